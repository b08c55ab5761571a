"""The comparison's sensitivity to what the paper does not say (section 4, Tables 2-3).

The paper's comparison depends on choices it leaves open (docs/conventions.md, 'What the
paper leaves open'). :func:`sensitivity` runs the comparison of :mod:`delta_ctrl.compare`
over each combination of

- the **hold** at the start point before the motion: 0, 0.5, 2 and 8 s (8 s = 4/lambda is
  the default of :func:`~delta_ctrl.compare.default_lead_in`);
- the **reading of the gains**: joint-side SI (the default: the gains act on the joint
  angle, as eq. (1) is written) or acting on the motor-side angle (belt ratio r = 12, so
  that the error the gains see is r q~). The motor-side reading is a change of the gains,
  exactly: with e_m = r e, ``K_p(e_m) e_m`` of eq. (13) equals a K_p' of the joint error
  with ``K_p0' = K_p0 r^alpha1``, ``[K_pmin', K_pmax'] = r [K_pmin, K_pmax]``,
  ``delta1' = delta1 / r`` (the same for (14) with alpha2, delta2); PD-SMC's fixed gains
  scale by r; H stays a joint-side torque and the boundary layer of s scales by 1/r. (The
  reading in degrees makes the 1 kHz loop unstable with this inertia and is not run.);
- the **switching function**: sign (the paper's), sat and tanh (Remark 5).

Each combination is a :class:`~delta_ctrl.compare.Comparison` (RMSE with its 95 %
interval, paired improvements, ranking with ties), on the same plant and encoder offsets;
all runs of one hold are one batched call of the simulator. :meth:`Sensitivity.table`
gives RMSE and ranking per reading with the default marked; :meth:`Sensitivity.conclusions`
says which statements of the comparison hold under every reading.

The default ensemble here (4 encoder realisations) is smaller than the comparison's 16, to
keep ``make report`` under a minute: the intervals say how far that resolves the ranking.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .compare import PAPER_TABLES, Comparison, default_lead_in
from .controllers import CONTROL_LAWS, DEFAULT_BOUNDARY_LAYER, LAW_TITLES, SWITCHES, ControllerSpec
from .errors import ConfigError
from .gains import Gains
from .model import DeltaModel
from .plant import PlantSpec, load_plant
from .simulate import Reference, SimResult, Simulator
from .tables import Cell, Column, Table

__all__ = ["HOLDS", "READINGS", "DEFAULT_SENSITIVITY_ENSEMBLE", "reading_gains", "Reading", "Sensitivity",
           "sensitivity"]

#: Holds before the motion [s].
HOLDS: tuple[float, ...] = (0.0, 0.5, 2.0, 8.0)
#: Readings of the gains: name -> what the gains act on.
READINGS: dict[str, str] = {"joint": "joint-side SI (the default)", "motor": "the motor-side angle (x r)"}
#: Encoder realisations per law and reading.
DEFAULT_SENSITIVITY_ENSEMBLE = 4


def reading_gains(gains: Gains, law: str, reading: str, ratio: float) -> tuple[Gains, float]:
    """The joint-side gains equivalent to ``gains`` read as ``reading``, and the factor of phi.

    Parameters
    ----------
    gains : Gains
        The gains as given.
    law : str
        ``"npd"``, ``"pd-smc"`` or ``"npd-smc"`` (PD-SMC uses K_p0, K_d0 as fixed gains).
    reading : {"joint", "motor"}
        What the gains act on.
    ratio : float
        The belt ratio r (motor angle = r x joint angle).

    Returns
    -------
    (Gains, float)
        The equivalent gains on the joint error, and the factor of the boundary layer phi.

    Raises
    ------
    ConfigError
        On an unknown reading.
    """
    if reading == "joint":
        return gains, 1.0
    if reading != "motor":
        raise ConfigError(f"unknown reading of the gains {reading!r} (known: {', '.join(READINGS)})")
    r = float(ratio)
    if law == "pd-smc":  # fixed gains: K_p0 (r e), K_d0 (r e_dot)
        return gains.replace(kp0=r * gains.kp0, kd0=r * gains.kd0), 1.0 / r
    return gains.replace(
        kp0=gains.kp0 * r**gains.alpha1, kp_min=r * gains.kp_min, kp_max=r * gains.kp_max, delta1=gains.delta1 / r,
        kd0=gains.kd0 * r**gains.alpha2, kd_min=r * gains.kd_min, kd_max=r * gains.kd_max, delta2=gains.delta2 / r,
    ), 1.0 / r


@dataclass(frozen=True)
class Reading:
    """One combination: hold, reading of the gains, switching function."""

    hold: float
    """Hold before the motion [s]."""
    gains: str
    """Key of :data:`READINGS`."""
    switch: str
    """``"sign"``, ``"sat"`` or ``"tanh"``."""

    @property
    def label(self) -> str:
        """``"hold 8 s, joint, sign"``."""
        return f"hold {self.hold:g} s, {self.gains}, {self.switch}"


@dataclass(frozen=True)
class Sensitivity:
    """The comparison of one case under every reading."""

    case: int
    plant: str
    comparisons: dict[Reading, Comparison]
    default: Reading
    """The reading of :func:`~delta_ctrl.compare.compare`'s defaults."""
    ensemble: int
    info: dict[str, Any] = field(default_factory=dict)

    def table(self) -> Table:
        """Per reading: the RMSE of each law [mm] (± 95 % interval), peak torque, our ranking; the default marked.

        Returns
        -------
        Table
            One row per reading.
        """
        cols = (Column("hold [s]", fmt="g"), Column("gains act on"), Column("switch"),
                *[Column(f"{LAW_TITLES[law]} RMSE [mm]") for law in CONTROL_LAWS],
                Column("peak torque [N m]", fmt=".2f"), Column("ranking, best first"), Column("default"))
        rows = []
        for rd, c in self.comparisons.items():
            cells = []
            for law in CONTROL_LAWS:
                st = c.statistics(law)
                ci = "" if c.deterministic else f" ± {1e3 * st['rmse_ci95']:.2f}"
                cells.append(Cell(f"{1e3 * st['rmse']:.2f}{ci}", numeric=True))
            peak = max(c.statistics(law)["peak_torque"] for law in CONTROL_LAWS)
            rows.append((rd.hold, rd.gains, rd.switch, *cells, peak, _ranking(c),
                         Cell("default", "ok") if rd == self.default else Cell("no")))
        return Table(cols, tuple(rows),
                     title=(f"Case {self.case}: the comparison under each reading of what the paper leaves open "
                            f"(plant '{self.plant}', {self.ensemble} encoder realisations each, paired)"),
                     notes=("~: the paired 95 % interval of the difference contains 0 (a tie).",), compact=True)

    def conclusions(self) -> list[tuple[str, int, int]]:
        """Statements of the comparison and under how many readings each holds: ``(statement, holds, of)``.

        Returns
        -------
        list[tuple[str, int, int]]
            Each statement, the number of readings where it holds, and the number of readings.
        """
        cs = list(self.comparisons.values())
        paper = sorted(CONTROL_LAWS, key=lambda law: PAPER_TABLES[self.case][law][3])

        def best_is(c: Comparison, law: str) -> bool:
            w, tied = c.winner()
            return w == law and not tied

        def improves(c: Comparison, other: str) -> bool:
            mean, hw = c.paired_improvement(other)
            return mean - hw > 0

        tests = [
            ("NPD+SMC has the lowest RMSE (no tie)", lambda c: best_is(c, "npd-smc")),
            ("NPD+SMC's RMSE is lower than NPD's (paired interval above 0)", lambda c: improves(c, "npd")),
            ("NPD+SMC's RMSE is lower than PD+SMC's (paired interval above 0)", lambda c: improves(c, "pd-smc")),
            ("the paper's ranking " + " < ".join(LAW_TITLES[x] for x in paper) + " holds",
             lambda c: c.paper_ranking_holds() is True),
            ("every law's RMSE is above the paper's", lambda c: all(
                c.statistics(law)["rmse"] > PAPER_TABLES[self.case][law][3] for law in CONTROL_LAWS)),
            ("every law's RMSE is within 3x the paper's", lambda c: all(
                c.statistics(law)["rmse"] <= 3 * PAPER_TABLES[self.case][law][3] for law in CONTROL_LAWS)),
            ("every law stays within the torque limit", lambda c: all(
                c.statistics(law)["peak_torque"] < self.info.get("torque_limit", float("inf")) - 1e-9
                for law in CONTROL_LAWS)),
        ]
        return [(text, sum(bool(fn(c)) for c in cs), len(cs)) for text, fn in tests]

    def conclusion_lines(self) -> list[str]:
        """The conclusions in sentences: which survive every reading, which do not.

        Returns
        -------
        list[str]
            One sentence per conclusion.
        """
        out = []
        for text, k, n in self.conclusions():
            if k == n:
                out.append(f"Survives every reading ({n} of {n}): {text}.")
            elif k == 0:
                out.append(f"Holds under no reading (0 of {n}): {text}.")
            else:
                out.append(f"Depends on the reading ({k} of {n}): {text}.")
        return out

    def text(self) -> str:
        """The table and the conclusions as text.

        Returns
        -------
        str
            Several lines for a terminal.
        """
        return self.table().text() + "\n\n" + "\n".join(self.conclusion_lines())

    def __str__(self) -> str:
        return self.text()

    def as_dict(self) -> dict[str, Any]:
        """For ``--json``: per reading the RMSE [m], intervals, ranking; the conclusions.

        Returns
        -------
        dict[str, Any]
            Case, plant, the default reading, per reading the statistics, and the conclusions.
        """
        return {
            "case": self.case, "plant": self.plant, "ensemble": self.ensemble,
            "default": {"hold": self.default.hold, "gains": self.default.gains, "switch": self.default.switch},
            "readings": [
                {"hold": rd.hold, "gains": rd.gains, "switch": rd.switch, "default": rd == self.default,
                 "rmse": {law: c.statistics(law)["rmse"] for law in CONTROL_LAWS},
                 "rmse_ci95": {law: c.statistics(law)["rmse_ci95"] for law in CONTROL_LAWS},
                 "peak_torque": {law: c.statistics(law)["peak_torque"] for law in CONTROL_LAWS},
                 "ranking": c.ranking()[0], "ties": [list(t) for t in c.ties()],
                 "paper_ranking_holds": c.paper_ranking_holds()}
                for rd, c in self.comparisons.items()
            ],
            "conclusions": [{"statement": t, "holds": k, "of": n} for t, k, n in self.conclusions()],
        }


