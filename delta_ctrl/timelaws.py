"""Time laws along a path: the paper's parabolic profile and time-optimal parameterisations.

A time law maps time t to the arc length s(t) of a :class:`~delta_ctrl.paths.CompositePath`, with
``sd = ds/dt``, ``sdd`` and ``sddd``. Along an arc-length path ``pdot = p' sd`` and
``pddot = p' sdd + p'' sd^2``, so ``|pdot| = sd`` and, p' being orthogonal to p'',
``|pddot|^2 = sdd^2 + kappa^2 sd^4`` with kappa = |p''| the curvature.

- :func:`parabolic_profile`, :func:`paper_timing`: the paper's "parabolic position
  profile" (section 4), run on each segment rest to rest: constant acceleration a_max,
  cruise at v_max if reached, constant deceleration. It bounds the *tangential*
  acceleration only; on an arc the centripetal part ``kappa sd^2`` comes on top.
- :func:`time_optimal`: the time-optimal parameterisation by reachability analysis as
  in TOPP-RA (Pham and Pham, 2018), in ``x = sd^2`` and ``u = sdd`` on a grid of N arc
  lengths, ``x_{i+1} = x_i + 2 (s_{i+1} - s_i) u_i``. Every limit is a linear inequality
  ``a u + b x <= c`` at each grid point: Cartesian speed, the acceleration limit of the
  selected kind (``tangential`` |sdd| <= a_max; ``axis`` each |pddot_k| <= a_max;
  ``norm`` |pddot| <= a_max, the disc ``u^2 + (kappa x)^2 <= a_max^2`` replaced by an
  inscribed 48-gon: never looser, at most 0.21 % tighter), joint speeds, and joint torques
  of the nominal inverse dynamics ``tau = M(q) qdd + C(q, qd) qd + G(q)``, eq. (1) with w = 0.
  The plate is at rest at the start, at the end and at every cusp of the path.
- :func:`time_optimal_jerk`: the same limits plus a bound on the path jerk
  ``sddd = d^3 s/dt^3`` (the tangential jerk), a free-final-time optimal control problem
  per rest-to-rest section solved with CasADi and IPOPT from the time-optimal solution.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import LIMIT_OPTIONS, check_positive, check_range, check_work, work_limits
from .errors import ConfigError, InfeasibleLimitsError, LimitError
from .numeric import MAP_THREADS, compile_functions, evaluate_dense, run_solver
from .paths import CompositePath
from .reachability import compact_lines, controllable_sets, forward_pass, kernel_available, rows_to_lines, split_rows

__all__ = [
    "ACCEL_LIMIT_KINDS",
    "Limits",
    "ParabolicProfile",
    "PathTiming",
    "ParabolicTiming",
    "NodeTiming",
    "JerkTiming",
    "ConstraintRow",
    "PathConstraints",
    "parabolic_profile",
    "paper_timing",
    "path_constraints",
    "time_optimal",
    "time_optimal_jerk",
]

#: The kinds of acceleration limit (see the module docstring).
ACCEL_LIMIT_KINDS: tuple[str, ...] = ("tangential", "norm", "axis")

#: Estimated IPOPT wall time per jerk piece of :func:`time_optimal_jerk` [s], for the up-front
#: check against the limit of solver seconds (measured on case 1; see the function's notes).
JERK_SECONDS_PER_PIECE: float = 2e-3

#: Grid size from which the path terms are evaluated on MAP_THREADS threads. Below it one
#: thread is faster or as fast, and steadier when the other core is busy (2-core machine,
#: load 4: 0.54/0.60 ms min/median serial against 0.60/0.96 ms on two threads at 1000 points;
#: at 4000 points 2.1/6.3 against 1.3/3.9 ms).
PATH_TERMS_THREADED: int = 2048

#: Vertices of the polygon inscribed in the acceleration disc of the ``norm`` limit.
NORM_POLYGON_VERTICES: int = 48


#: Range of each limit of :class:`Limits`, (low, high, unit): below 1e-6 (denormal limits) the
#: durations overflow; an infinite joint speed, torque or jerk limit means "not imposed".
LIMITS_RANGES: dict[str, tuple[float, float, str]] = {
    "v_max": (1e-6, 1e3, "m/s"),
    "a_max": (1e-6, 1e7, "m/s^2"),
    "joint_speed": (1e-6, math.inf, "rad/s"),
    "torque": (1e-9, math.inf, "N m"),
    "jerk": (1e-6, math.inf, "m/s^3"),
}


@dataclass(frozen=True)
class Limits:
    """The limits a time law must respect (SI units, all > 0).

    Construction validates every field against :data:`LIMITS_RANGES` and raises
    :class:`ConfigError` naming it and its range.
    """

    v_max: float
    """Cartesian speed limit |pdot| <= v_max [m/s]."""
    a_max: float
    """Acceleration limit [m/s^2], of the kind chosen where it is used."""
    joint_speed: float = math.inf
    """Joint speed limit |qdot_i| <= joint_speed [rad/s]."""
    torque: float = math.inf
    """Joint torque limit |tau_i| <= torque [N m] (nominal inverse dynamics)."""
    jerk: float = math.inf
    """Path jerk limit |sddd| <= jerk [m/s^3] (only for ``optimal-jerk``)."""

    def __post_init__(self) -> None:
        for name, (lo, hi, unit) in LIMITS_RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or math.isnan(value):
                raise ConfigError(f"limit '{name}' must be a number, got {value!r}")
            if not (lo <= value <= hi):
                raise ConfigError(f"limit '{name}' must be in [{lo:g}, {hi:g}] {unit}, got {value!r}")


def _check_kind(kind: str) -> str:
    if kind not in ACCEL_LIMIT_KINDS:
        raise ConfigError(f"accel_limit must be one of {', '.join(ACCEL_LIMIT_KINDS)}, got {kind!r}")
    return kind


# ---------------------------------------------------------------------- time laws
class PathTiming:
    """A time law s(t) on ``[0, duration]``: subclasses implement :meth:`sample`."""

    duration: float
    law: str = ""

    def sample(self, t: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        """Arc length and its time derivatives at times ``t`` (clipped to [0, duration]).

        Parameters
        ----------
        t : array_like
            Times [s] from the start of the motion.

        Returns
        -------
        s, sd, sdd, sddd : ndarray, shape (n,)
            [m], [m/s], [m/s^2], [m/s^3]. Where sdd jumps, sddd is reported as 0
            (it is a Dirac impulse there).
        """
        raise NotImplementedError


@dataclass(frozen=True)
class ParabolicProfile:
    """Rest-to-rest parabolic position profile over a length (the paper's, section 4).

    Accelerate at ``a_max`` for ``t_acc``, cruise at ``v_peak`` for ``t_cruise``,
    decelerate at ``a_max``: a trapezoid in speed if v_max is reached, else a triangle.
    """

    length: float
    """Distance covered [m]."""
    v_max: float
    """Speed limit [m/s]."""
    a_max: float
    """Tangential acceleration [m/s^2]."""
    t_acc: float
    """Duration of the acceleration (and of the deceleration) phase [s]."""
    t_cruise: float
    """Duration of the cruise [s] (0 for a triangle)."""
    v_peak: float
    """Peak speed reached [m/s]."""

    @property
    def duration(self) -> float:
        """Total time [s]."""
        return 2.0 * self.t_acc + self.t_cruise

    @property
    def triangular(self) -> bool:
        """True when v_max is not reached."""
        return self.t_cruise == 0.0

    def evaluate(self, t: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """s, sd, sdd at local times ``t`` (clipped to [0, duration]).

        Parameters
        ----------
        t : array_like
            Times [s] from the profile's start.

        Returns
        -------
        tuple[ndarray, ndarray, ndarray]
            s [m], sd [m/s], sdd [m/s^2], each the shape of ``t``.
        """
        a, ta, v = self.a_max, self.t_acc, self.v_peak
        T = self.duration
        tt = np.clip(np.asarray(t, dtype=float), 0.0, T)
        t2 = ta + self.t_cruise
        s_acc = 0.5 * a * ta * ta
        rem = T - tt
        s = np.where(tt < ta, 0.5 * a * tt * tt,
                     np.where(tt < t2, s_acc + v * (tt - ta), self.length - 0.5 * a * rem * rem))
        sd = np.where(tt < ta, a * tt, np.where(tt < t2, v, a * rem))
        sdd = np.where(tt < ta, a, np.where(tt < t2, 0.0, -a))
        sdd = np.where(tt >= T, 0.0, sdd)
        return s, sd, sdd


def parabolic_profile(length: float, v_max: float, a_max: float) -> ParabolicProfile:
    """The paper's rest-to-rest parabolic profile over ``length``, in closed form.

    Trapezoid when ``length >= v_max^2 / a_max``: ``t_acc = v_max / a_max``,
    ``t_cruise = (length - v_max^2/a_max) / v_max``; otherwise a triangle with
    ``t_acc = sqrt(length / a_max)`` and peak speed ``sqrt(length a_max)``.

    Parameters
    ----------
    length : float
        Arc length [m], >= 0.
    v_max : float
        Speed limit [m/s], > 0.
    a_max : float
        Tangential acceleration limit [m/s^2], > 0.

    Returns
    -------
    ParabolicProfile
        Trapezoidal-speed (or triangular, when v_max is not reached) profile, rest to rest.

    Raises
    ------
    ConfigError
        If any argument is not finite and > 0, or a limit is outside :data:`LIMITS_RANGES`.
    """
    check_positive("length", length, unit="m")
    for name, value in (("v_max", v_max), ("a_max", a_max)):
        lo, hi, unit = LIMITS_RANGES[name]
        check_range(name, value, lo, hi, unit=unit)
    if length >= v_max * v_max / a_max:
        ta = v_max / a_max
        return ParabolicProfile(length, v_max, a_max, ta, (length - v_max * ta) / v_max, v_max)
    ta = math.sqrt(length / a_max)
    return ParabolicProfile(length, v_max, a_max, ta, 0.0, a_max * ta)


class ParabolicTiming(PathTiming):
    """The paper's time law on a whole path: one :class:`ParabolicProfile` per segment."""

    law = "paper"

    def __init__(self, path: CompositePath, profiles: list[ParabolicProfile]) -> None:
        self.path = path
        self.profiles = tuple(profiles)
        self.starts = np.concatenate([[0.0], np.cumsum([p.duration for p in profiles])])
        self.duration = float(self.starts[-1])

    def sample(self, t: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        k = np.clip(np.searchsorted(self.starts, tt, side="right") - 1, 0, len(self.profiles) - 1)
        s, sd, sdd = (np.empty_like(tt) for _ in range(3))
        for j, prof in enumerate(self.profiles):
            m = k == j
            if m.any():
                sj, sdj, sddj = prof.evaluate(tt[m] - self.starts[j])
                s[m], sd[m], sdd[m] = sj + self.path.breaks[j], sdj, sddj
        return s, sd, sdd, np.zeros_like(tt)


def paper_timing(path: CompositePath, v_max: float, a_max: float) -> ParabolicTiming:
    """The paper's law: each segment of ``path`` rest to rest with :func:`parabolic_profile`.

    Parameters
    ----------
    path : CompositePath
        The plate's path.
    v_max : float
        Speed limit [m/s].
    a_max : float
        Tangential acceleration limit [m/s^2].

    Returns
    -------
    ParabolicTiming
        The segments' profiles one after the other.
    """
    return ParabolicTiming(path, [parabolic_profile(seg.length, v_max, a_max) for seg in path.segments])


class NodeTiming(PathTiming):
    """A time law given on a grid: ``x_i = sd^2`` at ``s_i``, constant ``sdd = u_i`` between.

    Between grid points ``sd`` is linear in time, and the time step is
    ``2 (s_{i+1} - s_i) / (sd_i + sd_{i+1})``, exactly.
    """

    def __init__(self, s: NDArray[np.float64], x: NDArray[np.float64], law: str = "optimal",
                 info: dict[str, Any] | None = None) -> None:
        self.s = np.asarray(s, dtype=float)
        self.x = np.maximum(np.asarray(x, dtype=float), 0.0)
        ds = np.diff(self.s)
        self.u = np.diff(self.x) / (2.0 * ds)
        self.sd = np.sqrt(self.x)
        den = self.sd[:-1] + self.sd[1:]
        if np.any(den <= 0):
            i = int(np.argmax(den <= 0))
            raise InfeasibleLimitsError(f"the time law stands still between s = {self.s[i]:.6g} and {self.s[i + 1]:.6g} m")
        self.t = np.concatenate([[0.0], np.cumsum(2.0 * ds / den)])
        self.duration = float(self.t[-1])
        self.law = law
        self.info = dict(info or {})

    def sample(self, t: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, self.s.size - 2)
        tau = tt - self.t[i]
        u = self.u[i]
        sd = np.maximum(self.sd[i] + u * tau, 0.0)
        s = np.minimum(self.s[i] + self.sd[i] * tau + 0.5 * u * tau * tau, self.s[i + 1])
        return s, sd, u.copy(), np.zeros_like(tt)


class JerkTiming(PathTiming):
    """A time law with piecewise-constant path jerk, section by section (rest to rest).

    Section k starts at time ``t0[k]`` and arc length ``s0[k]`` and has ``K`` pieces of
    duration ``h[k]`` with jerks ``j[k]`` and knot states (s, sd, sdd).
    """

    law = "optimal-jerk"

    def __init__(self, sections: list[dict[str, Any]], info: dict[str, Any] | None = None,
                 time_scale: float = 1.0) -> None:
        self.sections = sections
        self.t0 = np.concatenate([[0.0], np.cumsum([sec["h"] * len(sec["j"]) for sec in sections])])
        self.time_scale = float(time_scale)
        self.duration = float(self.t0[-1]) * self.time_scale
        self.info = dict(info or {})
        self.info["time_scale"] = self.time_scale

    def slowed(self, factor: float) -> "JerkTiming":
        """The same law run ``factor`` (>= 1) times slower: speeds / factor, accelerations
        / factor^2, jerks / factor^3.

        Parameters
        ----------
        factor : float
            The time scaling, >= 1.

        Returns
        -------
        JerkTiming
            The slower law, ``factor`` times longer.
        """
        return JerkTiming(self.sections, self.info, self.time_scale * factor)

    def sample(self, t: ArrayLike) -> tuple[NDArray[np.float64], ...]:
        c = self.time_scale
        s, sd, sdd, sddd = self._sample(np.atleast_1d(np.asarray(t, dtype=float)) / c)
        return s, sd / c, sdd / c**2, sddd / c**3

    def _sample(self, tt: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
        tt = np.clip(tt, 0.0, float(self.t0[-1]))
        k = np.clip(np.searchsorted(self.t0, tt, side="right") - 1, 0, len(self.sections) - 1)
        out = [np.zeros_like(tt) for _ in range(4)]
        for j, sec in enumerate(self.sections):
            m = k == j
            if not m.any():
                continue
            h, jk = sec["h"], sec["j"]
            loc = tt[m] - self.t0[j]
            i = np.clip((loc // h).astype(int), 0, jk.size - 1)
            tau = loc - i * h
            s0, v0, a0, jj = sec["s"][i], sec["v"][i], sec["a"][i], jk[i]
            out[0][m] = s0 + v0 * tau + a0 * tau**2 / 2 + jj * tau**3 / 6
            out[1][m] = np.maximum(v0 + a0 * tau + jj * tau**2 / 2, 0.0)
            out[2][m] = a0 + jj * tau
            out[3][m] = jj
        return tuple(out)


# ---------------------------------------------------------------------- constraints
@dataclass(frozen=True)
class ConstraintRow:
    """What one row ``a u + b x <= c`` of :class:`PathConstraints` limits (as toppra's
    constraint objects: data, so that code selects rows by kind instead of by label)."""

    kind: str
    """``"tangential"``, ``"axis"`` or ``"norm"`` (an acceleration limit), or ``"torque"``."""
    component: str = ""
    """The axis (x, y, z) or joint (1, 2, 3) it bounds; "" for the tangential and norm rows."""
    sign: int = 1
    """+1 for an upper bound, -1 for a lower bound (the norm polygon's facets: +1)."""
    at_end: bool = False
    """The limit of the interval's end point, imposed on its u (the interpolation scheme)."""

    @property
    def label(self) -> str:
        """A readable name, for messages."""
        up = self.sign > 0
        if self.kind == "tangential":
            text = f"tangential acceleration {'<=' if up else '>='} {'' if up else '-'}a_max"
        elif self.kind == "axis":
            text = f"acceleration {'+' if up else '-'}{self.component} <= a_max"
        elif self.kind == "norm":
            text = "acceleration norm <= a_max"
        else:
            text = f"torque joint {self.component} {'<=' if up else '>='} {'' if up else '-'}tau_max"
        return text + (" (at the interval's end)" if self.at_end else "")


@dataclass
class PathConstraints:
    """The limits as linear inequalities in (u, x) = (sdd, sd^2) on a grid.

    For interval i (from ``s[i]`` to ``s[i+1]``): ``A[i] u_i + B[i] x_i <= C[i]``, and
    ``x_lo[i] <= x_i <= x_hi[i]`` at every grid point. With the *interpolation* scheme
    (as toppra's default) the limits of grid point i + 1 are also imposed on ``u_i``
    through ``x_{i+1} = x_i + 2 ds u_i``.
    """

    s: NDArray[np.float64]
    A: NDArray[np.float64]
    B: NDArray[np.float64]
    C: NDArray[np.float64]
    x_hi: NDArray[np.float64]
    rows: tuple[ConstraintRow, ...]
    """What each column of A, B, C limits."""
    x_labels: NDArray[np.str_]
    stops: NDArray[np.int64]
    gravity: NDArray[np.float64]
    q: NDArray[np.float64]
    torque_limit: float
    kappa: NDArray[np.float64]
    """Curvature |p''| at every grid point, right-sided [1/m]."""
    accel_limit: str
    node_rows: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] = field(repr=False)
    """(A, B, C) at every grid point, right-sided (for the jerk law's interpolants)."""

    @property
    def labels(self) -> list[str]:
        """The rows' readable names (:attr:`ConstraintRow.label`), for messages."""
        return [r.label for r in self.rows]


class _PathTerms:
    """x, ps, pss -> q, qs, qss, a_tau, b_tau, G: the path terms of one model in joint space.

    Built once per model and compiled to C when the model is (:func:`compile_functions`,
    cached on disk), then evaluated on a whole grid in one call through raw buffers.
    """

    def __init__(self, model: Any) -> None:
        f = model.functions
        x, ps, pss = ca.SX.sym("x", 3), ca.SX.sym("ps", 3), ca.SX.sym("pss", 3)
        q = f.ik(x)
        J = f.jacobian(q)
        qs = ca.solve(J, ps)
        qss = ca.solve(J, pss - f.jacobian_dot(q, qs) @ qs)
        g = f.gravity(q)
        z = ca.DM.zeros(3)
        a_tau = f.inverse_dynamics(q, z, qs) - g
        b_tau = f.inverse_dynamics(q, qs, qss) - g
        # cse: the two inverse dynamics share M(q), the two solves share J(q) (4067 -> 1536 operations)
        fn = ca.Function("path_terms", [x, ps, pss], ca.cse([ca.densify(o) for o in (q, qs, qss, a_tau, b_tau, g)]))
        self.function = compile_functions([fn], "delta_ctrl_path_terms")[0] if model.jit else fn
        self._mapped: dict[int, ca.Function] = {}

    def __call__(self, p: NDArray[np.float64], ps: NDArray[np.float64],
                 pss: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        """The six terms at the rows of p, ps, pss (each (n, 3)), as (n, 3) arrays."""
        n = p.shape[0]
        fn = self._mapped.get(n)
        if fn is None:
            mode = "thread" if n >= PATH_TERMS_THREADED else "serial"
            fn = self._mapped[n] = self.function.map(n, mode, MAP_THREADS)
        return [o.T for o in evaluate_dense(fn, [p, ps, pss])]


#: The path terms of each model (a weak cache: it goes with the model).
_PATH_TERMS: "weakref.WeakKeyDictionary[Any, _PathTerms]" = weakref.WeakKeyDictionary()


def _path_terms(model: Any) -> _PathTerms:
    terms = _PATH_TERMS.get(model)
    if terms is None:
        terms = _PATH_TERMS[model] = _PathTerms(model)
    return terms


#: The (model, path) pairs whose path was checked inside the model's workspace (weak both ways).
_CHECKED: "weakref.WeakKeyDictionary[Any, weakref.WeakSet[CompositePath]]" = weakref.WeakKeyDictionary()


def _check_workspace(path: CompositePath, model: Any) -> None:
    """``path.check_workspace(model)``, once per model and path (both are immutable)."""
    done = _CHECKED.setdefault(model, weakref.WeakSet())
    if path not in done:
        path.check_workspace(model)
        done.add(path)


def _node_terms(path: CompositePath, model: Any, s: NDArray[np.float64], side: str) -> dict[str, NDArray[np.float64]]:
    p, ps, pss = path.evaluate(s, side=side)
    q, qs, qss, a_tau, b_tau, g = _path_terms(model)(p, ps, pss)
    return {"p": p, "ps": ps, "pss": pss, "q": q, "qs": qs, "qss": qss, "a_tau": a_tau, "b_tau": b_tau, "g": g}


def _rows(terms: dict[str, NDArray[np.float64]], limits: Limits, kind: str) -> tuple[NDArray, NDArray, NDArray, list[ConstraintRow]]:
    """(A, B, C, rows) at each grid point of the acceleration and torque limits.

    Each row is filled in place (no list of columns to stack); the entries are the same
    products as written row by row: ``sgn * ps_k``, ``sin(phi) * kappa``, ``tau_max - sgn * G_i``.
    """
    n = terms["p"].shape[0]
    ps, pss = terms["ps"], terms["pss"]
    amax = limits.a_max
    torque = math.isfinite(limits.torque)
    rows: list[ConstraintRow] = []
    if kind == "tangential":
        rows += [ConstraintRow("tangential", sign=1), ConstraintRow("tangential", sign=-1)]
    elif kind == "axis":
        rows += [ConstraintRow("axis", ax, sgn) for ax in "xyz" for sgn in (1, -1)]
    else:
        rows += [ConstraintRow("norm")] * (NORM_POLYGON_VERTICES // 2)
    k = len(rows)
    if torque:
        rows += [ConstraintRow("torque", str(i + 1), sgn) for i in range(3) for sgn in (1, -1)]
    m = len(rows)
    A, B, C = np.empty((n, m)), np.empty((n, m)), np.empty((n, m))
    C[:, :k] = amax
    if kind == "tangential":
        A[:, 0], A[:, 1] = 1.0, -1.0
        B[:, :2] = 0.0
    elif kind == "axis":
        A[:, 0:6:2], A[:, 1:6:2] = ps, -ps
        B[:, 0:6:2], B[:, 1:6:2] = pss, -pss
    else:  # norm: inscribed polygon of the disc u^2 + (kappa x)^2 <= a_max^2, w = kappa x >= 0
        kappa = np.linalg.norm(pss, axis=1)
        K = NORM_POLYGON_VERTICES
        phi = [(2 * j + 1) * math.pi / K for j in range(K // 2)]
        A[:, :k] = np.array([math.cos(f) for f in phi])
        B[:, :k] = kappa[:, None] * np.array([math.sin(f) for f in phi])
        C[:, :k] = amax * math.cos(math.pi / K)
    if torque:
        a_tau, b_tau, g = terms["a_tau"], terms["b_tau"], terms["g"]
        A[:, k::2], A[:, k + 1::2] = a_tau, -a_tau
        B[:, k::2], B[:, k + 1::2] = b_tau, -b_tau
        C[:, k::2], C[:, k + 1::2] = limits.torque - g, limits.torque + g
    return A, B, C, rows


def _x_bounds(terms: dict[str, NDArray[np.float64]], limits: Limits) -> tuple[NDArray, NDArray]:
    """Upper bounds on x = sd^2 from the Cartesian and joint speed limits, and which binds."""
    cand = [limits.v_max**2 / np.sum(terms["ps"] ** 2, axis=1)]
    names = ["speed"]
    if math.isfinite(limits.joint_speed):
        qs2 = np.maximum(terms["qs"] ** 2, 1e-300)
        for i in range(3):
            cand.append(limits.joint_speed**2 / qs2[:, i])
            names.append(f"joint speed {i + 1}")
    cand_a = np.column_stack(cand)
    k = np.argmin(cand_a, axis=1)
    return cand_a[np.arange(k.size), k], np.array(names)[k]


def path_constraints(path: CompositePath, model: Any, limits: Limits, accel_limit: str = "norm",
                     s: ArrayLike | None = None, n: int = 1000,
                     scheme: str = "interpolation") -> PathConstraints:
    """Assemble the limits as linear inequalities in (sdd, sd^2) on a grid of ``path``.

    Parameters
    ----------
    path : CompositePath
        The plate's path.
    model : DeltaModel
        Supplies ik, J, Jdot and the inverse dynamics (evaluated in one batch).
    limits : Limits
        Speed, acceleration, joint speed and torque limits.
    accel_limit : {"norm", "tangential", "axis"}
        How a_max bounds the plate's acceleration.
    s : array_like, optional
        The grid (increasing, from 0 to the length, containing every junction);
        ``path.grid(n)`` when omitted.
    n : int
        Grid size when ``s`` is omitted.
    scheme : {"interpolation", "collocation"}
        Impose the limits of both ends of each interval on its u (default), or of its
        start only.

    Returns
    -------
    PathConstraints
        The rows A u + B x <= C per interval and the bounds on x = sd^2, with typed rows.
    """
    kind = _check_kind(accel_limit)
    if scheme not in ("interpolation", "collocation"):
        raise ConfigError(f"scheme must be 'interpolation' or 'collocation', got {scheme!r}")
    sg = path.grid(n) if s is None else np.asarray(s, dtype=float)
    if sg.ndim != 1 or sg.size < 2 or np.any(np.diff(sg) <= 0):
        raise ConfigError("the grid must be increasing with at least 2 points")
    _check_workspace(path, model)
    right = _node_terms(path, model, sg, "right")
    Ar, Br, Cr, rows = _rows(right, limits, kind)
    x_hi, x_lab = _x_bounds(right, limits)
    # The left-sided terms differ from the right-sided ones at the junctions only (p'' jumps
    # there): every row is a function of its point's terms, so they are evaluated there alone.
    bidx = np.flatnonzero(np.isin(sg, path.breaks[1:-1]))
    left_rows = None
    if bidx.size:
        left = _node_terms(path, model, sg[bidx], "left")
        xl, xl_lab = _x_bounds(left, limits)
        right_binds = x_hi[bidx] <= xl
        x_lab[bidx] = np.where(right_binds, x_lab[bidx], xl_lab)
        x_hi[bidx] = np.minimum(x_hi[bidx], xl)
        left_rows = _rows(left, limits, kind)[:3]
    A, B, C = Ar[:-1], Br[:-1], Cr[:-1]
    if scheme == "interpolation":
        # the rows of point i + 1 (left-sided) imposed on u_i through x_{i+1} = x_i + 2 ds u_i
        n1, m = A.shape
        two_ds = 2.0 * np.diff(sg)[:, None]
        A2, B2, C2 = np.empty((n1, 2 * m)), np.empty((n1, 2 * m)), np.empty((n1, 2 * m))
        A2[:, :m], B2[:, :m], C2[:, :m] = A, B, C
        Al, Bl, Cl = A2[:, m:], B2[:, m:], C2[:, m:]
        Bl[:], Cl[:] = Br[1:], Cr[1:]
        # Al = A(i + 1) + 2 ds B(i + 1), written in place (no temporaries: at N = 4000 these
        # arrays are MB, and the time goes into moving them)
        np.multiply(two_ds, Bl, out=Al)
        np.add(Ar[1:], Al, out=Al)
        if left_rows is not None:
            j = bidx - 1
            Bl[j], Cl[j] = left_rows[1], left_rows[2]
            Al[j] = left_rows[0] + two_ds[j] * left_rows[1]
        A, B, C = A2, B2, C2
        rows = rows + [dataclasses.replace(r, at_end=True) for r in rows]
    stops = np.flatnonzero(np.isin(sg, path.stops))
    return PathConstraints(sg, A, B, C, x_hi, tuple(rows), x_lab, stops, right["g"], right["q"], limits.torque,
                           np.linalg.norm(right["pss"], axis=1), kind, (Ar, Br, Cr))


# ---------------------------------------------------------------------- reachability
#: The numpy references of the kernel's line split (kept under these names for the tests).
_lines = rows_to_lines
_compact = compact_lines


def time_optimal(path: CompositePath, model: Any, limits: Limits, accel_limit: str = "norm", n: int = 1000,
                 *, s: ArrayLike | None = None, scheme: str = "interpolation",
                 constraints: PathConstraints | None = None) -> NodeTiming:
    """Time-optimal parameterisation of ``path`` by reachability analysis (TOPP-RA).

    Backward pass: the controllable sets ``K_i = [lo_i, hi_i]`` of x_i from which the
    next controllable set, and finally rest at the end, can be reached; each is the
    projection on x of the polygon of limits at i intersected with
    ``lo_{i+1} <= x + 2 ds u <= hi_{i+1}``, found exactly from the crossings of the
    polygon's lower and upper lines. Forward pass: from rest, the largest admissible u
    that stays controllable. The plate is at rest at every stop of the path.

    Parameters
    ----------
    path : CompositePath
        The plate's path.
    model : DeltaModel
        The robot's model.
    limits : Limits
        Speed, acceleration, joint speed and torque limits.
    accel_limit : {"norm", "tangential", "axis"}
        Kind of the acceleration limit; ``norm`` (the default) bounds the full
        Cartesian acceleration, centripetal part included.
    n : int
        Grid size (default 1000) when ``s`` is not given.
    s : array_like, optional
        The grid; see :func:`path_constraints`.
    scheme : {"interpolation", "collocation"}
        How interval i's limits are imposed (toppra's two discretisations).
    constraints : PathConstraints, optional
        Pre-assembled constraints (then path, model, limits and grid are not used).

    Returns
    -------
    NodeTiming
        With ``info`` holding the controllable sets, the solve time and the grid.

    Raises
    ------
    InfeasibleLimitsError
        Where the limits cannot be met, with the limits that conflict there.
    """
    t0 = time.perf_counter()
    pc = constraints if constraints is not None else path_constraints(
        path, model, limits, accel_limit, s=s, n=n, scheme=scheme)
    t_assembled = time.perf_counter()
    sg = pc.s
    N = sg.size
    ds2 = 2.0 * np.diff(sg)
    x_scale = float(np.max(pc.x_hi[np.isfinite(pc.x_hi)], initial=1.0))
    kernel = kernel_available()  # (once: it looks for the compiler on PATH)
    r0, r1, l0, l1, xb_hi, xb_lo, bad = split_rows(pc.A, pc.B, pc.C, limits.a_max, x_scale, kernel=kernel)
    if bad.any():
        i = int(np.argmax(bad))
        _fail(pc, i, "a limit is violated whatever the motion", path)
    is_stop = np.zeros(N, dtype=bool)
    is_stop[pc.stops] = True
    tol = 1e-12 * x_scale
    hi, lo, fail = controllable_sets(r0, r1, l0, l1, np.minimum(pc.x_hi[:-1], xb_hi), np.maximum(xb_lo, 0.0),
                                     ds2, is_stop, float(pc.x_hi[-1]), tol, kernel=kernel)
    if fail >= 0:
        _fail(pc, fail, "no admissible speed there leads on to the end of the path", path, lo=lo[fail], hi=hi[fail])
    if lo[0] > tol:
        _fail(pc, 0, "the plate cannot start from rest", path, lo=lo[0], hi=hi[0])
    x = forward_pass(r0, r1, hi, lo, ds2, kernel=kernel)
    t_solved = time.perf_counter()
    info = {
        "grid_points": N, "scheme": scheme, "accel_limit": accel_limit,
        "controllable_hi": hi, "controllable_lo": lo,
        "assembly_time": t_assembled - t0, "solve_time": t_solved - t_assembled,
        "total_time": t_solved - t0,
    }
    return NodeTiming(sg, x, law="optimal", info=info)


def _fail(pc: PathConstraints, i: int, why: str, path: CompositePath, lo: float | None = None, hi: float | None = None) -> None:
    s = pc.s[i]
    p = path.evaluate(np.array([s]))[0][0]
    where = f"s = {s:.6g} m, x = ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m"
    parts = [f"the limits cannot be met at {where}: {why}"]
    if lo is not None and hi is not None:
        parts.append(f"(needs sd^2 >= {lo:.4g} but at most {max(hi, 0):.4g} m^2/s^2 is admissible)")
    # Name the limits in conflict at rest there.
    A, C = pc.A[min(i, pc.A.shape[0] - 1)], pc.C[min(i, pc.C.shape[0] - 1)]
    viol = [pc.labels[j] for j in range(A.size) if A[j] == 0 and C[j] < 0]
    lower = [(C[j] / A[j], pc.labels[j]) for j in range(A.size) if A[j] < 0]
    upper = [(C[j] / A[j], pc.labels[j]) for j in range(A.size) if A[j] > 0]
    if lower and upper:
        lmax, upmin = max(lower), min(upper)
        if lmax[0] > upmin[0]:
            parts.append(f"at rest, '{lmax[1]}' needs sdd >= {lmax[0]:.4g} m/s^2 while '{upmin[1]}' "
                         f"needs sdd <= {upmin[0]:.4g} m/s^2")
    if viol:
        parts.append("violated: " + ", ".join(viol))
    g = pc.gravity[i]
    j = int(np.argmax(np.abs(g)))
    if abs(g[j]) > pc.torque_limit:
        parts.append(f"gravity alone needs |tau_{j + 1}| = {abs(g[j]):.4g} N m > tau_max = "
                     f"{pc.torque_limit:.4g} N m there")
    raise InfeasibleLimitsError("; ".join(parts))


def time_optimal_jerk(path: CompositePath, model: Any, limits: Limits, accel_limit: str = "norm", n: int = 1000,
                      *, pieces_per_second: float = 400.0, optimal: NodeTiming | None = None,
                      constraints: PathConstraints | None = None) -> JerkTiming:
    """Time-optimal law with the path jerk bounded, ``|sddd| <= limits.jerk``.

    Each rest-to-rest section of the path (between stops) is a free-final-time optimal
    control problem with the triple integrator ``d^3 s/dt^3 = j``, j piecewise constant on
    K equal pieces (``K ~ pieces_per_second * T``), integrated exactly; the limits of
    :func:`path_constraints` (collocation form, interpolated linearly in s) hold at every
    knot, and sdd = 0 at rest (the acceleration is continuous). Solved by IPOPT through
    CasADi, started from the time-optimal law stretched by 15 %. The jerk bound holds
    exactly on any sampling (|j| is bounded piece by piece).

    Parameters
    ----------
    path, model, limits, accel_limit, n
        As :func:`time_optimal`; ``limits.jerk`` must be finite.
    pieces_per_second : float
        Density of the jerk pieces (default 400 per second; on a failure of IPOPT the
        section is tried again with half as many).
    optimal : NodeTiming, optional
        The unbounded time-optimal law (computed when omitted).
    constraints : PathConstraints, optional
        Its constraints (computed when omitted).

    Returns
    -------
    JerkTiming
        Piecewise constant jerk, meeting every limit of ``limits`` and the jerk bound.

    Raises
    ------
    ConfigError
        If ``limits.jerk`` is infinite.
    InfeasibleLimitsError
        If IPOPT does not converge on a section.
    """
    if not math.isfinite(limits.jerk):
        raise ConfigError("the optimal-jerk law needs a finite jerk limit ('jerk_limit' of the case)")
    t_start = time.perf_counter()
    pc = constraints if constraints is not None else path_constraints(
        path, model, limits, accel_limit, n=n, scheme="interpolation")
    opt = optimal if optimal is not None else time_optimal(path, model, limits, accel_limit, constraints=pc)
    sg = pc.s
    An, Bn, Cn = pc.node_rows
    sections = []
    stats = []
    for k in range(len(pc.stops) - 1):
        i0, i1 = int(pc.stops[k]), int(pc.stops[k + 1])
        norm_rows = [j for j, row in enumerate(pc.rows[:An.shape[1]]) if row.kind == "norm"]
        others = np.setdiff1d(np.arange(An.shape[1]), norm_rows)
        kap = pc.kappa[i0:i1 + 1] if norm_rows else None
        args = (sg[i0:i1 + 1], An[i0:i1 + 1, others], Bn[i0:i1 + 1, others], Cn[i0:i1 + 1, others],
                pc.x_hi[i0:i1 + 1], kap, opt, float(opt.t[i0]), float(opt.t[i1]), limits)
        try:
            sec = _jerk_section(*args, pieces_per_second, k + 1)
        except InfeasibleLimitsError:
            sec = _jerk_section(*args, 0.5 * pieces_per_second, k + 1)
        sections.append(sec)
        stats.append(sec.pop("stats"))
    info = {"accel_limit": accel_limit, "sections": stats, "optimal_duration": opt.duration,
            "total_time": time.perf_counter() - t_start}
    return JerkTiming(sections, info=info)


def _jerk_section(sg: NDArray, An: NDArray, Bn: NDArray, Cn: NDArray, x_hi: NDArray,
                  kappa: NDArray | None, opt: NodeTiming,
                  ta: float, tb: float, limits: Limits, pps: float, number: int) -> dict[str, Any]:
    """One rest-to-rest section of :func:`time_optimal_jerk`."""
    s0, L = float(sg[0]), float(sg[-1] - sg[0])
    loc = sg - s0
    keep = np.isfinite(Cn).all(axis=0) & (np.abs(An).max(axis=0) + np.abs(Bn).max(axis=0) > 0)
    An, Bn, Cn = An[:, keep], Bn[:, keep], Cn[:, keep]
    m = An.shape[1]
    stretch = 1.15
    T0 = (tb - ta) * stretch
    K = max(20, int(math.ceil(pps * T0)))
    budget = work_limits().solver_seconds
    check_work("solver_seconds", K * JERK_SECONDS_PER_PIECE,
               f"optimal-jerk: section {number} needs {K} jerk pieces ({T0:.4g} s of motion)",
               estimate=f"about {K * JERK_SECONDS_PER_PIECE:.3g} s of IPOPT at {JERK_SECONDS_PER_PIECE:g} s per piece")
    lin = "linear"
    fA = ca.interpolant(f"A{number}", lin, [loc], An.ravel(order="C").tolist())
    fB = ca.interpolant(f"B{number}", lin, [loc], Bn.ravel(order="C").tolist())
    fC = ca.interpolant(f"C{number}", lin, [loc], Cn.ravel(order="C").tolist())
    fX = ca.interpolant(f"X{number}", lin, [loc], np.minimum(x_hi, 1e6).tolist())

    jmax, amax = limits.jerk, limits.a_max
    opti = ca.Opti()
    T = opti.variable()
    S = opti.variable(1, K + 1)
    V = opti.variable(1, K + 1)
    Acn = opti.variable(1, K + 1)  # acceleration / a_max
    Jn = opti.variable(1, K)  # jerk / jerk limit
    Ac, J = amax * Acn, jmax * Jn
    h = T / K
    opti.minimize(T)
    opti.subject_to(S[1:] == S[:-1] + V[:-1] * h + Ac[:-1] * h**2 / 2 + J * h**3 / 6)
    opti.subject_to(V[1:] == V[:-1] + Ac[:-1] * h + J * h**2 / 2)
    opti.subject_to(Acn[1:] == Acn[:-1] + Jn * (h * jmax / amax))
    opti.subject_to(opti.bounded(-1, Jn, 1))
    opti.subject_to([S[0] == 0, V[0] == 0, Acn[0] == 0, S[-1] == L, V[-1] == 0, Acn[-1] == 0])
    opti.subject_to(opti.bounded(0, V, limits.v_max))
    opti.subject_to(opti.bounded(0.2 * T0 / stretch, T, 10 * T0))
    Si, Vi, Ai = S[1:-1], V[1:-1], Ac[1:-1]
    Sc = ca.fmin(ca.fmax(Si, 0), L)
    Ar, Br, Cr = fA.map(K - 1)(Sc), fB.map(K - 1)(Sc), fC.map(K - 1)(Sc)
    opti.subject_to(ca.vec((Ar * ca.repmat(Ai, m, 1) + Br * ca.repmat(Vi**2, m, 1) - Cr) / amax) <= 0)
    opti.subject_to(Vi**2 <= fX.map(K - 1)(Sc))
    if kappa is not None:  # the norm limit, exactly: sdd^2 + kappa^2 sd^4 <= a_max^2
        fK = ca.interpolant(f"kappa{number}", lin, [loc], kappa.tolist())
        opti.subject_to(Acn[1:-1] ** 2 + (fK.map(K - 1)(Sc) * Vi**2 / amax) ** 2 <= 1)

    # Initial guess: the time-optimal law, slowed down by the stretch factor.
    tk = np.linspace(0.0, T0, K + 1)
    s_g, sd_g, sdd_g, _ = opt.sample(ta + tk / stretch)
    opti.set_initial(T, T0)
    opti.set_initial(S, np.clip(s_g - s0, 0, L))
    opti.set_initial(V, sd_g / stretch)
    opti.set_initial(Acn, np.clip(sdd_g / stretch**2 / amax, -1, 1))
    opti.set_initial(Jn, np.clip(np.diff(sdd_g / stretch**2) / (T0 / K) / jmax, -1, 1))
    opti.solver("ipopt", {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
                          "ipopt.max_iter": 3000, "ipopt.tol": 1e-9, "ipopt.max_wall_time": float(budget)})
    t0 = time.perf_counter()
    try:
        sol = run_solver(opti.solve, opti.stats)
    except RuntimeError:
        status = opti.stats().get("return_status", "unknown")
        if status == "Maximum_WallTime_Exceeded":
            raise LimitError(
                f"optimal-jerk: IPOPT on section {number} ran past the limit of {budget:g} solver seconds; "
                f"{LIMIT_OPTIONS['solver_seconds']} raises it (Python: config.use_work_limits(solver_seconds=...))"
            ) from None
        raise InfeasibleLimitsError(
            f"optimal-jerk: IPOPT did not converge on section {number} (s = {s0:.6g} to "
            f"{s0 + L:.6g} m): {status}; the jerk limit {jmax:g} m/s^3 may be too low for the other limits"
        ) from None
    stats = {"section": number, "pieces": K, "iterations": int(opti.stats()["iter_count"]),
             "solve_time": time.perf_counter() - t0, "unbounded_duration": tb - ta}
    Tv = float(sol.value(T))
    stats["duration"] = Tv
    return {"h": Tv / K, "s": s0 + np.asarray(sol.value(S)).ravel(), "v": np.asarray(sol.value(V)).ravel(),
            "a": amax * np.asarray(sol.value(Acn)).ravel(), "j": jmax * np.asarray(sol.value(Jn)).ravel(),
            "stats": stats}
