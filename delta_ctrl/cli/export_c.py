"""``delta-ctrl export-c``: the control law as C, from the expression the simulator uses.

Writes ``delta_ctrl_law.c``, ``delta_ctrl_law.h`` (one documented step function),
``example.c`` and a ``README.md`` into ``--out`` (atomically: a failed export leaves no
partial directory). The gains are an input of the step function, or compiled in with
``--bake-gains``. Exit status 0, or 2 on bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from . import add_command
from .common import add_gains_option, add_law_options, positive_float

__all__ = ["register", "run"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``export-c`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "export-c")
    add_law_options(p, controller_help="the law (default npd-smc)",
                    switch_help="switching function of the SMC laws (default sign, as eq. (10))")
    p.add_argument("--boundary-layer", type=positive_float, default=None, metavar="PHI",
                   help="phi [rad/s] of sat and tanh (default 1.0); an entry of p unless --bake-gains")
    add_gains_option(p)
    p.add_argument("--bake-gains", action="store_true",
                   help="compile the gains in as constants (default: the step function takes them as p)")
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="directory to write (created or replaced)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Generate and write the export; print what was written.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl export-c``.

    Returns
    -------
    int
        Exit status: 0: the C files were written.
    """
    from ..controllers import DEFAULT_BOUNDARY_LAYER, ControllerSpec
    from ..export import C_FLAGS, export_c
    from ..fileio import check_directory_target
    from .common import load_gains_option

    check_directory_target(args.out)
    gains, src = load_gains_option(args.gains)
    phi = args.boundary_layer if args.boundary_layer is not None else DEFAULT_BOUNDARY_LAYER
    spec = ControllerSpec(args.controller, args.switch, phi)
    out = export_c(args.out, spec, gains, bake_gains=args.bake_gains, gains_source=str(src))
    print(f"wrote {out}/: delta_ctrl_law.c, delta_ctrl_law.h, example.c, README.md")
    print(f"law: {spec.title}" + (f", switch {spec.switch}, phi {phi:g} rad/s" if spec.law != "npd" else "")
          + f"; gains {'baked in from' if args.bake_gains else 'an input (p); example uses'} {src}")
    print(f"build: gcc {' '.join(C_FLAGS)} -c {out}/delta_ctrl_law.c")
    return 0
