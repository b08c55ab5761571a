"""The full design report: ``delta-ctrl report`` with its defaults (every section, HTML and PDF).

Goal (issue 16): the full report < 30 s wall on 2 cores. Each run is a fresh ``delta-ctrl
report`` into a temporary directory, timed from outside (interpreter start included) beside
the wall time the command prints (its timing table adds up to it). The machine's own speed
varies over a day on this shared 2-core machine (issue 16 measured the report at 25-26 s and,
in slower spells, at 31-35 s), so a pure-Python loop is timed before the runs as information.

The runs use the compiled CasADi functions that earlier runs left in the disk cache
(``delta_ctrl.numeric.cache_dir``), as a user's second and later reports do. What a user's
first report costs, compiling them, is printed first as information: one run with an empty
cache (``DELTA_CTRL_CACHE`` set to a new temporary folder; ``--no-cold`` leaves it out).

Run: .venv/bin/python benchmarks/bench_report.py [--repeat 3] [--no-cold]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(sys.executable).parent

#: The goal of issue 16 [s].
GOAL = 30.0


def python_loop() -> float:
    """Seconds of a pure-Python loop of 3e7 multiply-adds (the machine's speed, information)."""
    t0 = time.perf_counter()
    x = 0
    for i in range(30_000_000):
        x += i * i
    return time.perf_counter() - t0


def one_report(out: Path, cache: Path | None = None) -> tuple[float, float]:
    """One ``delta-ctrl report --out out --force``: (wall time from outside, the wall time it prints) [s].

    With ``cache``, the compiled functions are kept there (``DELTA_CTRL_CACHE``) instead of the user's cache.
    """
    env = {**os.environ, "DELTA_CTRL_CACHE": str(cache)} if cache is not None else None
    t0 = time.perf_counter()
    run = subprocess.run([str(HERE / "delta-ctrl"), "report", "--out", str(out), "--force"], check=True,
                         capture_output=True, text=True, env=env)
    outside = time.perf_counter() - t0
    m = re.search(r"^wall time ([\d.]+) s$", run.stdout, re.M)
    return outside, float(m.group(1)) if m else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="reports to run (default 1, about 30 s each)")
    ap.add_argument("--no-cold", dest="cold", action="store_false",
                    help="leave out the first-use run with an empty compile cache (about 60 s, information)")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    loop = python_loop()
    print(f"delta-ctrl report (defaults, every section, HTML and PDF), {args.repeat} run(s) "
          f"(load average {load:.2f} on 2 cores; a pure-Python loop took {loop:.2f} s, information)\n")
    with tempfile.TemporaryDirectory() as tmp:
        if args.cold:
            cache = Path(tmp) / "empty-cache"
            cache.mkdir()
            outside, printed = one_report(Path(tmp) / "cold", cache)
            print(f"first use (information): {outside:6.1f} s wall from outside ({printed:.1f} s printed), with an empty "
                  f"compile cache: compiling the CasADi functions that the runs below find compiled")
        for k in range(args.repeat):
            outside, printed = one_report(Path(tmp) / f"r{k}")
            ratio = outside / GOAL
            print(f"run {k + 1}: {outside:6.1f} s wall from outside ({printed:.1f} s printed by the command) "
                  f"= {ratio:.2f} x the goal {GOAL:g} s: {'met' if ratio < 1 else 'NOT met'}")


if __name__ == "__main__":
    main()
