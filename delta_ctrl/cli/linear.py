"""``delta-ctrl linear``: sampled-data margins of the law's linear part at chosen configurations.

The plant of ``--plant`` (its true robot, velocity estimate and computation delay) is
linearised at home, the workspace's corners, where beta2 and mu are attained and along
the case's trajectory; the loop is discretised with a zero-order hold at 1 ms
(:mod:`delta_ctrl.linear`). Prints per point the spectral radius, the least damping, the
margins of the worst joint loop, the largest stable control period and computation delay;
``--figures DIR`` also writes the Bode/Nyquist plot at the worst point and the poles along
the trajectory. Exit status 0, or 2 on bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import add_command
from .common import add_gains_option, add_json_option, add_law_options, add_robot_option, int_option

__all__ = ["register", "run", "parse_points"]

_KINDS = ("home", "corners", "argmax", "trajectory")


def parse_points(text: str) -> tuple[str, ...]:
    """argparse type: a comma-separated list of point kinds (home, corners, argmax, trajectory).

    Parameters
    ----------
    text : str
        The option's value, e.g. ``"home,corners"``.

    Returns
    -------
    tuple[str, ...]
        The kinds in the order given, without repeats.
    """
    kinds = tuple(k.strip() for k in text.split(",") if k.strip())
    bad = [k for k in kinds if k not in _KINDS]
    if bad or not kinds:
        raise argparse.ArgumentTypeError(
            f"unknown point kind {bad[0]!r}" if bad else "no point kind given"
            + f" (known: {', '.join(_KINDS)})")
    return tuple(dict.fromkeys(kinds))


#: ``--trajectory-points`` and ``--samples``: at least two points.
_AT_LEAST_TWO = int_option(2, 10**15)


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``linear`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "linear")
    add_robot_option(p)
    add_gains_option(p)
    p.add_argument("--case", type=int, choices=(1, 2), default=1, help="trajectory of the paper's case (default 1)")
    p.add_argument("--plant", default="nominal", metavar="NAME|FILE",
                   help="plant preset (nominal, lab) or TOML file: true robot, velocity estimate, delay "
                        "(default nominal)")
    p.add_argument("--points", type=parse_points, default=_KINDS, metavar="LIST",
                   help="comma-separated: home, corners, argmax, trajectory (default all)")
    add_law_options(p, controller_help="whose linear part (default npd-smc; npd has the same)",
                    switch_help="switching function (matters only with --switching linearised)")
    p.add_argument("--switching", choices=("excluded", "linearised"), default="excluded",
                   help="the term H sw(s): excluded (default) or, for sat/tanh, its gain H/phi")
    p.add_argument("--trajectory-points", type=_AT_LEAST_TWO, default=20, metavar="N",
                   help="samples of the motion analysed (default 20)")
    p.add_argument("--samples", type=_AT_LEAST_TWO, default=10**4, metavar="N",
                   help="Sobol samples locating the beta2 and mu points (default 10000)")
    p.add_argument("--figures", type=Path, default=None, metavar="DIR",
                   help="also write loop_case<N>.png (Bode/Nyquist, worst point) and poles_case<N>.png")
    add_json_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Analyse and print; exit status 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl linear``.

    Returns
    -------
    int
        Exit status: 0: the linear analysis ran and was printed.
    """
    from ..controllers import ControllerSpec
    from ..errors import ConfigError
    from ..linear import analyse
    from ..model import DeltaModel
    from ..plant import load_plant
    from ..config import check_work
    from .common import check_out, load_gains_option, load_robot, print_json

    params, src = load_robot(args.robot)
    gains, gains_src = load_gains_option(args.gains)
    plant = load_plant(args.plant)
    spec = ControllerSpec(args.controller, args.switch)
    if args.figures is not None and not args.figures.is_dir():
        raise ConfigError(f"--figures {args.figures}: not a directory")
    if args.figures is not None:  # writable, before the work (issue 10)
        check_out(args.figures / f"loop_case{args.case}.png")
    check_work("samples", args.samples, f"--samples {args.samples}")
    model = DeltaModel(params)
    an = analyse(args.case, gains, plant, model=model, spec=spec, switching=args.switching, kinds=args.points,
                 samples=args.samples, gains_source=str(gains_src), trajectory_points=args.trajectory_points)
    written = []
    if args.figures is not None:
        from ..plotting import save_figure

        if any(p.margins for p in an.all_points):
            written.append(save_figure(an.plot_loop(model, plant), args.figures / f"loop_case{args.case}.png"))
        if an.trajectory:
            written.append(save_figure(an.plot_poles(), args.figures / f"poles_case{args.case}.png"))
    if args.json:
        print_json({"robot_file": str(src), **an.as_dict(), "figures": [str(w) for w in written]})
        return 0
    print(f"robot: {src}")
    print(an.text())
    if an.trajectory:
        print("\n" + an.table("trajectory").text())
    for w in written:
        print(f"wrote {w}")
    print(f"\n{len(an.all_points)} points in {an.seconds:.2f} s")
    return 0
