"""The certificate's speed goals (issue 16), each against its baseline measured in this run.

- ``delta-ctrl certify`` (default: case 1, 10^5 samples): its computation after start-up
  (the CLI's ``run`` in this process, imports done), goal < 1.0 s;
- ``delta-ctrl certify --samples 1e6``: the same, goal < 5 s;
- beside them, what a user's fresh ``delta-ctrl certify`` process takes: its wall time
  minus the CLI's start-up (``python -c "import delta_ctrl.cli"``), and minus the start-up
  with the modules certify imports (casadi, numpy, scipy.special, the bounds), each
  sample printed (fresh processes interleaved with their start-ups, the compile cache
  warm as a user's second and later runs find it; as Python is set here and, where
  ``PYTHONDONTWRITEBYTECODE`` is set, also with Python's bytecode cache, its default),
  and the first use on a machine (an empty compile cache: the sampling functions and the
  refinement NLPs are compiled);
- the refinement of the six bounds from the same starts on compiled NLPs (the default when
  a C compiler is present) against the interpreted ones (the previous path;
  ``BoundsEngine(compiled_refinement=False)``);
- M's extreme eigenvalues at 10^6 configurations: one closed-form evaluation for beta1
  and beta2 against two LAPACK ``eigvalsh`` calls (the previous path).

Run: .venv/bin/python benchmarks/bench_certify.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import best_of, verdict
from delta_ctrl import DeltaModel
from delta_ctrl.bounds import BoundsEngine, _separated, _sym3_extreme_eigenvalues, sampled_bound
from delta_ctrl.cli import main as cli
from delta_ctrl.workspace import Workspace

NAMES = ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"]


def certify_seconds(args: list[str], repeat: int) -> float:
    """Best wall time of the CLI's certify in this process (start-up excluded)."""
    def once() -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            cli(["certify", *args])
    once()  # imports, caches of this process
    t, _ = best_of(once, repeat)
    return t


#: What a fresh process imports before certify computes (the CLI), and with the modules certify imports.
STARTUP = {"the CLI's start-up": "import delta_ctrl.cli",
           "start-up with certify's imports": "import delta_ctrl.cli, delta_ctrl.cli.certify, delta_ctrl.bounds, "
                                              "delta_ctrl.certificate, delta_ctrl.trajectory"}


