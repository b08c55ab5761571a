"""The paper's comparison (section 4, Tables 2 and 3): NPD, PD-SMC and NPD-SMC on one case.

The three controllers track the same trajectory of case 1 or 2 on the same simulated
robot; the RMSE of eqs. (34)-(35) is set beside the paper's printed values and the
improvement percentages it quotes (16 % and 33 % in case 1, 11 % and 44 % in case 2).

Protocol (chosen here; the paper does not say): the robot holds the start point under
the controller before the motion starts, as it would on a lab bench, long enough for
the hold to settle, and the metrics cover the motion only. The default lead-in is
``4 / lambda`` (four time constants of the sliding surface s = 0), clipped to [1, 20] s:
8 s with the paper's lambda = 0.5 1/s. A shorter hold leaves the SMC laws mid-way
through a slow drift, and their RMSE then depends on the hold's length. With a quantising encoder (the
``lab`` plant) each controller is run on an ensemble of encoder offsets
(:meth:`Simulator.ensemble`) and the ensemble mean is compared, with its spread. The
plant is never tuned to reproduce the paper's numbers.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controllers import CONTROL_LAWS, LAW_TITLES, ControllerSpec, DEFAULT_BOUNDARY_LAYER
from .config import check_count, check_range, check_work
from .gains import Gains
from .metrics import Metrics
from .model import DeltaModel
from .plant import PlantSpec, load_plant
from .simulate import Reference, SimResult, Simulator
from .tables import Cell, Column, Table

__all__ = ["protocol_runs", "protocol_key", "PAPER_TABLES", "PAPER_QUOTED_IMPROVEMENT", "Comparison", "compare", "default_lead_in",
           "improvement", "mean_interval", "ensemble_statistics"]

#: The paper's Tables 2 (case 1) and 3 (case 2): RMSE_x, RMSE_y, RMSE_z, RMSE [m].
PAPER_TABLES: dict[int, dict[str, tuple[float, float, float, float]]] = {
    1: {
        "npd": (4.3980e-4, 2.9400e-4, 2.9315e-4, 6.0481e-4),
        "pd-smc": (5.5766e-4, 3.5341e-4, 3.6034e-4, 7.5214e-4),
        "npd-smc": (3.7585e-4, 2.2682e-4, 2.9430e-4, 5.0485e-4),
    },
    2: {
        "npd": (1.4292e-3, 3.0272e-4, 5.5946e-4, 1.5643e-3),
        "pd-smc": (2.3538e-3, 3.6037e-4, 6.6297e-4, 2.4718e-3),
        "npd-smc": (1.2946e-3, 2.1189e-4, 4.6069e-4, 1.3903e-3),
    },
}

#: Note: the NPD+SMC column of Table 2 is inconsistent: eq. (34) on its RMSE_x, RMSE_y,
#: RMSE_z gives 5.2851e-4 m, not the printed 5.0485e-4 m; with the former the
#: improvements would be 12.6 % and 29.7 %, not 16 % and 33 %. Both are reported
#: (:meth:`Comparison.as_dict`, key ``rmse_from_axes``).

#: The improvements of NPD-SMC's RMSE the paper's text quotes [%].
PAPER_QUOTED_IMPROVEMENT: dict[int, dict[str, float]] = {
    1: {"npd": 16.0, "pd-smc": 33.0},
    2: {"npd": 11.0, "pd-smc": 44.0},
}

RMSE_FIELDS: tuple[str, ...] = ("rmse_x", "rmse_y", "rmse_z", "rmse")



def protocol_key(sim: Simulator, reference: Reference, seed: int) -> tuple[Any, ...]:
    """What runs of the comparison's protocol depend on besides the gains, the controller and the count.

    The simulator (nominal parameters, plant, period, substeps, compiled or not), the
    reference with its hold (a SHA-256 of its samples) and the seed of the encoder offsets:
    two runs with equal keys, gains, controller and offset are the same computation.

    Parameters
    ----------
    sim : Simulator
        The simulated robot.
    reference : Reference
        The motion with its hold, as run.
    seed : int
        Seed of the encoder offsets.

    Returns
    -------
    tuple
        Hashable; compare with ``==``.
    """
    digest = hashlib.sha256()
    for a in (reference.t, reference.q, reference.qd, reference.x):
        digest.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return (sim.model.params, sim.plant, sim.dt, sim.substeps, sim.jit, int(seed), digest.hexdigest())


def protocol_runs(
    sim: Simulator, traj: Any, gains: Gains, specs: list[ControllerSpec], *,
    ensemble: int = 16, lead_in: float | None = None, seed: int = 0, check: bool = True,
    known: "Comparison | None" = None,
) -> tuple[float, list[list[SimResult]]]:
    """The comparison's protocol (module docstring) for some controllers: hold, ensemble, the motion.

    Parameters
    ----------
    sim : Simulator
        The simulated robot.
    traj : Trajectory
        The motion (its ``t[0]`` is where the metrics start).
    gains : Gains
        The gains of every controller (10)-(14).
    specs : list of ControllerSpec
        The controllers to run.
    ensemble : int, optional
        Encoder-offset realisations (:meth:`Simulator.ensemble`).
    lead_in : float, optional
        The hold [s]; :func:`default_lead_in` when omitted.
    seed : int, optional
        Seed of the encoder offsets.
    check : bool, optional
        Raise on a diverging run (default); else mark it (:meth:`Simulator.run_many`).
    known : Comparison, optional
        A comparison whose runs are taken for the controllers it ran under these very
        inputs (:meth:`Comparison.runs_for`) instead of running them again; the others run.

    Returns
    -------
    (float, list of list of SimResult)
        The hold used, and per controller the realisations cut to the motion. Every
        caller that reports a comparison's figures (``compare``, the tuner's table) runs
        this, so that their numbers are the same runs.
    """
    lead_in = default_lead_in(gains) if lead_in is None else float(lead_in)
    ref = Reference.from_trajectory(traj).with_lead_in(lead_in)
    given = [known.runs_for(sim, ref, gains, s, ensemble, seed) if known is not None else None for s in specs]
    todo = [s for s, g in zip(specs, given) if g is None]
    ran = iter(sim.ensemble(ref, gains, todo, n=ensemble, seed=seed, check=check) if todo else [])
    t0 = float(traj.t[0])
    return lead_in, [g if g is not None else [r.after(t0) for r in next(ran)] for g in given]


def default_lead_in(gains: Gains) -> float:
    """The default hold before the motion [s]: ``4 / lambda``, clipped to [1, 20] s.

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).

    Returns
    -------
    float
        The hold [s].
    """
    return float(min(20.0, max(1.0, 4.0 / gains.lam)))

#: Default number of encoder-offset realisations per controller (plants with an encoder).
DEFAULT_ENSEMBLE = 16


def _from_axes(row: tuple[float, float, float, float]) -> float:
    """Eq. (34) on a table row's RMSE_x, RMSE_y, RMSE_z."""
    return float(np.sqrt(row[0] ** 2 + row[1] ** 2 + row[2] ** 2))


