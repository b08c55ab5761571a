"""The benchmarks' reproductions of previous paths still run against today's code.

``benchmarks/bench_sim.py`` reproduces the simulator's previous single-run path to measure the
overhead goal of issue 16 against it; when the chunk functions gained an output the
reproduction broke and ``make bench`` with it. This holds the reproduction equal to
:meth:`Simulator.run` (tolerance 0: the same compiled chunk calls on the same inputs).
"""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np

from delta_ctrl import DeltaModel
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.gains import Gains
from delta_ctrl.plant import load_plant
from delta_ctrl.simulate import Simulator
from delta_ctrl.trajectory import case_trajectory

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def _bench_module(name: str):
    """Import a benchmark script as the script sees its helpers (``benchmarks/`` on the path)."""
    if str(BENCHMARKS) not in sys.path:
        sys.path.insert(0, str(BENCHMARKS))
    return importlib.import_module(name)


def test_bench_sim_previous_path_equals_run() -> None:
    bench = _bench_module("bench_sim")
    model = DeltaModel()
    traj = case_trajectory(1, model=model)
    gains, spec = Gains.paper(), ControllerSpec("npd-smc", "sign")
    sim = Simulator(model, load_plant("lab"))
    q_prev = bench.previous_run(sim, traj, gains, spec)
    np.testing.assert_allclose(q_prev, sim.run(traj, gains, spec).q, rtol=0, atol=0)
