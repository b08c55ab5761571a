"""Shared pieces of the subcommands: options, validation, exit statuses, printing tables and JSON.

How a subcommand gets the shared validation (for the authors of new subcommands)
-------------------------------------------------------------------------------
A subcommand module ``delta_ctrl/cli/NAME.py`` provides ``register(subparsers)`` and
``run(args) -> int``, and is listed in ``delta_ctrl.cli.COMMANDS``. Then, with no code of
its own:

- ``--debug`` and the limits of work (``--max-samples``, ``--max-ensemble``,
  ``--max-trajectory-samples``, ``--max-solver-time``, ``--max-memory``) are added to it
  (:func:`add_shared_options`) and applied around ``run`` (:func:`run_guarded`), which
  maps a :class:`~delta_ctrl.errors.DeltaCtrlError` to one line on stderr and exit 2,
  any other exception to one line and exit 3 (traceback under ``--debug``), Ctrl-C to
  exit 130, and drops the warnings of a failed run;
- files given to :func:`load_robot`, :func:`load_gains_option` or any loader built on
  :func:`delta_ctrl.config.read_toml` are read as small regular UTF-8 files, and the
  dataclasses check their ranges.

What ``run`` must do itself, before the work starts:

- declare numeric options with :func:`int_option` / :func:`float_option` (a range stated
  in the error) rather than ``type=int`` / ``type=float``, which accept ``nan``/``1e308``;
- check every output path with :func:`check_out` (a file: folder exists and is writable,
  the target is no directory; a directory: also the marker of a previous output, unless
  ``--force``), so that a bad ``--out`` fails at once and not after the computation;
- check the work it is about to start with :func:`delta_ctrl.config.check_work` when it is
  not already done by the library function it calls (bounds, compare and trajectories do);
- check every number it prints with :func:`require_finite`, naming the inputs that
  produced it, so that a NaN never reaches stdout with exit 0.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import traceback
import warnings
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import LIMIT_OPTIONS, WorkLimits, use_work_limits
from ..errors import ConfigError, DeltaCtrlError, OutputError
from ..fileio import check_directory_target, check_file_target
from ..gains import PAPER_GAINS_FILE, Gains, load_gains
from ..params import PAPER_ROBOT_FILE, DeltaParams, load_params

from . import EXIT_BAD_INPUT, EXIT_INTERNAL, EXIT_INTERRUPTED, EXIT_NEGATIVE, EXIT_OK  # noqa: F401 - re-exported

if TYPE_CHECKING:
    from ..mismatch import Mismatch
    from ..workspace import Workspace

__all__ = [
    "EXIT_OK",
    "EXIT_NEGATIVE",
    "EXIT_BAD_INPUT",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "add_shared_options",
    "run_guarded",
    "report_internal_error",
    "int_option",
    "float_option",
    "positive_int",
    "positive_float",
    "check_out",
    "require_finite",
    "add_robot_option",
    "add_gains_option",
    "add_law_options",
    "add_json_option",
    "load_robot",
    "load_gains_option",
    "print_json",
    "format_table",
    "to_jsonable",
    "positive_int",
    "positive_float",
    "add_bounds_options",
    "load_workspace_option",
    "load_mismatch_option",
    "add_rigorous_options",
]


# ------------------------------------------------------------------ shared options and running

_LIMIT_HELP = {
    "samples": "Sobol samples per bound",
    "ensemble": "realisations per controller",
    "trajectory_samples": "samples of one trajectory",
    "solver_seconds": "wall time of one time-law solve [s]",
    "memory_bytes": "estimated memory of one batch of work [bytes]",
}


def add_shared_options(parser: argparse.ArgumentParser) -> None:
    """Add ``--debug`` and the limits of work to a subcommand's parser (done by :func:`~delta_ctrl.cli.build_parser`).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    known = {a.dest for a in parser._actions}  # noqa: SLF001 - idempotent: a module may add them itself
    if "debug" not in known:
        parser.add_argument("--debug", action="store_true",
                            help="on an error, print the traceback and the warnings of the run")
    group = None
    defaults = WorkLimits()
    for name, flag in LIMIT_OPTIONS.items():
        dest = f"max_{name}"
        if dest in known:
            continue
        if group is None:
            group = parser.add_argument_group("limits of work (checked up front against an estimate)")
        is_int = isinstance(getattr(defaults, name), int)
        group.add_argument(flag, dest=dest, metavar="N" if is_int else "X", default=None,
                           type=int_option(1, 10**15) if is_int else float_option(1e-3, 1e15),
                           help=f"{_LIMIT_HELP[name]} (default {getattr(defaults, name):g})")


