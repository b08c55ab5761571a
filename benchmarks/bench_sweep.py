"""Sweep throughput: scenarios per second on 1 and 2 local workers and on a Dask LocalCluster,
and the wall time of a large sweep, all measured in one run of this script.

The default scenario file (configs/sweep_default.toml: both cases, three controllers, the
lab plant's uncertainty), the same scenarios for every executor. Goals (issue 15):

- 2 local workers at least 1.8x the scenarios per second of 1 worker;
- a LocalCluster of 2 worker processes on 127.0.0.1 within 20 % of 2 local workers;
- N = 10 000 scenarios in less than 5 minutes on 2 cores.

Other programs loading the machine lower every figure, and on this virtual machine the
speed of one process's computation drifts by tens of per cent from minute to minute (and
between two processes at the same time). So the three phases (1 worker, 2 workers, the
cluster) are repeated ``--repeat`` times, interleaved (the order reversed every other
round, so that a drift falls on every phase alike): every sample is printed, each round
gives its two ratios of adjacent phases, and the verdicts are on the medians of those
ratios.

    .venv/bin/python benchmarks/bench_sweep.py [--n 2000] [--n-large 10000] [--repeat 3] [--lead-in S] [--chunk 25]

``--n-large 0`` measures the throughput only, ``--n 0`` the large run only (e.g. as two
short exclusive holds of the machine).

The analysis (scipy.stats) is imported only for the large run's summary: a spawned worker
(local or the cluster's) re-imports this script, and a module-level import would add
scipy.stats to every worker's start, which the workers of ``delta-ctrl sweep`` (whose CLI
imports the analysis lazily) do not pay.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from contextlib import contextmanager
from collections.abc import Iterator

from _common import verdict
from delta_ctrl.sweep import SWEEP_DEFAULT_FILE, load_scenarios, run_sweep


def rate(spec, n: int, chunk: int, **kw) -> tuple[float, float, float]:
    """Scenarios per second over the wall time (starting the workers included), the wall
    time, and the rate once every worker has delivered its first chunk (start-up excluded)."""
    stamps: list[tuple[float, int]] = []
    t0 = time.perf_counter()
    res = run_sweep(spec, n, None, chunk=chunk, progress=lambda done, total, r: stamps.append((time.perf_counter(), done)),
                    **kw)
    wall = time.perf_counter() - t0  # includes starting the workers
    assert res.scenarios_done == n
    k = min(int(kw.get("workers", 2)), len(stamps)) - 1  # the k-th result: every worker has started
    (ta, da), (tb, db) = stamps[k], stamps[-1]
    steady = (db - da) / (tb - ta) if tb > ta else float("nan")
    return n / wall, wall, steady


def _load() -> str:
    """The load averages over 1, 5 and 15 minutes."""
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


@contextmanager
def _environment_kept() -> Iterator[None]:
    """Restore this process's environment afterwards: a Dask nanny writes its
    ``pre-spawn-environ`` (``MALLOC_TRIM_THRESHOLD_``, ``OMP_NUM_THREADS``, ...) into its
    own process's ``os.environ`` before spawning a worker, and the local workers spawned by
    a later phase would inherit it, which those of ``delta-ctrl sweep`` never do."""
    saved = dict(os.environ)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _cluster_rate(spec, n: int, chunk: int) -> tuple[float, float, float]:
    """:func:`rate` through a fresh LocalCluster of 2 single-thread worker processes, started
    before the clock (an existing cluster, as ``--scheduler`` assumes)."""
    import distributed

    with _environment_kept(), distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, host="127.0.0.1", processes=True, dashboard_address=None,
            silence_logs=40) as cluster:
        return rate(spec, n, chunk, scheduler=cluster.scheduler_address)


#: A pure-Python loop of multiply-adds (no memory traffic): the machine's own pair scaling.
_LOOP = "x = 0.0\nfor i in range(8_000_000):\n    x = x * 0.999999 + 1.0\n"


def machine_pair_speedup() -> float:
    """How two cores scale for pure computation right now: one copy of :data:`_LOOP` in a
    fresh interpreter, then two copies at once; the work done per second by the pair over
    that of the one (2.0: two independent cores). On this virtual machine the figure
    drops in spells (the host gives the two virtual CPUs less than two cores), and every
    sweep phase measured in such a spell drops with it."""
    import subprocess
    import sys

    def run(copies: int) -> float:
        t0 = time.perf_counter()
        procs = [subprocess.Popen([sys.executable, "-c", _LOOP]) for _ in range(copies)]
        for p in procs:
            p.wait()
        return time.perf_counter() - t0

    one = run(1)
    return 2 * one / run(2)


def throughput(spec, n: int, chunk: int, repeat: int) -> None:
    """Scenarios per second on 1 and 2 local workers and on a LocalCluster of 2, ``repeat``
    interleaved rounds, every sample printed, with the goals' verdicts on the medians.

    Each wall time includes starting the workers (a sweep's real cost; the verdicts are on
    it); the cluster is started before its clock starts (an existing cluster, as
    ``--scheduler`` assumes). "Once started" is the rate after every worker's first chunk:
    how the computation itself scales, without the workers' imports and first builds."""
    phases = {"local, 1 worker": lambda: rate(spec, n, chunk, workers=1),
              "local, 2 workers": lambda: rate(spec, n, chunk, workers=2),
              "LocalCluster, 2 workers": lambda: _cluster_rate(spec, n, chunk)}
    speedups: list[float] = []
    clusters: list[float] = []
    for r in range(repeat):
        order = list(phases) if r % 2 == 0 else list(reversed(phases))
        got = {}
        print(f"round {r + 1} of {repeat} ({time.strftime('%H:%M:%S', time.gmtime())} UTC, load average {_load()}; "
              f"a pure-Python loop, two copies at once: {machine_pair_speedup():.2f}x one copy's rate)")
        for name in order:
            got[name] = phases[name]()
            rr, ww, ss = got[name]
            print(f"  {name + ':':25s} {rr:8.2f} scenarios/s  (N = {n}: {ww:.1f} s; once started {ss:.2f}/s)")
        (r1, _, s1), (r2, _, s2), (rc, _, sc) = (got[name] for name in phases)
        speedups.append(r2 / r1)
        clusters.append(rc / r2)
        print(f"  speed-up 1 -> 2 workers {r2 / r1:.2f}x (once started {s2 / s1:.2f}x); "
              f"cluster / local (2 workers) {rc / r2:.2f} (once started {sc / s2:.2f})")
    sp, cl = statistics.median(speedups), statistics.median(clusters)
    print(f"speed-up 1 -> 2 workers, every round: {', '.join(f'{v:.2f}x' for v in speedups)}; "
          f"median {sp:.2f}x (goal >= 1.8x): {verdict(sp, 1.8)}")
    print(f"cluster / local (2 workers), every round: {', '.join(f'{v:.2f}' for v in clusters)}; "
          f"median {cl:.2f} (goal >= 0.8): {verdict(cl, 0.8)}")
    print(f"load average {_load()} after the throughput runs")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=str(SWEEP_DEFAULT_FILE))
    ap.add_argument("--n", type=int, default=2000, help="scenarios of the throughput runs (0: skip)")
    ap.add_argument("--n-large", type=int, default=10_000, help="scenarios of the wall-time run (0: skip)")
    ap.add_argument("--repeat", type=int, default=3,
                    help="interleaved rounds of the three throughput phases (verdicts on the medians)")
    ap.add_argument("--lead-in", type=float, default=None, help="hold before the motion [s] (default: the file's)")
    ap.add_argument("--chunk", type=int, default=25)
    ap.add_argument("--summary", metavar="FILE", default=None,
                    help="also write the large run's summary (the JSON of delta-ctrl sweep --json) here")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error("--repeat must be >= 1")
    spec = load_scenarios(args.scenarios)
    if args.lead_in is not None:
        spec = spec.replace(lead_in=args.lead_in)
    print(f"scenario file {args.scenarios}; hold {spec.lead_in:g} s; cases {list(spec.cases)}; "
          f"{len(spec.controllers)} controllers; chunk {args.chunk}; {os.cpu_count()} cores; "
          f"load average {_load()} at the start")
    run_sweep(spec, 2, None, chunk=2)  # warm up: compile cache, certificate bounds
    if args.n:
        throughput(spec, args.n, args.chunk, args.repeat)
    if args.n_large:
        from delta_ctrl.sweep import analyse

        t0 = time.perf_counter()
        res = run_sweep(spec, args.n_large, None, chunk=args.chunk, workers=2)
        wall = time.perf_counter() - t0
        print(f"N = {args.n_large} on 2 local workers: {wall:.1f} s = {wall / 60:.2f} min (goal < 5 min): "
              f"{'met' if wall < 300 else 'NOT met'}")
        a = analyse(spec, args.n_large, res.table, res.bounds)
        print(a.table_text())
        if args.summary:
            import json

            from delta_ctrl.cli.common import to_jsonable

            with open(args.summary, "w") as fh:
                json.dump(to_jsonable(a.as_dict()), fh, indent=1)
    print(f"load average {_load()} at the end")


if __name__ == "__main__":
    main()
