"""The gain certificate: the theorem's conditions (15)-(17), synthesis and envelope.

The paper's theorem (section 3.2) guarantees ``qtilde, qtilde_dot -> 0`` when::

    (15)  H         > alpha beta2 + K_c V_m^2 + lambda beta2 V_m + K_G + l_d
    (16)  2 lambda K_pmin > 2 lambda mu + 2 lambda^2 mu + lambda K_dmax
    (17)  2 K_dmin  > 2 lambda mu + 2 mu + lambda K_dmax

These three lines are written here once (:func:`inequalities`); everything else
(synthesis, envelope, tables) is computed through them. Units: every term of (15) is a
torque [N m] (``K_c V_m^2`` bounds ``||C_n qd|| <= K_c ||qd||^2`` in (24)-(25), K_c in
kg m^2); (16) and (17) are in N m/rad and N m s/rad times 1/s.

The bounds come from :mod:`delta_ctrl.bounds`. The verdict is given as it is: if the
paper's own gains fail an inequality, the certificate says so, with the margins
``lhs - rhs`` and ``(lhs - rhs) / rhs``; nothing is adjusted to make it pass.

Design help:

- :func:`synthesize`: the smallest H, K_pmin and K_dmin (for the given lambda and K_dmax)
  that satisfy (15)-(17) with a relative margin (default 10 %). Each right side does not
  depend on the gain its left side holds, and each left side is proportional to it, so
  ``gain = (1 + margin) rhs / (lhs per unit gain)``. K_pmax is raised to K_pmin when
  needed (it does not enter (15)-(17)); K_dmin above K_dmax has no solution for that
  K_dmax and is reported as such.
- :func:`envelope`: the largest V_m, and the largest scaling s of the trajectory's
  accelerations (a time scaling: ``qdd_d -> s qdd_d``, ``qd_d -> sqrt(s) qd_d``, V_m derived
  from the trajectory scaling with ``sqrt(s)``), under which the given gains still certify.
  mu scales exactly with V_m (C is linear in qd); l_d is recomputed at each V_m.
- :func:`margins_against_speed`: the margins of (15)-(17) over a range of V_m, with the
  same scaling (the report's envelope figure).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bounds import Bounds, BoundsEngine, alpha_bound, compute_bounds
from .config import Record, check_range
from .errors import ConfigError
from .gains import RANGES as GAIN_RANGES
from .gains import Gains
from .mismatch import Mismatch
from .model import DeltaModel
from .tables import Cell, Column, Table
from .workspace import MAX_JOINT_SPEED_BOUND, Workspace

if TYPE_CHECKING:
    from .trajectory import TrajectorySummary

__all__ = [
    "Inequality",
    "Certificate",
    "Synthesis",
    "Envelope",
    "inequalities",
    "certify",
    "certify_trajectory",
    "synthesize",
    "envelope",
    "at_speed",
    "MarginCurve",
    "margins_against_speed",
    "DEFAULT_SYNTHESIS_MARGIN",
    "DEFAULT_CERTIFY_SAMPLES",
]

#: Sobol samples per bound of ``delta-ctrl certify`` (and of the tuner's certificate, so
#: that both compute the same bounds).
DEFAULT_CERTIFY_SAMPLES = 10**5

#: Relative margin of the synthesised gains over (15)-(17).
DEFAULT_SYNTHESIS_MARGIN = 0.10

#: Tolerance when checking that a relative margin is met (synthesised gains sit on it).
_MARGIN_RTOL = 1e-9


@dataclass(frozen=True)
class Inequality:
    """One of (15), (16), (17): left side, right side (with its terms), margins."""

    id: str
    """``"15"``, ``"16"`` or ``"17"``."""
    lhs: float
    """Left side."""
    rhs: float
    """Right side (the sum of :attr:`terms`)."""
    terms: dict[str, float]
    """The terms of the right side, by name."""
    lhs_name: str = ""
    """The left side as written."""
    unit: str = ""

    @property
    def margin(self) -> float:
        """``lhs - rhs``; > 0 when the inequality holds."""
        return self.lhs - self.rhs

    @property
    def relative_margin(self) -> float:
        """``(lhs - rhs) / rhs`` (inf when rhs = 0 < lhs)."""
        return self.margin / self.rhs if self.rhs > 0 else (math.inf if self.margin > 0 else 0.0)

    @property
    def holds(self) -> bool:
        """Whether ``lhs > rhs`` (strict, as in the theorem)."""
        return self.lhs > self.rhs

    def meets(self, margin: float) -> bool:
        """Whether the relative margin is at least ``margin`` (to within 1e-9).

        Parameters
        ----------
        margin : float
            Required relative margin, e.g. 0.1 for 10 %.

        Returns
        -------
        bool
            True when ``(lhs - rhs) / rhs >= margin - 1e-9``.
        """
        return self.holds and self.relative_margin >= margin - _MARGIN_RTOL

    def as_dict(self) -> dict[str, Any]:
        """``{"id", "lhs", "rhs", "margin", "relative_margin", "holds", ...}`` for JSON.

        Returns
        -------
        dict[str, Any]
            The inequality's id, sides [N m or N m/rad ...], margins, verdict and right-side terms.
        """
        return {
            "id": self.id, "lhs": self.lhs, "rhs": self.rhs, "margin": self.margin,
            "relative_margin": self.relative_margin, "holds": self.holds,
            "lhs_name": self.lhs_name, "terms": dict(self.terms), "unit": self.unit,
        }


#: Largest value of a bound accepted by :func:`inequalities`, :func:`synthesize` and
#: :func:`at_speed` (far beyond any robot, in its unit); V_m must also be > 0.
MAX_BOUND_VALUE = 1e12


def check_bound_values(b: Any, names: tuple[str, ...]) -> dict[str, float]:
    """The bound values ``names`` of mapping ``b`` as floats, each finite in [0, :data:`MAX_BOUND_VALUE`].

    Parameters
    ----------
    b : mapping
        Bound name to value (e.g. :meth:`Bounds.values`); other keys are kept as they are.
    names : tuple of str
        The bounds needed.

    Returns
    -------
    dict
        A copy with those values as floats.

    Raises
    ------
    ConfigError
        If ``b`` is not a mapping, a bound is missing, or a value is not a finite number in
        range (V_m must be > 0).
    """
    return _required_numbers(
        b, names, not_mapping="the bound values must be a mapping of name to value", missing="bound",
        check=lambda k, v: check_range(f"bound {k}", v, 0.0, MAX_BOUND_VALUE, lo_open=(k == "V_m")))


def check_gain_values(gains: Any, names: tuple[str, ...]) -> dict[str, float]:
    """The gains ``names`` of a :class:`Gains` or a mapping, each checked against :data:`~delta_ctrl.gains.RANGES`.

    Raises
    ------
    ConfigError
        If ``gains`` is neither, a gain is missing or out of its range.
    """
    if isinstance(gains, Gains):
        return gains.as_dict()
    return _required_numbers(
        gains, names, not_mapping="the gains must be Gains or a mapping", missing="gain",
        check=lambda k, v: check_range(k, v, GAIN_RANGES[k][0], GAIN_RANGES[k][1], unit=GAIN_RANGES[k][2],
                                       lo_open=True))


def _required_numbers(values: Any, names: tuple[str, ...], *, not_mapping: str, missing: str,
                      check: Callable[[str, Any], None]) -> dict[str, float]:
    """A copy of mapping ``values`` in which each of ``names`` is present, passed ``check(name, value)``
    and became a float; ConfigError ``not_mapping`` or "the certificate needs the <missing> 'name'"."""
    if not isinstance(values, Mapping):
        raise ConfigError(f"{not_mapping}, got {type(values).__name__}")
    out = dict(values)
    for k in names:
        if k not in values:
            raise ConfigError(f"the certificate needs the {missing} {k!r}")
        check(k, values[k])
        out[k] = float(values[k])
    return out


def inequalities(gains: Gains | Mapping[str, float], b: Mapping[str, float]) -> tuple[Inequality, Inequality, Inequality]:
    """The theorem's conditions (15), (16), (17) for gains and bound values.

    Parameters
    ----------
    gains : Gains or mapping
        Needs ``h``, ``kp_min``, ``kd_min``, ``kd_max``, ``lam``.
    b : mapping
        Bound values ``beta2``, ``K_c``, ``K_G``, ``mu``, ``V_m``, ``alpha``, ``l_d``.

    Returns
    -------
    tuple of Inequality
        (15), (16), (17).

    Raises
    ------
    ConfigError
        If a gain or a bound is missing, not a finite number, or out of its range.
    """
    g = check_gain_values(gains, ("h", "kp_min", "kd_min", "kd_max", "lam"))
    b = check_bound_values(b, ("beta2", "K_c", "K_G", "mu", "V_m", "alpha", "l_d"))
    lam, kd_max = g["lam"], g["kd_max"]
    beta2, mu, V = b["beta2"], b["mu"], b["V_m"]
    i15 = Inequality("15", g["h"], 0.0, {
        "alpha*beta2": b["alpha"] * beta2,
        "K_c*V_m^2": b["K_c"] * V**2,
        "lambda*beta2*V_m": lam * beta2 * V,
        "K_G": b["K_G"],
        "l_d": b["l_d"],
    }, "H", "N m")
    i16 = Inequality("16", 2.0 * lam * g["kp_min"], 0.0, {
        "2*lambda*mu": 2.0 * lam * mu,
        "2*lambda^2*mu": 2.0 * lam**2 * mu,
        "lambda*K_dmax": lam * kd_max,
    }, "2*lambda*K_pmin", "N m/(rad s)")
    i17 = Inequality("17", 2.0 * g["kd_min"], 0.0, {
        "2*lambda*mu": 2.0 * lam * mu,
        "2*mu": 2.0 * mu,
        "lambda*K_dmax": lam * kd_max,
    }, "2*K_dmin", "N m s/rad")
    return tuple(dataclasses.replace(i, rhs=float(sum(i.terms.values()))) for i in (i15, i16, i17))  # type: ignore[return-value]


#: Which gain each inequality's left side holds.
_GAIN_OF = {"15": "h", "16": "kp_min", "17": "kd_min"}
_INEQ_OF = {v: f"({k})" for k, v in _GAIN_OF.items()}
_GAIN_TITLES = {"h": "H [N m]", "kp_min": "K_pmin [N m/rad]", "kd_min": "K_dmin [N m s/rad]"}


@dataclass(frozen=True)
class Synthesis:
    """The smallest H, K_pmin, K_dmin meeting (15)-(17) with a relative margin."""

    margin: float
    """The relative margin asked for."""
    values: dict[str, float]
    """``{"h", "kp_min", "kd_min"}``: the synthesised values."""
    gains: Gains | None
    """The gains with those values (None when no valid gains exist, see :attr:`status`)."""
    status: str
    """``"ok"``; ``"kd_min_above_kd_max"`` (no K_dmin <= K_dmax meets (17)); or
    ``"infeasible_torque_limit"`` (the H that (15) needs exceeds the actuators' tau_max:
    :attr:`gains` are what the theorem asks for, not gains the robot can apply)."""
    notes: tuple[str, ...] = ()
    torque_limit: float | None = None
    """tau_max [N m] the synthesis was checked against (None: not checked)."""

    @property
    def feasible(self) -> bool:
        """True when the synthesised gains exist and the actuators can apply them."""
        return self.status == "ok"

    @property
    def headline(self) -> str:
        """One line: ok, or why not (e.g. "infeasible within tau_max = 3.5 N m")."""
        if self.status == "infeasible_torque_limit":
            return f"infeasible within tau_max = {self.torque_limit:g} N m (H = {self.values['h']:.4g} N m needed)"
        if self.status == "kd_min_above_kd_max":
            return "infeasible: no K_dmin <= K_dmax meets (17)"
        return "ok"

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON.

        Returns
        -------
        dict[str, Any]
            The margin, the synthesised H [N m], K_pmin [N m/rad], K_dmin [N m s/rad] and notes.
        """
        return {"margin": self.margin, "values": dict(self.values), "status": self.status,
                "feasible": self.feasible, "headline": self.headline, "torque_limit": self.torque_limit,
                "infeasible_within_torque_limit": self.status == "infeasible_torque_limit",
                "gains": self.gains.as_dict() if self.gains else None, "notes": list(self.notes)}

    def table(self, given: Gains) -> Table:
        """The given and the synthesised H, K_pmin, K_dmin, with the inequality each one meets.

        Parameters
        ----------
        given : Gains
            The gains that were certified, for comparison.

        Returns
        -------
        Table
            One row per synthesised gain.
        """
        rows = tuple((_GAIN_TITLES[k], _INEQ_OF[k], getattr(given, k), v) for k, v in self.values.items())
        return Table((Column("gain"), Column("meets"), Column("given", fmt=".5g"), Column("synthesised", fmt=".5g")),
                     rows, title=f"Synthesis: the smallest gains with a {100 * self.margin:g} % margin "
                                 f"(lambda = {given.lam:g}, K_dmax = {given.kd_max:g} kept): {self.headline}",
                     notes=self.notes)


