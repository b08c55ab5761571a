"""Sampled-data linear analysis of the control loop, with python-control.

The paper's theorem (section 3.2, conditions (15)-(17)) is continuous-time; its controllers
ran as C at 1 kHz (section 4). This module asks how much the sampling, the computation delay
and the velocity filter eat into stability, in the usual linear terms, at chosen
configurations of the robot.

**Plant**, eq. (1) of the simulated (true) robot of a :class:`~delta_ctrl.plant.PlantSpec`,
linearised at an operating point (q0, qd0, qdd0) with the time frozen::

    M(q0) dq'' + D dq' + K dq = dtau,   K = d ID / dq,   D = d ID / dqd + b 1,

with ``ID(q, qd, qdd) = M qdd + C qd + G`` the model's inverse dynamics (one definition:
:attr:`~delta_ctrl.model.ModelFunctions.inverse_dynamics`, differentiated by CasADi) and
b the viscous friction. At rest K is the gravity stiffness dG/dq. Left out, because they
have no small-signal linearisation or are inactive for small signals: the smoothed
Coulomb friction (a friction model, not a dynamic the loop can rely on), the encoder's
quantisation, the torque saturation and the external disturbance.

**Controller**, the linear part of eqs. (10)-(14) at small errors: the Jacobians of the
one law expression (:func:`delta_ctrl.controllers.control_torque`) at q~ = q~dot = 0, i.e.
K_p = clip(K_p0 delta1^(alpha1 - 1)) and K_d = clip(K_d0 delta2^(alpha2 - 1)) of (13)-(14)
for NPD and NPD-SMC, K_p0 and K_d0 for PD-SMC. The switching term ``H sw(s)`` is
**excluded** by default (``switching="excluded"``): ``sign`` is a relay, whose describing
function 4H/(pi a) depends on the amplitude a, and has no linearisation at s = 0. With
``switching="linearised"`` the ``sat`` and ``tanh`` terms are kept through their exact
small-signal gain H/phi on s = q~dot + lambda q~ (inside the boundary layer).

**Loop**, as :class:`~delta_ctrl.simulate.Simulator` implements it: the plant is
discretised with a zero-order hold at the control period T (``control.c2d``); the torque
computed at sample k is applied d samples later (the computation delay, d shift-register
states); the velocity estimate is the true velocity for ideal sensors, else the filtered
difference ``v_k = a v_(k-1) + (1 - a) (q_k - q_(k-1)) / T`` with ``a = exp(-2 pi f_c T)``
(:meth:`PlantSpec.filter_coefficient`; a = 0 is the plain difference), whose states are
(v_(k-1), q_(k-1)).

**Results** per operating point: the closed-loop poles (z-plane) with their natural
frequency and damping (``control.damp`` convention, s = ln z / T), the spectral radius,
per joint the gain, phase, stability (disk) and delay margins of the loop broken at that
joint's torque with the other two closed (``control.stability_margins`` on the frequency
response up to the Nyquist frequency), the largest control period T_max at which the loop
is still stable (the first loss of stability as T grows from the nominal period; the delay
stays one sample of the new period and the filter coefficient follows T), and the largest
computation delay, in whole samples (exact, from the spectral radius) and in seconds
(present delay plus the smallest delay margin). The **worst point** is the one with the
smallest delay margin.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controllers import PARAMETER_NAMES, ControllerSpec, control_torque, parameter_vector
from .errors import ConfigError
from .gains import Gains
from .model import DeltaModel
from .plant import PlantSpec, filter_coefficient

__all__ = [
    "SWITCHING_MODES",
    "POINT_KINDS",
    "LinearGains",
    "LinearPlant",
    "SensorChain",
    "SampledLoop",
    "JointMargins",
    "PointResult",
    "LinearAnalysis",
    "linear_gains",
    "linearise_plant",
    "build_loop",
    "joint_margins",
    "joint_responses",
    "margins_from_response",
    "frequency_grid",
    "largest_stable_period",
    "largest_stable_delay",
    "analyse_point",
    "workspace_corners",
    "operating_points",
    "analyse",
]

#: How the switching term H sw(s) enters the linear loop.
SWITCHING_MODES: tuple[str, ...] = ("excluded", "linearised")
#: The kinds of operating points :func:`operating_points` can produce.
POINT_KINDS: tuple[str, ...] = ("home", "corners", "argmax", "trajectory")
#: Frequencies of the margin computation per loop (log-spaced up to the Nyquist frequency).
FREQUENCY_POINTS = 500
#: Largest control period searched [s] and the relative resolution of its bisection.
PERIOD_SEARCH_LIMIT = 1.0
PERIOD_RTOL = 1e-3
#: Largest computation delay searched [samples].
DELAY_SEARCH_LIMIT = 200
#: Trajectory samples analysed along a case's motion.
TRAJECTORY_POINTS = 20


# ---------------------------------------------------------------------------- pieces
def single_blas_thread() -> Any:
    """Context manager: BLAS on one thread. The loops here are 6-20 states; on a busy machine
    a multi-threaded BLAS makes such small products and ``expm`` a thousand times slower
    (measured: 16 ms instead of 15 us for a 9 x 9 ``expm`` with 2 cores under load)."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1, user_api="blas")