def _ranking(c: Comparison) -> str:
    ours, _ = c.ranking()
    ties = set(c.ties())
    text = LAW_TITLES[ours[0]]
    for a, b in zip(ours, ours[1:]):
        text += (" ~ " if (a, b) in ties else " < ") + LAW_TITLES[b]
    return text


def sensitivity(
    case: int,
    *,
    plant: str | PlantSpec = "lab",
    gains: Gains | None = None,
    model: DeltaModel | None = None,
    holds: Sequence[float] = HOLDS,
    readings: Sequence[str] = tuple(READINGS),
    switches: Sequence[str] = SWITCHES,
    ensemble: int = DEFAULT_SENSITIVITY_ENSEMBLE,
    boundary_layer: float = DEFAULT_BOUNDARY_LAYER,
    seed: int = 0,
    known: Comparison | None = None,
) -> Sensitivity:
    """Run the comparison of case ``case`` under every combination of hold, gain reading and switch.

    Parameters
    ----------
    case : {1, 2}
        The paper's case (paper's time law).
    plant : str or PlantSpec, optional
        The simulated robot (default ``"lab"``).
    gains : Gains, optional
        Default: the paper's.
    model : DeltaModel, optional
        The nominal model (default: the paper's robot); its gear ratio is r of the
        motor-side reading.
    holds : sequence of float, optional
        Holds before the motion [s] (default :data:`HOLDS`).
    readings : sequence of str, optional
        Keys of :data:`READINGS`.
    switches : sequence of str, optional
        Switching functions.
    ensemble : int, optional
        Encoder realisations per law and reading (one run for an exact sensor).
    boundary_layer : float, optional
        phi of sat and tanh in the joint-side reading [rad/s].
    seed : int, optional
        Seed of the encoder offsets (the same offsets for every reading: paired).
    known : Comparison, optional
        A comparison whose runs are taken where they are this function's own runs (the same
        simulator, hold, gains, law, switch and encoder offsets:
        :meth:`~delta_ctrl.compare.Comparison.runs_for`), e.g. :func:`~delta_ctrl.compare.compare`'s
        with its defaults, which are the default reading's runs; the others run.

    Returns
    -------
    Sensitivity
        The comparison under each reading.

    Raises
    ------
    ConfigError
        On an empty or invalid list of holds, readings or switches, or ``ensemble < 1``.
    SimulationError
        If a reading makes the closed loop leave the workspace.
    """
    from .trajectory import case_trajectory  # noqa: PLC0415

    if ensemble < 1:
        raise ConfigError(f"the sensitivity needs ensemble >= 1, got {ensemble}")
    if not holds or any(not (h >= 0) for h in holds):
        raise ConfigError(f"holds must be a non-empty list of values >= 0 s, got {list(holds)!r}")
    for r in readings:
        if r not in READINGS:
            raise ConfigError(f"unknown reading of the gains {r!r} (known: {', '.join(READINGS)})")
    for sw in switches:
        if sw not in SWITCHES:
            raise ConfigError(f"unknown switching function {sw!r} (known: {', '.join(SWITCHES)})")
    model = model or DeltaModel()
    gains = gains or Gains.paper()
    spec_plant = plant if isinstance(plant, PlantSpec) else load_plant(plant)
    traj = case_trajectory(case, "paper", model=model)
    sim = Simulator(model, spec_plant)
    n = ensemble if spec_plant.encoder_counts else 1
    offsets = sim.encoder_offsets(n, seed)
    ratio = model.params.gear_ratio
    # NPD has no switching term: one run per reading serves every switch
    combos = [(rd, sw, law) for rd in readings for sw in switches for law in CONTROL_LAWS
              if law != "npd" or sw == switches[0]]
    controllers = []
    for rd, sw, law in combos:
        g, phi_factor = reading_gains(gains, law, rd, ratio)
        controllers.append((g, ControllerSpec(law, sw, boundary_layer * phi_factor)))
    t0 = float(traj.t[0])
    given: dict[float, list[Any]] = {}
    for h in map(float, holds):
        ref = Reference.from_trajectory(traj).with_lead_in(h)
        given[h] = [known.runs_for(sim, ref, g, spec, n, seed) if known is not None else None for g, spec in controllers]
    ran = _hold_runs(sim, traj, controllers, list(offsets), given)
    out: dict[Reading, Comparison] = {}
    for hold in holds:
        runs = ran[float(hold)]
        k = 0
        grouped: dict[tuple[str, str], dict[str, list[Any]]] = {}
        npd: dict[str, list[Any]] = {}
        for (rd, sw, law), got in zip(combos, given[float(hold)]):
            if got is None:
                motion_runs = [r.after(t0) for r in runs[k:k + n]]
                k += n
            else:
                motion_runs = got
            if law == "npd":
                npd[rd] = motion_runs
            grouped.setdefault((rd, sw), {})[law] = motion_runs
        for (rd, sw), motion in grouped.items():
            motion = {law: motion.get(law, npd[rd]) for law in CONTROL_LAWS}
            out[Reading(float(hold), rd, sw)] = Comparison(
                case=case, plant=spec_plant, time_law="paper", switch=sw, gains=gains, runs=motion,
                lead_in=float(hold), boundary_layer=boundary_layer, info={"reading": rd})
    default = Reading(default_lead_in(gains), "joint", "sign")
    return Sensitivity(case, spec_plant.name, out, default, n, info={"torque_limit": float(model.params.torque_limit)})