@dataclass(frozen=True)
class Envelope(Record):
    """How far V_m and the trajectory's accelerations may grow with the gains still certifying."""

    V_m_max: float | None
    """Largest V_m [rad/s] (alpha kept); 0 when no V_m certifies, None if not computed."""
    V_m_limit: str
    """The inequality that limits it."""
    accel_scale_max: float | None
    """Largest scaling s of the accelerations (speeds scale with sqrt(s)); 0 when none."""
    accel_scale_limit: str
    """The inequality (or ``"A1"``, a given V_m) that limits it."""
    rtol: float = 1e-3
    """Relative tolerance of the bisections."""
    notes: tuple[str, ...] = ()

    def lines(self, V_m_now: float | None = None) -> list[str]:
        """The envelope in sentences ("none" when no V_m or no scaling certifies the gains).

        Parameters
        ----------
        V_m_now : float, optional
            The current V_m [rad/s], to state how far the envelope reaches beyond it.

        Returns
        -------
        list[str]
            One sentence per limit (V_m, acceleration scaling).
        """
        def amount(v: float | None, unit: str) -> str:
            if v is None:
                return "not computed"
            if v == 0:
                return "none"
            return "unbounded" if math.isinf(v) else f"{v:.4g}{unit}"

        now = f"; the trajectory's V_m is {V_m_now:.4g} rad/s" if V_m_now is not None else ""
        out = [f"largest V_m that certifies: {amount(self.V_m_max, ' rad/s')} (limited by ({self.V_m_limit}){now})",
               f"largest scaling of the trajectory's accelerations that certifies: "
               f"{amount(self.accel_scale_max, ' x')} (speeds x its square root; limited by "
               f"{'A1' if self.accel_scale_limit == 'A1' else '(' + self.accel_scale_limit + ')'})"]
        return out + list(self.notes)