@dataclass(frozen=True)
class LinearGains:
    """The controller's linear part: ``dtau_c = Kp de + Kd de_dot`` at small errors.

    ``kp`` and ``kd`` are the Jacobians of the law w.r.t. q~ and q~dot (n x n, diagonal
    for the paper's laws) [N m/rad], [N m s/rad].
    """

    kp: NDArray[np.float64]
    kd: NDArray[np.float64]
    law: str
    switching: str

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.kp.shape[0])

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            The law, the switching mode and the diagonal of Kp [N m/rad] and Kd [N m s/rad].
        """
        kp, kd = np.diag(self.kp), np.diag(self.kd)
        sw = ("switching term excluded" if self.switching == "excluded"
              else "switching term linearised (H/phi inside the boundary layer)")
        return f"{self.law}: K_p = {_fmt_gain(kp)} N m/rad, K_d = {_fmt_gain(kd)} N m s/rad ({sw})"


def _fmt_gain(v: NDArray[np.float64]) -> str:
    return f"{v[0]:.4g}" if np.allclose(v, v[0]) else "(" + ", ".join(f"{x:.4g}" for x in v) + ")"


def linear_gains(gains: Gains, spec: ControllerSpec | None = None, switching: str = "excluded",
                 n: int = 3) -> LinearGains:
    """The small-error linear part of a law: Jacobians of eq. (10)-(14) at q~ = q~dot = 0.

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).
    spec : ControllerSpec, optional
        The law and switch (default NPD-SMC with sign).
    switching : {"excluded", "linearised"}
        ``"excluded"`` sets H = 0 in the law's parameter vector; ``"linearised"`` keeps
        ``sat``/``tanh`` (gain H/phi on s at s = 0).
    n : int
        Number of joints.

    Returns
    -------
    LinearGains
        Kp = d tau / d q~ [N m/rad] and Kd = d tau / d q~dot [N m s/rad], each (n, n).

    Raises
    ------
    ConfigError
        On an unknown mode, or ``"linearised"`` with ``sign`` (a relay has no linearisation).
    """
    spec = spec or ControllerSpec()
    if switching not in SWITCHING_MODES:
        raise ConfigError(f"unknown switching mode {switching!r} (known: {', '.join(SWITCHING_MODES)})")
    if switching == "linearised" and spec.law != "npd" and spec.switch == "sign":
        raise ConfigError("switching 'linearised' needs switch 'sat' or 'tanh': sign is a relay with no "
                          "linearisation at s = 0 (its describing function 4H/(pi a) depends on the amplitude)")
    p = parameter_vector(gains, spec.boundary_layer)
    if switching == "excluded":
        p[PARAMETER_NAMES.index("h")] = 0.0
    e, ed = ca.SX.sym("e", n), ca.SX.sym("ed", n)
    tau = control_torque(spec, e, ed, ca.DM(p))
    jac = ca.Function("law_jacobians", [e, ed], [ca.jacobian(tau, e), ca.jacobian(tau, ed)])
    kp, kd = jac(np.zeros(n), np.zeros(n))
    return LinearGains(np.array(kp, dtype=float), np.array(kd, dtype=float), spec.law, switching)


@dataclass(frozen=True)
class LinearPlant:
    """``M dq'' + D dq' + K dq = dtau``: the plant linearised at an operating point."""

    M: NDArray[np.float64]
    """Mass matrix M(q0) [kg m^2]."""
    D: NDArray[np.float64]
    """Damping d ID / d qd + b 1 [N m s/rad]."""
    K: NDArray[np.float64]
    """Stiffness d ID / d q [N m/rad] (gravity stiffness at rest)."""

    @property
    def n(self) -> int:
        """Number of joints."""
        return int(self.M.shape[0])

    def state_space(self) -> Any:
        """The continuous plant as ``control.StateSpace``: input tau, outputs (q, qd), states (q, qd).

        Returns
        -------
        Any
            A continuous ``control.StateSpace`` with 2n states, n inputs [N m] and 2n outputs [rad, rad/s].
        """
        import control as ct

        n = self.n
        Minv = np.linalg.inv(self.M)
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ self.K, -Minv @ self.D]])
        B = np.vstack([np.zeros((n, n)), Minv])
        return ct.ss(A, B, np.eye(2 * n), np.zeros((2 * n, n)))


@lru_cache(maxsize=8)
def _inverse_dynamics_jacobians(model: DeltaModel) -> ca.Function:
    f = model.functions.inverse_dynamics
    q, qd, qdd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3), ca.SX.sym("qdd", 3)
    tau = f(q, qd, qdd)
    return ca.Function("id_jacobians", [q, qd, qdd],
                       [model.functions.mass_matrix(q), ca.jacobian(tau, qd), ca.jacobian(tau, q)])


@lru_cache(maxsize=8)
def _true_model(params: Any) -> DeltaModel:
    return DeltaModel(params, jit=False)


def linearise_plant(model: DeltaModel, plant: PlantSpec, q: ArrayLike, qd: ArrayLike | None = None,
                    qdd: ArrayLike | None = None) -> LinearPlant:
    """The true robot of ``plant`` linearised at (q, qd, qdd), viscous friction included.

    Parameters
    ----------
    model : DeltaModel
        The nominal model (the plant's true robot is derived from its parameters).
    plant : PlantSpec
        The simulated plant (a preset or a realisation).
    q, qd, qdd : array_like, shape (3,)
        The operating point [rad], [rad/s], [rad/s^2] (qd, qdd default 0).

    Returns
    -------
    LinearPlant
        M [kg m^2], the stiffness K = d tau / d q [N m/rad] and damping D = d tau / d qd [N m s/rad] at the point.

    Raises
    ------
    WorkspaceError
        If q is unreachable or near a singularity.
    """
    q = model.check_q(q)
    qd = np.zeros(3) if qd is None else np.asarray(qd, dtype=float)
    qdd = np.zeros(3) if qdd is None else np.asarray(qdd, dtype=float)
    true = _true_model(plant.true_params(model.params))
    M, D, K = (np.array(a, dtype=float) for a in _inverse_dynamics_jacobians(true)(q, qd, qdd))
    return LinearPlant(M, D + plant.viscous_friction * np.eye(3), K)


