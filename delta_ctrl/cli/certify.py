"""``delta-ctrl certify``: the theorem's conditions (15)-(17) for a gains file, with margins.

The bounds are computed over the workspace for the trajectory of case 1 or 2
(docs/conventions.md, the paper's cases; default case 1): alpha of Assumption 3 and, unless given, V_m come from it.
Exit status 0 when (15), (16) and (17) all hold, 1 when one fails (or, with
``--synthesize``, when the synthesis is infeasible: e.g. "infeasible within tau_max =
3.5 N m" when the H that (15) needs exceeds the actuators' limit), 2 on bad input.
``--synthesize`` adds the smallest H, K_pmin, K_dmin meeting them with ``--margin``
(default 10 %) and the envelope (largest V_m and acceleration scaling that still certify).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ..certificate import DEFAULT_CERTIFY_SAMPLES, DEFAULT_SYNTHESIS_MARGIN, certify_trajectory
from ..model import DeltaModel
from . import add_command
from .common import (
    add_bounds_options,
    add_rigorous_options,
    add_gains_option,
    add_json_option,
    add_robot_option,
    load_gains_option,
    load_mismatch_option,
    load_robot,
    load_workspace_option,
    print_json,
    require_finite,
)

if TYPE_CHECKING:  # pragma: no cover
    from ..rigorous import RigorousBounds, RigorousVerdict

__all__ = ["register", "run", "merge_rigorous"]

#: Default Sobol samples of ``certify`` (the record to 10^6 is ``--samples 1e6``).
DEFAULT_SAMPLES = DEFAULT_CERTIFY_SAMPLES

#: Largest relative margin of ``--synthesize`` (1000 %).
MAX_MARGIN = 10.0


def _margin(text: str) -> float:
    try:
        v = float(text.rstrip("%")) / (100.0 if text.endswith("%") else 1.0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not 0 <= v <= MAX_MARGIN:
        raise argparse.ArgumentTypeError(f"must be in [0, {MAX_MARGIN:g}] (0 to {100 * MAX_MARGIN:g} %), got {text!r}")
    return v


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``certify`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subcommands of the ``delta-ctrl`` parser.
    """
    p = add_command(sub, "certify")
    add_robot_option(p)
    add_gains_option(p)
    p.add_argument("--case", type=int, choices=(1, 2), default=1,
                   help="the paper's case whose trajectory gives alpha and V_m (docs/conventions.md; default 1)")
    add_bounds_options(p, default_samples=DEFAULT_SAMPLES)
    p.add_argument("--synthesize", action="store_true",
                   help="also the smallest H, K_pmin, K_dmin with --margin, and the envelope")
    p.add_argument("--margin", type=_margin, default=DEFAULT_SYNTHESIS_MARGIN, metavar="M",
                   help="relative margin of --synthesize, e.g. 0.1 or 10%% (default 10%%)")
    add_rigorous_options(p)
    add_json_option(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Certify; exit status 0 certified, 1 not certified.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options of ``delta-ctrl certify``.

    Returns
    -------
    int
        Exit status: 0 when (15)-(17) all hold, 1 when one fails (bad input raises instead, exit 2).
    """
    params, src = load_robot(args.robot)
    gains, gains_src = load_gains_option(args.gains)
    ws = load_workspace_option(args)
    mismatch, msrc = load_mismatch_option(args)
    model = DeltaModel(params)
    from ..trajectory import case_trajectory  # noqa: PLC0415 - imported when the command runs

    traj = case_trajectory(args.case, model=model)
    info = traj.summary(case=args.case)
    from ..bounds import BoundsEngine  # noqa: PLC0415 - heavy imports inside the command

    engine = BoundsEngine(model, ws, mismatch)
    cert = certify_trajectory(
        model, gains, qd_d=traj.qd, qdd_d=traj.qdd, t=traj.t, samples=args.samples, case=args.case,
        trajectory=info, synthesize_margin=args.margin if args.synthesize else None,
        with_envelope=args.synthesize, engine=engine,
    )
    require_finite(cert.bounds.values(), "the bound", f"the robot file {src} and the workspace {ws.describe()}")
    require_finite({f"({i.id})": (i.lhs, i.rhs) for i in cert.inequalities}, "the inequality",
                   f"the gains file {gains_src} and the robot file {src}")
    rig = verdict = None
    if args.rigorous:
        from ..rigorous import DEFAULT_TOLERANCE, rigorous_bounds, rigorous_verdict  # noqa: PLC0415

        fine = case_trajectory(args.case, model=model, dt=traj.dt / 20)
        rig = rigorous_bounds(cert.bounds, engine, tol=args.tolerance or DEFAULT_TOLERANCE,
                              max_boxes=args.max_boxes, names=args.rigorous_bounds,
                              alpha_fine=(fine.qd, fine.qdd, fine.dt))
        verdict = rigorous_verdict(gains, cert.bounds.values(), rig)
    if args.json:
        doc = {"robot_file": str(src), "gains_file": str(gains_src), "mismatch_file": str(msrc),
               **cert.as_dict()}
        if rig is not None and verdict is not None:
            doc = merge_rigorous(doc, rig, verdict)
        print_json(doc)
    else:
        print(f"robot: {src}\ngains: {gains_src}\nworkspace: {ws.describe()}\nmismatch: {msrc}")
        print(f"trajectory: case {args.case}, law {info.law}, {info.duration:.4g} s; peak "
              f"|xdot| {info.peak_cartesian_speed:.4g} m/s, |xddot| {info.peak_cartesian_accel:.4g} m/s^2, "
              f"|qd_d| {info.peak_joint_speed:.4g} rad/s, |qdd_d| {info.peak_joint_accel:.4g} rad/s^2\n")
        print(cert.text())
        print(f"\n{args.samples} samples per bound, bounds in {cert.bounds.seconds:.2f} s")
        if rig is not None and verdict is not None:
            print("\n" + rig.text(cert.bounds.values()))
            print(f"\nThe verdict uses the certified side (upper bounds; the lower bound of beta1):\n"
                  f"{verdict.verdict()}\n(sampled verdict: {cert.verdict()})\n"
                  f"rigorous bounds in {rig.seconds:.2f} s")
    if cert.synthesis is not None and not cert.synthesis.feasible:
        return 1  # the synthesis found no gains the robot can apply
    if verdict is not None:
        return 0 if verdict.certified else 1
    return 0 if cert.certified else 1


def merge_rigorous(doc: dict, rig: "RigorousBounds", verdict: "RigorousVerdict") -> dict:
    """The certify JSON with the certified side: ``bounds.<name>.certified``, ``.gap`` (and boxes,
    seconds, converged) next to the sampled ``value``; ``rigorous`` holds the verdict that used
    them, and the top-level ``certified``/``verdict`` become that verdict (the sampled ones are
    kept as ``sampled_certified``/``sampled_verdict``).

    Parameters
    ----------
    doc : dict
        The JSON object of :meth:`Certificate.as_dict` (changed in place).
    rig : RigorousBounds
        The certified enclosures of the bounds.
    verdict : RigorousVerdict
        The verdict of (15)-(17) on the certified side.

    Returns
    -------
    dict
        ``doc``.
    """
    out = dict(doc)
    bounds = {k: dict(v) for k, v in out.get("bounds", {}).items()}
    for name, b in rig.bounds.items():
        entry = bounds.setdefault(name, {})
        entry.update(certified=b.certified, gap=b.gap, best=b.best, boxes=b.boxes,
                     rigorous_seconds=b.seconds, converged=b.converged, method=b.method, side=
                     "lower" if b.sense == "min" else "upper")
    out["bounds"] = bounds
    out["sampled_certified"], out["sampled_verdict"] = doc.get("certified"), doc.get("verdict")
    out["certified"], out["verdict"] = verdict.certified, verdict.verdict()
    out["rigorous"] = {**verdict.as_dict(), **{k: v for k, v in rig.as_dict().items() if k != "bounds"}}
    return out
