"""The three control laws of the paper's comparison, as CasADi expressions.

- the nonlinear gains, eq. (13) for K_p(q~) and eq. (14) for K_d(q~dot), each
  diagonal (eqs. (11)-(12)) and applied joint by joint;
- NPD, the nonlinear PD of the paper's ref. [1]: ``tau = K_p(q~) q~ + K_d(q~dot) q~dot``;
- PD-SMC, the paper's ref. [11]: ``tau = K_p0 q~ + K_d0 q~dot + H sw(s)``;
- NPD-SMC, eq. (10): ``tau = K_p(q~) q~ + K_d(q~dot) q~dot + H sw(s)``,

with the errors of the paper, ``q~ = q_d - q`` and ``s = q~dot + lambda q~``, and a
switching function ``sw``: ``sign`` as in (10), ``sat`` with boundary layer phi as the
paper's Remark 5 suggests, or ``tanh`` (s / phi).

Eq. (13) as printed has two branches, ``K_p0 |q~|^(alpha1-1)`` above the threshold delta1
and ``K_p0 delta1^(alpha1-1)`` at or below it, both clipped to [K_pmin, K_pmax]; they are
one expression, ``K_p0 max(|q~|, delta1)^(alpha1-1)`` clipped, which is how it is written
here (the same for (14)). With the paper's alpha1, alpha2 < 1 these gains *grow* as the
error shrinks, the reverse of the paper's Remark 3 (docs/conventions.md, 'Reading of the paper'); they are implemented
as written.

Every law is one CasADi expression of (q~, q~dot, p), with p the parameter vector of
:func:`parameter_vector`, so the same expression serves the simulator, C export and the
figures (:func:`evaluate`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Union

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError
from .gains import Gains

__all__ = [
    "CONTROL_LAWS",
    "SWITCHES",
    "ControllerSpec",
    "parameter_vector",
    "PARAMETER_NAMES",
    "kp_gain",
    "kd_gain",
    "switching",
    "control_torque",
    "tracking_errors",
    "control_function",
    "evaluate",
    "DEFAULT_BOUNDARY_LAYER",
]

Law = Literal["npd", "pd-smc", "npd-smc"]
Switch = Literal["sign", "sat", "tanh"]
Expr = Union[ca.SX, ca.MX, ca.DM]

#: The controllers of the comparison, in the column order of the paper's Tables 2-3.
CONTROL_LAWS: tuple[str, ...] = ("npd", "pd-smc", "npd-smc")
#: Display names as the paper prints them.
LAW_TITLES: dict[str, str] = {"npd": "NPD", "pd-smc": "PD+SMC", "npd-smc": "NPD+SMC"}
#: The switching functions.
SWITCHES: tuple[str, ...] = ("sign", "sat", "tanh")

#: Default boundary layer phi of ``sat`` and ``tanh`` [rad/s], in units of s. Inside the
#: layer the switching term acts as a gain H/phi on s; sampled at T with a one-sample
#: delay that loop needs H T / (phi lambda_min(M)) well below 1: 0.4 with the paper's
#: H = 2 N m, T = 1 ms and lambda_min(M) ~ 4.9e-3 kg m^2 (a thinner layer, e.g. 0.05,
#: chatters inside the layer just as sign does).
DEFAULT_BOUNDARY_LAYER = 1.0

#: Order of the entries of the parameter vector p.
PARAMETER_NAMES: tuple[str, ...] = (
    "kp0", "kd0", "kp_min", "kp_max", "kd_min", "kd_max",
    "lam", "alpha1", "alpha2", "delta1", "delta2", "h", "phi",
)


@dataclass(frozen=True)
class ControllerSpec:
    """Which law and which switching function.

    Raises :class:`~delta_ctrl.errors.ConfigError` on an unknown law or switch, or a
    boundary layer that is not > 0.
    """

    law: str = "npd-smc"
    """``"npd"``, ``"pd-smc"`` or ``"npd-smc"``."""
    switch: str = "sign"
    """``"sign"`` (the paper's), ``"sat"`` or ``"tanh"``."""
    boundary_layer: float = DEFAULT_BOUNDARY_LAYER
    """phi [rad/s]: width of the boundary layer of ``sat`` and ``tanh``."""

    def __post_init__(self) -> None:
        if self.law not in CONTROL_LAWS:
            raise ConfigError(f"unknown control law {self.law!r} (known: {', '.join(CONTROL_LAWS)})")
        if self.switch not in SWITCHES:
            raise ConfigError(f"unknown switching function {self.switch!r} (known: {', '.join(SWITCHES)})")
        if not (np.isfinite(self.boundary_layer) and self.boundary_layer > 0):
            raise ConfigError(f"boundary layer phi must be > 0, got {self.boundary_layer!r}")

    @property
    def title(self) -> str:
        """The law's name as the paper prints it."""
        return LAW_TITLES[self.law]


def parameter_vector(gains: Gains, boundary_layer: float = DEFAULT_BOUNDARY_LAYER) -> NDArray[np.float64]:
    """The gains and phi as the vector p of the CasADi laws, in :data:`PARAMETER_NAMES` order.

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).
    boundary_layer : float, optional
        phi [rad/s] of sat and tanh, the last entry of p.

    Returns
    -------
    ndarray
        Shape (13,): the gains in :data:`PARAMETER_NAMES` order (SI units), then phi.
    """
    return np.array([getattr(gains, k) for k in PARAMETER_NAMES[:-1]] + [float(boundary_layer)])


def _p(p: Expr, name: str) -> Expr:
    return p[PARAMETER_NAMES.index(name)]


def kp_gain(e: Expr, p: Expr) -> Expr:
    """Nonlinear proportional gain K_p(q~), eq. (13), elementwise [N m/rad].

    ``K_p0 max(|q~_i|, delta1)^(alpha1 - 1)``, clipped to [K_pmin, K_pmax].

    Parameters
    ----------
    e : Expr
        Position error q~ [rad], a CasADi column (or DM).
    p : Expr
        The parameter vector (:func:`parameter_vector`).

    Returns
    -------
    Expr
        K_p(q~) [N m/rad], the shape of ``e``.
    """
    raw = _p(p, "kp0") * ca.power(ca.fmax(ca.fabs(e), _p(p, "delta1")), _p(p, "alpha1") - 1.0)
    return ca.fmin(ca.fmax(raw, _p(p, "kp_min")), _p(p, "kp_max"))


def kd_gain(ed: Expr, p: Expr) -> Expr:
    """Nonlinear derivative gain K_d(q~dot), eq. (14), elementwise [N m s/rad].

    ``K_d0 max(|q~dot_i|, delta2)^(alpha2 - 1)``, clipped to [K_dmin, K_dmax].

    Parameters
    ----------
    ed : Expr
        Rate error q~dot [rad/s], a CasADi column (or DM).
    p : Expr
        The parameter vector (:func:`parameter_vector`).

    Returns
    -------
    Expr
        K_d(q~dot) [N m s/rad], the shape of ``ed``.
    """
    raw = _p(p, "kd0") * ca.power(ca.fmax(ca.fabs(ed), _p(p, "delta2")), _p(p, "alpha2") - 1.0)
    return ca.fmin(ca.fmax(raw, _p(p, "kd_min")), _p(p, "kd_max"))


def switching(s: Expr, switch: str, phi: Expr) -> Expr:
    """The switching function of the sliding-mode term: sign, sat(s/phi) or tanh(s/phi).

    Parameters
    ----------
    s : Expr
        The sliding variable s = q~dot + lambda q~ [rad/s].
    switch : str
        ``"sign"``, ``"sat"`` or ``"tanh"``.
    phi : Expr
        Boundary layer phi [rad/s] of sat and tanh (unused by sign).

    Returns
    -------
    Expr
        Values in [-1, 1], the shape of ``s``.
    """
    if switch == "sign":
        return ca.sign(s)
    if switch == "sat":
        return ca.fmin(ca.fmax(s / phi, -1.0), 1.0)
    if switch == "tanh":
        return ca.tanh(s / phi)
    raise ConfigError(f"unknown switching function {switch!r} (known: {', '.join(SWITCHES)})")


def tracking_errors(q_d: Expr, q_m: Expr, qd_d: Expr, v: Expr) -> tuple[Expr, Expr]:
    """The errors the laws act on: ``q~ = q_d - q_m`` and ``q~dot = qd_d - v`` (the paper's q~, eq. (10)).

    The controller sees the measured angle and the velocity estimate, not the true state:
    the simulator passes the encoder reading and the filtered difference, the exported C
    law whatever the robot's firmware measures.

    Parameters
    ----------
    q_d, q_m : casadi expression, shape (n, 1)
        Desired and measured joint angles [rad].
    qd_d, v : casadi expression, shape (n, 1)
        Desired joint rates and the velocity estimate [rad/s].

    Returns
    -------
    tuple of casadi expression
        ``(q~, q~dot)``: the position error [rad] and the rate error [rad/s].
    """
    return q_d - q_m, qd_d - v


def control_torque(spec: ControllerSpec, e: Expr, ed: Expr, p: Expr) -> Expr:
    """The joint torque of law ``spec.law`` [N m] for errors q~ = e, q~dot = ed.

    Parameters
    ----------
    spec : ControllerSpec
        The law and the switching function.
    e, ed : casadi expression, shape (n, 1)
        Position error q~ = q_d - q [rad] and rate error q~dot [rad/s].
    p : casadi expression, shape (13, 1)
        The parameter vector (:func:`parameter_vector`).

    Returns
    -------
    casadi expression, shape (n, 1)
        NPD: ``K_p(q~) q~ + K_d(q~dot) q~dot``; PD-SMC: ``K_p0 q~ + K_d0 q~dot + H sw(s)``;
        NPD-SMC, eq. (10): ``K_p(q~) q~ + K_d(q~dot) q~dot + H sw(s)``.
    """
    if spec.law == "pd-smc":
        pd = _p(p, "kp0") * e + _p(p, "kd0") * ed
    else:
        pd = kp_gain(e, p) * e + kd_gain(ed, p) * ed
    if spec.law == "npd":
        return pd
    s = ed + _p(p, "lam") * e
    return pd + _p(p, "h") * switching(s, spec.switch, _p(p, "phi"))


def control_function(spec: ControllerSpec, n: int = 3) -> ca.Function:
    """``tau = f(e, ed, p)`` as a ``casadi.Function`` (SX), e.g. for C code generation.

    Parameters
    ----------
    spec : ControllerSpec
        The law and its switching function.
    n : int, optional
        Number of joints (default 3).

    Returns
    -------
    casadi.Function
        ``tau_<law>_<switch>``: inputs ``e``, ``ed`` (n,) and ``p`` (13,), output ``tau`` (n,) [N m].
    """
    e = ca.SX.sym("e", n)
    ed = ca.SX.sym("ed", n)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    return ca.Function(
        f"tau_{spec.law.replace('-', '_')}_{spec.switch}", [e, ed, p],
        [control_torque(spec, e, ed, p)], ["e", "ed", "p"], ["tau"],
    )


def evaluate(
    what: str, gains: Gains, x: ArrayLike, y: ArrayLike | None = None,
    *, spec: ControllerSpec | None = None,
) -> NDArray[np.float64]:
    """Evaluate a gain law or a control law numerically, elementwise over arrays.

    Parameters
    ----------
    what : {"kp", "kd", "tau"}
        K_p(x) of (13), K_d(x) of (14), or the torque of ``spec`` for e = x, ed = y.
    gains : Gains
        The gains of the laws (10)-(14).
    x, y : array_like
        Errors (any shape; ``y`` only for ``"tau"``).
    spec : ControllerSpec, optional
        The law for ``"tau"`` (default NPD-SMC with sign).

    Returns
    -------
    ndarray
        Same shape as ``x``.
    """
    xa = np.asarray(x, dtype=float)
    spec = spec or ControllerSpec()
    p = ca.DM(parameter_vector(gains, spec.boundary_layer))
    X = ca.DM(xa.reshape(-1, 1))
    if what == "kp":
        out = kp_gain(X, p)
    elif what == "kd":
        out = kd_gain(X, p)
    elif what == "tau":
        if y is None:
            raise ValueError("evaluate('tau', ...) needs the rate error y")
        out = control_torque(spec, X, ca.DM(np.asarray(y, dtype=float).reshape(-1, 1)), p)
    else:
        raise ValueError(f"unknown quantity {what!r}: 'kp', 'kd' or 'tau'")
    return np.asarray(out.full()).reshape(xa.shape)
