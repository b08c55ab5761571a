"""The full design report: ``delta-ctrl report`` with its defaults (every section, HTML and PDF).

Goal (issue 16): the full report < 30 s wall on 2 cores. Each run is a fresh ``delta-ctrl
report`` into a temporary directory, timed from outside (interpreter start included) beside
the wall time the command prints (its timing table adds up to it). The machine's own speed
varies over a day on this shared 2-core machine, so a pure-Python loop is timed before the
runs as information (2.8 to 5.1 s when measured for issue 16; the report took 25-26 s when
the loop took about 3 s, 31-35 s in slower spells).

Run: .venv/bin/python benchmarks/bench_report.py [--repeat 3]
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


def one_report(out: Path) -> tuple[float, float]:
    """One ``delta-ctrl report --out out --force``: (wall time from outside, the wall time it prints) [s]."""
    t0 = time.perf_counter()
    run = subprocess.run([str(HERE / "delta-ctrl"), "report", "--out", str(out), "--force"], check=True,
                         capture_output=True, text=True)
    outside = time.perf_counter() - t0
    m = re.search(r"^wall time ([\d.]+) s$", run.stdout, re.M)
    return outside, float(m.group(1)) if m else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1, help="reports to run (default 1, about 30 s each)")
    args = ap.parse_args()
    load = os.getloadavg()[0]
    loop = python_loop()
    print(f"delta-ctrl report (defaults, every section, HTML and PDF), {args.repeat} run(s) "
          f"(load average {load:.2f} on 2 cores; a pure-Python loop took {loop:.2f} s, information)\n")
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            outside, printed = one_report(Path(tmp) / f"r{k}")
            ratio = outside / GOAL
            print(f"run {k + 1}: {outside:6.1f} s wall from outside ({printed:.1f} s printed by the command) "
                  f"= {ratio:.2f} x the goal {GOAL:g} s: {'met' if ratio < 1 else 'NOT met'}")


if __name__ == "__main__":
    main()