@dataclass(frozen=True)
class Certificate:
    """The verdict on a set of gains: (15)-(17) with their margins, and the bounds used."""

    gains: Gains
    bounds: Bounds
    inequalities: tuple[Inequality, Inequality, Inequality]
    case: int | None = None
    synthesis: Synthesis | None = None
    envelope: Envelope | None = None
    trajectory: TrajectorySummary | None = None
    """What the trajectory was (case, law, duration, peaks), if given."""

    @property
    def certified(self) -> bool:
        """True when (15), (16) and (17) all hold."""
        return all(i.holds for i in self.inequalities)

    @property
    def failed(self) -> list[str]:
        """The ids of the inequalities that do not hold."""
        return [i.id for i in self.inequalities if not i.holds]

    def verdict(self) -> str:
        """One plain sentence.

        Returns
        -------
        str
            ``"CERTIFIED: ..."`` or ``"NOT CERTIFIED: (15) fails by ..."``, naming the worst failure.
        """
        if self.certified:
            worst = min(self.inequalities, key=lambda i: i.relative_margin)
            return (f"CERTIFIED: (15), (16) and (17) hold; the smallest relative margin is "
                    f"{100 * worst.relative_margin:.1f} % in ({worst.id}).")
        parts = [f"({i.id}) fails by {-i.margin:.4g} {i.unit} ({100 * i.relative_margin:.1f} %)"
                 for i in self.inequalities if not i.holds]
        return "NOT CERTIFIED: " + "; ".join(parts) + "."

    def failing_terms(self) -> dict[str, tuple[str, float]]:
        """For each failing inequality, its largest right-side term: ``{id: (term, value)}``.

        Returns
        -------
        dict[str, tuple[str, float]]
            Inequality id (``"15"``, ...) to the name and value of its largest right-side term; empty when all hold.
        """
        return {i.id: max(i.terms.items(), key=lambda kv: kv[1]) for i in self.inequalities if not i.holds}

    def table(self) -> Table:
        """The inequalities (15)-(17) as rows: sides, margins, verdict, the right side's terms.

        Returns
        -------
        Table
            One row per inequality.
        """
        rows = tuple((f"({i.id})", i.lhs_name, i.lhs, i.rhs, i.margin, Cell(f"{100 * i.relative_margin:+.1f} %", numeric=True),
                      Cell("holds" if i.holds else "fails", "ok" if i.holds else "fail"),
                      " + ".join(f"{k} {v:.4g}" for k, v in i.terms.items()), i.unit)
                     for i in self.inequalities)
        cols = (Column("ineq."), Column("left side"), Column("lhs"), Column("rhs"), Column("margin"),
                Column("relative"), Column("verdict"), Column("right side terms"), Column("unit"))
        return Table(cols, rows, title="The theorem's conditions (15)-(17)", notes=(self.verdict(),))

    def text(self) -> str:
        """The certificate as text for people: bounds, inequalities, verdict, synthesis, envelope.

        Returns
        -------
        str
            Several lines for a terminal.
        """
        out = [self.bounds.text(), "", self.table().text()]
        if self.synthesis is not None:
            out += ["", self.synthesis.table(self.gains).text()]
        if self.envelope is not None:
            V = self.bounds.V_m.value if self.bounds.V_m is not None else None
            out += ["", "Envelope of the given gains:"] + ["  " + line for line in self.envelope.lines(V)]
        return "\n".join(out)

    def __str__(self) -> str:
        return self.text()

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``delta-ctrl certify --json``.

        Returns
        -------
        dict[str, Any]
            Gains, bounds, inequalities, verdict, trajectory summary, synthesis and envelope (when computed).
        """
        return {
            "certified": self.certified,
            "verdict": self.verdict(),
            "case": self.case,
            "inequalities": [i.as_dict() for i in self.inequalities],
            "bounds": self.bounds.as_dict(),
            "gains": self.gains.as_dict(),
            "workspace": self.bounds.workspace.as_dict(),
            "mismatch": self.bounds.mismatch.as_dict() if self.bounds.mismatch else None,
            "trajectory": self.trajectory.as_dict() if self.trajectory is not None else None,
            "samples": self.bounds.samples,
            "synthesis": self.synthesis.as_dict() if self.synthesis else None,
            "envelope": self.envelope.as_dict() if self.envelope else None,
        }


def certify(gains: Gains, bounds: Bounds, *, case: int | None = None,
            trajectory: TrajectorySummary | None = None) -> Certificate:
    """Evaluate (15)-(17) for ``gains`` with computed ``bounds``.

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).
    bounds : Bounds
        The computed bounds (beta2, K_c, K_G, mu, V_m, alpha, l_d are needed).
    case : int, optional
        The paper's case, recorded in the certificate.
    trajectory : TrajectorySummary, optional
        The trajectory the bounds were computed for, recorded in the certificate.

    Returns
    -------
    Certificate
        The three inequalities with margins and terms, and the verdict.

    Raises
    ------
    ConfigError
        If a bound the certificate needs is missing, or alpha was computed for another lambda.
    """
    if bounds.lam is not None and not math.isclose(bounds.lam, gains.lam, rel_tol=1e-12):
        raise ConfigError(f"alpha was computed for lambda = {bounds.lam!r}, the gains have {gains.lam!r}")
    vals = bounds.values()
    return Certificate(gains, bounds, inequalities(gains, vals), case=case, trajectory=trajectory)


#: Largest relative margin of :func:`synthesize` (1000 %).
MAX_SYNTHESIS_MARGIN = 10.0


def synthesize(gains: Gains, bound_values: Mapping[str, float],
               margin: float = DEFAULT_SYNTHESIS_MARGIN, *, torque_limit: float | None = None) -> Synthesis:
    """The smallest H, K_pmin and K_dmin satisfying (15)-(17) with ``margin``.

    Parameters
    ----------
    gains : Gains
        Gives lambda and K_dmax (kept) and the other gains (kept, but K_pmax raised to
        K_pmin if needed).
    bound_values : mapping
        The bound values (:meth:`Bounds.values`).
    margin : float
        Relative margin ``(lhs - rhs) / rhs`` to meet (>= 0); default 0.10.
    torque_limit : float, optional
        tau_max [N m] of the actuators: an H above it cannot be applied (the switching term
        alone would ask for more than the motor gives), and the synthesis is then
        ``"infeasible_torque_limit"``, never ok. None skips the check.

    Returns
    -------
    Synthesis
        The smallest gains, with notes (e.g. H beyond the torque limit).
    """
    if not isinstance(gains, Gains):
        raise ConfigError(f"synthesize needs Gains, got {type(gains).__name__}")
    check_range("margin", margin, 0.0, MAX_SYNTHESIS_MARGIN)
    g = gains.as_dict()
    rhs = {i.id: i.rhs for i in inequalities(g, bound_values)}
    unit = {i.id: i.lhs for i in inequalities({**g, "h": 1.0, "kp_min": 1.0, "kd_min": 1.0}, bound_values)}
    values = {_GAIN_OF[k]: (1.0 + margin) * rhs[k] / unit[k] for k in ("15", "16", "17")}
    notes = []
    if values["kd_min"] > gains.kd_max:
        notes.append(f"(17) needs K_dmin = {values['kd_min']:.6g} > K_dmax = {gains.kd_max:.6g}: "
                     "no K_dmin meets it with this K_dmax and lambda")
        return Synthesis(margin, values, None, "kd_min_above_kd_max", tuple(notes))
    changes = dict(values)
    if values["kp_min"] > gains.kp_max:
        notes.append(f"K_pmax raised from {gains.kp_max:.6g} to K_pmin = {values['kp_min']:.6g}")
        changes["kp_max"] = values["kp_min"]
    status = "ok"
    if torque_limit is not None and values["h"] > torque_limit:
        status = "infeasible_torque_limit"
        notes.append(f"infeasible within tau_max = {torque_limit:g} N m: (15) needs H = {values['h']:.4g} N m "
                     f"with this margin (H > {rhs['15']:.4g} N m without), more than the actuators give")
    return Synthesis(margin, values, gains.replace(**changes), status, tuple(notes), torque_limit)


def _largest(ok: Callable[[float], bool], rtol: float, lo: float = 0.0, start: float = 1.0,
             cap: float = 1e6) -> float:
    """Largest x > lo with ok(x), assuming {x: ok(x)} is an interval starting at lo; 0 if none."""
    tiny = start * 1e-6
    if not ok(tiny):
        return 0.0
    a, b = tiny, start
    while ok(b):
        a, b = b, 2.0 * b
        if b > cap:
            return math.inf
    while b - a > rtol * a:
        m = 0.5 * (a + b)
        a, b = (m, b) if ok(m) else (a, m)
    return a


def at_speed(bound_values: Mapping[str, float], V_m: float) -> dict[str, float]:
    """The bound values with the joint speed bound moved to ``V_m`` (l_d kept as given).

    mu scales exactly with V_m, since C(q, qd) is linear in qd; beta1, beta2, K_c, K_G and
    alpha do not depend on it. l_d does, and is recomputed by the callers that need it
    (:func:`envelope`, :func:`margins_against_speed`).

    Parameters
    ----------
    bound_values : Mapping[str, float]
        Bound name to value (:meth:`Bounds.values`).
    V_m : float
        The new joint speed bound [rad/s].

    Returns
    -------
    dict[str, float]
        A copy with V_m replaced and mu scaled as K_c V_m.

    Raises
    ------
    ConfigError
        If the bound values are not valid (:func:`check_bound_values`) or ``V_m`` is not
        in (0, :data:`~delta_ctrl.workspace.MAX_JOINT_SPEED_BOUND`] rad/s.
    """
    b = check_bound_values(bound_values, ("V_m", "mu"))
    check_range("V_m", V_m, 0.0, MAX_JOINT_SPEED_BOUND, unit="rad/s", lo_open=True)
    V0 = b["V_m"]
    return {**b, "V_m": float(V_m), "mu": b["mu"] * float(V_m) / V0}


def _l_d_at_speed(bounds: Bounds, engine: BoundsEngine, samples: int) -> Callable[[float], float]:
    """l_d(V_m), recomputed by ``engine`` (Sobol samples, refined from the nominal optimum), cached."""
    cache: dict[float, float] = {}

    def l_d(V: float) -> float:
        if V not in cache:
            cache[V] = engine.compute(["l_d"], samples, V_m=V, show_progress=False, starts=1,
                                      extra_starts={"l_d": [bounds.l_d.argmax]})["l_d"].value
        return cache[V]

    return l_d


@dataclass(frozen=True)
class MarginCurve:
    """The margins of (15)-(17) for given gains over a range of joint speed bounds V_m."""

    V_m: NDArray[np.float64]
    """(K,) joint speed bounds [rad/s]."""
    margins: dict[str, NDArray[np.float64]]
    """``{"15", "16", "17"}``: (K,) margins ``lhs - rhs`` (each in its own unit)."""
    relative: dict[str, NDArray[np.float64]]
    """``{"15", "16", "17"}``: (K,) relative margins ``(lhs - rhs) / rhs``."""
    l_d: NDArray[np.float64]
    """(K,) l_d at each V_m [N m]."""
    V_m_nominal: float
    """The V_m of the bounds (the trajectory's) [rad/s]."""
    units: dict[str, str] = field(default_factory=dict)
    """Unit of each inequality's margin."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (lists) for JSON.

        Returns
        -------
        dict[str, Any]
            ``V_m`` [rad/s] and each inequality's margins as lists.
        """
        return {"V_m": self.V_m.tolist(), "margins": {k: v.tolist() for k, v in self.margins.items()},
                "relative": {k: v.tolist() for k, v in self.relative.items()}, "l_d": self.l_d.tolist(),
                "V_m_nominal": self.V_m_nominal, "units": dict(self.units)}


def margins_against_speed(gains: Gains, bounds: Bounds, engine: BoundsEngine, V_m: ArrayLike, *,
                          samples: int = 2**13) -> MarginCurve:
    """The margins of (15)-(17) at each joint speed bound of ``V_m`` (alpha kept).

    The same scaling as :func:`envelope`: mu exactly proportional to V_m, l_d recomputed
    at each V_m by ``engine``. Plotted by :func:`delta_ctrl.plotting.plot_margins`.

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).
    bounds : Bounds
        The bounds at the nominal trajectory (mu, V_m, alpha, l_d needed).
    engine : BoundsEngine
        The engine that computed them.
    V_m : array_like, shape (K,)
        Joint speed bounds [rad/s], > 0.
    samples : int
        Sobol samples of each l_d(V_m) evaluation (then refined).

    Returns
    -------
    MarginCurve
        The margins of (15)-(17) at each V_m.
    """
    grid = np.asarray(V_m, dtype=float).reshape(-1)
    if grid.size == 0 or not np.all(np.isfinite(grid) & (grid > 0)):
        raise ConfigError("the V_m grid must be a non-empty array of finite values > 0")
    base = bounds.values()
    l_d = _l_d_at_speed(bounds, engine, samples)
    rows = [inequalities(gains, {**at_speed(base, V), "l_d": l_d(float(V))}) for V in grid]
    ids = ("15", "16", "17")
    return MarginCurve(
        V_m=grid,
        margins={k: np.array([r[j].margin for r in rows]) for j, k in enumerate(ids)},
        relative={k: np.array([r[j].relative_margin for r in rows]) for j, k in enumerate(ids)},
        l_d=np.array([l_d(float(V)) for V in grid]),
        V_m_nominal=float(base["V_m"]),
        units={k: rows[0][j].unit for j, k in enumerate(ids)},
    )


def envelope(gains: Gains, bounds: Bounds, engine: BoundsEngine, *, qd_d: ArrayLike, qdd_d: ArrayLike,
             rtol: float = 1e-3, samples: int = 2**13) -> Envelope:
    """The largest V_m and acceleration scaling under which ``gains`` still certify.

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).
    bounds : Bounds
        The bounds at the nominal trajectory (mu, V_m, alpha, l_d needed).
    engine : BoundsEngine
        The engine that computed them (its caches make each l_d(V_m) cheap).
    qd_d, qdd_d : array_like, shape (N, 3)
        The trajectory's desired joint speeds and accelerations.
    rtol : float
        Relative tolerance of the bisections.
    samples : int
        Sobol samples of each l_d(V_m) evaluation (then refined).

    Returns
    -------
    Envelope
        The largest V_m [rad/s] and acceleration scaling, each found by bisection to ``rtol``.

    Notes
    -----
    The certified sets are taken to be intervals from 0 (every right side grows with V_m;
    alpha with s along the paper's profiles); the bisection brackets the boundary.
    """
    base = bounds.values()
    V0 = base["V_m"]
    qd = np.asarray(qd_d, dtype=float)
    qdd = np.asarray(qdd_d, dtype=float)
    l_d = _l_d_at_speed(bounds, engine, samples)

    def first_failure(vals: dict[str, float], need_l_d: Callable[[], float]) -> str | None:
        fast = inequalities(gains, {**vals, "l_d": 0.0})
        for i in fast[1:]:
            if not i.holds:
                return i.id
        if not fast[0].holds:
            return "15"
        full = inequalities(gains, {**vals, "l_d": need_l_d()})
        return None if full[0].holds else "15"

    def at_V(V: float, alpha: float) -> dict[str, float]:
        return {**at_speed(base, V), "alpha": alpha}

    limit_V = {"id": ""}

    def ok_V(V: float) -> bool:
        f = first_failure(at_V(V, base["alpha"]), lambda: l_d(V))
        if f:
            limit_V["id"] = f
        return f is None

    V_max = _largest(ok_V, rtol, start=V0)
    derived = bounds.V_m is not None and bounds.V_m.argmax.get("source") == "trajectory"
    peak = float(np.max(np.linalg.norm(qd, axis=1)))
    limit_s = {"id": ""}

    def ok_s(s: float) -> bool:
        alpha = alpha_bound(math.sqrt(s) * qd, s * qdd, gains.lam).value
        V = V0 * math.sqrt(s) if derived else V0
        if not derived and math.sqrt(s) * peak > V0:
            limit_s["id"] = "A1"
            return False
        f = first_failure(at_V(V, alpha), lambda: l_d(V))
        if f:
            limit_s["id"] = f
        return f is None

    s_max = _largest(ok_s, rtol, start=1.0)
    notes = ["mu scales with V_m exactly (C is linear in qd); l_d is recomputed at each V_m "
             f"({samples} samples, refined from the best and from the nominal optimum)"]
    if not derived:
        notes.append("V_m is given: it stays fixed under the acceleration scaling, which is then "
                     "also limited by the trajectory's peak speed reaching V_m (A1)")
    return Envelope(V_max, limit_V["id"] or "none", s_max, limit_s["id"] or "none", rtol, tuple(notes))


def certify_trajectory(
    model: DeltaModel,
    gains: Gains,
    *,
    qd_d: ArrayLike,
    qdd_d: ArrayLike,
    t: ArrayLike | None = None,
    workspace: Workspace | None = None,
    mismatch: Mismatch | None = None,
    samples: int = 10**6,
    case: int | None = None,
    trajectory: TrajectorySummary | None = None,
    synthesize_margin: float | None = None,
    with_envelope: bool = False,
    show_progress: bool | None = None,
    seed: int = 0,
    engine: BoundsEngine | None = None,
) -> Certificate:
    """Compute the bounds for a trajectory and certify ``gains``; optionally synthesise and envelope.

    Parameters
    ----------
    model : DeltaModel
        The robot's model.
    gains : Gains
        The gains of the laws (10)-(14).
    qd_d, qdd_d : array_like, shape (N, 3)
        Desired joint speeds and accelerations along the trajectory (alpha, and V_m when
        the workspace does not give it).
    t : array_like, optional
        Sample times [s].
    workspace, mismatch : optional
        Defaults: the default workspace cylinder (docs/conventions.md) and :meth:`Mismatch.default`.
    samples : int
        Sobol samples of each bound.
    case : int, optional
        The case number, reported.
    trajectory : TrajectorySummary, optional
        The trajectory's summary (:meth:`Trajectory.summary`), reported.
    synthesize_margin : float, optional
        Also synthesise H, K_pmin, K_dmin with this relative margin.
    with_envelope : bool
        Also compute the envelope (a few seconds more).
    show_progress : bool, optional
        Progress on stderr (default: when it is a terminal).
    seed : int
        Sobol scrambling seed.
    engine : BoundsEngine, optional
        A prepared engine for the same model, workspace and mismatch (its compiled
        functions and caches are reused, e.g. across the two cases of a report); then
        ``workspace`` and ``mismatch`` are the engine's.

    Returns
    -------
    Certificate
        With its bounds, and the synthesis and envelope when asked for.
    """
    engine = engine if engine is not None else BoundsEngine(model, workspace, mismatch)
    bounds = compute_bounds(model, qd_d=qd_d, qdd_d=qdd_d, t=t, lam=gains.lam, samples=samples,
                            engine=engine, show_progress=show_progress, seed=seed)
    cert = certify(gains, bounds, case=case, trajectory=trajectory)
    syn = (synthesize(gains, bounds.values(), synthesize_margin, torque_limit=model.params.torque_limit)
           if synthesize_margin is not None else None)
    env = envelope(gains, bounds, engine, qd_d=qd_d, qdd_d=qdd_d) if with_envelope else None
    return dataclasses.replace(cert, synthesis=syn, envelope=env)

