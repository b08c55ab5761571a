"""``delta-ctrl tune``: search the gains that track best within the actuators' limits.

Differential evolution over the law's gains (:mod:`delta_ctrl.tuning`), every generation one
batched run of the simulator; the best candidates are re-run with the comparison's protocol
and set beside the paper's gains and the synthesised ones. Exit status 0 (gains found and
written with ``--out``), 1 (no feasible candidate: nothing written), 2 bad input,
130 interrupted (the best so far is printed and written).

The ``--gains`` file fixes some variables and may narrow the search box::

    [gains]            # any subset: held at these values
    alpha1 = 1.0
    [bounds]           # name = [min, max]
    lam = [1.0, 50.0]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from . import add_command
from .common import add_json_option, add_law_options, add_robot_option, load_robot, positive_float, positive_int, print_json

__all__ = ["register", "run", "read_tuning_file"]

#: Default evaluation budget.
DEFAULT_BUDGET = 2000


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``tune`` subcommand.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        The subparsers of the ``delta-ctrl`` parser.
    """
    from ..controllers import DEFAULT_BOUNDARY_LAYER  # light: no CasADi graph built
    from ..linear import DEFAULT_GAIN_MARGIN, DEFAULT_PHASE_MARGIN, DEFAULT_SPECTRAL_RADIUS

    p = add_command(sub, "tune")
    p.add_argument("--case", type=int, choices=(1, 2), required=True, help="the paper's case")
    add_law_options(p, controller_help="the law to tune (default npd-smc)", switch_help="switching function of the SMC laws")
    p.add_argument("--phi", type=positive_float, default=None,
                   help="fix the boundary layer of sat/tanh [rad/s] (default: searched, from "
                        f"{DEFAULT_BOUNDARY_LAYER:g} in the first candidate)")
    p.add_argument("--plant", default="lab", metavar="NAME|FILE", help="plant preset or file; default lab")
    p.add_argument("--law", choices=("paper", "optimal"), default="paper", help="time law of the reference")
    p.add_argument("--ensemble", type=positive_int, default=None, metavar="N",
                   help="encoder offsets per candidate in the search (default 8); the table uses compare's 16")
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET, metavar="EVALS",
                   help=f"candidate evaluations (default {DEFAULT_BUDGET})")
    p.add_argument("--certified", action="store_true",
                   help="only gains that meet (15)-(17) at their lambda (NPD-SMC)")
    p.add_argument("--gain-margin", type=float, default=DEFAULT_GAIN_MARGIN, metavar="G",
                   help="least gain margin of the sampled loop, either way, at every point delta-ctrl linear "
                        f"analyses (default {DEFAULT_GAIN_MARGIN:g}, i.e. 6 dB)")
    p.add_argument("--phase-margin", type=float, default=DEFAULT_PHASE_MARGIN, metavar="DEG",
                   help=f"least phase margin of the sampled loop [deg] (default {DEFAULT_PHASE_MARGIN:g})")
    p.add_argument("--spectral-radius", type=float, default=DEFAULT_SPECTRAL_RADIUS, metavar="R",
                   help=f"largest closed-loop spectral radius (default {DEFAULT_SPECTRAL_RADIUS:g})")
    p.add_argument("--no-stability", action="store_true",
                   help="drop the sampled-loop stability constraint (gains may then be at the edge of stability)")
    p.add_argument("--seed", type=int, default=0, help="seed of the optimizer and the search ensemble")
    p.add_argument("--gains", type=Path, default=None, metavar="FILE",
                   help="fixed gains ([gains], any subset) and search bounds ([bounds] name = [min, max])")
    p.add_argument("--mismatch", type=Path, default=None, metavar="FILE",
                   help="mismatch model: l_d of the certificate, and the plant realisations of --realisations")
    p.add_argument("--realisations", type=int, default=0, metavar="N",
                   help="plant realisations drawn from the mismatch model, times the encoder offsets (default 0)")
    p.add_argument("--out", type=Path, default=None, metavar="FILE", help="write the tuned gains (TOML)")
    p.add_argument("--figures", type=Path, default=None, metavar="DIR",
                   help="write convergence.png and front.png to DIR")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="one line per generation on stderr (default: on a terminal, off under CI)")
    add_robot_option(p)
    add_json_option(p)
    p.set_defaults(run=run)