def run_guarded(args: argparse.Namespace) -> int:
    """Run ``args.run(args)`` under the limits of ``--max-*``; map errors to exit statuses.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed arguments with ``run`` and ``command``.

    Returns
    -------
    int
        The subcommand's status; 2 after a :class:`DeltaCtrlError`, 3 after any other
        exception, 130 after Ctrl-C.
    """
    debug = bool(getattr(args, "debug", False))
    prefix = f"delta-ctrl {getattr(args, 'command', '')}".rstrip()
    limits = {k: getattr(args, f"max_{k}") for k in LIMIT_OPTIONS if getattr(args, f"max_{k}", None) is not None}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        try:
            with use_work_limits(**limits):
                status = int(args.run(args))
        except DeltaCtrlError as exc:
            _replay(caught, debug)
            if debug:
                traceback.print_exc()
            print(f"{prefix}: error: {_one_line(exc)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt:
            _replay(caught, debug)
            print(f"{prefix}: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        except BrokenPipeError:
            _silence_stdout()
            return EXIT_OK
        except Exception as exc:  # noqa: BLE001 - the point: no traceback reads as a verdict
            _replay(caught, debug)
            return report_internal_error(prefix, exc, debug)
        _replay(caught, True)
    return status


def report_internal_error(prefix: str, exc: BaseException, debug: bool) -> int:
    """Print an internal error as one line (after the traceback under ``--debug``); return 3.

    Parameters
    ----------
    prefix : str
        ``"delta-ctrl NAME"``.
    exc : BaseException
        The exception (being handled).
    debug : bool
        Print the traceback first.

    Returns
    -------
    int
        :data:`EXIT_INTERNAL`.
    """
    if debug:
        traceback.print_exception(exc)
    what = "out of memory" if isinstance(exc, MemoryError) else f"{type(exc).__name__}: {_one_line(exc)}"
    hint = "" if debug else "run again with --debug for the traceback; "
    print(f"{prefix}: internal error: {what} (a bug of delta_ctrl, not of the input; {hint}exit status 3)",
          file=sys.stderr)
    return EXIT_INTERNAL


def _replay(caught: list[warnings.WarningMessage], show: bool) -> None:
    """Print the warnings of the run (after success, or under ``--debug``), each once."""
    if not show:
        caught.clear()
        return
    seen = set()
    for w in caught:
        key = (str(w.message), w.category, w.filename, w.lineno)
        if key in seen:
            continue
        seen.add(key)
        sys.stderr.write(warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line))
    caught.clear()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


def _silence_stdout() -> None:
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


# ------------------------------------------------------------------ validated option types

def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def int_option(lo: int = 1, hi: int | float = math.inf) -> Any:
    """argparse type: an integer in [lo, hi] (accepts ``1e6``); the error states the range.

    Parameters
    ----------
    lo, hi : int
        The range, both ends included.

    Returns
    -------
    callable
        The converter for ``type=``.
    """

    def convert(text: str) -> int:
        v = _number(text)
        if not (math.isfinite(v) and v == int(v) and lo <= v <= hi):
            raise argparse.ArgumentTypeError(f"must be an integer in [{lo:g}, {hi:g}], got {text!r}")
        return int(v)

    convert.__name__ = "integer"
    return convert


def float_option(lo: float = 0.0, hi: float = math.inf, *, lo_open: bool = False, unit: str = "") -> Any:
    """argparse type: a finite number in [lo, hi] (or (lo, hi] with ``lo_open``); the error states the range.

    Parameters
    ----------
    lo, hi : float
        The range.
    lo_open : bool, optional
        Exclude ``lo``.
    unit : str, optional
        Printed after the range.

    Returns
    -------
    callable
        The converter for ``type=``.
    """

    def convert(text: str) -> float:
        v = _number(text)
        ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi
        if not ok:
            u = f" {unit}" if unit else ""
            raise argparse.ArgumentTypeError(
                f"must be a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]{u}, got {text!r}")
        return v

    convert.__name__ = "number"
    return convert


_POSITIVE_INT = int_option(1, 10**15)
_POSITIVE_FLOAT = float_option(0.0, 1e15, lo_open=True)


def positive_int(text: str) -> int:
    """argparse type: an integer in [1, 1e15] (accepts 1e6); the limits of work bound it further.

    Parameters
    ----------
    text : str
        The option's value.

    Returns
    -------
    int
        The value.
    """
    return _POSITIVE_INT(text)


def add_law_options(parser: argparse.ArgumentParser, *, controller_help: str, switch_help: str) -> None:
    """Add ``--controller`` (one of the control laws, default npd-smc) and ``--switch`` (default sign).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    controller_help, switch_help : str
        The options' help lines (what the law and the switching function mean to the command).
    """
    from ..controllers import CONTROL_LAWS, SWITCHES  # noqa: PLC0415 - only when the subcommand is built

    parser.add_argument("--controller", choices=CONTROL_LAWS, default="npd-smc", help=controller_help)
    parser.add_argument("--switch", choices=SWITCHES, default="sign", help=switch_help)


def positive_float(text: str) -> float:
    """argparse type: a finite number in (0, 1e15].

    Parameters
    ----------
    text : str
        The option's value.

    Returns
    -------
    float
        The value.
    """
    return _POSITIVE_FLOAT(text)


def check_out(path: Path, *, kind: str = "file", suffixes: Sequence[str] | None = None,
              force: bool = False) -> Path:
    """Check an output path before any work: writable, of the right kind and extension.

    Parameters
    ----------
    path : Path
        The ``--out`` value.
    kind : {"file", "directory"}
        A file (written by :func:`~delta_ctrl.fileio.atomic_write`) or a directory
        (:func:`~delta_ctrl.fileio.atomic_directory`).
    suffixes : sequence of str, optional
        Accepted extensions of a file (lower case, with the dot).
    force : bool, optional
        For a directory: replace one that is not a previous output.

    Returns
    -------
    Path
        ``path``, unchanged.

    Raises
    ------
    ConfigError
        Naming the path and what is wrong with it.
    """
    if kind == "directory":
        return check_directory_target(path, force=force)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ConfigError(f"--out {path}: unknown extension (use {', '.join(suffixes)})")
    return check_file_target(path)


def require_finite(values: Any, what: str, cause: str) -> None:
    """Raise :class:`OutputError` unless every number in ``values`` is finite.

    Parameters
    ----------
    values : number, array, or (nested) mapping / sequence of them
        What is about to be printed.
    what : str
        What it is, e.g. ``"G(q) at the home position"``.
    cause : str
        The inputs that produced it, e.g. ``"the robot file robot.toml"``.

    Raises
    ------
    OutputError
        Naming the first non-finite entry and the cause.
    """
    bad = _first_nonfinite(values, what)
    if bad is not None:
        raise OutputError(f"{bad} is not finite: {cause} give values this model cannot evaluate "
                          "in double precision")


def _first_nonfinite(v: Any, where: str) -> str | None:
    if isinstance(v, Mapping):
        for k, x in v.items():
            found = _first_nonfinite(x, f"{where}[{k}]")
            if found:
                return found
        return None
    if isinstance(v, (bool, np.bool_, str)) or v is None:
        return None
    if isinstance(v, (list, tuple)):
        for i, x in enumerate(v):
            found = _first_nonfinite(x, f"{where}[{i}]")
            if found:
                return found
        return None
    try:
        arr = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.size and not np.all(np.isfinite(arr)):
        return where
    return None


def add_robot_option(parser: argparse.ArgumentParser) -> None:
    """``--robot FILE``: the robot TOML file (default: the paper's robot).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument(
        "--robot", metavar="FILE", type=Path, default=None,
        help=f"robot parameters (TOML, [robot] table); default {PAPER_ROBOT_FILE.name}",
    )


def add_gains_option(parser: argparse.ArgumentParser) -> None:
    """``--gains FILE``: the gains TOML file (default: the paper's gains).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument(
        "--gains", metavar="FILE", type=Path, default=None,
        help=f"gains (TOML, [gains] table); default {PAPER_GAINS_FILE.name} (the paper's)",
    )


def load_gains_option(path: Path | None) -> tuple[Gains, Path]:
    """The gains of ``--gains`` (or the paper's), and the file they came from.

    Parameters
    ----------
    path : Path, optional
        The ``--gains`` file; None for the paper's gains.

    Returns
    -------
    tuple[Gains, Path]
        The gains and the file they were read from.
    """
    src = path if path is not None else PAPER_GAINS_FILE
    return load_gains(src), src


def add_json_option(parser: argparse.ArgumentParser) -> None:
    """``--json``: one JSON object on stdout instead of tables.

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("--json", action="store_true", help="print one JSON object for machines")


def load_robot(path: Path | None) -> tuple[DeltaParams, Path]:
    """The robot of ``--robot`` (or the paper's), and the file it came from.

    Parameters
    ----------
    path : Path, optional
        The ``--robot`` file; None for the paper's robot.

    Returns
    -------
    tuple[DeltaParams, Path]
        The robot and the file it was read from.
    """
    src = path if path is not None else PAPER_ROBOT_FILE
    return load_params(src), src


def to_jsonable(obj: Any) -> Any:
    """Convert numpy arrays and scalars (recursively) to JSON-compatible values.

    Parameters
    ----------
    obj : Any
        Dicts, lists, tuples, numpy arrays and scalars, paths and plain values.

    Returns
    -------
    Any
        The same structure with lists, floats, ints and strings only.
    """
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def print_json(obj: Any) -> None:
    """Print ``obj`` as one indented JSON object on stdout.

    Parameters
    ----------
    obj : Any
        Dicts, lists, numbers, strings, numpy arrays and scalars (:func:`to_jsonable`); NaN and inf become null.
    """
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def format_table(headers: Sequence[str], rows: Iterable[Sequence[Any]], *, title: str | None = None) -> str:
    """A plain-text table with aligned columns (numbers right-aligned): :meth:`Table.text`.

    Parameters
    ----------
    headers : Sequence[str]
        Column headings.
    rows : Iterable[Sequence[Any]]
        Rows of cells, one per heading.
    title : str, optional
        A line printed above the table.

    Returns
    -------
    str
        The table's lines joined by newlines.
    """
    from ..tables import Column, Table  # noqa: PLC0415

    return Table(tuple(Column(h, fmt=".6g") for h in headers), tuple(tuple(r) for r in rows), title=title or "").text()


def add_bounds_options(p: argparse.ArgumentParser, *, default_samples: int) -> None:
    """``--workspace``, ``--samples``, ``--joint-speed-bound``, ``--mismatch`` (``bounds``, ``certify``).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    default_samples : int
        The command's default of ``--samples``.
    """
    from ..mismatch import MISMATCH_DEFAULT_FILE  # noqa: PLC0415 - the CLI imports common for every command
    p.add_argument("--workspace", metavar="FILE", type=Path, default=None,
                   help="workspace (TOML, [workspace] table); default the cylinder r 0.15 m, z -0.47..-0.33 m")
    p.add_argument("--samples", metavar="N", type=positive_int, default=default_samples,
                   help=f"Sobol samples per bound (default {default_samples:.0e})")
    p.add_argument("--joint-speed-bound", metavar="V", type=positive_float, default=None,
                   help="V_m [rad/s] of Assumption 1 (default: the workspace file's, else from the trajectory)")
    p.add_argument("--mismatch", metavar="FILE", type=Path, default=None,
                   help=f"mismatch model for l_d (TOML, [mismatch]); default {MISMATCH_DEFAULT_FILE.name}")


def load_workspace_option(args: argparse.Namespace) -> Workspace:
    """The workspace of ``--workspace``, with ``--joint-speed-bound`` applied.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``workspace``, ``joint_speed_bound``).

    Returns
    -------
    Workspace
        The validated workspace (the default one without ``--workspace``).
    """
    from ..workspace import Workspace, load_workspace  # noqa: PLC0415
    ws = load_workspace(args.workspace) if args.workspace is not None else Workspace.default()
    if args.joint_speed_bound is not None:
        ws = ws.replace(joint_speed_bound=args.joint_speed_bound)
    return ws


def load_mismatch_option(args: argparse.Namespace) -> tuple[Mismatch, Path]:
    """The mismatch of ``--mismatch`` (or the default) and its file.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``mismatch``).

    Returns
    -------
    tuple[Mismatch, Path]
        The mismatch model and the file it was read from.
    """
    from ..mismatch import MISMATCH_DEFAULT_FILE, load_mismatch  # noqa: PLC0415
    src = args.mismatch if args.mismatch is not None else MISMATCH_DEFAULT_FILE
    return load_mismatch(src), src


def add_rigorous_options(parser: argparse.ArgumentParser) -> None:
    """``--rigorous``, ``--tolerance``, ``--max-boxes``: certified interval bounds (delta_ctrl.rigorous).

    Parameters
    ----------
    parser : argparse.ArgumentParser
        The subcommand's parser.
    """
    parser.add_argument("--rigorous", action="store_true",
                        help="also enclose each bound by interval branch-and-bound; the verdict uses "
                             "the certified side")
    parser.add_argument("--tolerance", metavar="T", type=_fraction, default=None,
                        help="relative gap of --rigorous, e.g. 0.02 or 2%% (default 2%%)")
    parser.add_argument("--max-boxes", metavar="N", type=_box_budget, default=None,
                        help="box budget of each bound of --rigorous (default 4e5; at most 1e7)")
    parser.add_argument("--rigorous-bounds", metavar="NAMES", type=_bound_names, default=None,
                        help="comma-separated bounds to enclose with --rigorous (default all: "
                             "beta1,beta2,K_c,K_G,mu,alpha,l_d); the others count as not enclosed")


def _box_budget(text: str) -> int:
    from ..rigorous import MAX_BOXES_LIMIT  # noqa: PLC0415

    n = positive_int(text)
    if n > MAX_BOXES_LIMIT:
        raise argparse.ArgumentTypeError(f"{text} exceeds the limit of {MAX_BOXES_LIMIT:.0e} boxes per bound "
                                         "(the open boxes are held in memory)")
    return n


def _bound_names(text: str) -> tuple[str, ...]:
    known = ("beta1", "beta2", "K_c", "K_G", "mu", "alpha", "l_d")
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in known]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"unknown bound {bad[0] if bad else text!r} (known: {', '.join(known)})")
    return names


def _fraction(text: str) -> float:
    try:
        v = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 < v < 1:
        raise argparse.ArgumentTypeError(f"must be in (0, 1), got {text!r}")
    return v