def improvement(ours: float, other: float) -> float:
    """Relative RMSE improvement of ``ours`` over ``other`` [%]: ``100 (other - ours) / other``.

    Parameters
    ----------
    ours : float
        Our RMSE [m].
    other : float
        The other law's RMSE [m].

    Returns
    -------
    float
        Per cent; positive when ours is lower.
    """
    return 100.0 * (other - ours) / other


@dataclass(frozen=True)
class Comparison:
    """The three controllers on one case: runs, statistics and the paper's values."""

    case: int
    """1 or 2."""
    plant: PlantSpec
    """The simulated robot."""
    time_law: str
    """``"paper"`` or ``"optimal"``."""
    switch: str
    """The switching function of the SMC laws."""
    gains: Gains
    """The gains."""
    runs: dict[str, list[SimResult]]
    """Per law, the ensemble of runs (the motion only, after the lead-in)."""
    lead_in: float
    """Hold before the motion [s]."""
    boundary_layer: float = DEFAULT_BOUNDARY_LAYER
    """phi of ``sat`` / ``tanh`` [rad/s]."""
    info: dict[str, Any] = field(default_factory=dict)
    """Trajectory facts (duration, peaks) and settings."""
    protocol: tuple[Any, ...] | None = None
    """:func:`protocol_key` of the runs (:func:`compare` sets it), which lets others take them
    (:meth:`runs_for`); None: not known (the runs are taken by nobody)."""

    def runs_for(self, sim: Simulator, reference: Reference, gains: Gains, spec: ControllerSpec, n: int,
                 seed: int) -> list[SimResult] | None:
        """This comparison's runs of ``spec``, cut to the motion, if they are the runs asked for, else None.

        They are when the inputs are equal: :func:`protocol_key` (simulator, reference with
        its hold, seed), the gains, the controller (law, switch and phi of this comparison)
        and the encoder offsets (the first ``n`` of this comparison's, compared as arrays).

        Parameters
        ----------
        sim : Simulator
            The simulated robot that would run them.
        reference : Reference
            The motion with its hold.
        gains : Gains
            The gains.
        spec : ControllerSpec
            The controller.
        n : int
            Realisations (one with an exact sensor).
        seed : int
            Seed of the encoder offsets.

        Returns
        -------
        list of SimResult or None
            ``n`` runs cut to the motion (the objects of :attr:`runs`), or None.
        """
        runs = self.runs.get(spec.law)
        if (self.protocol is None or runs is None or gains != self.gains
                or spec != ControllerSpec(spec.law, self.switch, self.boundary_layer)
                or self.protocol != protocol_key(sim, reference, seed)):
            return None
        m = n if sim.plant.encoder_counts else 1
        if not 1 <= m <= len(runs) or not np.array_equal(sim.encoder_offsets(m, seed),
                                                         sim.encoder_offsets(len(runs), seed)[:m]):
            return None
        return list(runs[:m])

    def statistics(self, law: str) -> dict[str, float]:
        """Ensemble mean of every metric of ``law``, with the spread and 95 % interval of the RMSE [m].

        Parameters
        ----------
        law : str
            ``"npd"``, ``"pd-smc"`` or ``"npd-smc"``.

        Returns
        -------
        dict[str, float]
            Metric name to ensemble mean (SI units), plus ``rmse_std`` and ``rmse_ci95`` [m].
        """
        return dict(self._statistics[law])

    @cached_property
    def _statistics(self) -> dict[str, dict[str, float]]:
        """The statistics of every law, computed once (ranking, ties and tables all read them)."""
        return {law: ensemble_statistics([r.metrics() for r in runs]) for law, runs in self.runs.items()}

    def rmse_samples(self, law: str) -> NDArray[np.float64]:
        """The RMSE [m] of each realisation of ``law`` (realisation j of every law shares encoder offset j).

        Parameters
        ----------
        law : str
            ``"npd"``, ``"pd-smc"`` or ``"npd-smc"``.

        Returns
        -------
        ndarray
            Shape (ensemble,) [m].
        """
        return self._rmse[law].copy()

    @cached_property
    def _rmse(self) -> dict[str, NDArray[np.float64]]:
        return {law: np.array([r.metrics().rmse for r in runs]) for law, runs in self.runs.items()}

    @property
    def deterministic(self) -> bool:
        """True when each law ran once (an exact sensor): no spread, no interval."""
        return all(len(r) == 1 for r in self.runs.values())

    def paired_improvement(self, other: str, law: str = "npd-smc") -> tuple[float, float]:
        """``law``'s RMSE improvement over ``other`` [%], realisation by realisation: mean, 95 % half-width.

        Realisation j of both laws has the same encoder offset, so the per-realisation
        improvements ``100 (other_j - law_j) / other_j`` are paired; the interval is
        Student's t on their mean (0 for a single, deterministic run).

        Parameters
        ----------
        other : str
            The law compared with.
        law : str, optional
            The law whose improvement it is (default NPD-SMC).

        Returns
        -------
        tuple[float, float]
            Mean improvement [%] and the half-width of its 95 % interval [%].
        """
        a, b = self.rmse_samples(law), self.rmse_samples(other)
        if len(a) != len(b):
            raise ValueError("paired improvement needs the same realisations of both laws")
        return mean_interval(100.0 * (b - a) / b)

    def improvements(self) -> dict[str, dict[str, float]]:
        """NPD-SMC's RMSE improvement over NPD and over PD-SMC [%]: ours (mean of the paired
        per-realisation improvements, with its 95 % half-width), the paper's tables, as quoted.

        Returns
        -------
        dict[str, dict[str, float]]
            ``"npd"`` and ``"pd-smc"`` to ``ours``, ``ours_ci95``, ``paper_tables`` and ``paper_quoted`` [%].
        """
        paper = {law: PAPER_TABLES[self.case][law][3] for law in CONTROL_LAWS}
        out = {}
        for other in ("npd", "pd-smc"):
            mean, hw = self.paired_improvement(other)
            out[other] = {"ours": mean, "ours_ci95": hw,
                          "paper_tables": improvement(paper["npd-smc"], paper[other]),
                          "paper_quoted": PAPER_QUOTED_IMPROVEMENT[self.case][other]}
        return out

    def ranking(self) -> tuple[list[str], list[str]]:
        """The laws from best to worst RMSE: ours, and the paper's.

        Returns
        -------
        tuple[list[str], list[str]]
            Our order of the laws and the paper's, best first.
        """
        ours = sorted(CONTROL_LAWS, key=lambda law: self.statistics(law)["rmse"])
        paper = sorted(CONTROL_LAWS, key=lambda law: PAPER_TABLES[self.case][law][3])
        return ours, paper

    def difference(self, a: str, b: str) -> tuple[float, float]:
        """``b``'s RMSE minus ``a``'s [m], paired by realisation: mean and 95 % half-width.

        Parameters
        ----------
        a : str
            The first law.
        b : str
            The second law.

        Returns
        -------
        tuple[float, float]
            Mean difference [m] and the half-width of its 95 % interval [m].
        """
        return mean_interval(self.rmse_samples(b) - self.rmse_samples(a))

    def ties(self) -> list[tuple[str, str]]:
        """Neighbours in our ranking whose RMSE difference is not resolved.

        The difference of neighbours is paired by realisation (the same encoder offsets);
        a tie is a 95 % interval of its mean that contains 0. With an exact sensor (one run
        each) there is no spread and only equal values tie.

        Returns
        -------
        list[tuple[str, str]]
            Pairs of laws, better first, whose 95 % interval contains 0.
        """
        ours, _ = self.ranking()
        out = []
        for a, b in zip(ours, ours[1:]):
            mean, hw = self.difference(a, b)
            if mean - hw <= 0.0:
                out.append((a, b))
        return out

    def winner(self) -> tuple[str, list[str]]:
        """The law with the smallest mean RMSE, and the laws it is tied with (see :meth:`ties`).

        Returns
        -------
        tuple[str, list[str]]
            The best law and those tied with it.
        """
        ours, _ = self.ranking()
        tied: list[str] = []
        for a, b in zip(ours, ours[1:]):
            if (a, b) not in self.ties():
                break
            tied.append(b)
        return ours[0], tied

    def paper_ranking_holds(self) -> bool | None:
        """True if our ranking is the paper's, False if it differs, None if a tie leaves it open.

        Returns
        -------
        bool | None
            The verdict on the paper's ranking.
        """
        ours, paper = self.ranking()
        if ours == paper:
            return None if self.ties() else True
        # a different order may still be the paper's within the spread: swap tied neighbours
        for a, b in self.ties():
            i = ours.index(a)
            swapped = ours[:i] + [b, a] + ours[i + 2:]
            if swapped == paper:
                return None
        return False

    def as_dict(self) -> dict[str, Any]:
        """Everything for ``--json``: per controller our metrics beside the paper's.

        Returns
        -------
        dict[str, Any]
            Case, plant, protocol, per-controller statistics and the paper's values, improvements, ranking.
        """
        ours, paper = self.ranking()
        best, tied = self.winner()
        return {
            "case": self.case,
            "plant": self.plant.name,
            "time_law": self.time_law,
            "switch": self.switch,
            "boundary_layer": self.boundary_layer,
            "lead_in": self.lead_in,
            "gains": self.gains.as_dict(),
            "trajectory": self.info,
            "controllers": {
                law: {
                    **self.statistics(law),
                    "paper": {**dict(zip(RMSE_FIELDS, PAPER_TABLES[self.case][law])),
                              "rmse_from_axes": _from_axes(PAPER_TABLES[self.case][law])},
                    "ratio_to_paper": self.statistics(law)["rmse"] / PAPER_TABLES[self.case][law][3],
                }
                for law in CONTROL_LAWS
            },
            "improvement": self.improvements(),
            "ranking": {"ours": ours, "paper": paper, "ties": [list(t) for t in self.ties()],
                        "winner": best, "tied_with_winner": tied,
                        "paper_ranking_holds": self.paper_ranking_holds(),
                        "text": self.ranking_line()},
        }

    def _rmse_cell(self, law: str, name: str) -> Any:
        """Our value of ``name`` [mm], with its 95 % interval for the total RMSE of an ensemble."""
        st = self.statistics(law)
        if name == "rmse" and not self.deterministic:
            return Cell(f"{1e3 * st['rmse']:.3f} ± {1e3 * st['rmse_ci95']:.3f}", numeric=True)
        return 1e3 * st[name]

    def table(self) -> Table:
        """The comparison in the layout of the paper's Tables 2-3, ours beside the paper's, in mm.

        Rows: RMSE_x, RMSE_y, RMSE_z, RMSE of eqs. (34)-(35) (ours with the 95 % interval of
        the ensemble mean when there is an ensemble), our RMSE over the paper's, the largest
        error, RMS and peak torque, chattering. The paper gives only the RMSE rows: its
        cells of the other rows say so.

        Returns
        -------
        Table
            One row per controller.
        """
        cols = [Column("")] + [Column(f"{LAW_TITLES[law]} {who}", fmt=".3f" if who == "ours" else ".5f")
                               for law in CONTROL_LAWS for who in ("ours", "paper")]
        labels = {"rmse_x": "RMSE_x [mm]", "rmse_y": "RMSE_y [mm]", "rmse_z": "RMSE_z [mm]", "rmse": "RMSE [mm]"}
        rows: list[list[Any]] = []
        for k, name in enumerate(RMSE_FIELDS):
            rows.append([labels[name], *[v for law in CONTROL_LAWS
                                         for v in (self._rmse_cell(law, name), 1e3 * PAPER_TABLES[self.case][law][k])]])
        not_given = Cell("not given")
        rows.append(["RMSE ours / paper", *[v for law in CONTROL_LAWS for v in (
            Cell(f"{self.statistics(law)['rmse'] / PAPER_TABLES[self.case][law][3]:.1f}x", numeric=True), not_given)]])
        for label, name, scale, fmt in (("max error [mm]", "max_error", 1e3, ".2f"),
                                        ("RMS torque [N m]", "rms_torque_all", 1.0, ".3f"),
                                        ("peak torque [N m]", "peak_torque", 1.0, ".3f"),
                                        ("chattering [N m/step]", "chattering", 1.0, ".3f")):
            rows.append([label, *[v for law in CONTROL_LAWS for v in (
                Cell(format(scale * self.statistics(law)[name], fmt), numeric=True), not_given)]])
        n = self.statistics("npd")["realisations"]
        ens = (f"mean of {n} encoder realisations, ± the 95 % interval of the mean" if not self.deterministic
               else "one deterministic run per controller (exact sensor: no spread)")
        title = (f"Case {self.case}: plant '{self.plant.name}', time law '{self.time_law}', "
                 f"switch '{self.switch}', hold {self.lead_in:g} s before the motion; {ens}")
        return Table(tuple(cols), tuple(tuple(r) for r in rows), title=title, notes=tuple(self.notes()))

    def notes(self) -> list[str]:
        """The sentences under the table: the paper's own inconsistencies, the improvements, the ranking.

        Returns
        -------
        list[str]
            One sentence each.
        """
        out = []
        for law in CONTROL_LAWS:
            printed, axes = PAPER_TABLES[self.case][law][3], _from_axes(PAPER_TABLES[self.case][law])
            if abs(axes - printed) > 1e-3 * printed:
                out.append(f"The paper's {LAW_TITLES[law]} RMSE {1e3 * printed:.4f} mm disagrees with eq. (34) on "
                           f"its own RMSE_x, RMSE_y, RMSE_z ({1e3 * axes:.4f} mm).")
        for other, i in self.improvements().items():
            out.append(f"NPD+SMC vs {LAW_TITLES[other]}: {self.improvement_text(other)}; the paper quotes "
                       f"{i['paper_quoted']:.0f} % (its table gives {i['paper_tables']:.1f} %).")
        line = self.ranking_line()
        out.append(line[0].upper() + line[1:] + "."
                   + (" (~: the paired 95 % interval of the difference contains 0.)" if self.ties() else ""))
        return out

    def improvement_text(self, other: str) -> str:
        """``"RMSE 9.8 % ± 1.2 % lower"`` (or higher) than ``other``, paired, with its interval.

        Parameters
        ----------
        other : str
            The law compared with.

        Returns
        -------
        str
            The phrase, percentages with one decimal.
        """
        mean, hw = self.paired_improvement(other)
        word = "lower" if mean >= 0 else "higher"
        ci = f" ± {hw:.1f} %" if not self.deterministic else ""
        return f"RMSE {abs(mean):.1f} %{ci} {word}"

    def text(self) -> str:
        """The comparison as text for a terminal (the rows of :meth:`table`).

        Returns
        -------
        str
            Several lines for a terminal.
        """
        return self.table().text()

    def __str__(self) -> str:
        return self.text()

    def ranking_line(self) -> str:
        """Our ranking (``~`` between ties) beside the paper's, and whether the paper's holds.

        Returns
        -------
        str
            One line.
        """
        ours, paper = self.ranking()
        ties = set(self.ties())
        ranked = LAW_TITLES[ours[0]]
        for a, b in zip(ours, ours[1:]):
            ranked += (" ~ " if (a, b) in ties else " < ") + LAW_TITLES[b]
        verdict = {True: "holds", False: "does not hold", None: "is not resolved (a tie)"}[self.paper_ranking_holds()]
        return (f"ranking, best first: ours {ranked}; paper " + " < ".join(LAW_TITLES[x] for x in paper)
                + f": the paper's ranking {verdict}")