@dataclass(frozen=True)
class SensorChain:
    """What stands between the plant and the law: velocity estimate and computation delay."""

    delay_samples: int = 0
    """Computation delay d [samples]: the torque of sample k is applied from k + d on."""
    velocity: str = "true"
    """``"true"`` (ideal sensors: the true velocity) or ``"filtered"`` (filtered difference)."""
    filter_hz: float = 0.0
    """f_c [Hz] of the first-order filter of the difference (0: the plain difference)."""

    def __post_init__(self) -> None:
        if int(self.delay_samples) != self.delay_samples or self.delay_samples < 0:
            raise ConfigError(f"delay must be a whole number of samples >= 0, got {self.delay_samples!r}")
        if self.velocity not in ("true", "filtered"):
            raise ConfigError(f"velocity must be 'true' or 'filtered', got {self.velocity!r}")
        if not (math.isfinite(self.filter_hz) and self.filter_hz >= 0):
            raise ConfigError(f"filter cut-off must be >= 0 Hz, got {self.filter_hz!r}")

    @classmethod
    def from_plant(cls, plant: PlantSpec) -> "SensorChain":
        """The chain the simulator builds for ``plant``.

        Parameters
        ----------
        plant : PlantSpec
            The simulated plant (a preset or a realisation).

        Returns
        -------
        SensorChain
            Its encoder resolution, velocity filter cut-off and delay.
        """
        return cls(plant.delay_samples, "true" if plant.ideal_sensors else "filtered", plant.velocity_filter_hz)

    def coefficient(self, dt: float) -> float:
        """a = exp(-2 pi f_c T) (0 without filter): :func:`delta_ctrl.plant.filter_coefficient`.

        Parameters
        ----------
        dt : float
            Sampling period [s].

        Returns
        -------
        float
            The filter coefficient a in [0, 1) at period ``dt``.
        """
        return filter_coefficient(self.filter_hz, dt)

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            E.g. ``"filtered difference (f_c 200 Hz), computation delay 1 sample(s)"``.
        """
        v = ("true velocity" if self.velocity == "true" else
             f"filtered difference (f_c {self.filter_hz:g} Hz)" if self.filter_hz else "plain difference")
        return f"{v}, computation delay {self.delay_samples} sample(s)"


@dataclass(frozen=True)
class SampledLoop:
    """The discrete loop at one operating point, as ``control.StateSpace`` blocks.

    Signal flow: ``tau_c -> delay -> plant (ZOH) -> (q, qd) -> feedback -> y``, and the law
    computes ``tau_c = Kp r + Kd r_dot - y`` for the reference r.
    """

    dt: float
    plant: Any
    """Discrete plant (ZOH): applied torque -> (q, qd)."""
    feedback_part: Any
    """The law's feedback part: (q, qd) -> ``Kp q + Kd v`` (v the velocity estimate)."""
    delay: Any
    """The delay: tau_c -> applied torque (a static identity for d = 0)."""
    gains: LinearGains
    chain: SensorChain

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.gains.n

    def open_loop(self) -> Any:
        """The return ratio L(z) at the torque (n x n): the loop is ``tau_c = -L tau_c``.

        Returns
        -------
        Any
            A discrete ``control.StateSpace`` (period T) with n inputs and n outputs [N m].
        """
        import control as ct

        return ct.series(self.delay, self.plant, self.feedback_part)

    def closed_loop(self) -> Any:
        """The closed loop from the torque command ``Kp r + Kd r_dot`` to (q, qd).

        Returns
        -------
        Any
            A discrete ``control.StateSpace``: n inputs [N m], 2n outputs (q [rad], qd [rad/s]).
        """
        import control as ct

        return ct.feedback(ct.series(self.delay, self.plant), self.feedback_part, sign=-1)

    def reference_response(self) -> Any:
        """The closed loop from a set-point reference r (r_dot = 0) to q.

        Returns
        -------
        Any
            A discrete ``control.StateSpace`` from r [rad] to q [rad], n x n (unit DC gain when the loop tracks).
        """
        cl = self.closed_loop()
        return cl[list(range(self.n)), list(range(self.n))] * self.gains.kp

    def joint_loop(self, i: int) -> Any:
        """SISO loop broken at joint ``i``'s torque, the other joints' loops closed.

        Parameters
        ----------
        i : int
            The joint, 0 to n - 1.

        Returns
        -------
        Any
            A discrete SISO ``control.StateSpace``, the return ratio at that torque.
        """
        import control as ct

        others = np.eye(self.n)
        others[i, i] = 0.0
        return ct.feedback(self.open_loop(), others, sign=-1)[i, i]

    def poles(self) -> NDArray[np.complex128]:
        """The closed-loop poles (z-plane).

        Returns
        -------
        ndarray
            Complex, one per state of the closed loop.
        """
        return np.asarray(self.closed_loop().poles())

    def spectral_radius(self) -> float:
        """max |z| of the closed-loop poles (< 1: stable).

        Returns
        -------
        float
            The largest pole modulus.
        """
        return float(np.max(np.abs(self.poles())))


def build_loop(plant: LinearPlant, gains: LinearGains, chain: SensorChain, dt: float) -> SampledLoop:
    """The sampled loop: ZOH plant, velocity estimate, law's linear part, delay states.

    Parameters
    ----------
    plant : LinearPlant
        The robot linearised at the operating point.
    gains : LinearGains
        The law's linear part.
    chain : SensorChain
        Encoder, velocity estimate and computation delay.
    dt : float
        Control period T [s].

    Returns
    -------
    SampledLoop
        The discrete loop at period ``dt``.

    Raises
    ------
    ConfigError
        If ``dt`` is not > 0 or the sizes differ.
    """
    import control as ct

    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"control period must be > 0, got {dt!r} s")
    n = plant.n
    if gains.n != n:
        raise ConfigError(f"gains for {gains.n} joints, plant with {n}")
    Pd = ct.c2d(plant.state_space(), dt, method="zoh")
    Kp, Kd, Z, I = gains.kp, gains.kd, np.zeros((n, n)), np.eye(n)
    if chain.velocity == "true":
        fb = ct.ss([], [], [], np.hstack([Kp, Kd]), dt)
    else:
        a = chain.coefficient(dt)
        c = (1.0 - a) / dt
        # states (v_(k-1), q_(k-1)); v_k = a v_(k-1) + c (q_k - q_(k-1))
        A = np.block([[a * I, -c * I], [Z, Z]])
        B = np.block([[c * I, Z], [I, Z]])
        C = np.hstack([a * Kd, -c * Kd])
        D = np.hstack([Kp + c * Kd, Z])
        fb = ct.ss(A, B, C, D, dt)
    d = int(chain.delay_samples)
    if d == 0:
        delay = ct.ss([], [], [], I, dt)
    else:
        A = np.kron(np.eye(d, k=-1), I)  # x_(j+1)' = x_j: a shift register of d torque vectors
        B = np.vstack([I] + [Z] * (d - 1))
        C = np.hstack([Z] * (d - 1) + [I])
        delay = ct.ss(A, B, C, np.zeros((n, n)), dt)
    return SampledLoop(dt, Pd, fb, delay, gains, chain)


# ---------------------------------------------------------------------------- margins
@dataclass(frozen=True)
class JointMargins:
    """Margins of the loop broken at one joint (the others closed).

    ``gain_margin`` is the factor by which that loop's gain can grow before instability
    (the smallest crossing of -180 deg with gain margin > 1; inf if none);
    ``gain_margin_lower`` the factor it can shrink to (the largest below 1; 0 if none,
    as at an undamped resonance of the open loop); ``phase_margin`` [deg] the smallest
    in magnitude over the gain crossovers; ``stability_margin`` the smallest distance of
    the Nyquist curve to -1; ``delay_margin`` [s] the smallest ``phase margin / crossover
    frequency`` over the crossovers, the extra delay the loop tolerates.
    """

    joint: int
    gain_margin: float
    gain_margin_lower: float
    phase_margin: float
    stability_margin: float
    phase_crossover: float
    gain_crossover: float
    delay_margin: float

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON (inf as None).

        Returns
        -------
        dict[str, Any]
            The fields: joint (from 0), gain margins (upper, lower), phase margin [deg], stability margin, crossovers [rad/s], delay margin [s].
        """
        return {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                for k, v in self.__dict__.items()}


def frequency_grid(dt: float, n: int = FREQUENCY_POINTS, low: float = 1e-2) -> NDArray[np.float64]:
    """Log-spaced frequencies [rad/s] from ``low`` to just below the Nyquist frequency pi/T.

    Parameters
    ----------
    dt : float
        Sampling period [s].
    n : int, optional
        Number of frequencies.
    low : float, optional
        Lowest frequency [rad/s].

    Returns
    -------
    ndarray
        Shape (n,), increasing [rad/s].
    """
    return np.logspace(math.log10(low), math.log10(0.9999 * math.pi / dt), n)


def joint_responses(loop: SampledLoop, omega: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Frequency responses of the joint loops, shape (n, len(omega)).

    ``L_i = [(1 + L E_i)^-1 L]_ii`` with ``E_i`` the identity without its i-th 1, from one
    frequency response of the MIMO return ratio L: the same as
    :meth:`SampledLoop.joint_loop` (the tests check it), without three state-space
    feedbacks.

    Parameters
    ----------
    loop : SampledLoop
        The sampled loop.
    omega : ndarray
        Frequencies [rad/s], below the Nyquist frequency pi/T.

    Returns
    -------
    ndarray
        Complex, shape (n, len(omega)): L_i(e^{j omega T}) of each joint loop.
    """
    Lw = np.moveaxis(np.asarray(loop.open_loop().frequency_response(omega).frdata), -1, 0)  # (w, n, n)
    n = loop.n
    out = np.empty((n, len(omega)), dtype=complex)
    for i in range(n):
        E = np.eye(n)
        E[i, i] = 0.0
        out[i] = np.linalg.solve(np.eye(n) + Lw @ E, Lw)[:, i, i]
    return out


