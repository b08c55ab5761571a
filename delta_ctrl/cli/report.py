"""``delta-ctrl report``: the design report for both cases, as HTML and PDF (:mod:`delta_ctrl.report`).

Writes ``DIR/report.html`` (one self-contained file, figures inline as SVG) and
``DIR/report.pdf`` (the same HTML rendered by WeasyPrint), atomically: a run that fails
leaves the previous report as it was. Progress goes to stderr when it is a terminal.
Exit status 0 when written (whatever the certificate's verdict, which the report and
the last lines printed give), 2 on bad input.
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ..errors import ConfigError
from ..plant import PLANT_PRESETS
from ..report import (
    DEFAULT_OUT,
    FORMATS,
    ReportSettings,
    build_report,
    elsewhere_note,
    parse_formats,
    pdf_problem,
    terminal_progress,
    write_report,
)
from . import add_command
from .common import add_gains_option, add_robot_option, check_out, format_table, positive_int

__all__ = ["register", "run"]


def _formats(text: str) -> tuple[str, ...]:
    try:
        return parse_formats(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``report`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "report")
    add_robot_option(p)
    add_gains_option(p)
    p.add_argument("--plant", default="lab", metavar="NAME|FILE",
                   help=f"simulated plant: a preset ({', '.join(PLANT_PRESETS)}) or a plant TOML file; default lab")
    p.add_argument("--mismatch", metavar="FILE", type=Path, default=None,
                   help="mismatch model behind l_d (TOML, [mismatch]); default mismatch_default.toml "
                        "(configs/mismatch_lab.toml covers the lab plant)")
    p.add_argument("--out", metavar="DIR", type=Path, default=DEFAULT_OUT,
                   help=f"report directory, replaced as a whole (default {DEFAULT_OUT})")
    p.add_argument("--force", action="store_true",
                   help="replace --out even if it is a non-empty directory that holds no previous report")
    p.add_argument("--format", type=_formats, default=None, metavar="LIST",
                   help="comma-separated formats among html, pdf (default html,pdf; html alone, with a "
                        "note, where the optional PDF renderer is not installed)")
    p.add_argument("--quick", action="store_true",
                   help="reduced sample counts and ensembles (10^4 samples, 2 realisations), for tests")
    p.add_argument("--samples", metavar="N", type=positive_int, default=None,
                   help="Sobol samples per bound (default 1e6; 1e4 with --quick)")
    p.add_argument("--ensemble", metavar="N", type=positive_int, default=None,
                   help="encoder realisations per controller (default 16; 2 with --quick)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Build and write the report; print where it went and the wall time; exit status 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl report``.

    Returns
    -------
    int
        Exit status: 0: the report was written (whatever the certificate's verdict).
    """
    t0 = time.perf_counter()
    if args.out == DEFAULT_OUT:
        DEFAULT_OUT.parent.mkdir(exist_ok=True)  # reports/ beside the working directory
    check_out(args.out, kind="directory", force=args.force)  # fail before the computation, not after
    settings = ReportSettings.quick_settings() if args.quick else ReportSettings()
    if args.samples is not None:
        settings = settings.replace(samples=args.samples)
    if args.ensemble is not None:
        settings = settings.replace(ensemble=args.ensemble)
    formats, note = default_formats(args.format, pdf_problem)
    progress = terminal_progress(start=t0)
    report = build_report(args.robot, args.gains, args.plant, mismatch=args.mismatch, settings=settings, progress=progress,
                          command="delta-ctrl " + shlex.join(sys.argv[1:]) if sys.argv[1:] else "delta-ctrl report",
                          started=t0)
    if progress:
        progress("rendering " + " and ".join(formats))
    written = write_report(report, args.out, formats, force=args.force)
    for case, cs in report.cases.items():
        print(f"case {case}: {cs.certificate.verdict()}")
    for path in written.values():
        print(f"wrote {path}")
    if note:
        print(note)
    rows = report.provenance.timing_rows()  # every stage, rendering included: they add up to the wall time
    print(format_table(["stage", "seconds"], [(name, f"{v:.2f}") for name, v in rows[:-1]],
                       title="\nWall time of each stage"))
    print(f"wall time {rows[-1][1]:.1f} s")
    if report.provenance.elsewhere:
        print(elsewhere_note(report.provenance))
    return 0


def default_formats(requested: tuple[str, ...] | None,
                    problem: Callable[[], str | None]) -> tuple[tuple[str, ...], str]:
    """The formats to write, and a one-line note when the PDF is left out.

    Without ``--format`` both formats are written where the optional PDF renderer is
    installed, else the HTML alone with a note; formats asked for explicitly are written
    as asked (a PDF that cannot be rendered is then an error).

    Parameters
    ----------
    requested : tuple of str or None
        The ``--format`` value (None when not given).
    problem : callable
        :func:`delta_ctrl.report.pdf_problem`: why the PDF cannot be rendered, or None.

    Returns
    -------
    (tuple of str, str)
        The formats, and the note ("" when nothing is left out).
    """
    if requested is not None:
        return requested, ""
    why = problem()
    if why is None:
        return tuple(FORMATS), ""
    return ("html",), f"note: HTML only, no PDF: {why}"