def wall(cmd: list[str], env: dict[str, str] | None = None) -> float:
    """Wall time of one run of ``cmd`` in a fresh process [s] (output discarded; it must succeed or fail
    as certify does: exit status 0 or 1)."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env, check=False)
    dt = time.perf_counter() - t0
    if proc.returncode not in (0, 1):
        raise RuntimeError(f"{cmd} exited with {proc.returncode}: {proc.stderr[-500:]}")
    return dt


def fresh_certify(rounds: int, env: dict[str, str], what: str) -> None:
    """Print fresh ``delta-ctrl certify`` processes minus each start-up, every sample, interleaved."""
    certify = [sys.executable, "-m", "delta_ctrl.cli", "certify"]
    wall(certify, env)  # the first run writes what later runs find (compile cache, bytecode)
    runs: dict[str, list[float]] = {"certify": [], **{k: [] for k in STARTUP}}
    for _ in range(rounds):
        for label, code in STARTUP.items():
            runs[label].append(wall([sys.executable, "-c", code], env))
        runs["certify"].append(wall(certify, env))
    print(f"fresh process, {what} (`python -m delta_ctrl.cli certify`, {rounds} rounds): wall "
          + " ".join(f"{t:.3f}" for t in runs["certify"]) + " s")
    for label in STARTUP:
        net = [c - s for c, s in zip(runs["certify"], runs[label])]
        med = statistics.median(net)
        print(f"  minus {label} ({' '.join(f'{t:.3f}' for t in runs[label])} s): "
              + " ".join(f"{t:.3f}" for t in net) + f" s; median {med:.3f} s = {med:.2f} x the goal 1.0 s: "
              f"{verdict(1.0 / med, 1.0)}")


def first_use() -> None:
    """Print a fresh ``delta-ctrl certify`` with an empty compile cache (the first use on a machine)."""
    with tempfile.TemporaryDirectory(prefix="bench_certify_cache_") as empty:
        env = {**os.environ, "DELTA_CTRL_CACHE": str(Path(empty))}
        cold = wall([sys.executable, "-m", "delta_ctrl.cli", "certify"], env)
        start = wall([sys.executable, "-c", STARTUP["the CLI's start-up"]], env)
    print(f"first use on this machine (empty compile cache: the sampling functions and the five refinement "
          f"NLPs compiled): {cold:.3f} s wall, {cold - start:.3f} s after the CLI's start-up")


def fresh_processes(rounds: int) -> None:
    """:func:`fresh_certify` as Python is set here, and with Python's bytecode cache when it is off here
    (``PYTHONDONTWRITEBYTECODE``: every import compiles delta_ctrl's sources again, which a user's
    Python, writing its bytecode cache by default, does once), then :func:`first_use`."""
    fresh_certify(rounds, dict(os.environ), "Python as set here" + (
        " (PYTHONDONTWRITEBYTECODE: no bytecode cache)" if os.environ.get("PYTHONDONTWRITEBYTECODE") else ""))
    if os.environ.get("PYTHONDONTWRITEBYTECODE"):
        with tempfile.TemporaryDirectory(prefix="bench_certify_pyc_") as pyc:
            env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
            fresh_certify(rounds, {**env, "PYTHONPYCACHEPREFIX": pyc}, "with Python's bytecode cache (its default)")
    first_use()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores\n")

    t_default = certify_seconds([], args.repeat)
    print(f"certify (default, 1e5 samples), computation after start-up: {t_default:7.3f} s   "
          f"= {t_default:.2f} x the goal 1.0 s: {verdict(1.0 / t_default, 1.0)}")
    t_million = certify_seconds(["--samples", "1e6"], 1)
    print(f"certify --samples 1e6, computation after start-up:        {t_million:7.3f} s   "
          f"= {t_million / 5:.2f} x the goal 5 s: {verdict(5.0 / t_million, 1.0)}")

    fresh_processes(args.repeat)

    model = DeltaModel()
    V = 8.0
    interpreted = BoundsEngine(model, Workspace(joint_speed_bound=V), compiled_refinement=False)
    compiled = BoundsEngine(model, Workspace(joint_speed_bound=V), compiled_refinement=True)
    sampled = interpreted.sample(NAMES, 10**5, V_m=V, show_progress=False)
    starts = {}
    for k in NAMES:
        bound = sampled_bound(k)
        rows = [u[: bound.dims] for _, u in sampled[k][1]]
        starts[k] = [bound.decode(interpreted, u[None, :], V) for u in _separated(rows, bound.starts)]
    t0 = time.perf_counter()
    for eng in (interpreted, compiled):
        for k in NAMES:
            eng._nlp(k)  # build (and for the compiled engine, compile or load from the cache)
    setup = time.perf_counter() - t0

    def refine_all(eng: BoundsEngine) -> dict[str, float]:
        return {k: max(v for v, _ in eng.refine(k, starts[k], V_m=V)) if k != "beta1" else
                min(v for v, _ in eng.refine(k, starts[k], V_m=V)) for k in NAMES}

    t_int, v_int = best_of(lambda: refine_all(interpreted), args.repeat)
    t_cmp, v_cmp = best_of(lambda: refine_all(compiled), args.repeat)
    worst = max(abs(v_cmp[k] / v_int[k] - 1) for k in NAMES)
    print(f"refinement of the six bounds (21 IPOPT solves): interpreted {t_int:.3f} s, compiled {t_cmp:.3f} s "
          f"= {t_cmp / t_int:.2f} x the previous path; largest relative difference of the bounds {worst:.1e} "
          f"(NLPs built/compiled/loaded once: {setup:.1f} s)")

    rng = np.random.default_rng(0)
    n = 10**6
    X = np.column_stack([0.15 * np.sqrt(rng.random(n)) * np.cos(th := 2 * np.pi * rng.random(n)),
                         0.15 * np.sqrt(rng.random(n)) * np.sin(th), rng.uniform(-0.47, -0.33, n)])
    M = model.batch("mass_matrix", model.batch("ik", X, check=False), check=False)
    t_prev, ev = best_of(lambda: (np.linalg.eigvalsh(M)[:, 0], np.linalg.eigvalsh(M)[:, -1]), args.repeat)
    t_now, lohi = best_of(lambda: _sym3_extreme_eigenvalues(M), args.repeat)
    err = max(np.max(np.abs(lohi[0] - ev[0])) / ev[0].min(), np.max(np.abs(lohi[1] - ev[1])) / ev[1].min())
    print(f"beta1 and beta2 eigenvalues at 1e6 points: previous (eigvalsh twice) {t_prev:.3f} s, now (closed form "
          f"once) {t_now:.3f} s = {t_now / t_prev:.2f} x; largest relative difference {err:.1e}")


if __name__ == "__main__":
    main()
