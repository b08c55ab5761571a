"""``delta-ctrl sweep``: a Monte-Carlo robustness sweep of the controllers (:mod:`delta_ctrl.sweep`).

Runs N scenarios of a scenario file, chunk by chunk, locally (K worker processes) or on
an existing Dask scheduler, into a results directory that ``--resume`` continues; prints
the summary statistics (``--json``: one object, the same whatever executor ran the
scenarios). A progress bar goes to stderr on a terminal (never under CI). Exit status 0,
2 on bad input (a bad scenario file, a directory holding another sweep, an unreachable
scheduler).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from . import add_command
from .common import add_json_option, add_robot_option, load_robot, positive_int, print_json

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``sweep`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "sweep")
    p.add_argument("--scenarios", metavar="FILE", type=Path, default=None,
                   help="scenario file (TOML: [sweep], [parameters.*]); default configs/sweep_default.toml")
    p.add_argument("--n", metavar="N", type=positive_int, required=True, help="number of scenarios")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", default=None,
                       help="address of an existing Dask scheduler (e.g. tcp://127.0.0.1:8786): chunks are its tasks")
    where.add_argument("--local-workers", metavar="K", type=positive_int, default=None,
                       help="local processes computing chunks: this one and K-1 spawned (default: the number of cores)")
    p.add_argument("--chunk", metavar="C", type=positive_int, default=None,
                   help="scenarios per chunk (one task, one file); default 25")
    p.add_argument("--out", metavar="DIR", type=Path, default=None,
                   help="results directory (default reports/sweep_<spec id>_n<N>)")
    p.add_argument("--resume", action="store_true", help="continue the sweep in --out: only missing chunks run")
    p.add_argument("--figures", action="store_true", help="also write the figures (PNG) into the results directory")
    add_robot_option(p)
    add_json_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run or resume the sweep and print its summary; exit status 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl sweep``.

    Returns
    -------
    int
        Exit status: 0: the sweep ran (or resumed) and its summary was printed.
    """
    from ..sweep import DEFAULT_CHUNK, SWEEP_DEFAULT_FILE, analyse, load_scenarios, run_sweep
    from ..sweep.runner import terminal_progress

    spec = load_scenarios(args.scenarios if args.scenarios is not None else SWEEP_DEFAULT_FILE)
    params, _ = load_robot(args.robot)
    out = args.out if args.out is not None else Path("reports") / f"sweep_{spec.identity()}_n{args.n}"
    if args.out is None:
        out.parent.mkdir(exist_ok=True)
    workers = args.local_workers if args.local_workers is not None else (os.cpu_count() or 1)
    res = run_sweep(spec, args.n, out, chunk=args.chunk or DEFAULT_CHUNK, workers=workers,
                    scheduler=args.scheduler, resume=args.resume, robot=params, progress=terminal_progress())
    a = analyse(spec, args.n, res.table, res.bounds)
    if args.figures:
        for name in ("distributions", "paired", "sensitivity", "margin"):
            fig = getattr(a, f"plot_{name}")()
            fig.savefig(res.out / f"{name}.png", dpi=120)
    if args.json:
        print_json(a.as_dict())
        return 0
    print(a.table_text())
    rate = res.computed / res.seconds if res.seconds > 0 else 0.0
    print(f"\nresults: {res.out} ({res.computed} scenarios computed in {res.seconds:.1f} s, "
          f"{rate:.1f} scenarios/s; {args.n - res.computed} resumed)", file=sys.stdout)
    return 0
