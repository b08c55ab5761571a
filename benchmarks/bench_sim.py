"""Closed-loop simulation speed: one run, the same run as a per-step Python loop, and a
batch of 100 scenarios, all in one run of this script.

Case 1 (the paper's time law), NPD-SMC with sign switching, the lab plant. Goals
(issue 4): one run at least 500x faster than real time, and at least 100x faster
than the per-step Python loop calling the same compiled CasADi step function.

    .venv/bin/python benchmarks/bench_sim.py [--scenarios 100]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _common import best_of, verdict
from delta_ctrl import DeltaModel
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.gains import Gains
from delta_ctrl.plant import load_plant
from delta_ctrl.simulate import Simulator
from delta_ctrl.trajectory import case_trajectory


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    m = ap.parse_args().scenarios

    model = DeltaModel()
    traj = case_trajectory(1, model=model)
    gains = Gains.paper()
    spec = ControllerSpec("npd-smc", "sign")
    t0 = time.perf_counter()
    sim = Simulator(model, load_plant("lab"))
    build = time.perf_counter() - t0
    sim.run(traj, gains, spec)  # warm up
    duration = traj.duration

    t_run, res = best_of(lambda: sim.run(traj, gains, spec), repeat=20)
    t_loop, q_loop = best_of(lambda: sim.run_python_loop(traj, gains, spec), repeat=3)
    np.testing.assert_allclose(q_loop, res.q, rtol=0, atol=1e-12)

    rng = np.random.default_rng(0)
    scen_gains = [gains.replace(h=float(h), kp0=float(k)) for h, k in zip(rng.uniform(1, 3, m), rng.uniform(1.5, 3, m))]
    offsets = list(sim.encoder_offsets(m, seed=1))
    sim.run_many(traj, scen_gains, [spec], encoder_offsets=offsets)  # warm up the mapped function
    t_batch, _ = best_of(lambda: sim.run_many(traj, scen_gains, [spec], encoder_offsets=offsets), repeat=3)

    steps = len(traj.t)
    rtf = duration / t_run
    print(f"case 1, NPD-SMC (sign), lab plant: {steps} steps of 1 ms ({duration:.3f} s simulated), "
          f"{sim.substeps} RK4 sub-step(s); compiled in {build:.2f} s")
    print(f"one run (compiled mapaccum)   {1e3 * t_run:9.3f} ms   {1e6 * t_run / steps:7.3f} us/step   "
          f"real-time factor {rtf:8.0f}x   goal >= 500x: {verdict(rtf, 500)}")
    ratio = t_loop / t_run
    print(f"per-step Python loop          {1e3 * t_loop:9.3f} ms   {1e6 * t_loop / steps:7.3f} us/step   "
          f"compiled run {ratio:.0f}x faster   goal >= 100x: {verdict(ratio, 100)}")
    per_run = t_batch / m
    print(f"{m} scenarios (Function.map, 2 threads) {1e3 * t_batch:9.2f} ms   {1e3 * per_run:.3f} ms/run   "
          f"{m * duration / t_batch:8.0f}x real time   {t_run / per_run:.2f}x the throughput of single runs")


if __name__ == "__main__":
    main()