def _hold_runs(sim: Simulator, traj: Any, controllers: list[tuple[Gains, ControllerSpec]], offsets: list[Any],
               given: dict[float, list[Any]]) -> dict[float, list[SimResult]]:
    """Per hold, the runs (controller-major, then offset) of the controllers ``given`` has no runs for.

    Held longer is held, then held more: with no disturbance the reference of the hold is the
    same sample at every step, so the loop state after a hold of h2 > h1 is the state after
    h1 run on for the difference. Each (controller, offset) is then held once, hold after hold
    in increasing order, from the end state of the previous one (:meth:`Simulator.run_many`'s
    ``initial_states``: a run split in two is the unsplit run exactly), and its motion run from
    each hold's state: the same numbers as the run of each hold from rest, without the holds'
    common part computed again (8000 steps of hold per controller, not 10 500, for the holds
    0, 0.5, 2 and 8 s). With a disturbance, or a hold shorter than two samples, each hold runs
    from rest.
    """
    motion = Reference.from_trajectory(traj)
    dt = motion.dt

    def run(ref: Reference, cs: list[int], states: list[Any] | None = None) -> list[SimResult]:
        """The runs of controllers ``cs`` (by index) on ``ref``, each with every offset, from ``states``."""
        if not cs:
            return []
        return sim.run_many(ref, [controllers[c][0] for c in cs for _ in offsets],
                            [controllers[c][1] for c in cs for _ in offsets],
                            encoder_offsets=[o for _ in cs for o in offsets], initial_states=states)

    steps = {h: int(round(h / dt)) for h in given}
    order = sorted(given)
    gaps = [b - a for a, b in zip([0] + [steps[h] for h in order], [steps[h] for h in order])]
    if sim.plant.disturbance_amplitude > 0 or any(g == 1 for g in gaps):
        out: dict[float, list[SimResult]] = {}
        for h in given:
            out[h] = run(motion.with_lead_in(h), [c for c, got in enumerate(given[h]) if got is None])
        return out
    # the longest hold each controller still needs a state for (its runs after longer ones are given)
    last = [max((h for h in order if given[h][c] is None), default=-1.0) for c in range(len(controllers))]
    state: list[Any] = [None] * (len(controllers) * len(offsets))  # at rest
    held, out = 0, {}
    for h in order:
        live = [c for c in range(len(controllers)) if last[c] >= h]
        if steps[h] > held and live:
            m = steps[h] - held
            hold = Reference(motion.t[0] - dt * np.arange(m, 0, -1), np.tile(motion.q[0], (m, 1)), np.zeros((m, 3)),
                             np.tile(motion.x[0], (m, 1)))
            idx = [c * len(offsets) + j for c in live for j in range(len(offsets))]
            for i, r in zip(idx, run(hold, live, [state[i] for i in idx])):
                state[i] = r.end_state
        held = steps[h]
        todo = [c for c in range(len(controllers)) if given[h][c] is None]
        out[h] = run(motion, todo, [state[c * len(offsets) + j] for c in todo for j in range(len(offsets))])
    return out


