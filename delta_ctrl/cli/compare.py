"""``delta-ctrl compare``: NPD, PD-SMC and NPD-SMC on one case, beside the paper's Tables 2-3."""

from __future__ import annotations

import argparse

from ..compare import DEFAULT_ENSEMBLE, MAX_LEAD_IN, check_ensemble, compare
from ..sensitivity import DEFAULT_SENSITIVITY_ENSEMBLE, HOLDS, sensitivity
from ..controllers import DEFAULT_BOUNDARY_LAYER, SWITCHES
from ..errors import ConfigError
from ..model import DeltaModel
from ..plant import PLANT_PRESETS
from . import add_command
from .common import (
    add_gains_option,
    add_json_option,
    add_robot_option,
    float_option,
    load_gains_option,
    positive_int,
    load_robot,
    print_json,
)

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "compare")
    p.add_argument("--case", type=int, choices=(1, 2), required=True, help="the paper's case")
    p.add_argument("--plant", default="lab", metavar="NAME|FILE",
                   help=f"plant preset ({', '.join(PLANT_PRESETS)}) or a plant TOML file; default lab")
    p.add_argument("--law", choices=("paper", "optimal"), default="paper", help="time law of the reference")
    p.add_argument("--switch", choices=SWITCHES, default="sign", help="switching function of the SMC laws")
    p.add_argument("--phi", type=float_option(0.0, 1e3, lo_open=True, unit="rad/s"), default=DEFAULT_BOUNDARY_LAYER,
                   help=f"boundary layer of sat/tanh [rad/s] (default {DEFAULT_BOUNDARY_LAYER:g})")
    p.add_argument("--ensemble", type=positive_int, default=None,
                   help=f"encoder-offset realisations per controller (default {DEFAULT_ENSEMBLE}; "
                        f"{DEFAULT_SENSITIVITY_ENSEMBLE} with --sensitivity)")
    p.add_argument("--sensitivity", action="store_true",
                   help="run the comparison under every reading of what the paper leaves open: hold "
                        f"({', '.join(f'{h:g}' for h in HOLDS)} s) x gains on the joint or the motor-side angle x "
                        "sign/sat/tanh; RMSE and ranking of each, and the conclusions that survive every reading")
    p.add_argument("--lead-in", type=float_option(0.0, MAX_LEAD_IN, unit="s"), default=None, metavar="SECONDS",
                   help="hold of the start point before the motion [s] (default 4/lambda, in [1, 20] s)")
    add_gains_option(p)
    add_robot_option(p)
    add_json_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the comparison (or its sensitivity) and print it; exit status 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl compare``.

    Returns
    -------
    int
        Exit status 0: the comparison ran and was printed.
    """
    if args.ensemble is not None:
        check_ensemble(args.ensemble)
    params, robot_src = load_robot(args.robot)
    gains, gains_src = load_gains_option(args.gains)
    if args.sensitivity:
        if args.lead_in is not None or args.switch != "sign" or args.law != "paper":
            raise ConfigError("--sensitivity runs every hold and switch on the paper's time law: "
                              "drop --lead-in, --switch and --law")
        res = sensitivity(args.case, plant=args.plant, gains=gains, model=DeltaModel(params),
                          ensemble=args.ensemble or DEFAULT_SENSITIVITY_ENSEMBLE, boundary_layer=args.phi)
        if args.json:
            print_json({"robot_file": str(robot_src), "gains_file": str(gains_src), **res.as_dict()})
        else:
            print(f"robot: {robot_src}\ngains: {gains_src}\n")
            print(res.text())
        return 0
    result = compare(
        args.case, plant=args.plant, time_law=args.law, gains=gains, switch=args.switch,
        boundary_layer=args.phi, model=DeltaModel(params), ensemble=args.ensemble or DEFAULT_ENSEMBLE,
        lead_in=args.lead_in,
    )
    if args.json:
        print_json({"robot_file": str(robot_src), "gains_file": str(gains_src), **result.as_dict()})
        return 0
    print(f"robot: {robot_src}\ngains: {gains_src}\nplant: {result.plant.name}: {result.plant.description}\n")
    print(result.text())
    return 0