def read_tuning_file(path: Path) -> tuple[dict[str, float], dict[str, tuple[float, float]]]:
    """The fixed gains and the bounds of a ``--gains`` file.

    Raises
    ------
    ConfigError
        On a malformed file, another table, a value that is not a number, or a bound that
        is not a pair [min, max].

    Parameters
    ----------
    path : Path
        The file.

    Returns
    -------
    (dict, dict)
        Fixed gains by name, and bounds ``name -> (min, max)``.
    """
    from ..config import read_toml
    from ..errors import ConfigError

    doc = read_toml(path)
    unknown = sorted(set(doc) - {"gains", "bounds"})
    if unknown:
        raise ConfigError(f"{path}: unknown table {unknown[0]!r} (a tuning file has [gains] and [bounds])")
    fixed: dict[str, float] = {}
    for name, value in (doc.get("gains") or {}).items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path}: gain {name!r} must be a number, got {value!r}")
        fixed[name] = float(value)
    bounds: dict[str, tuple[float, float]] = {}
    for name, pair in (doc.get("bounds") or {}).items():
        if not (isinstance(pair, list) and len(pair) == 2 and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair)):
            raise ConfigError(f"{path}: bound {name!r} must be [min, max], got {pair!r}")
        bounds[name] = (float(pair[0]), float(pair[1]))
    return fixed, bounds


def run(args: argparse.Namespace) -> int:
    """Tune; print the table; write the gains. Exit 0, 1 (infeasible), 2 or 130.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options.

    Returns
    -------
    int
        0 gains found, 1 no feasible candidate, 130 interrupted (best so far written).

    Raises
    ------
    ConfigError
        On bad input (exit 2 through the CLI).
    """
    from ..controllers import DEFAULT_BOUNDARY_LAYER, ControllerSpec
    from ..errors import ConfigError
    from ..fileio import atomic_write
    from ..mismatch import load_mismatch
    from ..model import DeltaModel
    from ..plant import load_plant
    from ..linear import StabilityRequirement
    from ..tuning import DEFAULT_SEARCH_ENSEMBLE, case_problem, gains_toml, table_rows, tune

    if args.budget <= 0:
        raise ConfigError(f"--budget must be >= 1 evaluation, got {args.budget}")
    if args.realisations < 0:
        raise ConfigError(f"--realisations must be >= 0, got {args.realisations}")
    if args.out is not None and not (args.out.parent if str(args.out.parent) else Path(".")).is_dir():
        raise ConfigError(f"--out {args.out}: directory {args.out.parent} does not exist")
    stability = None if args.no_stability else StabilityRequirement(args.gain_margin, args.phase_margin,
                                                                     args.spectral_radius)
    fixed, bounds = read_tuning_file(args.gains) if args.gains is not None else ({}, {})
    if args.phi is not None:
        fixed["phi"] = args.phi
    params, robot_src = load_robot(args.robot)
    plant = load_plant(args.plant)
    mismatch = load_mismatch(args.mismatch) if args.mismatch is not None else None
    if args.realisations and mismatch is None:
        raise ConfigError("--realisations needs --mismatch FILE (the model to draw the plants from)")
    spec = ControllerSpec(args.controller, args.switch, fixed.get("phi", DEFAULT_BOUNDARY_LAYER))
    model = DeltaModel(params)
    problem = case_problem(
        args.case, spec, plant=plant, model=model, time_law=args.law, certified=args.certified,
        mismatch=mismatch, realisations=args.realisations, fixed=fixed, bounds=bounds,
        search_ensemble=args.ensemble or DEFAULT_SEARCH_ENSEMBLE, seed=args.seed, stability=stability)
    from ..gains import Gains

    result = tune(problem, args.budget, show_progress=args.progress, start=[Gains.paper()])
    label = "tuned-certified" if args.certified else "tuned"
    best = (result.best.gains, result.best.boundary_layer) if result.best else None
    result.rows = table_rows(problem, {label: best})
    written = None
    if result.best is not None and args.out is not None:
        written = atomic_write(args.out, lambda fh: fh.write(gains_toml(result.best.gains, header=_header(args, result))))
    if args.figures is not None:
        _figures(result, args.figures)
    if args.json:
        print_json({"robot_file": str(robot_src), "case": args.case, "gains_file": str(written) if written else None,
                    "verify_command": _verify_command(args, result), **result.as_dict()})
    else:
        print(_text(args, result, label, written))
    if result.status == "infeasible":
        return 1
    return 130 if result.interrupted else 0


def _verify_command(args: argparse.Namespace, result: Any) -> str | None:
    if result.best is None:
        return None
    cmd = f"delta-ctrl compare --case {args.case} --plant {args.plant} --law {args.law} --gains {args.out or 'FILE'}"
    if args.controller != "npd" and args.switch != "sign":
        cmd += f" --switch {args.switch} --phi {result.best.boundary_layer:.12g}"
    return cmd


