"""Gain tuning: the gains that track best on the simulated robot within the actuators' limits.

The design loop of the workbench closed around the batched simulator:

- **Decision variables** (:func:`decision_variables`): the gains of the chosen law, NPD
  (13)-(14): K_p0, K_d0, K_pmin, K_pmax, K_dmin, K_dmax, alpha_1, alpha_2, delta_1, delta_2;
  PD-SMC: K_p0, K_d0, lambda, H; NPD-SMC (10): all twelve; and the boundary layer phi for
  ``sat``/``tanh``. Each lies in a box (:data:`DEFAULT_BOUNDS`, searched on a log scale
  for the gains, linearly for the exponents). The law stays well formed at every point
  of the box: every gain > 0, and where a candidate has K_pmax < K_pmin (or
  K_dmax < K_dmin) the upper clip is raised to the lower one, so the clip of (13)-(14)
  is always an interval; this needs the bounds of K_pmin (K_dmin) at or below those of
  K_pmax (K_dmax), which :class:`TuningProblem` checks. A gains file may fix any subset.
- **Objective**: the mean total RMSE (34) over an ensemble of encoder offsets (and plant
  realisations drawn from a mismatch model when given, :func:`plant_realisations`).
- **Constraints**: the peak |tau| of the *commanded* torque (before the actuators' limit)
  at most tau_max; no divergence (a diverging candidate is infeasible, never an error);
  with ``certified``, inequalities (15)-(17) with the bounds evaluated at the candidate's
  lambda (alpha of (9) along the trajectory) and margin >= 0; and **stability of the
  sampled loop** (:class:`~delta_ctrl.linear.StabilityRequirement`, default gain margin
  >= 2 (6 dB) either way, phase margin >= 30 deg, spectral radius <= 0.9999): the law's
  linear part at small errors (switching term excluded) in the loop ``delta-ctrl linear``
  analyses -- ZOH at the control period, the computation delay, the velocity filter, the
  true robot of each plant realisation linearised at home, the workspace's corners, the
  beta2 and mu argmax points and 20 points of the motion -- checked for a whole generation
  at once by :class:`~delta_ctrl.linear.LoopScreen` *before* simulating: a candidate that
  fails it is infeasible and not run. The nonlinear run alone cannot be trusted here: a
  loop at the edge of stability (spectral radius 1.008 with the 1-sample delay) still
  tracks well for the few seconds of a run. Infeasible candidates rank behind every
  feasible one, by their violation (Deb's rule, as a penalty).
- **Optimizer**: SciPy's differential evolution (``vectorized=True``): a whole
  generation is one batch of (candidate x realisation) runs through
  :meth:`~delta_ctrl.simulate.Simulator.run_many`, i.e. one ``Function.map`` call per
  chunk of samples on two threads. Seeded, so a run is reproducible; Ctrl-C returns the
  best candidate found so far.

**The hold before the motion** is most of a run's cost (docs/conventions.md, what the paper leaves open). Measured on the lab
plant with 8 encoder offsets (case 1 and 2, NPD-SMC with sign; ``benchmarks`` notes in the
README): the motion's RMSE stops changing, to within the ensemble's spread, once the hold
reaches about 4/lambda for the sliding-mode laws (lambda = 20: 0.25 s already gives
1.75 mm against 1.69 mm after 16 s; lambda = 5: 1 s; lambda = 0.5: 8 s) and 4 K_dmax/K_pmin
for NPD (paper gains: 2 s; K_p = 20: 0.1 s). The search therefore holds each candidate
for :func:`search_hold`: that time, at least 0.25 s, rounded up to a power of two so that
the candidates of a generation fall into a few batches of equal length. The reported
figures are *not* those of the search: the best candidates are re-run with the
comparison's protocol (:func:`delta_ctrl.compare.protocol_runs`: hold 4/lambda in [1, 20] s,
the compare command's ensemble and seed), so that ``delta-ctrl compare --gains`` gives
the same numbers. The search's own ensemble (drawn from ``seed``) differs from that
verification ensemble (compare's seed 0): the table is out of sample.
"""

from __future__ import annotations

import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from .controllers import LAW_TITLES, PARAMETER_NAMES, ControllerSpec, DEFAULT_BOUNDARY_LAYER
from .linear import LoopScreen, StabilityRequirement
from .errors import ConfigError
from .gains import RANGES, Gains
from .mismatch import MASS_FIELDS, Mismatch
from .model import DeltaModel
from .plant import PlantSpec
from .simulate import Reference, SimResult, Simulator
from .tables import Table

if TYPE_CHECKING:
    from .compare import Comparison

__all__ = [
    "DEFAULT_BOUNDS",
    "LOG_SCALE",
    "DEFAULT_SEARCH_ENSEMBLE",
    "decision_variables",
    "search_box",
    "search_hold",
    "plant_realisations",
    "Evaluation",
    "TuningProblem",
    "TuningResult",
    "tune",
    "case_problem",
    "gains_toml",
    "table_rows",
]

#: Default search box of every decision variable (joint-side SI units). H stops at the
#: actuators' 3.5 N m (a larger H cannot be applied); lambda spans the slow sliding of the
#: paper (0.5 1/s) to 200 1/s; the exponents allow the paper's < 1 and the reverse.
DEFAULT_BOUNDS: dict[str, tuple[float, float]] = {
    "kp0": (0.2, 300.0), "kd0": (0.01, 5.0),
    "kp_min": (0.2, 300.0), "kp_max": (0.2, 300.0),
    "kd_min": (0.01, 5.0), "kd_max": (0.01, 5.0),
    "lam": (0.5, 200.0), "alpha1": (0.1, 1.5), "alpha2": (0.1, 1.5),
    "delta1": (1e-4, 1.0), "delta2": (1e-3, 10.0), "h": (0.01, 3.5), "phi": (0.01, 10.0),
}
#: Variables searched on a log scale (their range spans decades); the others linearly.
LOG_SCALE: frozenset[str] = frozenset({"kp0", "kd0", "kp_min", "kp_max", "kd_min", "kd_max", "lam",
                                       "delta1", "delta2", "h", "phi"})

#: Encoder offsets (times plant realisations) per candidate in the search.
DEFAULT_SEARCH_ENSEMBLE = 8
#: Sobol samples locating the beta2 and mu points of the stability screen: ``delta-ctrl
#: linear``'s default, so that the screen's points are the ones that command analyses.
LINEAR_SAMPLES = 10**4
#: The shortest hold of the search [s] and the factor c of c / rate (see the module docstring).
MIN_SEARCH_HOLD, HOLD_TIME_CONSTANTS = 0.25, 4.0
#: Objective of an infeasible candidate: 1 (above any feasible RMSE [m]) plus v / (1 + v) for
#: a violation v; 10 for a diverging one.
_INFEASIBLE = 1.0
_DIVERGED = 10.0

_NPD = ("kp0", "kd0", "kp_min", "kp_max", "kd_min", "kd_max", "alpha1", "alpha2", "delta1", "delta2")


def decision_variables(spec: ControllerSpec) -> tuple[str, ...]:
    """The gains that act in ``spec``'s law (with ``phi`` for ``sat``/``tanh``), in search order.

    Raises
    ------
    ConfigError
        On an unknown law.

    Parameters
    ----------
    spec : ControllerSpec
        The law and its switching function.

    Returns
    -------
    tuple of str
        Names of :class:`~delta_ctrl.gains.Gains` fields (and ``"phi"``).
    """
    if spec.law == "npd":
        names: tuple[str, ...] = _NPD
    elif spec.law == "pd-smc":
        names = ("kp0", "kd0", "lam", "h")
    elif spec.law == "npd-smc":
        names = _NPD + ("lam", "h")
    else:  # ControllerSpec validates; kept for a clear message
        raise ConfigError(f"unknown controller {spec.law!r}")
    return names + (("phi",) if spec.law != "npd" and spec.switch != "sign" else ())