#: Memory of one simulated step of one run, results and inputs [bytes]: ~ 40 doubles.
_BYTES_PER_STEP = 320

#: Longest hold of the start point before the motion [s] (20 s is the default's upper end).
MAX_LEAD_IN = 600.0


def check_ensemble(ensemble: int) -> int:
    """Check a number of ensemble realisations: an integer >= 1 within the limit of work.

    Parameters
    ----------
    ensemble : int
        Plant realisations per controller.

    Returns
    -------
    int
        ``ensemble`` as a Python int.

    Raises
    ------
    ConfigError
        If ``ensemble`` is not an integer >= 1.
    LimitError
        If it exceeds :attr:`~delta_ctrl.config.WorkLimits.ensemble` (``--max-ensemble``).
    """
    return check_count(ensemble, "ensemble", invalid="the ensemble needs an integer >= 1 of realisations",
                       what="an ensemble of {} realisations per controller")


def ensemble_statistics(metrics: Sequence[Metrics]) -> dict[str, float]:
    """Ensemble mean of every metric, with the spread and the 95 % interval of the RMSE [m].

    Parameters
    ----------
    metrics : sequence of Metrics
        One per realisation (at least one).

    Returns
    -------
    dict
        Means of the RMSE fields, ``max_error``, ``rms_torque_all``, ``chattering`` and
        ``peak_torque``; ``rmse_std`` (0 for one run), ``rmse_ci95`` (:func:`mean_interval`),
        ``rmse_min``, ``rmse_max`` and ``realisations``.
    """
    st = {name: float(np.mean([getattr(m, name) for m in metrics]))
          for name in RMSE_FIELDS + ("max_error", "rms_torque_all", "chattering", "peak_torque")}
    rmse = np.array([m.rmse for m in metrics])
    st.update(rmse_std=float(rmse.std(ddof=1)) if len(rmse) > 1 else 0.0, rmse_ci95=mean_interval(rmse)[1],
              rmse_min=float(rmse.min()), rmse_max=float(rmse.max()), realisations=len(metrics))
    return st


