"""Tuning speed: candidate evaluations per second of the batched path against a loop of single
compiled runs, the stability screen, and the wall time of ``delta-ctrl tune --budget 2000``.

Case 1, NPD-SMC with sign on the lab plant, 8 encoder offsets per candidate (the tuner's
search ensemble), the tuner's holds. Goals (issue 11): the batched path >= 20x the
evaluations per second of the loop; ``tune --budget 2000`` under 60 s on 2 cores. Both are
measured here, on this machine as it is loaded now (the script prints the load average).

Why the 20x cannot be reached on 2 cores is measured too. Batching can only (a) put the
second core to work and (b) save the fixed cost of a single run outside its compiled loop
(Python, argument packing, the call): with a fixed cost f per run, measured here on runs of
two samples, the ratio is at most ``2 / (1 - f / t_run)``, so 20x needs a single run to spend
over 90 % of its time outside the compiled loop. The batch mapped serially (one thread) is
printed too: on this machine it is *slower* per step than single runs (one large mapped call).

The stability screen (delta_ctrl.linear.LoopScreen, the tuner's constraint) is timed for
the same candidates against python-control's per-candidate analysis at the same points
(TuningProblem.stability_check, what ``delta-ctrl linear`` computes).

    .venv/bin/python benchmarks/bench_tune.py [--candidates 64] [--skip-cli] [--only-cli]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

import numpy as np

from _common import verdict
from delta_ctrl import DeltaModel
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.plant import load_plant
from delta_ctrl.simulate import Reference
from delta_ctrl.trajectory import case_trajectory
from delta_ctrl.tuning import TuningProblem, search_hold


def batched_against_loop(n_cand: int) -> None:
    model = DeltaModel()
    traj = case_trajectory(1, model=model)
    spec = ControllerSpec("npd-smc", "sign")
    # the simulation alone: no screen, every candidate is run
    problem = TuningProblem(model, load_plant("lab"), traj, spec, stability=None)
    rng = np.random.default_rng(0)
    lo, hi = np.array(problem.scipy_bounds).T
    cands = [problem.decode(u) for u in rng.uniform(lo, hi, (n_cand, len(lo)))]
    problem.evaluate(cands)  # compile / load the step, build and choose (serial or threads) the mapped functions
    sim = problem.sim

    t0 = time.perf_counter()
    batched = problem.evaluate(cands)
    t_batch = time.perf_counter() - t0
    threads, sim.threads = sim.threads, 1
    problem.evaluate(cands[:2])  # build the serial maps
    t0 = time.perf_counter()
    serial = problem.evaluate(cands)
    t_serial = time.perf_counter() - t0
    sim.threads = threads

    # the same runs, one compiled run (Simulator.run_many of one run) at a time
    t_start = float(traj.t[0])
    sim.run_many(Reference.from_trajectory(traj), [cands[0][0]], [spec], check=False)  # warm up
    t0 = time.perf_counter()
    looped = []
    for g, phi in cands:
        hold = search_hold(g, spec)
        ref = Reference.from_trajectory(traj).with_lead_in(hold)
        runs = [sim.run_many(ref, [g], [ControllerSpec("npd-smc", "sign", phi)], encoder_offsets=[o],
                             check=False)[0].after(t_start) for o in problem.search_offsets]
        looped.append(problem._judge(g, phi, runs, hold))
    t_loop = time.perf_counter() - t0

    def same(a: list, b: list) -> bool:
        return all(x.objective == y.objective or (np.isnan(x.objective) and np.isnan(y.objective)) for x, y in zip(a, b))

    n, k = len(cands), len(problem.search_offsets)
    steps = sum(int(round((search_hold(g, spec) + traj.t[-1] - traj.t[0]) / sim.dt)) + 1 for g, _ in cands) * k
    ratio = t_loop / t_batch
    print(f"{n} random candidates x {k} encoder offsets, holds by search_hold (the tuner's): {steps:.3g} steps")
    print(f"batched, mapped on {threads} threads ({sim.parallel_mode or 'serial'} chosen)  "
          f"{n / t_batch:8.1f} evaluations/s  {1e6 * t_batch / steps:6.3f} us/step")
    print(f"batched, mapped serially (1 thread)     {n / t_serial:8.1f} evaluations/s  {1e6 * t_serial / steps:6.3f} us/step"
          f"   same objectives: {same(batched, serial)}")
    print(f"loop of single compiled runs            {n / t_loop:8.1f} evaluations/s  {1e6 * t_loop / steps:6.3f} us/step"
          f"   same objectives: {same(batched, looped)}")
    print(f"batched / loop                          {ratio:8.2f}x   goal >= 20x: {verdict(ratio, 20)}")
    # the fixed cost of one run outside its compiled loop: single runs of two samples
    tiny = Reference(traj.t[:2], traj.q[:2], traj.qd[:2], traj.x[:2])
    g0, phi0 = cands[0]
    reps = 200
    sim.run_many(tiny, [g0], [spec], check=False)
    t0 = time.perf_counter()
    for _ in range(reps):
        sim.run_many(tiny, [g0], [ControllerSpec("npd-smc", "sign", phi0)], check=False)
    fixed = (time.perf_counter() - t0) / reps
    share = fixed * n * k / t_loop
    print(f"  fixed cost of a single run outside its compiled loop {1e3 * fixed:.3f} ms, {100 * share:.1f} % of the "
          f"loop's {1e3 * t_loop / (n * k):.2f} ms per run: on 2 cores batching can give at most "
          f"2 / (1 - {share:.3f}) = {2 / (1 - share):.2f}x")

    screened = TuningProblem(model, load_plant("lab"), traj, spec)
    t0 = time.perf_counter()
    screened.screen  # noqa: B018  (built once per tune)
    t_build = time.perf_counter() - t0
    screened.stability_of(cands[:2])
    t0 = time.perf_counter()
    figs = screened.stability_of(cands)
    t_screen = time.perf_counter() - t0
    few = cands[:4]
    t0 = time.perf_counter()
    checks = [screened.stability_check(g) for g, _ in few]
    t_pc = (time.perf_counter() - t0) / len(few)
    agree = all((f["violation"] == 0) == c["passed"] for f, c in zip(figs, checks))
    rejected = sum(f["violation"] > 0 for f in figs)
    print(f"stability screen ({len(screened.screen.names)} points): built in {t_build:.2f} s, then "
          f"{1e3 * t_screen / n:.2f} ms per candidate in a batch of {n} against {1e3 * t_pc:.0f} ms per candidate "
          f"by python-control ({t_pc * n / t_screen:.0f}x); it rejects {rejected} of {n} before any run; "
          f"verdicts agree on the first {len(few)}: {agree}")


def cli_wall() -> None:
    cmd = [sys.executable, "-m", "delta_ctrl.cli", "tune", "--case", "1", "--budget", "2000", "--json", "--no-progress"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    print(f"delta-ctrl tune --case 1 --budget 2000: {wall:.1f} s wall (bounds, screen, search and table)   "
          f"60 s / wall = {60.0 / wall:.2f}   goal < 60 s: {verdict(60.0 / wall, 1.0)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=64)
    ap.add_argument("--skip-cli", action="store_true", help="skip the tune --budget 2000 wall time")
    ap.add_argument("--only-cli", action="store_true", help="only the tune --budget 2000 wall time")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if not args.only_cli:
        batched_against_loop(args.candidates)
    if not args.skip_cli:
        cli_wall()
    print(f"load average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