def margins_from_response(resp: ArrayLike, omega: ArrayLike, nyquist: complex | None = None,
                          joint: int = 0) -> JointMargins:
    """``control.stability_margins`` of one loop from its frequency response.

    Parameters
    ----------
    resp : array_like of complex
        L(e^(j w T)) on ``omega``.
    omega : array_like
        Increasing frequencies [rad/s] below the Nyquist frequency.
    nyquist : complex, optional
        L(-1), the response at the Nyquist frequency itself; real for a real system, and a
        phase crossover when negative (the grid, below pi/T, cannot see it).
    joint : int
        Index stored in the result.

    Returns
    -------
    JointMargins
        Gain, phase, delay and stability margins with their crossover frequencies.
    """
    import control as ct

    L = np.asarray(resp, dtype=complex)
    w = np.asarray(omega, dtype=float)
    mag, phase = np.abs(L), np.degrees(np.angle(L))
    gm, pm, sm, wpc, wgc, _ = ct.stability_margins((mag, phase, w), returnall=True)
    gm, pm, wpc, wgc = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (gm, pm, wpc, wgc))
    if nyquist is not None and np.real(nyquist) < 0 and abs(np.imag(nyquist)) <= 1e-9 * abs(nyquist):
        gm = np.append(gm, 1.0 / abs(nyquist))
        wpc = np.append(wpc, math.pi / _dt_of(w))
    up = gm > 1.0
    k_up = int(np.argmin(np.where(up, gm, np.inf))) if up.any() else -1
    lower = float(np.max(gm[~up])) if (~up).any() else 0.0
    if pm.size:
        lag = np.remainder(pm, 360.0)  # phase that an extra delay may add before -180 is reached
        dms = np.radians(lag) / wgc
        k_pm = int(np.argmin(np.abs(pm)))
        pm_min, w_gc, dm = float(pm[k_pm]), float(wgc[k_pm]), float(np.min(dms))
    else:
        pm_min, w_gc, dm = math.inf, math.nan, math.inf
    # python-control reports interior minima of |1 + L| only; the grid's ends count too
    sm_min = float(min(np.min(np.abs(1.0 + L)), np.min(sm) if np.size(sm) else math.inf))
    return JointMargins(joint, float(gm[k_up]) if k_up >= 0 else math.inf, lower, pm_min, sm_min,
                        float(wpc[k_up]) if k_up >= 0 else math.nan, w_gc, dm)


def _dt_of(omega: NDArray[np.float64]) -> float:
    """The period whose Nyquist frequency closes a :func:`frequency_grid`."""
    return math.pi * 0.9999 / float(omega[-1])


def joint_margins(loop: SampledLoop, omega: NDArray[np.float64] | None = None) -> tuple[JointMargins, ...]:
    """The margins of each joint loop (broken at that joint's torque, the others closed).

    Computed by python-control's ``stability_margins`` from the frequency response on
    ``omega`` (default :func:`frequency_grid`; its ``frd`` method: the polynomial method
    is inaccurate for these loops, whose double poles lie near z = 1), plus the phase
    crossover at the Nyquist frequency when L(-1) < 0.

    Parameters
    ----------
    loop : SampledLoop
        The sampled loop.
    omega : ndarray, optional
        Frequencies [rad/s] of the responses (default :func:`frequency_grid` of the loop's period).

    Returns
    -------
    tuple of JointMargins
        One per joint, in order.
    """
    w = frequency_grid(loop.dt) if omega is None else np.asarray(omega, dtype=float)
    if abs(_dt_of(w) - loop.dt) > 1e-9 * loop.dt:
        raise ConfigError("frequency grid and loop period differ: build it with frequency_grid(dt)")
    resp = joint_responses(loop, w)
    nyq = joint_responses(loop, np.array([math.pi / loop.dt]))[:, 0]
    return tuple(margins_from_response(resp[i], w, nyq[i].real + 0j if abs(nyq[i].imag) <= 1e-9 * abs(nyq[i])
                                       else nyq[i], joint=i) for i in range(loop.n))


def _stable(plant: LinearPlant, gains: LinearGains, chain: SensorChain, dt: float) -> bool:
    return build_loop(plant, gains, chain, dt).spectral_radius() < 1.0


def largest_stable_period(plant: LinearPlant, gains: LinearGains, chain: SensorChain, dt: float,
                          *, limit: float = PERIOD_SEARCH_LIMIT, rtol: float = PERIOD_RTOL) -> float:
    """The largest control period T [s] at which the loop is stable, searched from ``dt`` up.

    The period is raised by factors 1.25 until the loop is unstable, then bisected to
    ``rtol``; the delay stays ``chain.delay_samples`` samples of the new period and the
    filter coefficient follows it. If the loop is unstable at ``dt`` already, the search
    goes down instead (the largest stable period below ``dt``; 0 if none above dt/1000).

    Parameters
    ----------
    plant : LinearPlant
        The robot linearised at the operating point.
    gains : LinearGains
        The law's linear part.
    chain : SensorChain
        Encoder, velocity estimate and computation delay (rebuilt at each period).
    dt : float
        Sampling period [s].
    limit : float, optional
        Largest period searched [s].
    rtol : float, optional
        Relative tolerance of the bisection on T.

    Returns
    -------
    float
        T_max [s]; inf if the loop is still stable at ``limit``.
    """
    if _stable(plant, gains, chain, dt):
        lo, hi = dt, dt * 1.25
        while _stable(plant, gains, chain, hi):
            lo, hi = hi, hi * 1.25
            if lo > limit:
                return math.inf
    else:
        lo, hi = dt / 1.25, dt
        while not _stable(plant, gains, chain, lo):
            lo, hi = lo / 1.25, lo
            if lo < dt * 1e-3:
                return 0.0
    while hi - lo > rtol * lo:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _stable(plant, gains, chain, mid) else (lo, mid)
    return lo