def mean_interval(values: ArrayLike, level: float = 0.95) -> tuple[float, float]:
    """Mean of ``values`` and the half-width of its ``level`` confidence interval (Student's t).

    Parameters
    ----------
    values : array_like
        The sample (1-D).
    level : float, optional
        Confidence level (default 0.95).

    Returns
    -------
    (float, float)
        The mean and the half-width; the half-width is 0 for a single value (a
        deterministic run has no spread).
    """
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("mean_interval needs at least one value")
    mean = float(x.mean())
    if x.size == 1:
        return mean, 0.0
    # Student's t quantile by scipy.special (what scipy.stats.t.ppf evaluates, bit for bit),
    # without importing scipy.stats (about 1 s of a fresh process)
    from scipy.special import stdtrit  # noqa: PLC0415

    hw = float(stdtrit(x.size - 1, 0.5 + level / 2.0) * x.std(ddof=1) / np.sqrt(x.size))
    return mean, hw


def compare(
    case: int,
    *,
    plant: str | PlantSpec = "lab",
    time_law: str = "paper",
    gains: Gains | None = None,
    switch: str = "sign",
    boundary_layer: float = DEFAULT_BOUNDARY_LAYER,
    model: DeltaModel | None = None,
    ensemble: int = DEFAULT_ENSEMBLE,
    lead_in: float | None = None,
    accel_limit: str = "norm",
    seed: int = 0,
) -> Comparison:
    """Run NPD, PD-SMC and NPD-SMC on case ``case`` and collect the comparison.

    Parameters
    ----------
    case : {1, 2}
        The paper's case (docs/conventions.md, the paper's cases).
    plant : str or PlantSpec, optional
        ``"nominal"``, ``"lab"`` (default) or a plant file.
    time_law : {"paper", "optimal"}, optional
        The reference's time law (:func:`delta_ctrl.trajectory.case_trajectory`).
    gains : Gains, optional
        Default: the paper's.
    switch : {"sign", "sat", "tanh"}, optional
        Switching function of PD-SMC and NPD-SMC.
    boundary_layer : float, optional
        phi of ``sat`` and ``tanh`` [rad/s].
    model : DeltaModel, optional
        The nominal model (default: the paper's robot).
    ensemble : int, optional
        Encoder-offset realisations per controller (one run for an exact sensor).
    lead_in : float, optional
        Hold of the start point before the motion [s]; :func:`default_lead_in` when omitted.
    accel_limit : str, optional
        Acceleration-limit kind of the ``optimal`` time law.
    seed : int, optional
        Seed of the encoder offsets.

    Returns
    -------
    Comparison
        The three controllers' ensembles, statistics and the paper's tables.
    """
    from .trajectory import case_trajectory

    check_ensemble(ensemble)
    if lead_in is not None:
        check_range("lead_in", lead_in, 0.0, MAX_LEAD_IN, unit="s")
    model = model or DeltaModel()
    gains = gains or Gains.paper()
    spec_plant = plant if isinstance(plant, PlantSpec) else load_plant(plant)
    traj = case_trajectory(case, law=time_law, accel_limit=accel_limit, model=model)
    hold = default_lead_in(gains) if lead_in is None else float(lead_in)
    steps = int(hold / traj.dt) + len(traj.t)
    runs_total = len(CONTROL_LAWS) * (ensemble if spec_plant.encoder_counts else 1)
    need = runs_total * steps * _BYTES_PER_STEP
    check_work("memory_bytes", need, f"{runs_total} runs of {steps} steps", estimate=f"about {need / 1e9:.3g} GB of results")
    sim = Simulator(model, spec_plant)
    specs = [ControllerSpec(law, switch, boundary_layer) for law in CONTROL_LAWS]
    lead_in, runs = protocol_runs(sim, traj, gains, specs, ensemble=ensemble, lead_in=lead_in, seed=seed)
    motion = dict(zip(CONTROL_LAWS, runs))
    info = {"duration": traj.duration, "samples": len(traj.t), "peaks": traj.peaks()}
    key = protocol_key(sim, Reference.from_trajectory(traj).with_lead_in(lead_in), seed)
    return Comparison(case=case, plant=spec_plant, time_law=time_law, switch=switch, gains=gains,
                      runs=motion, lead_in=lead_in, boundary_layer=boundary_layer, info=info, protocol=key)
