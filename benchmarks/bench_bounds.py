"""Benchmark: all bounds of the default workspace, batched vs a per-point Python loop.

Samples 10^5 Sobol points per bound (beta1, beta2, K_c, K_G, mu, l_d; V_m = 8 rad/s, the
default mismatch) through the batched CasADi path, then refines; and evaluates the same
samples one by one through the numpy wrappers of DeltaModel (l_d with models built for the
perturbed robots). Prints both times and their ratio, and the time of the whole
certificate of case 1 (trajectory, bounds, verdict). Goals: certificate < 5 s, batched
sampling >= 50x faster than the loop.

Usage: .venv/bin/python benchmarks/bench_bounds.py [--samples N] [--loop-samples N]
(``--loop-samples`` times the loop on the first N samples only and scales the time.)
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from delta_ctrl import DeltaModel
from delta_ctrl.bounds import BoundsEngine, sampled_bound
from delta_ctrl.certificate import certify_trajectory
from delta_ctrl.gains import Gains
from delta_ctrl.trajectory import case_trajectory
from delta_ctrl.workspace import Workspace, sobol

from _common import verdict

NAMES = ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"]
V_M = 8.0


def loop(engine: BoundsEngine, U: np.ndarray) -> dict[str, float]:
    """The same samples, one point at a time through the numpy wrappers."""
    m = engine.model
    mm = engine.mismatch
    names = mm.parameter_names
    st = {k: sampled_bound(k).decode(engine, U, V_M) for k in NAMES}
    trues: dict[tuple, DeltaModel] = {}
    best = {"beta1": np.inf, **{k: -np.inf for k in NAMES[1:]}}
    for i in range(len(U)):
        q = m.ik(st["beta1"]["p"][i])
        ev = np.linalg.eigvalsh(m.mass_matrix(q))
        best["beta1"] = min(best["beta1"], ev[0])
        best["beta2"] = max(best["beta2"], ev[-1])
        best["K_G"] = max(best["K_G"], np.linalg.norm(m.gravity(q)))
        best["K_c"] = max(best["K_c"], np.linalg.norm(m.coriolis_matrix(q, st["K_c"]["v"][i]), 2))
        best["mu"] = max(best["mu"], np.linalg.norm(m.coriolis_matrix(q, st["mu"]["qd"][i]), 2))
        s = st["l_d"]
        theta = s["theta"][i]
        key = tuple(theta)
        if key not in trues:
            trues[key] = DeltaModel(m.params.replace(**dict(zip(names, theta))), jit=False)
        true = trues[key]
        qd = s["qd"][i]
        wf = mm.viscous_friction * qd + s["c"][i] + s["w"][i]
        qdd = true.forward_dynamics(q, qd, s["a"][i] - wf)
        d = ((true.mass_matrix(q) - m.mass_matrix(q)) @ qdd
             + (true.coriolis_matrix(q, qd) - m.coriolis_matrix(q, qd)) @ qd
             + true.gravity(q) - m.gravity(q) + wf)
        best["l_d"] = max(best["l_d"], np.linalg.norm(d))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10**5)
    ap.add_argument("--loop-samples", type=int, default=None)
    args = ap.parse_args()
    n = args.samples

    t = time.perf_counter()
    model = DeltaModel()
    engine = BoundsEngine(model, Workspace(joint_speed_bound=V_M))
    engine.compute(NAMES, 2048, V_m=V_M, show_progress=False)  # builds, compiles, solvers
    t_setup = time.perf_counter() - t

    t = time.perf_counter()
    sampled = engine.sample(NAMES, n, V_m=V_M, show_progress=False)
    t_batch = time.perf_counter() - t
    t = time.perf_counter()
    refined = engine.compute(NAMES, n, V_m=V_M, show_progress=False)
    t_all = time.perf_counter() - t

    n_loop = args.loop_samples or n
    U = sobol(21, n_loop)
    t = time.perf_counter()
    ref = loop(engine, U)
    t_loop = (time.perf_counter() - t) * n / n_loop

    print(f"bounds of the default workspace, V_m = {V_M} rad/s, default mismatch, {n} samples per bound")
    print(f"{'bound':6} {'batched sample max':>20} {'loop max':>14} {'refined':>14}")
    for k in NAMES:
        sv = sampled[k][0][-1][1]
        print(f"{k:6} {sv:20.9g} {ref[k] if n_loop == n else float('nan'):14.9g} {refined[k].value:14.9g}")
        if n_loop == n and not np.isclose(sv, ref[k], rtol=1e-9, atol=0):
            print(f"   MISMATCH between batched and loop for {k}")
    print(f"\nsetup (build, JIT compile, solvers, once): {t_setup:8.3f} s")
    print(f"batched sampling, all bounds:              {t_batch:8.3f} s")
    print(f"batched sampling + refinement:             {t_all:8.3f} s")
    print(f"per-point loop over the numpy wrappers:    {t_loop:8.3f} s"
          + ("" if n_loop == n else f"  (timed on {n_loop} samples, scaled)"))
    print(f"ratio loop / batched sampling:             {t_loop / t_batch:8.1f} x   "
          f"(goal >= 50 x: {verdict(t_loop / t_batch, 50)})")

    t = time.perf_counter()
    m2 = DeltaModel()
    traj = case_trajectory(1, model=m2)
    cert = certify_trajectory(m2, Gains.paper(), qd_d=traj.qd, qdd_d=traj.qdd, t=traj.t, samples=n,
                              show_progress=False)
    t_cert = time.perf_counter() - t
    print(f"whole certificate, case 1, cold (model, trajectory, {n} samples + refinement): "
          f"{t_cert:.3f} s   (goal < 5 s: {verdict(5.0 / t_cert, 1.0)})")
    print(cert.verdict())


if __name__ == "__main__":
    main()
