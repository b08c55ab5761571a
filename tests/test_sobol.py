"""delta_ctrl.sobol draws scipy.stats.qmc.Sobol's scrambled points bit for bit, without importing scipy.stats."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy
from scipy.stats import qmc

from delta_ctrl.errors import ConfigError
from delta_ctrl.sobol import TABLE_DIMENSIONS, ScrambledSobol, _kernel, _table


def _scipy(dim: int, seed: int, sizes: list[int]) -> list[np.ndarray]:
    eng = qmc.Sobol(dim, scramble=True, seed=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the balance warning of prefixes
        return [eng.random(n) for n in sizes]


@pytest.mark.parametrize("compiled", [False, True])
def test_the_points_are_scipys_bit_for_bit(compiled: bool) -> None:
    if compiled and _kernel() is None:
        pytest.skip("no C compiler")
    sizes = [1, 7, 50, 0, 1000, 3, 64]
    for dim in (1, 2, 3, 5, 6, 21, TABLE_DIMENSIONS, TABLE_DIMENSIONS + 3):  # the last one: scipy's table
        for seed in (0, 1, 2**31 + 5):
            ours = ScrambledSobol(dim, seed)
            for n, ref in zip(sizes, _scipy(dim, seed, sizes)):
                np.testing.assert_array_equal(ours.random(n, compiled=compiled), ref)  # tolerance 0


def test_compiled_and_numpy_draws_continue_each_other() -> None:
    eng = ScrambledSobol(21, 3)
    got = np.vstack([eng.random(n, compiled=bool(i % 2)) for i, n in enumerate([5, 300, 1, 2000, 17])])
    np.testing.assert_array_equal(got, np.vstack(_scipy(21, 3, [2323])))


def test_the_table_is_scipys() -> None:
    with np.load(Path(scipy.__file__).parent / "stats" / "_sobol_direction_numbers.npz") as f:
        poly, vinit = f["poly"], f["vinit"]
    ours_poly, ours_vinit = _table(TABLE_DIMENSIONS)
    assert ours_poly == poly[:TABLE_DIMENSIONS].tolist()
    for d, row in enumerate(ours_vinit):
        m = max(1, ours_poly[d].bit_length() - 1)
        assert row == vinit[d, :m].tolist() and not vinit[d, m:].any()


def test_bad_dimensions_and_too_many_points_are_errors() -> None:
    with pytest.raises(ConfigError, match="dimension"):
        ScrambledSobol(0)
    eng = ScrambledSobol(2)
    eng.num_generated = 2**30 - 1
    with pytest.raises(ConfigError, match="2\\*\\*30"):
        eng.random(2)


def test_sampling_does_not_import_scipy_stats() -> None:
    code = ("import sys; from delta_ctrl.workspace import sobol; sobol(21, 10); "
            "print('scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
