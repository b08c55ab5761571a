"""A case study: everything the workbench computes for the paper's cases, as one reusable object.

For each of the paper's two cases (section 4; the reading of the paper in
``docs/conventions.md``), :meth:`CaseStudy.compute` builds

- the three time laws on the paper's path (:mod:`delta_ctrl.trajectory`);
- the bounds of P1-P2 and A1-A3 and the certificate of the theorem's conditions
  (15)-(17) for the given gains, with the synthesised gains certified again and the
  envelope (:mod:`delta_ctrl.certificate`), and the margins against V_m;
- the comparison of NPD, PD-SMC and NPD-SMC beside the paper's Tables 2-3
  (:mod:`delta_ctrl.compare`, RMSE of eqs. (34)-(35)).

:class:`DesignStudy` holds the inputs (robot, gains, plant, mismatch files) and one
:class:`CaseStudy` per case. The report (:mod:`delta_ctrl.report`) renders a study; a
notebook can compute one and read its results (``study.cases[1].comparison.table()``)
or show its summary (:meth:`CaseStudy.summary`).

Choices written down here:

- The certificate and the comparison use the paper's parabolic time law (the experiment
  of the paper); the time-optimal laws are computed beside it.
- The margin curve spans 0.1 to 1.5 times the trajectory's V_m (further when the
  envelope's largest V_m lies beyond).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .bounds import BoundsEngine
from .certificate import DEFAULT_SYNTHESIS_MARGIN, Certificate, MarginCurve, certify, certify_trajectory, margins_against_speed
from .compare import DEFAULT_ENSEMBLE, PAPER_TABLES, Comparison, compare
from .controllers import LAW_TITLES
from .errors import ConfigError
from .gains import PAPER_GAINS_FILE, Gains, load_gains
from .mismatch import MISMATCH_DEFAULT_FILE, Mismatch, load_mismatch
from .model import DeltaModel
from .params import PAPER_ROBOT_FILE, DeltaParams, load_params
from .plant import PLANT_PRESETS, PlantSpec, load_plant, plant_file
from .trajectory import TIME_LAWS
from .trajectory import Trajectory, case_file, case_trajectory
from .workspace import Workspace
from .config import Record

__all__ = ["CASES", "StudySettings", "CaseStudy", "DesignStudy"]

#: The cases of the paper.
CASES: tuple[int, ...] = (1, 2)


@dataclass(frozen=True)
class StudySettings(Record):
    """How much computing a study does (the report's defaults; :meth:`quick_settings` for tests)."""

    samples: int = 10**6
    """Sobol samples per bound (the convergence record goes to 10^6)."""
    ensemble: int = DEFAULT_ENSEMBLE
    """Encoder-offset realisations per controller in the comparison."""
    envelope_samples: int = 2**13
    """Sobol samples of each l_d(V_m) of the margin curve."""
    margin_points: int = 15
    """Points of the margin curve against V_m."""
    synthesis_margin: float = DEFAULT_SYNTHESIS_MARGIN
    """Relative margin of the synthesised gains."""
    sensitivity_ensemble: int = 4
    """Encoder realisations per law and reading in the sensitivity section."""
    quick: bool = False
    """Whether these are the reduced settings of :meth:`quick_settings` (said in the report)."""

    def __post_init__(self) -> None:
        for name in ("samples", "ensemble", "envelope_samples", "margin_points", "sensitivity_ensemble"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"report setting {name!r} must be an integer >= 1, got {v!r}")
        if self.margin_points < 2:
            raise ConfigError(f"report setting 'margin_points' must be >= 2, got {self.margin_points!r}")
        if not (math.isfinite(self.synthesis_margin) and self.synthesis_margin >= 0):
            raise ConfigError(f"report setting 'synthesis_margin' must be >= 0, got {self.synthesis_margin!r}")

    @classmethod
    def quick_settings(cls) -> "StudySettings":
        """Reduced sample counts and ensembles (for tests): 10^4 samples, 2 realisations.

        Returns
        -------
        StudySettings
            The reduced settings.
        """
        return cls(samples=10**4, ensemble=2, envelope_samples=2**10, margin_points=5, sensitivity_ensemble=2,
                   quick=True)

    def rows(self) -> list[tuple[str, str, str]]:
        """Each setting in words: (what it is, its value, the field's name).

        Returns
        -------
        list of (str, str, str)
            One triple per field, in declaration order; counts as ``10^k`` or ``2^k`` where exact.
        """
        from .tables import count_text as count

        return [("Sobol samples per bound", count(self.samples), "samples"),
                ("encoder realisations per controller (comparison)", str(self.ensemble), "ensemble"),
                ("Sobol samples of each l_d(V_m) of the margin curve", count(self.envelope_samples),
                 "envelope_samples"),
                ("points of the margin curve", str(self.margin_points), "margin_points"),
                ("relative margin of the synthesised gains", f"{100 * self.synthesis_margin:g} %", "synthesis_margin"),
                ("encoder realisations per reading (sensitivity)", str(self.sensitivity_ensemble),
                 "sensitivity_ensemble"),
                ("reduced settings (--quick)", "yes" if self.quick else "no", "quick")]


def _stage(timings: dict[str, float], say: Callable[[str], None], name: str) -> Callable[[], None]:
    say(name)
    t0 = time.perf_counter()
    return lambda: timings.__setitem__(name, time.perf_counter() - t0)


@dataclass(frozen=True)
class CaseStudy:
    """Everything computed for one case: trajectories, certificate, margins, comparison."""

    case: int
    """1 or 2."""
    trajectories: dict[str, Trajectory]
    """By time law ("paper", "optimal", "optimal-jerk")."""
    certificate: Certificate
    """The paper-law trajectory's bounds and the verdict, with synthesis and envelope."""
    synthesised: Certificate | None
    """The synthesised gains certified with the same bounds (None when synthesis failed)."""
    margins: MarginCurve
    """Margins of (15)-(17) against V_m."""
    comparison: Comparison
    """NPD, PD-SMC and NPD-SMC on the paper-law trajectory."""
    torque_limit: float = math.inf
    """The robot's joint torque limit [N m] (to judge the synthesised H)."""

    @classmethod
    def compute(
        cls,
        case: int,
        *,
        model: DeltaModel | None = None,
        gains: Gains | None = None,
        plant: PlantSpec | str = "lab",
        engine: BoundsEngine | None = None,
        settings: StudySettings | None = None,
        progress: Callable[[str], None] | None = None,
        timings: dict[str, float] | None = None,
        show_progress: bool | None = None,
    ) -> "CaseStudy":
        """Compute the study of one case.

        Parameters
        ----------
        case : {1, 2}
            The paper's case.
        model : DeltaModel, optional
            The nominal model (default: the paper's robot).
        gains : Gains, optional
            Default: the paper's.
        plant : PlantSpec or str, optional
            The simulated plant (default ``"lab"``).
        engine : BoundsEngine, optional
            A prepared bounds engine for ``model`` (reused across cases); default workspace
            and mismatch otherwise.
        settings : StudySettings, optional
            Sample counts and ensembles (default :class:`StudySettings`).
        progress : callable, optional
            Called with a line at the start of each stage.
        timings : dict, optional
            Filled with the wall time of each stage [s].
        show_progress : bool, optional
            Show the bounds' own progress (a sample counter updated in place); default: when
            ``progress`` is given.

        Returns
        -------
        CaseStudy
            The case's trajectory, certificate, comparison and runs.

        Raises
        ------
        ConfigError, WorkspaceError
            On bad input, or a robot that cannot follow the case's path.
        """
        cfg = settings if settings is not None else StudySettings()
        model = model if model is not None else DeltaModel()
        gains = gains if gains is not None else Gains.paper()
        plant_spec = plant if isinstance(plant, PlantSpec) else load_plant(plant)
        engine = engine if engine is not None else BoundsEngine(model)
        say = progress if progress is not None else (lambda msg: None)
        tm = timings if timings is not None else {}

        done = _stage(tm, say, f"case {case}: trajectories ({', '.join(TIME_LAWS)})")
        trajs = {law: case_trajectory(case, law, model=model) for law in TIME_LAWS}
        done()
        done = _stage(tm, say, f"case {case}: bounds ({cfg.rows()[0][1]} samples each), certificate, envelope")
        tr = trajs["paper"]
        cert = certify_trajectory(model, gains, qd_d=tr.qd, qdd_d=tr.qdd, t=tr.t, samples=cfg.samples, case=case,
                                  trajectory=tr.summary(case), synthesize_margin=cfg.synthesis_margin,
                                  with_envelope=True,
                                  show_progress=progress is not None if show_progress is None else show_progress,
                                  engine=engine)
        syn = cert.synthesis
        synthesised = certify(syn.gains, cert.bounds, case=case) if syn is not None and syn.gains else None
        done()
        done = _stage(tm, say, f"case {case}: margins against V_m ({cfg.margin_points} points)")
        V0 = cert.bounds.V_m.value
        env_V = cert.envelope.V_m_max if cert.envelope is not None else None
        top = max(1.5 * V0, 1.2 * env_V) if env_V is not None and math.isfinite(env_V) else 1.5 * V0
        margins = margins_against_speed(gains, cert.bounds, engine, np.linspace(0.1 * V0, top, cfg.margin_points),
                                        samples=cfg.envelope_samples)
        done()
        done = _stage(tm, say, f"case {case}: comparison on plant '{plant_spec.name}' (ensemble {cfg.ensemble})")
        cmp = compare(case, plant=plant_spec, time_law="paper", gains=gains, model=model, ensemble=cfg.ensemble)
        done()
        return cls(case, trajs, cert, synthesised, margins, cmp, torque_limit=float(model.params.torque_limit))

    def summary(self) -> dict[str, Any]:
        """The answers of the case, as data (the report's summary renders them).

        Returns
        -------
        dict
            ``verdict``, ``certified``, ``failing`` (``{id: (largest term, value)}``);
            ``winner``, ``tied_with``, ``rmse_mm`` and ``rmse_ci95_mm`` per law,
            ``improvement`` (NPD-SMC over each other law: paired mean and 95 % half-width
            [%], the paper's quoted), ``ratio_to_paper`` per law; ``torque`` (RMS and peak
            [N m]) and ``chattering`` [N m/step] per law; ``synthesised`` (H, K_pmin,
            K_dmin), ``synthesis_status`` (a key) and ``synthesis_headline`` (in words),
            ``h_over_torque_limit``; ``accel_scale`` (the
            largest scaling of the accelerations that certifies the given gains, 0 when
            none) and ``h_needed`` (the smallest H meeting (15) with no margin) [N m].
        """
        cert, cmp = self.certificate, self.comparison
        best, tied = cmp.winner()
        st = {law: cmp.statistics(law) for law in cmp.runs}
        syn = cert.synthesis
        i15 = next(i for i in cert.inequalities if i.id == "15")
        env = cert.envelope
        return {
            "case": self.case,
            "certified": cert.certified,
            "verdict": cert.verdict(),
            "failing": cert.failing_terms(),
            "winner": best,
            "winner_title": LAW_TITLES[best],
            "tied_with": tied,
            "deterministic": cmp.deterministic,
            "rmse_mm": {law: 1e3 * s["rmse"] for law, s in st.items()},
            "rmse_ci95_mm": {law: 1e3 * s["rmse_ci95"] for law, s in st.items()},
            "ratio_to_paper": {law: s["rmse"] / PAPER_TABLES[self.case][law][3] for law, s in st.items()},
            "improvement": cmp.improvements(),
            "ranking": cmp.ranking_line(),
            "paper_ranking_holds": cmp.paper_ranking_holds(),
            "torque_rms": {law: s["rms_torque_all"] for law, s in st.items()},
            "torque_peak": {law: s["peak_torque"] for law, s in st.items()},
            "chattering": {law: s["chattering"] for law, s in st.items()},
            "synthesised": dict(syn.values) if syn is not None else None,
            "synthesis_status": syn.status if syn is not None else "not computed",
            "synthesis_headline": syn.headline if syn is not None else "not computed",
            "synthesised_certified": self.synthesised.certified if self.synthesised is not None else False,
            "h_over_torque_limit": (syn.values["h"] > self.torque_limit) if syn is not None else None,
            "torque_limit": self.torque_limit,
            "accel_scale": env.accel_scale_max if env is not None else None,
            "V_m_max": env.V_m_max if env is not None else None,
            "h_needed": i15.rhs,
        }


@dataclass(frozen=True)
class DesignStudy:
    """The inputs and one :class:`CaseStudy` per case of the paper."""

    params: DeltaParams
    robot_file: Path
    gains: Gains
    gains_file: Path
    plant: PlantSpec
    plant_file: Path
    mismatch: Mismatch
    mismatch_file: Path
    workspace: Workspace
    cases: dict[int, CaseStudy]
    settings: StudySettings
    model: DeltaModel
    engine: BoundsEngine
    timings: dict[str, float] = field(default_factory=dict)
    """Wall time of each stage [s] (the report adds its own sections')."""
    results: dict[Any, Any] = field(default_factory=dict, repr=False, compare=False)
    """Results computed from the study by other modules, kept so that each is computed once
    (e.g. the verified tuned gains, read by the summary and by the tuning section)."""

    @classmethod
    def compute(
        cls,
        robot: str | Path | None = None,
        gains: str | Path | None = None,
        plant: str | Path = "lab",
        *,
        mismatch: str | Path | None = None,
        settings: StudySettings | None = None,
        progress: Callable[[str], None] | None = None,
        cases: tuple[int, ...] = CASES,
        show_progress: bool | None = None,
    ) -> "DesignStudy":
        """Load the inputs and compute the study of each case.

        Parameters
        ----------
        robot : str or Path, optional
            Robot file (default: the paper's robot).
        gains : str or Path, optional
            Gains file (default: the paper's gains).
        plant : str or Path, optional
            Plant preset (``"nominal"``, ``"lab"``, the default) or a plant file.
        mismatch : str or Path, optional
            Mismatch file behind l_d (default ``configs/mismatch_default.toml``).
        settings : StudySettings, optional
            Sample counts and ensembles.
        progress : callable, optional
            Called with a line at the start of each stage (the bounds' progress too).
        cases : tuple of int, optional
            The cases to compute (default both).
        show_progress : bool, optional
            Show the bounds' own progress (default: when ``progress`` is given).

        Returns
        -------
        DesignStudy
            The inputs, the engine and both cases' studies.

        Raises
        ------
        ConfigError
            On a malformed input file.
        WorkspaceError
            If the robot cannot reach the paper's path or the workspace.
        """
        cfg = settings if settings is not None else StudySettings()
        say = progress if progress is not None else (lambda msg: None)
        timings: dict[str, float] = {}
        done = _stage(timings, say, "inputs and model")
        robot_file = Path(robot) if robot is not None else PAPER_ROBOT_FILE
        gains_file = Path(gains) if gains is not None else PAPER_GAINS_FILE
        params = load_params(robot_file)
        g = load_gains(gains_file)
        plant_path = plant_file(str(plant)) if str(plant) in PLANT_PRESETS else Path(plant)
        plant_spec = load_plant(plant)
        mismatch_file = Path(mismatch) if mismatch is not None else MISMATCH_DEFAULT_FILE
        mm = load_mismatch(mismatch_file)
        workspace = Workspace.default()
        model = DeltaModel(params)
        engine = BoundsEngine(model, workspace, mm)
        done()
        studies = {c: CaseStudy.compute(c, model=model, gains=g, plant=plant_spec, engine=engine, settings=cfg,
                                        progress=progress, timings=timings, show_progress=show_progress)
                   for c in cases}
        return cls(params, robot_file, g, gains_file, plant_spec, plant_path, mm, mismatch_file, workspace,
                   studies, cfg, model, engine, timings)

    def inputs(self) -> dict[str, Path]:
        """Every input file by role (robot, gains, plant, mismatch, case files).

        Returns
        -------
        dict[str, Path]
            Role (``"robot"``, ``"gains"``, ``"plant (lab)"``, ``"mismatch"``, ``"case 1"``, ...) to the file.
        """
        return {"robot": self.robot_file, "gains": self.gains_file, f"plant ({self.plant.name})": self.plant_file,
                "mismatch": self.mismatch_file, **{f"case {c}": case_file(c) for c in self.cases}}