def _header(args: argparse.Namespace, result: Any) -> list[str]:
    b = result.best
    lines = [f"Gains tuned by delta-ctrl tune --case {args.case} --controller {args.controller} --switch {args.switch} "
             f"--plant {args.plant} --law {args.law} --budget {args.budget} --seed {args.seed}"
             + (" --certified" if args.certified else "") + _stability_flags(args),
             f"{result.message}; verified with compare's protocol ({b.summary['realisations']} encoder offsets, "
             f"hold {b.hold:g} s): mean RMSE {1e3 * b.summary['rmse']:.4f} mm, peak commanded torque "
             f"{b.peak_command:.3f} N m",
             f"reproduce: {_verify_command(args, result)}"]
    chk, req = result.stability_check, result.problem.stability
    if chk is not None and req is not None:
        lines.append(f"sampled loop at the {len(result.problem.screen.names)} points of delta-ctrl linear: "
                     f"required {req.describe()}; python-control: spectral radius {chk['spectral_radius']:.6g}, "
                     f"gain margin {_num(chk['gain_margin'])}, phase margin {_num(chk['phase_margin'])} deg")
    if args.controller != "npd" and args.switch != "sign":
        lines.append(f"boundary layer phi = {b.boundary_layer!r} rad/s (pass --phi to compare)")
    return lines


def _num(v: float | None) -> str:
    return "inf" if v is None else f"{v:.4g}"


def _stability_flags(args: argparse.Namespace) -> str:
    from ..linear import DEFAULT_GAIN_MARGIN, DEFAULT_PHASE_MARGIN, DEFAULT_SPECTRAL_RADIUS

    if args.no_stability:
        return " --no-stability"
    return "".join(f" --{flag} {value:g}" for flag, value, default in (
        ("gain-margin", args.gain_margin, DEFAULT_GAIN_MARGIN), ("phase-margin", args.phase_margin, DEFAULT_PHASE_MARGIN),
        ("spectral-radius", args.spectral_radius, DEFAULT_SPECTRAL_RADIUS)) if value != default)


def _figures(result: Any, folder: Path) -> None:
    from ..errors import ConfigError
    from ..plotting import save_figure

    if not folder.is_dir():
        raise ConfigError(f"--figures {folder}: not a directory")
    import matplotlib.pyplot as plt

    for name, fig in (("convergence.png", result.plot_convergence()), ("front.png", result.plot_front())):
        save_figure(fig, folder / name)
        plt.close(fig)


def _text(args: argparse.Namespace, result: Any, label: str, written: Path | None) -> str:
    from ..controllers import LAW_TITLES

    p = result.problem
    out = [f"tune: case {args.case}, {LAW_TITLES[args.controller]} ({args.switch}), plant '{p.plant.name}', "
           f"{len(p.names)} variables, budget {args.budget}, seed {args.seed}"
           + (", certified (15)-(17)" if p.certified else ""),
           "stability: " + (f"{p.stability.describe()}, at the {len(p.screen.names)} points delta-ctrl linear analyses "
                            "(screened before simulating)" if p.stability is not None else "not constrained (--no-stability)"),
           f"search: {len(p.search_offsets) * len(p.plants)} runs per candidate, hold 4/lambda rounded up to "
           f"0.25 s x 2^k (module delta_ctrl.tuning); table: compare's protocol, {p.verify_ensemble} encoder offsets",
           f"status: {result.status}: {result.message}", ""]
    out.append(result.table().text())
    out.append("")
    if result.best is not None:
        out.append(f"{label} gains:")
        out.extend(f"  {k:<7} = {v:.6g}" for k, v in result.best.gains.as_dict().items())
        if args.controller != "npd" and args.switch != "sign":
            out.append(f"  phi     = {result.best.boundary_layer:.6g}")
        chk = result.stability_check
        if chk is not None:
            gm, pm = _num(chk["gain_margin"]), _num(chk["phase_margin"])
            out.append(f"sampled loop (python-control, as delta-ctrl linear): spectral radius "
                       f"{chk['spectral_radius']:.6g}, gain margin {gm}, phase margin {pm} deg"
                       + (f" (least at {chk['point']})" if chk["point"] else ""))
        out.append(f"written to {written}" if written else "(not written: give --out FILE)")
        out.append(f"reproduce: {_verify_command(args, result)}")
    else:
        out.append("no gains file written")
    return "\n".join(out)