def report_section(study: Any) -> list[Any]:
    """The report's section (see :mod:`delta_ctrl.report`): each case's table and conclusions.

    Parameters
    ----------
    study : DesignStudy
        Gives the model, gains, plant and ``settings.sensitivity_ensemble``.

    Returns
    -------
    list of blocks
    """
    from .tables import Bullets, Heading, Paragraph  # noqa: PLC0415

    out: list[Any] = [Paragraph(
        "The paper does not say how long the robot held its start point before the motion, in which units its "
        "gains act, nor (beyond Remark 5) how the switching term was computed. Each row is the comparison under "
        "one reading: the hold (0 to 8 s), the gains acting on the joint angle (SI, the default) or on the "
        f"motor-side angle (x {study.model.params.gear_ratio:g}: K_p, K_d scaled exactly through eqs. (13)-(14), "
        "H unchanged), and sign, sat or tanh. The reading in degrees makes the 1 kHz loop unstable and is not run. "
        "The default row is the reading of the comparison section (its numbers differ by the ensemble size).")]
    for c in study.cases:
        res = sensitivity(c, plant=study.plant, gains=study.gains, model=study.model,
                          ensemble=study.settings.sensitivity_ensemble, known=study.cases[c].comparison)
        out += [Heading(f"Case {c}"), res.table(), Bullets(tuple(res.conclusion_lines()))]
    return out