def search_hold(gains: Gains, spec: ControllerSpec) -> float:
    """The hold before the motion in the search [s] (module docstring).

    ``4 / rate`` with rate = lambda for the sliding-mode laws and K_pmin / K_dmax for NPD,
    at least :data:`MIN_SEARCH_HOLD`, at most 20 s, rounded up to 0.25 s times a power of two.

    Parameters
    ----------
    gains : Gains
        The candidate's gains (its lambda sets the hold).
    spec : ControllerSpec
        The law (NPD's hold does not depend on lambda).

    Returns
    -------
    float
        The hold [s].
    """
    rate = gains.lam if spec.law != "npd" else gains.kp_min / gains.kd_max
    need = min(20.0, max(MIN_SEARCH_HOLD, HOLD_TIME_CONSTANTS / rate))
    return float(min(20.0, MIN_SEARCH_HOLD * 2.0 ** math.ceil(math.log2(need / MIN_SEARCH_HOLD) - 1e-12)))


def search_box(
    spec: ControllerSpec, fixed: Mapping[str, float], bounds: Mapping[str, tuple[float, float]] | None,
    tau_max: float,
) -> tuple[tuple[str, ...], dict[str, tuple[float, float]]]:
    """The free decision variables of ``spec`` and their box, validated.

    Parameters
    ----------
    spec : ControllerSpec
        The law and its switching function.
    fixed : mapping
        Gains held at a value.
    bounds : mapping, optional
        ``name -> (min, max)`` replacing :data:`DEFAULT_BOUNDS` entries.
    tau_max : float
        The actuators' limit [N m]: the largest H searched.

    Returns
    -------
    (tuple of str, dict)
        The free variables in search order, and their (min, max).

    Raises
    ------
    ConfigError
        On an unknown variable, a fixed value that is not > 0, min > max, a min <= 0, an H
        above tau_max, bounds of K_pmin above K_pmax's (K_dmin, K_dmax), or every variable fixed.
    """
    for name, value in fixed.items():
        if name not in PARAMETER_NAMES:
            raise ConfigError(f"unknown gain {name!r} to fix (known: {', '.join(PARAMETER_NAMES)})")
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ConfigError(f"fixed gain {name!r} must be a number > 0, got {value!r}")
    box = dict(DEFAULT_BOUNDS)
    for name, pair in (bounds or {}).items():
        if name not in DEFAULT_BOUNDS:
            raise ConfigError(f"unknown variable {name!r} in the bounds (known: {', '.join(DEFAULT_BOUNDS)})")
        lo, hi = (float(v) for v in pair)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ConfigError(f"bounds of {name!r} must be finite, got ({lo!r}, {hi!r})")
        if lo > hi:
            raise ConfigError(f"bounds of {name!r}: min {lo:g} > max {hi:g}")
        if lo <= 0:
            raise ConfigError(f"bounds of {name!r}: min {lo:g} must be > 0 (every gain is > 0)")
        if name in RANGES and not (RANGES[name][0] < lo and hi <= RANGES[name][1]):
            low, high, unit = RANGES[name]
            raise ConfigError(f"bounds of {name!r} ({lo:g}, {hi:g}) leave the gain's range ({low:g}, {high:g}] {unit}")
        box[name] = (lo, hi)
    if box["h"][1] > tau_max:
        raise ConfigError(f"bounds of 'h': max {box['h'][1]:g} exceeds tau_max = {tau_max:g} N m")
    names = tuple(n for n in decision_variables(spec) if n not in fixed)
    if not names:
        raise ConfigError(f"every decision variable of {spec.title} ({', '.join(decision_variables(spec))}) "
                          "is fixed: nothing to tune")
    for lo_name, hi_name in (("kp_min", "kp_max"), ("kd_min", "kd_max")):
        if lo_name in names and hi_name in names and (
                box[lo_name][0] > box[hi_name][0] or box[lo_name][1] > box[hi_name][1]):
            raise ConfigError(f"bounds of {lo_name!r} {box[lo_name]} must lie at or below those of "
                              f"{hi_name!r} {box[hi_name]}: the clip [{lo_name}, {hi_name}] must be an interval")
    return names, {n: box[n] for n in names}


def plant_realisations(base: PlantSpec, mismatch: Mismatch, n: int, seed: int = 0) -> list[PlantSpec]:
    """``n`` plants drawn uniformly from ``mismatch`` around the nominal model, with ``base``'s sensors.

    Each mass error uniform in +-its bound, the payload in [payload_min, payload_max], the
    viscous and Coulomb friction uniform in [0, bound]; the sensor chain, delay, saturation
    and disturbance stay ``base``'s, so every realisation shares its structure.

    Parameters
    ----------
    base : PlantSpec
        The sensor chain, delay, saturation and disturbance to keep.
    mismatch : Mismatch
        The ranges to draw from.
    n : int
        How many (>= 1).
    seed : int
        Seed of the draw.

    Returns
    -------
    list of PlantSpec
        ``n`` plants sharing ``base``'s structure (no recompilation).

    Raises
    ------
    ConfigError
        If ``n`` < 1.
    """
    if n < 1:
        raise ConfigError(f"the number of plant realisations must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        errors = {f"{name}_error": float(rng.uniform(-1, 1) * getattr(mismatch, f"{name}_error"))
                  for name in MASS_FIELDS}
        out.append(dataclasses.replace(
            base, name=f"{base.name}~{k}", payload_mass=float(rng.uniform(mismatch.payload_min, mismatch.payload_max)),
            viscous_friction=float(rng.uniform(0, mismatch.viscous_friction)),
            coulomb_friction=float(rng.uniform(0, mismatch.coulomb_friction)), **errors))
    return out


