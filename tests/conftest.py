"""Shared fixtures: one model of the paper's robot per test session (building it costs ~50 ms)."""

from __future__ import annotations

import numpy as np
import pytest

from delta_ctrl import DeltaModel, DeltaParams


@pytest.fixture(scope="session")
def params() -> DeltaParams:
    return DeltaParams.paper()


@pytest.fixture(scope="session")
def model(params: DeltaParams) -> DeltaModel:
    return DeltaModel(params)


@pytest.fixture()
def rng() -> np.random.Generator:
    return np.random.default_rng(20181029)
