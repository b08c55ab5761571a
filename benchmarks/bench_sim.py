"""Closed-loop simulation speed: one run, its overhead against the previous path, the same run
as a per-step Python loop, and a batch of 100 scenarios, all in one run of this script.

Case 1 (the paper's time law), NPD-SMC with sign switching, the lab plant. Goals:
one run at least 500x faster than real time and at least 100x faster than the per-step
Python loop calling the same compiled CasADi step function (issue 4); the single-run
overhead (everything but the compiled chunk calls: argument packing, result unpacking,
checks) at most half that of the previous path (issue 16), which this script reproduces
(``previous_run``: one call per chunk, a new FunctionBuffer per call, the plant vector
rebuilt, the checks run by run) and measures beside it.

    .venv/bin/python benchmarks/bench_sim.py [--scenarios 100]
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from _common import best_of, verdict
from delta_ctrl import DeltaModel
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.gains import Gains
from delta_ctrl.plant import load_plant
from delta_ctrl.simulate import MAX_JOINT_ERROR, Reference, Simulator, _segments
from delta_ctrl.trajectory import case_trajectory

N_STATE = 15


def _call(fn, arrays):
    """evaluate_dense as it was: a new FunctionBuffer on every call."""
    buf, run = fn.buffer()
    inputs = [np.ascontiguousarray(a, dtype=float) for a in arrays]
    for i, a in enumerate(inputs):
        buf.set_arg(i, memoryview(a))
    outs = [np.empty((fn.size2_out(i), fn.size1_out(i))) for i in range(fn.n_out())]
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    run()
    return [o.T for o in outs]


def previous_run(sim: Simulator, traj, gains: Gains, spec: ControllerSpec) -> np.ndarray:
    """One run through the previous path of Simulator.run (before issue 16); returns q."""
    ref = Reference(np.asarray(traj.t, float), np.asarray(traj.q, float), np.asarray(traj.qd, float),
                    np.asarray(traj.x, float))
    np.allclose(np.diff(ref.t), ref.t[1] - ref.t[0], rtol=1e-9, atol=1e-12)  # its check of the reference
    plant = sim.plant
    sim._plant_vectors.clear()  # the plant vector was rebuilt on every run
    P = np.concatenate([sim._control_vector(gains, spec, None), sim.plant_vector(plant)])[None, :]
    R = sim._inputs(ref, None, plant)
    Z0 = sim.initial_state(ref, None, plant)[None, :]
    n = len(ref.t)
    total = R.shape[0]
    states = np.empty((1, total + 1, N_STATE))
    cond = np.empty((1, total, 5))
    states[:, 0] = Z0
    for start, stop in _segments(n):
        K = stop - start
        fn = sim.chunk_functions[K]
        outs = _call(fn, [Z0, R[start:stop], P])  # every output is allocated and computed
        Z, D = outs[fn.index_out("Z")], outs[fn.index_out("cond")]
        Zc = Z.T.reshape(1, K, N_STATE)
        states[:, start + 1: stop + 1] = Zc
        cond[:, start:stop] = D.T.reshape(1, K, 5)
        Z0 = Zc[:, -1].copy()
    block, c = states[0, :n], cond[0, :n]  # its checks, run by run
    finite = np.all(np.isfinite(block[:, 0:6]), axis=1)
    with np.errstate(invalid="ignore"):
        np.abs(ref.q - block[:, 0:3]).max(axis=1) > MAX_JOINT_ERROR
    sim.model.conditioning_problem(block[:, 0:3], c[:, 0], c[:, 1], c[:, 2:].T)
    assert finite.all()
    return block[:, 0:3].copy()


def compiled_only(sim: Simulator, R: np.ndarray, P: np.ndarray, Z0: np.ndarray, n: int) -> None:
    """The compiled chunk calls alone, back to back (the floor of a run)."""
    z = Z0
    for start, stop in _segments(n):
        Z = _call(sim.chunk_functions[stop - start], [z, R[start:stop], P])[0]
        z = Z.T[-1:].copy()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=100)
    m = ap.parse_args().scenarios

    model = DeltaModel()
    traj = case_trajectory(1, model=model)
    gains = Gains.paper()
    spec = ControllerSpec("npd-smc", "sign")
    t0 = __import__("time").perf_counter()
    sim = Simulator(model, load_plant("lab"))
    build = __import__("time").perf_counter() - t0
    sim.run(traj, gains, spec)  # warm up
    duration = traj.duration

    ref = Reference.from_trajectory(traj)
    R = sim._inputs(ref, None)
    P = sim.parameters(gains, spec)[None, :]
    Z0 = sim.initial_state(ref)[None, :]
    t_run, res = best_of(lambda: sim.run(traj, gains, spec), repeat=50)
    t_prev, q_prev = best_of(lambda: previous_run(sim, traj, gains, spec), repeat=50)
    t_core, _ = best_of(lambda: compiled_only(sim, R, P, Z0, len(ref.t)), repeat=50)
    np.testing.assert_allclose(q_prev, res.q, rtol=0, atol=0)
    t_loop, q_loop = best_of(lambda: sim.run_python_loop(traj, gains, spec), repeat=3)
    np.testing.assert_allclose(q_loop, res.q, rtol=0, atol=1e-12)

    rng = np.random.default_rng(0)
    scen_gains = [gains.replace(h=float(h), kp0=float(k)) for h, k in zip(rng.uniform(1, 3, m), rng.uniform(1.5, 3, m))]
    offsets = list(sim.encoder_offsets(m, seed=1))
    sim.run_many(traj, scen_gains, [spec], encoder_offsets=offsets)  # warm up; measures threads vs serial
    t_batch, _ = best_of(lambda: sim.run_many(traj, scen_gains, [spec], encoder_offsets=offsets), repeat=3)

    steps = len(traj.t)
    rtf = duration / t_run
    print(f"case 1, NPD-SMC (sign), lab plant: {steps} steps of 1 ms ({duration:.3f} s simulated), "
          f"{sim.substeps} RK4 sub-step(s); compiled in {build:.2f} s (load average {os.getloadavg()[0]:.2f} "
          f"on {os.cpu_count()} cores)")
    print(f"one run (compiled mapaccum)   {1e3 * t_run:9.3f} ms   {1e6 * t_run / steps:7.3f} us/step   "
          f"real-time factor {rtf:8.0f}x   goal >= 500x: {verdict(rtf, 500)}")
    over, over_prev = t_run - t_core, t_prev - t_core
    print(f"  compiled chunk calls alone  {1e3 * t_core:9.3f} ms; overhead of a run {1e3 * over:.3f} ms "
          f"({100 * over / t_run:.0f} %), previous path {1e3 * over_prev:.3f} ms ({100 * over_prev / t_prev:.0f} %): "
          f"ratio {over / over_prev:.2f}   goal <= 0.5: {verdict(0.5 * over_prev / over, 1.0)}")
    ratio = t_loop / t_run
    print(f"per-step Python loop          {1e3 * t_loop:9.3f} ms   {1e6 * t_loop / steps:7.3f} us/step   "
          f"compiled run {ratio:.0f}x faster   goal >= 100x: {verdict(ratio, 100)}")
    per_run = t_batch / m
    print(f"{m} scenarios (run_many, {sim.parallel_mode} as measured) {1e3 * t_batch:9.2f} ms   "
          f"{1e3 * per_run:.3f} ms/run   {m * duration / t_batch:8.0f}x real time   "
          f"{t_run / per_run:.2f}x the throughput of single runs")


if __name__ == "__main__":
    main()