@dataclass(frozen=True)
class Evaluation:
    """One candidate's figures over an ensemble, and whether it is feasible."""

    gains: Gains
    boundary_layer: float
    """phi of sat/tanh [rad/s]."""
    summary: dict[str, float]
    """Ensemble means (:func:`~delta_ctrl.compare.ensemble_statistics`; SI units), empty if diverged."""
    peak_command: float
    """Largest |commanded torque| over the ensemble's motions [N m] (inf if diverged)."""
    saturated_fraction: float
    """Fraction of motion samples and joints whose commanded torque exceeds tau_max."""
    diverged: str | None
    """None, or the first diverging run's message."""
    margins: dict[str, float] | None
    """Relative margins of (15), (16), (17) at the candidate's lambda (None without bounds)."""
    violation: float
    """0 when feasible; else the sum of the relative constraint violations."""
    hold: float
    """The hold before the motion used [s] (nan: not run)."""
    stability: dict[str, Any] | None = None
    """Worst sampled-loop figures over the screen's points (:meth:`~delta_ctrl.linear.StabilityFigures.row`,
    plus ``point``, the worst one, and ``violation``); None without a stability requirement."""
    runs: tuple[SimResult, ...] = ()
    """The runs (motion only), kept by :meth:`TuningProblem.verify` when asked (for figures)."""

    @property
    def feasible(self) -> bool:
        """No divergence and every constraint met."""
        return self.diverged is None and self.violation == 0.0

    @property
    def simulated(self) -> bool:
        """Whether the candidate was run (the stability screen rejects before running)."""
        return bool(self.summary) or self.diverged is not None

    @property
    def stable(self) -> bool:
        """The sampled loop meets the stability requirement (True without one)."""
        return self.stability is None or self.stability["violation"] == 0.0

    @property
    def objective(self) -> float:
        """The mean RMSE [m] if feasible; otherwise a penalty ranking it behind every feasible one."""
        if self.diverged is not None:
            return _DIVERGED
        if self.violation > 0:  # in [1, 2): behind every feasible, ahead of every diverged candidate
            return _INFEASIBLE + self.violation / (1.0 + self.violation)
        return self.summary["rmse"]

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON (SI units).

        Returns
        -------
        dict
            The gains, phi, ensemble means, peak command, feasibility and its reason.
        """
        return {"gains": self.gains.as_dict(), "boundary_layer": self.boundary_layer, **self.summary,
                "peak_command": self.peak_command, "saturated_fraction": self.saturated_fraction,
                "diverged": self.diverged, "margins": self.margins, "violation": self.violation,
                "feasible": self.feasible, "hold": self.hold, "stability": self.stability}


class TuningProblem:
    """What is tuned, on which robot and motion, under which constraints.

    Parameters
    ----------
    model : DeltaModel
        The nominal model (its ``torque_limit`` is tau_max).
    plant : PlantSpec
        The simulated robot.
    motion : Trajectory
        The motion to track (``t``, ``q``, ``qd``, ``x``; ``qdd`` for the certificate).
    spec : ControllerSpec
        The law and switch; its boundary layer is phi unless phi is a decision variable.
    fixed : mapping, optional
        Gains held at a value (any of :data:`~delta_ctrl.controllers.PARAMETER_NAMES`).
    bounds : mapping, optional
        ``name -> (min, max)`` replacing :data:`DEFAULT_BOUNDS` entries.
    base : Gains, optional
        Values of the gains that are neither free nor fixed (default the paper's); they do
        not act in the law (e.g. lambda and H for NPD).
    certificate : (Mapping, ndarray, ndarray), optional
        ``(bound_values, qd_d, qdd_d)``: the bounds of (15)-(17) but alpha, and the
        trajectory for alpha at each candidate's lambda. Given, the margins are computed
        for every candidate (for the front figure).
    certified : bool, optional
        Make (15)-(17) constraints (needs ``certificate``; NPD-SMC only).
    search_ensemble : int, optional
        Encoder offsets per candidate in the search (:data:`DEFAULT_SEARCH_ENSEMBLE`).
    plants : sequence of PlantSpec, optional
        Plant realisations of the search (default ``[plant]``); the ensemble is their
        product with the offsets.
    seed : int, optional
        Seed of the search's encoder offsets.
    lead_in : float, optional
        A fixed hold for every candidate, in the search and the verification (default:
        :func:`search_hold` and the comparison's protocol).
    verify_ensemble : int, optional
        Encoder offsets of the verification (default compare's 16).
    stability : StabilityRequirement or None, optional
        What the sampled loop must have at every point of the screen (default
        :class:`~delta_ctrl.linear.StabilityRequirement` ()); None: no stability constraint.
    known : Comparison, optional
        A comparison whose runs the verification takes where they are its own runs (the
        same simulator, motion, hold, gains, law and encoder offsets:
        :meth:`~delta_ctrl.compare.Comparison.runs_for`), e.g. the paper's gains in a report
        that has run the comparison already.
    known_points : dict, optional
        Point results of :meth:`stability_check`, shared with other problems of the same
        robot (:func:`~delta_ctrl.linear.analyse_point`'s ``known``: taken where every input
        is equal, e.g. the home and corners of two cases checked at the same gains).

    Raises
    ------
    ConfigError
        On an unknown or duplicated variable, min > max, a box outside the law's domain,
        bounds of K_pmin above K_pmax's (K_dmin, K_dmax), every variable fixed, or
        ``certified`` without a certificate or for another law than NPD-SMC.
    """

    def __init__(
        self, model: DeltaModel, plant: PlantSpec, motion: Any, spec: ControllerSpec, *,
        fixed: Mapping[str, float] | None = None, bounds: Mapping[str, tuple[float, float]] | None = None,
        base: Gains | None = None, certificate: tuple[Mapping[str, float], NDArray[np.float64], NDArray[np.float64]] | None = None,
        certified: bool = False, search_ensemble: int = DEFAULT_SEARCH_ENSEMBLE,
        plants: Sequence[PlantSpec] | None = None, seed: int = 0, lead_in: float | None = None,
        verify_ensemble: int = 16, stability: StabilityRequirement | None = StabilityRequirement(),
        known: Comparison | None = None, known_points: dict[Any, Any] | None = None,
    ) -> None:
        self.model, self.plant, self.motion, self.spec = model, plant, motion, spec
        self.base = base or Gains.paper()
        self.fixed = dict(fixed or {})
        self.certified = bool(certified)
        self.certificate = certificate
        self.tau_max = float(model.params.torque_limit)
        self.seed = int(seed)
        self.lead_in = None if lead_in is None else float(lead_in)
        if self.lead_in is not None and not (math.isfinite(self.lead_in) and self.lead_in >= 0):
            raise ConfigError(f"lead-in must be >= 0 s, got {lead_in!r}")
        self.names, self.box = search_box(spec, self.fixed, bounds, self.tau_max)
        if certified and spec.law != "npd-smc":
            raise ConfigError(f"--certified: the theorem (15)-(17) is about NPD-SMC, not {spec.title}")
        if certified and certificate is None:
            raise ConfigError("certified tuning needs the certificate's bounds")
        if search_ensemble < 1 or verify_ensemble < 1:
            raise ConfigError(f"ensembles need >= 1 run, got {search_ensemble} and {verify_ensemble}")
        self.sim = Simulator(model, plant)
        self.plants = list(plants) if plants else [plant]
        n_off = search_ensemble if plant.encoder_counts else 1
        rng = np.random.default_rng(self.seed)
        self.search_offsets = list(rng.uniform(0.0, 1.0, (n_off, 3)) * plant.encoder_resolution)
        self.verify_ensemble = int(verify_ensemble)
        self.evaluations = 0
        self.stability = stability
        self.known = known
        self.known_points = known_points
        self._screen: LoopScreen | None = None
        self._points: list[Any] | None = None

    @property
    def screen(self) -> LoopScreen | None:
        """The stability screen (built at first use, about 2 s): every plant realisation at the
        operating points ``delta-ctrl linear`` analyses for this motion; None without a requirement."""
        if self.stability is None:
            return None
        if self._screen is None:
            self._screen = LoopScreen.at_points(self.model, self.plants, self.screen_points(), dt=self.sim.dt)
        return self._screen

    def screen_points(self) -> list[Any]:
        """The operating points of the stability screen: all of :data:`~delta_ctrl.linear.POINT_KINDS`.

        Home, the default workspace's corners, the beta2 and mu argmax points
        (:data:`LINEAR_SAMPLES` Sobol samples) and points of the motion, as
        :func:`delta_ctrl.linear.operating_points` gives them (a motion without accelerations,
        e.g. a :class:`~delta_ctrl.simulate.Reference`, is linearised at qdd = 0).

        Returns
        -------
        list of OperatingPoint
            The points, named as delta-ctrl linear names them.
        """
        from types import SimpleNamespace

        from .linear import POINT_KINDS, operating_points

        if self._points is None:
            m = self.motion
            motion = m if hasattr(m, "qdd") else SimpleNamespace(t=m.t, q=m.q, qd=m.qd, x=m.x, qdd=np.zeros_like(m.q))
            self._points = operating_points(self.model, POINT_KINDS, trajectory=motion, samples=LINEAR_SAMPLES)
        return list(self._points)

    def stability_of(self, candidates: Sequence[tuple[Gains, float]]) -> list[dict[str, Any] | None]:
        """The sampled-loop figures of candidates (gains, phi) by the screen, with their violation.

        Parameters
        ----------
        candidates : sequence of (Gains, float)
            Gains and phi (phi does not enter: the switching term is excluded).

        Returns
        -------
        list of dict or None
            Per candidate :meth:`~delta_ctrl.linear.StabilityFigures.row` with ``point`` (the
            worst) and ``violation`` (0: the requirement is met); None without a requirement.
        """
        screen = self.screen
        if screen is None or not candidates:
            return [None] * len(candidates)
        from .linear import linear_gain_arrays

        kp, kd = linear_gain_arrays([g for g, _ in candidates], self.spec, screen.n)
        figs, violation = screen.figures(kp, kd, self.stability)
        return [{**figs.row(k), "point": screen.names[int(figs.worst_point[k])], "violation": float(violation[k])}
                for k in range(len(candidates))]

    # ------------------------------------------------------------------ encoding
    @property
    def scipy_bounds(self) -> list[tuple[float, float]]:
        """The box in search coordinates (log10 for :data:`LOG_SCALE`)."""
        return [tuple(math.log10(v) for v in self.box[n]) if n in LOG_SCALE else self.box[n] for n in self.names]

    def decode(self, u: NDArray[np.float64]) -> tuple[Gains, float]:
        """Gains and phi of a point ``u`` of the search box (the law kept well formed).

        Parameters
        ----------
        u : ndarray
            A point in search coordinates (:attr:`scipy_bounds`).

        Returns
        -------
        (Gains, float)
            The gains and phi.
        """
        values = {**self.base.as_dict(), **{k: v for k, v in self.fixed.items() if k != "phi"}}
        phi = float(self.fixed.get("phi", self.spec.boundary_layer))
        for name, x in zip(self.names, np.asarray(u, dtype=float)):
            lo, hi = self.box[name]
            v = float(np.clip(10.0 ** x if name in LOG_SCALE else x, lo, hi))
            if name == "phi":
                phi = v
            else:
                values[name] = v
        values["kp_max"] = max(values["kp_max"], values["kp_min"])
        values["kd_max"] = max(values["kd_max"], values["kd_min"])
        return Gains(**values), phi

    def encode(self, gains: Gains, phi: float | None = None) -> NDArray[np.float64]:
        """The point of the search box of ``gains`` (clipped into the box).

        Parameters
        ----------
        gains : Gains
            The gains to place in the box.
        phi : float, optional
            Boundary layer (default the spec's).

        Returns
        -------
        ndarray
            Search coordinates.
        """
        values = {**gains.as_dict(), "phi": self.spec.boundary_layer if phi is None else phi}
        out = []
        for name in self.names:
            lo, hi = self.box[name]
            v = float(np.clip(values[name], lo, hi))
            out.append(math.log10(v) if name in LOG_SCALE else v)
        return np.array(out)

    # ------------------------------------------------------------------ evaluation
    def bound_values(self, lam: float) -> dict[str, float]:
        """The certificate's bound values with alpha of (9) at ``lam`` along the motion.

        Raises
        ------
        ConfigError
            If the problem has no certificate bounds.

        Parameters
        ----------
        lam : float
            lambda [1/s].

        Returns
        -------
        dict
            Every bound value of (15)-(17).
        """
        if self.certificate is None:
            raise ConfigError("this tuning problem has no certificate bounds")
        from .bounds import alpha_bound

        values, qd, qdd = self.certificate
        return {**values, "alpha": alpha_bound(qd, qdd, lam).value}

    def margins(self, gains: Gains) -> dict[str, float] | None:
        """Relative margins of (15)-(17) at the candidate's lambda, or None without bounds.

        Parameters
        ----------
        gains : Gains
            The candidate.

        Returns
        -------
        dict or None
            ``{"15", "16", "17"}``: relative margins.
        """
        if self.certificate is None:
            return None
        from .certificate import inequalities

        return {i.id: float(i.relative_margin) for i in inequalities(gains, self.bound_values(gains.lam))}

    def synthesised(self, gains: Gains | None = None) -> Any:
        """``certify --synthesize``'s smallest H, K_pmin, K_dmin for ``gains`` (default the base gains).

        Returns
        -------
        Synthesis
            As :func:`delta_ctrl.certificate.synthesize`, with the problem's bounds.

        Parameters
        ----------
        gains : Gains, optional
            The gains whose non-synthesised fields are kept.
        """
        from .certificate import DEFAULT_SYNTHESIS_MARGIN, synthesize

        g = gains or self.base
        return synthesize(g, self.bound_values(g.lam), DEFAULT_SYNTHESIS_MARGIN, torque_limit=self.tau_max)

    def least_h(self) -> tuple[float, float]:
        """The least right side of (15) over the lambda of the box, and that lambda: (lambda [1/s], H [N m]).

        The right side of (15) is convex in lambda (alpha(lambda) is a maximum of norms of
        affine functions of lambda, the other terms affine), so its least value over the
        lambda range is found by a bounded scalar minimisation (the ends checked too).

        Returns
        -------
        (float, float)
            The lambda of the least right side [1/s] and that right side [N m].

        Raises
        ------
        ConfigError
            If the problem has no certificate bounds.
        """
        from scipy.optimize import minimize_scalar

        from .certificate import inequalities

        if self.certificate is None:
            raise ConfigError("this tuning problem has no certificate bounds")
        lo, hi = self.box.get("lam", (self.fixed.get("lam", self.base.lam),) * 2)

        def rhs15(log_lam: float) -> float:
            lam = 10.0 ** log_lam
            return inequalities(self.base.replace(lam=lam), self.bound_values(lam))[0].rhs

        if lo == hi:
            return lo, rhs15(math.log10(lo))
        opt = minimize_scalar(rhs15, bounds=(math.log10(lo), math.log10(hi)), method="bounded",
                              options={"xatol": 1e-6})
        best_log, best = float(opt.x), float(opt.fun)
        for edge in (math.log10(lo), math.log10(hi)):
            if rhs15(edge) < best:
                best_log, best = edge, rhs15(edge)
        return 10.0 ** best_log, best

    def certified_infeasible(self) -> str | None:
        """Why no candidate of the box can meet (15) within tau_max (checked before any run), or None.

        If the largest H of the box does not exceed the least right side of (15) over the
        lambda range (:meth:`least_h`), no certified candidate exists.

        Returns
        -------
        str or None
            The reason, in words, or None.
        """
        if not (self.certified and self.certificate is not None):
            return None
        lo, hi = self.box.get("lam", (self.fixed.get("lam", self.base.lam),) * 2)
        h_max = self.box.get("h", (self.fixed.get("h", self.base.h),) * 2)[1]
        lam, best = self.least_h()
        if best >= h_max:
            return (f"(15) needs H > {best:.4g} N m at the best lambda ({lam:.4g} 1/s in "
                    f"[{lo:g}, {hi:g}]): infeasible within tau_max = {self.tau_max:g} N m")
        return None

    def _violation(self, peak: float, margins: dict[str, float] | None, stability: dict[str, Any] | None) -> float:
        v = max(0.0, peak / self.tau_max - 1.0) + (stability["violation"] if stability else 0.0)
        if self.certified and margins is not None:
            # strictly positive margins: certify asks for lhs > rhs
            v += sum(max(0.0, 1e-9 - m) for m in margins.values())
        return float(v)

    def _judge(self, gains: Gains, phi: float, runs: list[SimResult], hold: float,
               stability: dict[str, Any] | None = None) -> Evaluation:
        margins = self.margins(gains)
        bad = next((r.info.get("diverged") for r in runs if r.info.get("diverged")), None)
        if bad is not None:
            return Evaluation(gains, phi, {}, math.inf, 1.0, bad, margins, math.inf, hold, stability)
        cmd = np.concatenate([r.tau_command for r in runs])
        peak = float(np.max(np.abs(cmd)))
        metrics = [r.metrics() for r in runs]
        from .compare import ensemble_statistics

        summary = ensemble_statistics(metrics)
        summary["peak_torque"] = float(max(m.peak_torque for m in metrics))
        saturated = float(np.mean(np.abs(cmd) > self.tau_max))
        return Evaluation(gains, phi, summary, peak, saturated, None, margins, self._violation(peak, margins, stability),
                          hold, stability)

    def evaluate(self, candidates: Sequence[tuple[Gains, float]]) -> list[Evaluation]:
        """The search's evaluation of candidates (gains, phi): ensemble, search hold, constraints.

        The stability screen judges the whole batch first; the candidates that fail it are
        infeasible and not run. The others are grouped by hold; each group is one batch of
        (candidate x realisation) runs through :meth:`Simulator.run_many` (``Function.map`` on
        two threads).

        Parameters
        ----------
        candidates : sequence of (Gains, float)
            Gains and phi.

        Returns
        -------
        list of Evaluation
            In the order of ``candidates``.
        """
        t0 = float(self.motion.t[0])
        holds = [self.lead_in if self.lead_in is not None else search_hold(g, ControllerSpec(
            self.spec.law, self.spec.switch, phi)) for g, phi in candidates]
        out: list[Evaluation | None] = [None] * len(candidates)
        stability = self.stability_of(candidates)
        for i, st in enumerate(stability):
            if st is not None and st["violation"] > 0:
                g, phi = candidates[i]
                margins = self.margins(g)
                out[i] = Evaluation(g, phi, {}, math.nan, math.nan, None, margins, self._violation(0.0, margins, st),
                                    math.nan, st)
        realisations = [(o, pl) for pl in self.plants for o in self.search_offsets]
        k = len(realisations)
        for hold in sorted(set(holds)):
            idx = [i for i, h in enumerate(holds) if h == hold and out[i] is None]
            if not idx:
                continue
            ref = Reference.from_trajectory(self.motion).with_lead_in(hold)
            specs = [ControllerSpec(self.spec.law, self.spec.switch, candidates[i][1]) for i in idx]
            runs = self.sim.run_many(
                ref, [candidates[i][0] for i in idx for _ in range(k)], [s for s in specs for _ in range(k)],
                encoder_offsets=[o for _ in idx for o, _ in realisations],
                plants=[pl for _ in idx for _, pl in realisations], check=False)
            for j, i in enumerate(idx):
                motion = [r.after(t0) for r in runs[j * k:(j + 1) * k]]
                out[i] = self._judge(candidates[i][0], candidates[i][1], motion, hold, stability[i])
        self.evaluations += len(candidates)
        return out  # type: ignore[return-value]

    def verify(self, gains: Gains, phi: float | None = None, *, keep_runs: bool = False) -> Evaluation:
        """``gains`` under the comparison's protocol (what ``delta-ctrl compare --gains`` runs).

        Parameters
        ----------
        gains : Gains
            The candidate.
        phi : float, optional
            Boundary layer of sat/tanh (default the problem's).
        keep_runs : bool, optional
            Keep the runs in :attr:`Evaluation.runs` (for figures).

        Returns
        -------
        Evaluation
            Ensemble means of the verification ensemble, feasibility, and the runs if ``keep_runs``.
        """
        from .compare import protocol_runs

        phi = self.spec.boundary_layer if phi is None else float(phi)
        spec = ControllerSpec(self.spec.law, self.spec.switch, phi)
        lead_in, runs = protocol_runs(self.sim, self.motion, gains, [spec], ensemble=self.verify_ensemble,
                                      lead_in=self.lead_in, check=False, known=self.known)
        ev = self._judge(gains, phi, runs[0], lead_in, self.stability_of([(gains, phi)])[0])
        return dataclasses.replace(ev, runs=tuple(runs[0])) if keep_runs else ev

    def stability_check(self, gains: Gains) -> dict[str, Any] | None:
        """The stability requirement checked by python-control, independently of the screen.

        :func:`delta_ctrl.linear.analyse_point` (what ``delta-ctrl linear`` runs: python-control's
        ``stability_margins`` on the joint loops, the closed loop's poles) at every point of the
        screen: the screen interpolates the margins on its grid, this uses a spline and brentq,
        so a candidate right at the requirement may pass one and fail the other by ~1e-3.

        Parameters
        ----------
        gains : Gains
            The gains to check (the problem's law).

        Returns
        -------
        dict or None
            ``spectral_radius`` (largest), ``gain_margin`` (two-sided, least), ``phase_margin``
            (least |PM|, deg), ``point`` (of the least phase margin), ``passed``; None without a
            requirement.
        """
        screen, req = self.screen, self.stability
        if screen is None or req is None:
            return None
        from .linear import analyse_point, linear_gains

        lin = linear_gains(gains, self.spec)
        points = self.screen_points()
        rho, two, pm, where = 0.0, math.inf, math.inf, ""
        for plant in self.plants:
            for pt in points:
                r = analyse_point(self.model, plant, lin, pt, self.sim.dt, limits=False, known=self.known_points)
                rho = max(rho, r.spectral_radius)
                for m in r.margins:
                    two = min(two, m.gain_margin, 1.0 / m.gain_margin_lower if m.gain_margin_lower > 0 else math.inf)
                    if abs(m.phase_margin) < pm:  # python-control's PM of the crossover nearest -180 deg
                        pm, where = abs(m.phase_margin), pt.name
        v = float(req.violation(rho, two, pm))
        return {"spectral_radius": rho, "gain_margin": two if math.isfinite(two) else None,
                "phase_margin": pm if math.isfinite(pm) else None, "point": where, "passed": v == 0.0,
                "method": "python-control stability_margins (delta-ctrl linear)"}


@dataclass
class TuningResult:
    """The outcome of :func:`tune`: the best gains, their verified figures, the history."""

    problem: TuningProblem
    best: Evaluation | None
    """The verified best candidate (comparison's protocol), None when none is feasible."""
    history: list[Evaluation]
    """Every candidate of the search, in evaluation order (search figures)."""
    seconds: float
    interrupted: bool = False
    status: str = "ok"
    """``"ok"``, ``"infeasible"`` (no feasible candidate) or ``"interrupted"`` (Ctrl-C, best so far)."""
    message: str = ""
    rows: dict[str, Evaluation] = field(default_factory=dict)
    """Labelled verified rows of the table (e.g. paper, synthesised, tuned)."""
    notes: list[str] = field(default_factory=list)
    stability_check: dict[str, Any] | None = None
    """:meth:`TuningProblem.stability_check` of the best (python-control, independent of the screen)."""

    def convergence(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(evaluations, best feasible search objective so far [m]; NaN before the first feasible).

        Returns
        -------
        (ndarray, ndarray)
            Evaluation counts and the best objective [m] after each, same length.
        """
        obj = np.array([e.objective if e.feasible else np.nan for e in self.history])
        best = np.fmin.accumulate(np.where(np.isnan(obj), np.inf, obj))
        best[np.isinf(best)] = np.nan
        return np.arange(1, len(obj) + 1), best

    def front(self) -> dict[str, NDArray[np.float64]]:
        """RMSE [m] against the relative margin of (15) of every non-diverged candidate, and feasibility.

        Returns
        -------
        dict
            ``rmse`` [m], ``margin15`` [-] and ``feasible`` arrays.
        """
        ok = [e for e in self.history if e.diverged is None and e.simulated and e.margins is not None]
        return {"rmse": np.array([e.summary["rmse"] for e in ok]),
                "margin15": np.array([e.margins["15"] for e in ok]),  # type: ignore[index]
                "feasible": np.array([e.feasible for e in ok])}

    def as_dict(self) -> dict[str, Any]:
        """Everything for ``--json``.

        Returns
        -------
        dict
            Problem settings, the best gains, the verified rows, the search history.
        """
        p = self.problem
        it, best = self.convergence()
        return {
            "status": self.status, "message": self.message, "controller": {"law": p.spec.law, "switch": p.spec.switch},
            "plant": p.plant.name, "certified_constraint": p.certified, "tau_max": p.tau_max,
            "variables": {n: {"min": p.box[n][0], "max": p.box[n][1], "scale": "log" if n in LOG_SCALE else "linear"}
                          for n in p.names},
            "fixed": dict(p.fixed), "evaluations": len(self.history), "seconds": self.seconds,
            "interrupted": self.interrupted, "seed": p.seed, "search_ensemble": len(p.search_offsets) * len(p.plants),
            "verify_ensemble": p.verify_ensemble,
            "best": self.best.as_dict() if self.best else None,
            "rows": {k: v.as_dict() for k, v in self.rows.items()},
            "convergence": {"evaluations": it[::max(1, len(it) // 200)].tolist(),
                            "best_rmse": best[::max(1, len(it) // 200)].tolist()},
            "notes": list(self.notes),
            "stability_requirement": p.stability.as_dict() if p.stability is not None else None,
            "stability_check": self.stability_check,
        }

    def table(self, title: str | None = None) -> Table:
        """The comparison table of :attr:`rows`: RMSE mm +- 95 % CI, max error, torques, chattering, verdict.

        Returns
        -------
        Table
            One row per label; ``.text()`` for a terminal, ``.html()`` for the report.

        Parameters
        ----------
        title : str, optional
            Table title (default names the case, law and plant).
        """
        from .tables import Cell, Column, Table

        cols = (Column("gains"), Column("RMSE ± 95 %", "mm"), Column("max error", "mm", ".3f"),
                Column("peak command", "N m", ".3f"), Column("RMS torque", "N m", ".3f"),
                Column("chattering", "N m/step", ".4f"), Column("saturated", "%", ".2f"),
                Column("GM / PM", "- / deg"), Column("verdict"), Column("margins (15) / (16) / (17)", "%"))
        tau_max = self.problem.tau_max
        rows = []
        for label, e in self.rows.items():
            if e.diverged:
                rows.append((label, Cell("diverged", "fail"), *(["not run to the end"] * 5), _stability_cell(e),
                             Cell("diverged", "fail"), "not computed"))
                continue
            s = e.summary
            m = e.margins or {}
            verdict = _verdict(e, tau_max)
            margins = (" / ".join(f"{100 * m[k]:+.1f}" for k in ("15", "16", "17")) if all(k in m for k in
                                                                                          ("15", "16", "17"))
                       else "no certificate")
            rows.append((label, Cell(f"{1e3 * s['rmse']:.3f} ± {1e3 * s['rmse_ci95']:.3f}", numeric=True),
                         1e3 * s["max_error"], e.peak_command, s["rms_torque_all"], s["chattering"],
                         100 * e.saturated_fraction, _stability_cell(e),
                         Cell(verdict, "ok" if verdict == "certified" else "fail"), Cell(margins)))
        notes = (f"peak command: the controller's torque before the actuators' limit tau_max = {tau_max:g} N m; "
                 "saturated: share of samples and joints above it",
                 "margins: relative, (lhs - rhs) / rhs of (15)-(17) at the gains' lambda")
        if self.problem.stability is not None:
            notes += (f"GM / PM: the least gain margin and phase margin (either way) of the sampled loop over the "
                      f"{len(self.problem.screen.names)} points delta-ctrl linear analyses; required: "
                      f"{self.problem.stability.describe()}",)
        return Table(cols, tuple(rows), title=title or "Tuned gains beside the paper's and the synthesised ones",
                     notes=notes)

    def plot_convergence(self, **kwargs: Any) -> Any:
        """Best objective against evaluations; see :func:`delta_ctrl.plotting.plot_tuning_convergence`.

        Parameters
        ----------
        **kwargs
            Passed to the plotting function.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from .plotting import plot_tuning_convergence

        return plot_tuning_convergence(self, **kwargs)

    def plot_front(self, **kwargs: Any) -> Any:
        """RMSE against the margin of (15); see :func:`delta_ctrl.plotting.plot_tuning_front`.

        Parameters
        ----------
        **kwargs
            Passed to the plotting function.

        Returns
        -------
        matplotlib.figure.Figure
            The figure.
        """
        from .plotting import plot_tuning_front

        return plot_tuning_front(self, **kwargs)


def _stability_cell(e: Evaluation) -> Any:
    """The "GM / PM" cell of a table row: the least gain and phase margins, marked when short of the requirement."""
    from .tables import Cell

    st = e.stability
    if st is None:
        return "not checked"
    if st["spectral_radius"] >= 1.0:
        return Cell(f"unstable (rho {st['spectral_radius']:.4f})", "fail")
    gm = "inf" if st["gain_margin"] is None else f"{st['gain_margin']:.3g}"
    pm = "inf" if st["phase_margin"] is None else f"{st['phase_margin']:.3g}"
    return Cell(f"{gm} / {pm}", "ok" if st["violation"] == 0.0 else "fail", numeric=True)


def _verdict(e: Evaluation, tau_max: float) -> str:
    """"certified", "not certified", or why certified gains cannot be applied."""
    if e.margins is None:
        return "no certificate"
    if not all(m > 0 for m in e.margins.values()):
        return "not certified"
    if e.gains.h > tau_max:
        return f"certified, H {e.gains.h:.3g} > tau_max"
    if e.peak_command > tau_max:
        return "certified, commands > tau_max"
    return "certified"


class _Progress:
    """One line per generation on a terminal (stderr), nothing otherwise (CI=true or no TTY)."""

    def __init__(self, enabled: bool | None, budget: int) -> None:
        if enabled is None:
            enabled = sys.stderr.isatty() and os.environ.get("CI", "").lower() not in ("1", "true", "yes")
        self.enabled, self.budget, self.t0 = enabled, budget, time.perf_counter()

    def __call__(self, evaluations: int, best: Evaluation | None, feasible: int, size: int) -> None:
        if not self.enabled:
            return
        b = f"best {1e3 * best.summary['rmse']:.3f} mm" if best else "no feasible candidate yet"
        sys.stderr.write(f"\r  {evaluations}/{self.budget} evaluations, {b}, {feasible}/{size} feasible in the "
                         f"last generation, {time.perf_counter() - self.t0:.0f} s   ")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def tune(
    problem: TuningProblem, budget: int = 2000, *, seed: int | None = None, show_progress: bool | None = None,
    start: Sequence[Gains] = (), verify_top: int = 3,
    popsize: int | None = None,
) -> TuningResult:
    """Search the gains of ``problem`` by differential evolution; verify the best.

    Parameters
    ----------
    problem : TuningProblem
        What to tune, on which plant and ensemble (:func:`case_problem`).
    budget : int
        Candidate evaluations of the search (each over the search ensemble), >= 1.
    seed : int, optional
        Seed of the optimizer (default the problem's).
    show_progress : bool, optional
        One line per generation on stderr (default: on a terminal, not under CI).
    start : sequence of Gains, optional
        Candidates put into the first generation (e.g. the paper's gains).
    verify_top : int
        How many of the best distinct feasible candidates are re-run with the comparison's
        protocol; the best verified one is returned (guards against a lucky search ensemble).
    popsize : int, optional
        Candidates per generation (default max(16, 2 x variables), at most the budget).

    Returns
    -------
    TuningResult
        ``status`` ``"infeasible"`` when no candidate met the constraints (``best`` None).

    Raises
    ------
    ConfigError
        On a budget <= 0.
    """
    from scipy.optimize import differential_evolution

    if not (isinstance(budget, (int, np.integer)) and budget >= 1):
        raise ConfigError(f"the budget must be an integer >= 1 evaluation, got {budget!r}")
    d = len(problem.names)
    size = int(popsize or max(16, 2 * d))
    size = max(5, min(size, int(budget)))
    generations = max(0, int(budget) // size - 1)
    history: list[Evaluation] = []
    progress = _Progress(show_progress, int(budget))
    rng = np.random.default_rng(problem.seed if seed is None else seed)
    lo = np.array([b[0] for b in problem.scipy_bounds])
    hi = np.array([b[1] for b in problem.scipy_bounds])
    from scipy.stats import qmc

    init = qmc.LatinHypercube(d=d, seed=rng).random(size) * (hi - lo) + lo
    for k, g in enumerate(start[: size]):
        init[k] = problem.encode(g)
    best_so_far: list[Evaluation] = []

    def objective(X: NDArray[np.float64]) -> NDArray[np.float64]:
        cands = [problem.decode(X[:, j]) for j in range(X.shape[1])]
        evals = problem.evaluate(cands)
        history.extend(evals)
        feas = [e for e in evals if e.feasible]
        if feas:
            cand = min(feas, key=lambda e: e.objective)
            if not best_so_far or cand.objective < best_so_far[0].objective:
                best_so_far[:] = [cand]
        progress(len(history), best_so_far[0] if best_so_far else None, len(feas), len(evals))
        return np.array([e.objective for e in evals])

    t0 = time.perf_counter()
    blocked = problem.certified_infeasible()
    if blocked:
        return TuningResult(problem, None, [], time.perf_counter() - t0, status="infeasible",
                            message=f"no feasible candidate: {blocked}")
    interrupted = False
    try:
        if generations > 0:
            differential_evolution(objective, list(zip(lo, hi)), vectorized=True, updating="deferred",
                                   maxiter=generations, popsize=size, init=init, seed=rng, polish=False,
                                   tol=0.0, atol=0.0, mutation=(0.5, 1.0), recombination=0.7)
        else:
            objective(init.T)
    except KeyboardInterrupt:
        interrupted = True
    progress.done()
    result = TuningResult(problem, None, history, 0.0, interrupted=interrupted)
    feasible = sorted((e for e in history if e.feasible), key=lambda e: e.objective)
    distinct: list[Evaluation] = []
    for e in feasible:
        if all(e.gains != f.gains or e.boundary_layer != f.boundary_layer for f in distinct):
            distinct.append(e)
        if len(distinct) >= max(1, verify_top):
            break
    verified = sorted((v for v in (problem.verify(e.gains, e.boundary_layer) for e in distinct) if v.feasible),
                      key=lambda v: v.objective)
    for v in verified:  # the best that python-control's margins confirm (the screen interpolates)
        result.stability_check = problem.stability_check(v.gains)
        if result.stability_check is None or result.stability_check["passed"]:
            result.best = v
            break
    result.seconds = time.perf_counter() - t0
    if result.best is not None:
        result.status = "interrupted" if interrupted else "ok"
        result.message = (f"interrupted after {len(history)} evaluations: the best so far" if interrupted else
                          f"{len(history)} evaluations in {result.seconds:.1f} s")
    else:
        result.status = "infeasible"
        why = (_infeasible_reason(problem, history) if not verified else
               f"the {len(verified)} best met the requirement on the screen's grid but not by python-control's "
               f"margins ({result.stability_check})")
        result.message = f"no feasible candidate in {len(history)} evaluations: {why}"
    return result


def _infeasible_reason(problem: TuningProblem, history: list[Evaluation]) -> str:
    """Which constraint kept every candidate out, in words."""
    diverged = sum(e.diverged is not None for e in history)
    unstable = sum(not e.stable for e in history)
    over = sum(e.diverged is None and e.simulated and e.peak_command > problem.tau_max for e in history)
    return (f"{diverged} diverged, "
            + (f"{unstable} failed the stability requirement ({problem.stability.describe()}), "
               if problem.stability is not None else "")
            + f"{over} commanded more than tau_max = {problem.tau_max:g} N m"
            + (", the rest failed (15)-(17)" if problem.certified else ""))


def table_rows(problem: TuningProblem, tuned: Mapping[str, tuple[Gains, float] | None], *,
               keep_runs: bool = False) -> dict[str, Evaluation]:
    """The verified rows of the tuner's table: the paper's gains, the synthesised ones, then ``tuned``.

    Parameters
    ----------
    problem : TuningProblem
        The problem whose verification protocol runs.
    tuned : mapping
        Label (e.g. ``"tuned"``, ``"tuned-certified"``) to (gains, phi), or None to leave out.
    keep_runs : bool, optional
        Keep each row's runs (:attr:`Evaluation.runs`).

    Returns
    -------
    dict
        Label to :class:`Evaluation` under the comparison's protocol (:meth:`TuningProblem.verify`).
        The synthesised row is left out when synthesis has no solution.
    """
    rows = {"paper": problem.verify(Gains.paper(), keep_runs=keep_runs)}
    if problem.certificate is not None:
        syn = problem.synthesised(Gains.paper())
        if syn.gains is not None:
            rows["synthesised"] = problem.verify(syn.gains, keep_runs=keep_runs)
    for label, item in tuned.items():
        if item is not None:
            rows[label] = problem.verify(*item, keep_runs=keep_runs)
    return rows


def case_problem(
    case: int, spec: ControllerSpec, *, plant: PlantSpec, model: DeltaModel | None = None,
    time_law: str = "paper", certified: bool = False, mismatch: Mismatch | None = None,
    realisations: int = 0, fixed: Mapping[str, float] | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None, search_ensemble: int = DEFAULT_SEARCH_ENSEMBLE,
    verify_ensemble: int = 16, seed: int = 0, samples: int | None = None, with_margins: bool = True,
    stability: StabilityRequirement | None = StabilityRequirement(),
) -> TuningProblem:
    """The tuning problem of the paper's case 1 or 2 (the certificate's bounds as ``certify`` computes them).

    Parameters
    ----------
    case : {1, 2}
        The paper's case.
    spec : ControllerSpec
        The law to tune.
    plant : PlantSpec
        The simulated plant of the search and the verification.
    model : DeltaModel, optional
        The nominal model (default the paper's robot).
    time_law : {"paper", "optimal"}
        The case's time law.
    certified : bool
        (15)-(17) as constraints.
    mismatch : Mismatch, optional
        For l_d of the certificate (default :meth:`Mismatch.default`, as ``certify``) and,
        with ``realisations`` > 0, the plant realisations of the search.
    realisations : int
        Plant realisations drawn from ``mismatch`` (0: the plant only).
    fixed, bounds, search_ensemble, verify_ensemble, seed
        As :class:`TuningProblem`.
    samples : int, optional
        Sobol samples of the bounds (default: ``delta-ctrl certify``'s, so that its verdict
        is the one the tuner computed).
    with_margins : bool
        Compute the bounds (for the margins of every candidate) even when not ``certified``.
    stability : StabilityRequirement or None
        The sampled loop's requirement (:class:`TuningProblem`); None: none.

    Returns
    -------
    TuningProblem
        Ready for :func:`tune`.
    """
    from .certificate import DEFAULT_CERTIFY_SAMPLES
    from .trajectory import case_trajectory

    model = model or DeltaModel()
    search_box(spec, dict(fixed or {}), bounds, model.params.torque_limit)  # bad input fails before the bounds
    if certified and spec.law != "npd-smc":
        raise ConfigError(f"--certified: the theorem (15)-(17) is about NPD-SMC, not {spec.title}")
    traj = case_trajectory(case, law=time_law, model=model)
    cert = None
    if certified or with_margins:
        from .bounds import BoundsEngine, compute_bounds

        engine = BoundsEngine(model, None, mismatch)
        b = compute_bounds(model, qd_d=traj.qd, qdd_d=traj.qdd, t=traj.t, lam=(fixed or {}).get("lam", 0.5),
                           samples=samples or DEFAULT_CERTIFY_SAMPLES, engine=engine, show_progress=False)
        values = {k: v for k, v in b.values().items() if k != "alpha"}
        cert = (values, np.asarray(traj.qd), np.asarray(traj.qdd))
    plants = plant_realisations(plant, mismatch or Mismatch.default(), realisations, seed) if realisations else None
    return TuningProblem(model, plant, traj, spec, fixed=fixed, bounds=bounds, certificate=cert,
                         certified=certified, search_ensemble=search_ensemble, plants=plants, seed=seed,
                         verify_ensemble=verify_ensemble, stability=stability)


def gains_toml(gains: Gains, *, header: Sequence[str] = ()) -> str:
    """A gains file (``[gains]`` table, every field) that every command loads, with comment lines.

    Parameters
    ----------
    gains : Gains
        The gains to write.
    header : sequence of str
        Comment lines (without ``#``).

    Returns
    -------
    str
        The file's text.
    """
    units = {"kp0": "N m/rad", "kd0": "N m s/rad", "kp_min": "N m/rad", "kp_max": "N m/rad", "kd_min": "N m s/rad",
             "kd_max": "N m s/rad", "lam": "1/s", "alpha1": "-", "alpha2": "-", "delta1": "rad", "delta2": "rad/s",
             "h": "N m"}
    lines = [f"# {h}" for h in header] + ["[gains]"]
    for name, value in gains.as_dict().items():
        lines.append(f"{name:<7}= {value!r:<22} # {units[name]}")
    return "\n".join(lines) + "\n"


#: The shipped tuned gains: case -> label -> file in ``delta_ctrl/configs`` (written by
#: ``delta-ctrl tune --case C --budget 2000 --seed 0 --out ...``, NPD-SMC, sign, lab plant,
#: the default stability requirement). No certified file: in case 2 no certified gains exist
#: within tau_max; in case 1 ``--certified`` found no candidate meeting (15)-(17), tau_max and
#: the stability requirement together (H must exceed 3.15 N m for (15), which leaves the PD
#: part less than 0.35 N m of the 3.5 N m, too little for a loop damped to 30 deg of phase
#: margin: the stable certified candidates command 3.6-4.3 N m).
SHIPPED_TUNED: dict[int, dict[str, str]] = {
    1: {"tuned": "tuned_case1.toml"},
    2: {"tuned": "tuned_case2.toml"},
}
#: Why a case has no shipped certified gains (the report says it).
NO_CERTIFIED: dict[int, str] = {
    1: ("delta-ctrl tune --case 1 --certified (budget 2000, seed 0) found no candidate that meets (15)-(17), the "
        "torque limit and the sampled loop's stability requirement together: (15) needs H > 3.15 N m (at lambda = 0.5 1/s, its least), which leaves "
        "the PD part under 0.35 N m, too little for a loop with 30 deg of phase margin (the stable certified "
        "candidates command 3.6-4.3 N m); exit 1, no gains file"),
}
#: Budget of the small tune the report runs for its figures (the shipped gains are re-verified).
REPORT_BUDGET = 32


def shipped_tuned_gains(case: int) -> dict[str, Gains]:
    """The shipped tuned gains of ``case`` by label (:data:`SHIPPED_TUNED`)."""
    from importlib import resources

    from .gains import load_gains

    folder = Path(str(resources.files("delta_ctrl") / "configs"))
    return {label: load_gains(folder / name) for label, name in SHIPPED_TUNED.get(case, {}).items()}


def verified_tuned(study: Any, case: int) -> tuple[TuningProblem, dict[str, Evaluation]]:
    """The shipped tuned gains of ``case`` re-verified on the study's plant, with the paper's and the
    synthesised gains (:func:`table_rows`, runs kept), computed once per study.

    Parameters
    ----------
    study : DesignStudy
        The report's study: its model, plant, case trajectory, certificate bounds and ensemble.
    case : int
        The paper's case, 1 or 2.

    Returns
    -------
    (TuningProblem, dict of str to Evaluation)
        The problem (NPD-SMC, sign, the case's bounds) and the verified rows by label
        (``paper``, ``synthesised``, then the labels of :data:`SHIPPED_TUNED`). A row whose
        runs the case's comparison ran already (the paper's gains, when they are the study's)
        takes them (``known``) instead of running them again.
    """
    key = ("tuning.verified_tuned", case)
    if key not in study.results:
        cs = study.cases[case]
        bounds = cs.certificate.bounds
        values = {k: v for k, v in bounds.values().items() if k != "alpha"}
        traj = cs.trajectories["paper"]
        problem = TuningProblem(study.model, study.plant, traj, ControllerSpec("npd-smc", "sign"),
                                certificate=(values, np.asarray(traj.qd), np.asarray(traj.qdd)),
                                search_ensemble=4, verify_ensemble=study.settings.ensemble, known=cs.comparison,
                                known_points=study.results.setdefault("tuning.stability_points", {}))
        shipped = shipped_tuned_gains(case)
        rows = table_rows(problem, {label: (g, problem.spec.boundary_layer) for label, g in shipped.items()},
                          keep_runs=True)
        study.results[key] = (problem, rows)
    return study.results[key]  # type: ignore[no-any-return]


def tuned_summary(study: Any, case: int) -> dict[str, dict[str, Any]]:
    """Each shipped tuned gains' figures beside the paper's gains, for the report's summary.

    Parameters
    ----------
    study : DesignStudy
    case : int
        The paper's case, 1 or 2.

    Returns
    -------
    dict
        Label (``tuned``, ``tuned-certified``) to ``file``; ``rmse_mm`` and ``rmse_ci95_mm``
        (95 % half-width of the mean over the encoder offsets), the paper gains' ``paper_rmse_mm``
        and ``paper_rmse_ci95_mm`` under the same protocol; ``improvement`` (the paired mean
        of ``100 (paper_j - tuned_j) / paper_j`` over realisation j [%]) and ``improvement_ci95``;
        ``verdict`` (certified or not, or why not applicable), ``peak_command`` [N m],
        ``diverged`` (None, or the message). Empty when no tuned gains are shipped for ``case``.
    """
    from .compare import mean_interval

    problem, rows = verified_tuned(study, case)
    paper = rows["paper"]
    out: dict[str, dict[str, Any]] = {}
    for label, name in SHIPPED_TUNED.get(case, {}).items():
        e = rows.get(label)
        if e is None:
            continue
        item: dict[str, Any] = {"file": name, "diverged": e.diverged, "verdict": _verdict(e, problem.tau_max),
                                "peak_command": e.peak_command}
        if e.diverged is None and paper.diverged is None:
            a = np.array([r.metrics().rmse for r in e.runs])
            b = np.array([r.metrics().rmse for r in paper.runs])
            imp, hw = mean_interval(100.0 * (b - a) / b) if len(a) == len(b) and len(a) else (math.nan, math.nan)
            item.update(rmse_mm=1e3 * e.summary["rmse"], rmse_ci95_mm=1e3 * e.summary["rmse_ci95"],
                        paper_rmse_mm=1e3 * paper.summary["rmse"], paper_rmse_ci95_mm=1e3 * paper.summary["rmse_ci95"],
                        improvement=imp, improvement_ci95=hw)
        out[label] = item
    return out


def report_section(study: Any) -> list[Any]:
    """The report's "Tuned gains" section: per case the table, convergence, front and tracking errors.

    Cheap by design (``make report`` < 60 s): the table re-verifies the shipped tuned gains
    (:data:`SHIPPED_TUNED`) with the comparison's protocol, with the certificate's bounds of
    the study; the two figures come from a small tune of :data:`REPORT_BUDGET` evaluations
    run here (4 encoder offsets), and say so.
    """
    from .tables import Figure, Heading, Paragraph

    out: list[Any] = [Paragraph(
        "Gains searched by differential evolution (delta-ctrl tune, NPD-SMC with sign on the plant of the study): "
        "objective the mean RMSE (34) over an ensemble of encoder offsets, constraints the peak commanded torque "
        f"at most tau_max and no divergence, and with --certified the inequalities (15)-(17) at the candidate's "
        "lambda. The table re-runs the shipped tuned gains (delta_ctrl/configs/tuned_case*.toml, budget 2000, "
        "seed 0) with the comparison's protocol beside the paper's and the synthesised gains; the figures come "
        f"from a small tune of {REPORT_BUDGET} evaluations made for this report.")]
    for c, cs in study.cases.items():
        traj = cs.trajectories["paper"]
        problem, rows = verified_tuned(study, c)
        small = tune(problem, REPORT_BUDGET, show_progress=False, start=[Gains.paper()], verify_top=1)
        shipped = shipped_tuned_gains(c)
        small.rows = dict(rows)
        out.append(Heading(f"Case {c}"))
        out.append(small.table(title=f"Case {c}: tuned gains beside the paper's and the synthesised ones "
                                     f"(plant '{study.plant.name}', {study.settings.ensemble} encoder offsets)"))
        if "tuned-certified" not in shipped:
            certified = TuningProblem(study.model, study.plant, traj, ControllerSpec("npd-smc", "sign"),
                                      certificate=problem.certificate, certified=True)
            why = certified.certified_infeasible() or NO_CERTIFIED.get(c, "no certified candidate was found")
            out.append(Paragraph(f"No certified tuning for case {c}: {why}.", "fail"))
        shown = [k for k in ("paper", "tuned") if k in small.rows and small.rows[k].runs]
        runs = [small.rows[k].runs[0] for k in shown]
        names = {"paper": "NPD+SMC (sign), the paper's gains", "tuned": f"NPD+SMC (sign), tuned gains "
                                                                        f"({SHIPPED_TUNED.get(c, {}).get('tuned', '')})"}

        def errors(runs: list[Any] = runs, c: int = c, labels: tuple[str, ...] = tuple(names[k] for k in shown)) -> Any:
            from .plotting import plot_tracking_errors

            return plot_tracking_errors(runs, title=f"Case {c}: tracking errors, paper gains and tuned gains "
                                                    "(first encoder offset)", labels=labels)

        out.append(Figure(errors, f"Case {c}: x, y, z tracking errors of NPD-SMC with the paper's gains and with "
                                  "the shipped tuned gains (the first realisation of the table's ensemble)."))
        out.append(Figure(lambda r=small, c=c: r.plot_convergence(title=f"Case {c}: convergence (report's small tune)"),
                          f"Case {c}: best feasible mean RMSE of the search against candidate evaluations, in the "
                          f"report's small tune ({REPORT_BUDGET} evaluations, 4 encoder offsets)."))
        out.append(Figure(lambda r=small, c=c: r.plot_front(title=f"Case {c}: RMSE against the margin of (15)"),
                          f"Case {c}: mean RMSE against the relative margin of (15) at each candidate's lambda, every "
                          "candidate of the report's small tune; filled: within tau_max. The star is the verified best. "
                          "Right of zero (15) holds."))
    return out