def largest_stable_delay(plant: LinearPlant, gains: LinearGains, chain: SensorChain, dt: float,
                         *, limit: int = DELAY_SEARCH_LIMIT) -> int:
    """The largest computation delay [whole samples] with a stable loop (-1: unstable at 0).

    Delays 0, 1, 2, ... are tried in turn (the spectral radius of each loop); ``limit``
    is returned if the loop is still stable there.

    Parameters
    ----------
    plant : LinearPlant
        The robot linearised at the operating point.
    gains : LinearGains
        The law's linear part.
    chain : SensorChain
        Encoder and velocity estimate; its own delay is replaced by the one tried.
    dt : float
        Sampling period [s].
    limit : int, optional
        Largest delay tried [samples].

    Returns
    -------
    int
        Whole samples; ``limit`` when still stable there.
    """
    d = -1
    for k in range(0, limit + 1):
        if not _stable(plant, gains, replace(chain, delay_samples=k), dt):
            return d
        d = k
    return d


# ---------------------------------------------------------------------------- one point
@dataclass(frozen=True)
class PointResult:
    """The loop at one operating point."""

    name: str
    kind: str
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    x: NDArray[np.float64] | None
    t: float | None
    poles: NDArray[np.complex128]
    """Closed-loop poles (z-plane)."""
    natural_frequency: NDArray[np.float64]
    """|s| [rad/s] of each pole, s = ln z / T."""
    damping: NDArray[np.float64]
    """-cos(arg s) of each pole (``control.damp``)."""
    spectral_radius: float
    margins: tuple[JointMargins, ...]
    period: float = 1e-3
    """The control period T [s] of the analysis."""
    period_max: float | None = None
    """T_max [s] (None when not computed)."""
    delay_max_samples: int | None = None
    """Largest stable computation delay [samples] at the nominal period, the same delay on
    every joint (exact, from the spectral radius; None: not computed)."""

    @property
    def delay_max(self) -> float | None:
        """The largest stable computation delay [s] (whole samples times the period)."""
        return None if self.delay_max_samples is None else self.delay_max_samples * self.dt

    @property
    def dt(self) -> float:
        """The control period the point was analysed at [s]."""
        return self.period

    @property
    def min_damping(self) -> float:
        """The smallest damping ratio of the closed-loop poles."""
        return float(np.min(self.damping))

    @property
    def worst_joint(self) -> JointMargins | None:
        """The joint loop with the smallest delay margin (None if margins were not computed)."""
        return min(self.margins, key=lambda m: m.delay_margin) if self.margins else None

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON.

        Returns
        -------
        dict[str, Any]
            The point (name, kind, q, qd, qdd, x, t), its poles, natural frequencies, damping, spectral radius and the margins per joint.
        """
        return {
            "name": self.name, "kind": self.kind, "q": self.q.tolist(), "qd": self.qd.tolist(),
            "qdd": self.qdd.tolist(), "x": None if self.x is None else self.x.tolist(), "t": self.t,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "natural_frequency": self.natural_frequency.tolist(), "damping": self.damping.tolist(),
            "min_damping": self.min_damping, "spectral_radius": self.spectral_radius,
            "margins": [m.as_dict() for m in self.margins],
            "period_max": _finite(self.period_max), "delay_max_samples": self.delay_max_samples,
            "delay_max": _finite(self.delay_max),
        }


def _finite(v: float | None) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


@dataclass(frozen=True)
class OperatingPoint:
    """A configuration to linearise at, with its velocity and acceleration."""

    name: str
    kind: str
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    qdd: NDArray[np.float64]
    x: NDArray[np.float64] | None = None
    t: float | None = None


def analyse_point(model: DeltaModel, plant: PlantSpec, gains: LinearGains, point: OperatingPoint,
                  dt: float, *, limits: bool = True, margins: bool = True,
                  omega: NDArray[np.float64] | None = None) -> PointResult:
    """Poles, damping, spectral radius and margins at one point (and T_max, delay_max if ``limits``).

    Parameters
    ----------
    model : DeltaModel
        The robot's model.
    plant : PlantSpec
        The simulated plant (a preset or a realisation).
    gains : LinearGains
        The law's linear part.
    point : OperatingPoint
        Where to linearise (q, qd, qdd).
    dt : float
        The control period [s].
    limits : bool
        Also search the largest stable period and delay (the costly part).
    margins : bool
        Compute the joint loops' margins (else only poles, damping and spectral radius).
    omega : ndarray, optional
        Frequencies of the margins.

    Returns
    -------
    PointResult
        The point's poles, least damping, spectral radius, joint margins and (with ``limits``) T_max, delay_max.
    """
    with single_blas_thread():
        return _analyse_point(model, plant, gains, point, dt, limits, margins, omega)


def _analyse_point(model: DeltaModel, plant: PlantSpec, gains: LinearGains, point: OperatingPoint,
                   dt: float, limits: bool, with_margins: bool, omega: NDArray[np.float64] | None) -> PointResult:
    chain = SensorChain.from_plant(plant)
    lp = linearise_plant(model, plant, point.q, point.qd, point.qdd)
    loop = build_loop(lp, gains, chain, dt)
    cl = loop.closed_loop()
    wn, zeta, poles = cl.damp()
    margins = joint_margins(loop, omega) if with_margins else ()
    extra: dict[str, Any] = {}
    if limits:
        extra = dict(period_max=largest_stable_period(lp, gains, chain, dt),
                     delay_max_samples=largest_stable_delay(lp, gains, chain, dt))
    return PointResult(point.name, point.kind, point.q, point.qd, point.qdd, point.x, point.t, np.asarray(poles),
                       np.asarray(wn, dtype=float), np.asarray(zeta, dtype=float),
                       float(np.max(np.abs(poles))), margins, dt, **extra)


# ---------------------------------------------------------------------------- points
def workspace_corners(workspace: Any) -> NDArray[np.float64]:
    """The corners of a workspace region: points (Cartesian) or joint angles (joint boxes).

    A cylinder's corners are the points of its two rims at the azimuth of arm 1 and half-way
    between arms 1 and 2 (0 and 60 deg): the cylinder is centred on the base axis and the
    robot has the three-fold symmetry of its arms (docs/conventions.md, frames and kinematics), so the rim points at 120
    and 240 deg (180 and 300 deg) give the same loop with the joints permuted, and the
    joints' gains are equal. A box's corners are its 8 vertices.

    Parameters
    ----------
    workspace : Any
        A :class:`~delta_ctrl.workspace.Workspace` (cylinder, box or joint box).

    Returns
    -------
    ndarray, shape (k, 3)
        Plate positions [m], or joint angles [rad] for joint boxes.
    """
    region = workspace.region
    if region.kind == "cylinder":
        az = np.radians([0.0, 60.0])
        pts = [[region.radius * math.cos(a), region.radius * math.sin(a), z]
               for z in (region.z_max, region.z_min) for a in az]
        return np.array(pts)
    lo, hi = region.lower, region.upper
    return np.array([[(lo, hi)[b >> k & 1][k] for k in range(3)] for b in range(8)], dtype=float)


def operating_points(model: DeltaModel, kinds: Sequence[str], *, trajectory: Any = None,
                     workspace: Any = None, bounds: Any = None, samples: int = 10**4,
                     trajectory_points: int = TRAJECTORY_POINTS) -> list[OperatingPoint]:
    """The operating points of ``kinds`` (see :data:`POINT_KINDS`).

    Parameters
    ----------
    model : DeltaModel
        The robot's model.
    kinds : sequence of str
        ``home`` (x = (0, 0, -0.40) m), ``corners`` (:func:`workspace_corners`), ``argmax``
        (where beta2 and mu are attained; mu with its joint speed, both signs: the norm of
        C is even in qd), ``trajectory``
        (``trajectory_points`` samples of the motion with their qd, qdd).
    trajectory : Trajectory, optional
        Needed for ``trajectory`` and for V_m of mu.
    workspace : Workspace, optional
        Default: the cylinder of docs/conventions.md (the default workspace).
    bounds : Bounds, optional
        Already computed bounds (their beta2 and mu argmax); else computed here with
        ``samples`` Sobol samples.
    samples : int, optional
        Sobol samples locating the beta2 and mu argmax points.
    trajectory_points : int, optional
        Samples of the motion taken, evenly spaced in time.

    Returns
    -------
    list of OperatingPoint
        In the order of ``kinds``, each named (e.g. ``"home"``, ``"corner 3"``, ``"argmax beta2"``).

    Raises
    ------
    ConfigError
        On an unknown kind, or ``trajectory`` without a trajectory.
    """
    from .workspace import Workspace

    unknown = [k for k in kinds if k not in POINT_KINDS]
    if unknown:
        raise ConfigError(f"unknown point kind {unknown[0]!r} (known: {', '.join(POINT_KINDS)})")
    ws = workspace if workspace is not None else Workspace.default()
    z3 = np.zeros(3)
    out: list[OperatingPoint] = []
    if "home" in kinds:
        q = model.home()
        out.append(OperatingPoint("home", "home", q, z3, z3, model.fk(q)))
    if "corners" in kinds:
        pts = workspace_corners(ws)
        qs = ws.joint_angles(model, pts)
        for k, (p, q) in enumerate(zip(pts, qs)):
            x = p if ws.space == "cartesian" else model.fk(q)
            out.append(OperatingPoint(f"corner {k + 1}", "corners", np.asarray(q), z3, z3, np.asarray(x)))
    if "argmax" in kinds:
        if bounds is None:
            bounds = _argmax_bounds(model, ws, trajectory, samples)
        for name in ("beta2", "mu"):
            b = bounds.get(name)
            if b is None:
                continue
            q = np.asarray(b.argmax["q"], dtype=float)
            if name == "beta2":
                out.append(OperatingPoint("beta2 argmax", "argmax", q, z3, z3, model.fk(q)))
                continue
            # ||C(q, qd)|| is even in qd: mu is attained at +qd and -qd alike (the optimiser
            # returns either), and the linearised Coriolis damping differs between them
            qd = np.asarray(b.argmax["qd"], dtype=float)
            qd = qd if qd[np.argmax(np.abs(qd))] > 0 else -qd
            for sign, label in ((1.0, "+"), (-1.0, "-")):
                out.append(OperatingPoint(f"mu argmax ({label}qd)", "argmax", q, sign * qd, z3, model.fk(q)))
    if "trajectory" in kinds:
        if trajectory is None:
            raise ConfigError("points 'trajectory' need a trajectory")
        idx = np.unique(np.linspace(0, len(trajectory.t) - 1, trajectory_points).round().astype(int))
        for k in idx:
            out.append(OperatingPoint(f"t = {trajectory.t[k]:.3f} s", "trajectory", np.asarray(trajectory.q[k]),
                                      np.asarray(trajectory.qd[k]), np.asarray(trajectory.qdd[k]),
                                      np.asarray(trajectory.x[k]), float(trajectory.t[k])))
    return out


def _argmax_bounds(model: DeltaModel, ws: Any, trajectory: Any, samples: int) -> Any:
    """beta2 and (with a trajectory's V_m) mu, with their argmax."""
    from .bounds import BoundsEngine, Bounds, speed_bound

    eng = BoundsEngine(model, ws)
    V = speed_bound(ws, trajectory.qd, trajectory.t) if trajectory is not None else None
    names = ["beta2"] + (["mu"] if V is not None else [])
    got = eng.compute(names, samples, V_m=V.value if V is not None else None, show_progress=False)
    return _BoundsView(got)


@dataclass(frozen=True)
class _BoundsView:
    got: dict[str, Any]

    def get(self, name: str) -> Any:
        return self.got.get(name)


# ---------------------------------------------------------------------------- a case
@dataclass(frozen=True)
class LinearAnalysis:
    """The sampled-data analysis of one case: every operating point and the worst one."""

    case: int | None
    plant: str
    controller: ControllerSpec
    gains_source: str
    linear: LinearGains
    chain: SensorChain
    dt: float
    points: tuple[PointResult, ...]
    """The named points (home, corners, argmax), with T_max and delay_max."""
    trajectory: tuple[PointResult, ...]
    """Points along the motion (poles and margins)."""
    seconds: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def all_points(self) -> tuple[PointResult, ...]:
        """Named and trajectory points."""
        return self.points + self.trajectory

    @property
    def worst(self) -> PointResult:
        """The point with the smallest delay margin (named points first on a tie)."""
        return min((p for p in self.all_points if p.margins), key=lambda p: p.worst_joint.delay_margin)

    @property
    def period_max(self) -> float:
        """The smallest T_max over the named points [s]."""
        vals = [p.period_max for p in self.points if p.period_max is not None]
        return min(vals) if vals else math.nan

    @property
    def delay_max_samples(self) -> int | None:
        """The smallest largest-stable-delay over the named points [samples]."""
        vals = [p.delay_max_samples for p in self.points if p.delay_max_samples is not None]
        return min(vals) if vals else None

    @property
    def delay_max(self) -> float | None:
        """The smallest largest-stable-delay over the named points [s] (whole samples)."""
        d = self.delay_max_samples
        return None if d is None else d * self.dt

    def summary(self) -> dict[str, Any]:
        """The figures a user asks first: worst point, its margins, T_max, delay_max.

        Returns
        -------
        dict[str, Any]
            ``worst_point``, ``worst_joint``, its margins (gain, dB, phase [deg], delay [s], stability), the largest spectral radius, least damping, ``period_max`` [s] and ``delay_max`` [s, samples]; inf as None.
        """
        w = self.worst
        j = w.worst_joint
        return {
            "worst_point": w.name, "worst_joint": j.joint + 1,
            "gain_margin": _finite(j.gain_margin), "gain_margin_db": _finite(20 * math.log10(j.gain_margin))
            if math.isfinite(j.gain_margin) and j.gain_margin > 0 else None,
            "phase_margin_deg": _finite(j.phase_margin), "delay_margin": _finite(j.delay_margin),
            "stability_margin": _finite(j.stability_margin),
            "spectral_radius": max(p.spectral_radius for p in self.all_points),
            "min_damping": min(p.min_damping for p in self.all_points),
            "period_max": _finite(self.period_max), "delay_max": _finite(self.delay_max),
            "delay_max_samples": self.delay_max_samples,
        }

    def table(self, which: str = "named") -> Any:
        """The points as a :class:`~delta_ctrl.tables.Table`: one row per point.

        Parameters
        ----------
        which : {"named", "trajectory"}
            The named points (with T_max and d_max) or the points along the motion.

        Returns
        -------
        Table
            Columns: point, spectral radius, least damping, and the margins of the joint
            loop with the smallest delay margin (joint, GM, PM, DM, disk margin s_m); for the
            named points T_max and d_max too. Margins not computed read n/a.
        """
        from .tables import Column, Table

        named = which == "named"
        if which not in ("named", "trajectory"):
            raise ConfigError(f"table {which!r}: 'named' or 'trajectory'")
        cols = [Column("point"), Column("rho", fmt=".6g"), Column("min zeta"), Column("joint"), Column("GM"),
                Column("PM", "deg"), Column("DM", "ms"), Column("s_m")]
        if named:
            cols += [Column("T_max", "ms"), Column("d_max", "samples")]
        rows = []
        for p in (self.points if named else self.trajectory):
            j = p.worst_joint
            m = [None] * 5 if j is None else [j.joint + 1, j.gain_margin, j.phase_margin, 1e3 * j.delay_margin,
                                              j.stability_margin]
            extra = [None if p.period_max is None else 1e3 * p.period_max, p.delay_max_samples] if named else []
            rows.append([p.name, p.spectral_radius, p.min_damping, *m, *extra])
        title = ("Named points (margins of the joint loop with the smallest delay margin)" if named else
                 "Along the trajectory")
        notes = ("rho: spectral radius of the closed loop (stable below 1); min zeta: least damping of its "
                 "poles; GM: gain margin (factor), PM: phase margin, DM: delay margin, s_m: stability margin (least "
                 "distance of the loop's Nyquist curve to -1), of the joint loop broken at its torque",)
        if named:
            notes += ("T_max: longest control period with a stable loop; d_max: most samples of computation delay "
                      "with a stable loop (every joint)",)
        return Table(tuple(cols), tuple(tuple(r) for r in rows), title=title, notes=notes)

    def text(self) -> str:
        """The analysis as text: settings, the table of named points, the summary.

        Returns
        -------
        str
            Plain text, several lines.
        """
        s = self.summary()
        lines = [
            f"case {self.case}, plant {self.plant}, {self.controller.title}, gains {self.gains_source}",
            f"linear part: {self.linear.describe()}",
            f"loop: ZOH at T = {1e3 * self.dt:g} ms, {self.chain.describe()}",
            "",
            self.table("named").text(),
            "",
            *([f"along the trajectory ({len(self.trajectory)} points): spectral radius up to "
               f"{max(p.spectral_radius for p in self.trajectory):.6g}, damping down to "
               f"{min(p.min_damping for p in self.trajectory):.4g}"
               + (f", delay margin down to {1e3 * min(p.worst_joint.delay_margin for p in self.trajectory if p.margins):.4g}"
                  " ms" if any(p.margins for p in self.trajectory) else ""), ""] if self.trajectory else []),
            f"worst point: {s['worst_point']} (joint {s['worst_joint']}): GM {_num(s['gain_margin'])}"
            f" ({_num(s['gain_margin_db'])} dB), PM {_num(s['phase_margin_deg'])} deg, "
            f"DM {_num(None if s['delay_margin'] is None else 1e3 * s['delay_margin'])} ms",
            f"largest stable control period: {_num(None if s['period_max'] is None else 1e3 * s['period_max'])} ms "
            f"(nominal {1e3 * self.dt:g} ms)",
            f"largest stable computation delay (the same on every joint): {s['delay_max_samples']} samples "
            f"= {_num(None if s['delay_max'] is None else 1e3 * s['delay_max'])} ms (now "
            f"{self.chain.delay_samples}); a joint loop alone tolerates its delay margin on top of the present delay",
        ]
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON.

        Returns
        -------
        dict[str, Any]
            Settings, :meth:`summary` and every point's :meth:`PointResult.as_dict`.
        """
        return {
            "case": self.case, "plant": self.plant, "controller": self.controller.law,
            "switch": self.controller.switch, "switching": self.linear.switching,
            "gains_file": self.gains_source, "dt": self.dt,
            "kp": np.diag(self.linear.kp).tolist(), "kd": np.diag(self.linear.kd).tolist(),
            "velocity": self.chain.velocity, "filter_hz": self.chain.filter_hz,
            "delay_samples": self.chain.delay_samples, "summary": self.summary(),
            "points": [p.as_dict() for p in self.points],
            "trajectory": [p.as_dict() for p in self.trajectory],
            "seconds": self.seconds, **self.info,
        }

    def worst_loop(self, model: DeltaModel, plant: PlantSpec) -> SampledLoop:
        """The sampled loop at the worst point (``model`` and ``plant`` as analysed).

        Parameters
        ----------
        model : DeltaModel
            The robot's model.
        plant : PlantSpec
            The simulated plant (a preset or a realisation).

        Returns
        -------
        SampledLoop
            The loop of the worst point, rebuilt (not stored with the analysis).
        """
        w = self.worst
        with single_blas_thread():
            return build_loop(linearise_plant(model, plant, w.q, w.qd, w.qdd), self.linear, self.chain, self.dt)

    def plot_loop(self, model: DeltaModel, plant: PlantSpec, **kwargs: Any) -> Any:
        """Bode and Nyquist of the joint loops at the worst point (:func:`delta_ctrl.plotting.plot_loop`).

        Parameters
        ----------
        model : DeltaModel
            The robot's model.
        plant : PlantSpec
            The simulated plant (a preset or a realisation).
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plotting import plot_loop

        w = frequency_grid(self.dt)
        with single_blas_thread():
            resp = joint_responses(self.worst_loop(model, plant), w)
        title = kwargs.pop("title", f"Case {self.case}, {self.plant} plant: joint loops at the worst point "
                                    f"({self.worst.name})")
        return plot_loop(w, list(resp), self.dt, title=title, **kwargs)

    def plot_poles(self, **kwargs: Any) -> Any:
        """Poles along the trajectory (:func:`delta_ctrl.plotting.plot_poles`).

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plotting import plot_poles

        return plot_poles(self.trajectory, self.points, **kwargs)


def _num(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.4g}"


def analyse(
    case: int | None,
    gains: Gains,
    plant: PlantSpec,
    *,
    model: DeltaModel | None = None,
    spec: ControllerSpec | None = None,
    switching: str = "excluded",
    kinds: Sequence[str] = POINT_KINDS,
    dt: float = 1e-3,
    trajectory: Any = None,
    bounds: Any = None,
    workspace: Any = None,
    samples: int = 10**4,
    gains_source: str = "paper",
    trajectory_points: int = TRAJECTORY_POINTS,
    trajectory_margins: bool = True,
) -> LinearAnalysis:
    """The sampled-data analysis of a case at every operating point of ``kinds``.

    Parameters
    ----------
    case : {1, 2} or None
        The paper's case whose trajectory gives the ``trajectory`` points and V_m for mu
        (None: pass ``trajectory`` or leave those kinds out).
    gains : Gains
        The gains of the laws (10)-(14).
    plant : PlantSpec
        Sensor chain and true robot (``nominal`` or ``lab``).
    model : DeltaModel, optional
        The nominal model (default the paper's robot).
    spec : ControllerSpec, optional
        The law (default NPD-SMC with sign).
    switching : {"excluded", "linearised"}
        The term H sw(s): left out, or its gain H/phi (sat and tanh only).
    kinds : sequence of str
        Among :data:`POINT_KINDS`.
    dt : float
        The control period [s] (default 1 ms).
    trajectory : Trajectory, optional
        Instead of the case's.
    bounds : Bounds, optional
        Reuse computed bounds for the ``argmax`` points.
    workspace : Workspace, optional
        Region of the corners and argmax points (default :meth:`Workspace.default`).
    samples : int
        Sobol samples for beta2 and mu when ``bounds`` is not given.
    gains_source : str
        Where the gains came from (printed).
    trajectory_points : int
        Samples of the motion analysed (poles, damping, spectral radius).
    trajectory_margins : bool
        Also the margins along the motion (about 0.15 s a point on a busy 2-core machine).

    Returns
    -------
    LinearAnalysis
        Every point's result, the worst one, T_max and delay_max.
    """
    t0 = time.perf_counter()
    model = model if model is not None else DeltaModel()
    spec = spec or ControllerSpec()
    lin = linear_gains(gains, spec, switching)
    if trajectory is None and case is not None and ("trajectory" in kinds or "argmax" in kinds):
        from .trajectory import case_trajectory

        trajectory = case_trajectory(case, model=model, dt=dt)
    pts = operating_points(model, kinds, trajectory=trajectory, workspace=workspace, bounds=bounds, samples=samples,
                           trajectory_points=trajectory_points)
    omega = frequency_grid(dt)
    named = tuple(analyse_point(model, plant, lin, p, dt, omega=omega) for p in pts if p.kind != "trajectory")
    along = tuple(analyse_point(model, plant, lin, p, dt, limits=False, margins=trajectory_margins, omega=omega)
                  for p in pts if p.kind == "trajectory")
    return LinearAnalysis(case, plant.name, spec, gains_source, lin, SensorChain.from_plant(plant), dt, named, along,
                          seconds=time.perf_counter() - t0)


# ---------------------------------------------------------------------------- report
#: Points along the motion in the report (poles only; the margins at the named points).
REPORT_TRAJECTORY_POINTS = 12


def report_section(study: Any) -> list[Any]:
    """The report's section "Sampled-data margins": per case the named points, the worst point, figures.

    The study's plant, gains and model; the beta2 and mu points of each case's certificate
    bounds; the case's paper-law trajectory (:data:`REPORT_TRAJECTORY_POINTS` points, poles
    only). About 3 s a case on 2 busy cores.

    Parameters
    ----------
    study : DesignStudy

    Returns
    -------
    list of Block
    """
    from .tables import Figure, Heading, Paragraph

    chain = SensorChain.from_plant(study.plant)
    out: list[Any] = [Paragraph(
        f"The plant '{study.plant.name}' (its true robot with viscous friction; {chain.describe()}) linearised at "
        "home, the workspace's corners, where beta2 and mu are attained and along the trajectory, in a loop closed "
        "as the simulator runs it: ZOH at the control period, the delay as states, the velocity estimate with its "
        "filter. The law's linear part at small errors (K_p, K_d of (13)-(14) at q~ = q~dot = 0); the switching "
        "term H sw(s) is excluded (sign is a relay, with no linearisation). Margins of each joint loop (broken at "
        "that joint's torque, the others closed, python-control's stability_margins); T_max the largest control "
        "period with a stable loop, d_max the largest computation delay on every joint. Coulomb friction, "
        "encoder quantisation and saturation are left out.")]
    for c, cs in study.cases.items():
        an = analyse(c, study.gains, study.plant, model=study.model, trajectory=cs.trajectories["paper"],
                     bounds=cs.certificate.bounds, workspace=study.workspace,
                     trajectory_points=REPORT_TRAJECTORY_POINTS, trajectory_margins=False,
                     gains_source=str(study.gains_file))
        s = an.summary()
        verdict = (f"Worst point {s['worst_point']} (joint {s['worst_joint']}): gain margin {s['gain_margin']:.3g} "
                   f"({s['gain_margin_db']:.3g} dB), phase margin {s['phase_margin_deg']:.3g} deg, delay margin "
                   f"{1e3 * s['delay_margin']:.3g} ms. The loop stays stable up to T_max = "
                   f"{1e3 * s['period_max']:.3g} ms (the control period is {1e3 * an.dt:g} ms) and with up to "
                   f"{s['delay_max_samples']} samples of computation delay; along the motion the spectral radius "
                   f"reaches {max(p.spectral_radius for p in an.trajectory):.6g} and the least damping "
                   f"{min(p.min_damping for p in an.trajectory):.3g}.")
        out += [Heading(f"Case {c}"), an.table("named"), Paragraph(verdict)]

        def loop_fig(an: LinearAnalysis = an) -> Any:
            return an.plot_loop(study.model, study.plant)

        out.append(Figure(loop_fig, f"Case {c}: Bode (magnitude, phase) and Nyquist plots of the three joint loops "
                                    f"at the worst point ({an.worst.name}), each broken at one joint's torque with "
                                    "the other two closed; dotted: the Nyquist frequency; x: -1."))
        out.append(Figure(an.plot_poles, f"Case {c}: closed-loop poles along the trajectory (colour: time) and at "
                                         "the named points (+), the spectral radius and the least damping over time."))
    return out
