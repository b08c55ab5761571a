"""``delta-ctrl model``: the robot's parameters, lumped masses, home position, M and G there."""

from __future__ import annotations

import argparse

import numpy as np

from ..model import HOME_POSITION, DeltaModel
from ..params import DeltaParams
from . import add_command
from .common import add_json_option, add_robot_option, format_table, load_robot, print_json, require_finite

__all__ = ["register", "run", "summary"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``model`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "model")
    add_robot_option(p)
    add_json_option(p)
    p.set_defaults(run=run)


def summary(model: DeltaModel) -> dict:
    """The facts ``delta-ctrl model`` prints, as a dict.

    Parameters
    ----------
    model : DeltaModel
        The robot's model.

    Returns
    -------
    dict
        ``parameters`` (value and unit of each robot field), ``lumped`` masses and inertia, and ``home``: x [m], q [rad and deg], M, G and M's eigenvalues at home.
    """
    p: DeltaParams = model.params
    q = model.home()
    return {
        "parameters": {k: {"value": v, "unit": DeltaParams.unit(k)} for k, v in p.as_dict().items()},
        "lumped": {
            "travelling_mass": {"value": p.travelling_mass, "unit": "kg"},
            "elbow_mass": {"value": p.elbow_lumped_mass, "unit": "kg"},
            "arm_inertia": {"value": p.arm_inertia, "unit": "kg m^2"},
        },
        "home": {
            "x": list(HOME_POSITION),
            "q": q,
            "q_deg": np.degrees(q),
            "M": model.mass_matrix(q),
            "G": model.gravity(q),
            "eig_M": np.linalg.eigvalsh(model.mass_matrix(q)),
        },
    }


def run(args: argparse.Namespace) -> int:
    """Print the summary (table or JSON); exit status 0.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl model``.

    Returns
    -------
    int
        Exit status: 0: the model summary was printed.
    """
    params, src = load_robot(args.robot)
    info = summary(DeltaModel(params))
    require_finite({k: info["home"][k] for k in ("q", "M", "G", "eig_M")}, "the home position's q, M, G",
                   f"the robot file {src}")
    if args.json:
        print_json({"robot_file": str(src), **info})
        return 0
    print(f"robot: {src}\n")
    print(format_table(["parameter", "value", "unit"],
                       [(k, v["value"], v["unit"]) for k, v in info["parameters"].items()],
                       title="Parameters"))
    print()
    print(format_table(["lumped quantity", "value", "unit"],
                       [(k, v["value"], v["unit"]) for k, v in info["lumped"].items()],
                       title="Lumped masses and inertia (Codourey's model)"))
    h = info["home"]
    print(f"\nHome position x = {tuple(h['x'])} m")
    print("q = (" + ", ".join(f"{v:.6f}" for v in h["q"]) + ") rad = ("
          + ", ".join(f"{v:.3f}" for v in h["q_deg"]) + ") deg")
    print("\nM(q) [kg m^2]:")
    for row in h["M"]:
        print("  " + "  ".join(f"{v: .6e}" for v in row))
    print("eigenvalues of M: " + ", ".join(f"{v:.6e}" for v in h["eig_M"]))
    print("G(q) [N m]: (" + ", ".join(f"{v:.6f}" for v in h["G"]) + ")")
    return 0
