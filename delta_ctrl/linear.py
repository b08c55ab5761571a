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
    "state_space_response",
    "margins_from_response",
    "frequency_grid",
    "largest_stable_period",
    "largest_stable_delay",
    "loops_at_a_time",
    "StabilityRequirement",
    "StabilityFigures",
    "LoopScreen",
    "linear_gain_arrays",
    "grid_margins",
    "DEFAULT_GAIN_MARGIN",
    "DEFAULT_PHASE_MARGIN",
    "DEFAULT_SPECTRAL_RADIUS",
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
    kp, kd = _law_jacobians(spec, n)(np.zeros(n), np.zeros(n), p)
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
    return np.moveaxis(loops_at_a_time(state_space_response(loop.open_loop(), omega)), -1, 0)


def state_space_response(sys: Any, omega: ArrayLike) -> NDArray[np.complex128]:
    """The frequency response of a discrete ``control.StateSpace``, every frequency in one batched solve.

    ``C (z I - A)^-1 B + D`` at ``z = exp(j omega T)``: what python-control's
    ``frequency_response`` evaluates without Slycot (its ``horner``: one ``solve`` per
    frequency, in a Python loop), here one stacked ``numpy.linalg.solve`` over the
    frequencies. Each frequency is the same LAPACK call on the same matrix, so the values
    are those of python-control bit for bit (the tests hold them with tolerance 0), in about
    a quarter of the time for the loops here (15 states, 500 frequencies). Where python-control
    takes another path (a system of at most one state, a frequency at a pole) it is called
    instead.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time (``sys.dt`` > 0).
    omega : array_like
        Frequencies [rad/s] (python-control sorts them; so does this).

    Returns
    -------
    ndarray
        Complex, shape (len(omega), outputs, inputs).

    Raises
    ------
    ConfigError
        If ``sys`` is not a discrete-time system.
    """
    dt = sys.dt
    if dt is None or dt is True or not (isinstance(dt, (int, float)) and dt > 0):
        raise ConfigError(f"a discrete-time system with a sampling period is needed, got dt = {dt!r}")
    w = np.sort(np.array(omega, dtype=float, ndmin=1))
    A, B, C, D = (np.asarray(m) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    if n > 1:
        z = np.exp(1j * w * dt)
        try:
            return C @ np.linalg.solve(z[:, None, None] * np.eye(n) - A, B) + D  # type: ignore[no-any-return]
        except np.linalg.LinAlgError:  # a frequency at a pole: python-control's own handling
            pass
    return np.moveaxis(np.asarray(sys.frequency_response(w).frdata).reshape(D.shape + (len(w),)), -1, 0)


def loops_at_a_time(Lw: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """The joint loops ``L_i`` of MIMO return ratios ``Lw`` (..., n, n): shape (..., n).

    ``L_i = [(1 + L E_i)^-1 L]_ii``, the loop broken at joint i with the others closed, is
    ``1 / [(1 + L)^-1]_ii - 1``: the (i, i) entry of the sensitivity is the inverse of the
    Schur complement ``1 + L_ii - L_io (1 + L_oo)^-1 L_oi = 1 + L_i``. One inverse serves every
    joint and any batch shape.

    Parameters
    ----------
    Lw : ndarray, shape (..., n, n)
        Return ratios L(exp(j w T)) at the torque, any batch shape in front.

    Returns
    -------
    ndarray, shape (..., n)
        L_i of every joint i.
    """
    n = Lw.shape[-1]
    M = np.eye(n) + Lw
    if n == 3:  # the Delta robot: cofactors in closed form, ~20x faster than a batched inverse
        cof = np.stack([M[..., 1, 1] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 1],
                        M[..., 0, 0] * M[..., 2, 2] - M[..., 0, 2] * M[..., 2, 0],
                        M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0]], axis=-1)
        det = (M[..., 0, 0] * cof[..., 0] - M[..., 0, 1] * (M[..., 1, 0] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 0])
               + M[..., 0, 2] * (M[..., 1, 0] * M[..., 2, 1] - M[..., 1, 1] * M[..., 2, 0]))
        return det[..., None] / cof - 1.0
    return 1.0 / np.diagonal(np.linalg.inv(M), axis1=-2, axis2=-1) - 1.0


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


# ---------------------------------------------------------------------------- many gains at once
#: The stability the tuner asks of the sampled loop by default: 6 dB of gain margin either
#: way, 30 deg of phase margin, and every closed-loop pole inside |z| <= 0.9999 (a decay
#: time constant of at most T / 1e-4 = 10 s at 1 kHz: a weak requirement on purpose, since
#: slow well-damped modes near z = 1 are not a fragility; the margins are the robustness).
DEFAULT_GAIN_MARGIN, DEFAULT_PHASE_MARGIN, DEFAULT_SPECTRAL_RADIUS = 2.0, 30.0, 0.9999


@dataclass(frozen=True)
class StabilityRequirement:
    """What a gain set's sampled loop must have at every operating point (the tuner's constraint).

    Per point and joint loop (broken at that joint's torque, the others closed): every phase
    crossover's gain margin at least ``gain_margin`` or at most ``1 / gain_margin`` (the loop
    tolerates its gain scaled by any factor in [1/g, g]); every gain crossover at least
    ``phase_margin`` [deg] from -180 deg either way, |PM| with PM in (-180, 180] as
    python-control reports it (the loop tolerates a phase lag or lead of that much; a
    crossover near 0 deg, e.g. at low frequency where the gravity stiffness meets K_p, reads
    PM = -172 deg and is far from -1); and the closed loop's spectral radius at most
    ``spectral_radius``.
    """

    gain_margin: float = DEFAULT_GAIN_MARGIN
    phase_margin: float = DEFAULT_PHASE_MARGIN
    spectral_radius: float = DEFAULT_SPECTRAL_RADIUS

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain_margin) and self.gain_margin >= 1.0):
            raise ConfigError(f"the least gain margin must be a number >= 1, got {self.gain_margin!r}")
        if not (math.isfinite(self.phase_margin) and 0.0 <= self.phase_margin < 180.0):
            raise ConfigError(f"the least phase margin must be in [0, 180) deg, got {self.phase_margin!r}")
        if not (math.isfinite(self.spectral_radius) and 0.0 < self.spectral_radius <= 1.0):
            raise ConfigError(f"the largest spectral radius must be in (0, 1], got {self.spectral_radius!r}")

    def violation(self, spectral_radius: ArrayLike, gain_margin: ArrayLike, phase_margin: ArrayLike
                  ) -> NDArray[np.float64]:
        """The relative violation (0: met), elementwise.

        The sum of ``max(0, rho - rho_max) / (1 - rho_max + 1e-3)``, ``max(0, 1 - ln(g) / ln(g_min))``
        (g the two-sided gain margin, >= 1) and ``max(0, (phi_min - phi) / max(phi_min, 1 deg))``.

        Parameters
        ----------
        spectral_radius, gain_margin, phase_margin : array_like
            Worst values (:attr:`StabilityFigures`): rho, the two-sided gain margin g >= 1,
            the least two-sided phase margin phi = min |PM| >= 0 [deg].

        Returns
        -------
        ndarray
            Elementwise; 0 where the requirement is met.
        """
        rho, g, pm = (np.asarray(a, dtype=float) for a in (spectral_radius, gain_margin, phase_margin))
        v = np.maximum(0.0, rho - self.spectral_radius) / (1.0 - self.spectral_radius + 1e-3)
        if self.gain_margin > 1.0:
            v = v + np.maximum(0.0, 1.0 - np.log(np.maximum(g, 1.0)) / math.log(self.gain_margin))
        return v + np.maximum(0.0, (self.phase_margin - pm) / max(self.phase_margin, 1.0))

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            The requirement in words.
        """
        return (f"gain margin >= {self.gain_margin:g} ({20 * math.log10(self.gain_margin):.3g} dB) and phase margin "
                f">= {self.phase_margin:g} deg either way, spectral radius <= {self.spectral_radius:g}")

    def as_dict(self) -> dict[str, float]:
        """Plain dict for JSON.

        Returns
        -------
        dict
            The three figures (the phase margin in degrees).
        """
        return {"gain_margin": self.gain_margin, "phase_margin_deg": self.phase_margin,
                "spectral_radius": self.spectral_radius}


@dataclass(frozen=True)
class StabilityFigures:
    """Worst figures of many gain sets over the screen's points and joints (arrays of one entry per set)."""

    spectral_radius: NDArray[np.float64]
    """Largest closed-loop spectral radius over the points."""
    gain_margin: NDArray[np.float64]
    """Two-sided gain margin, the least over points and joints of ``min(g_up, 1 / g_low)`` (>= 1; inf: none)."""
    gain_margin_upper: NDArray[np.float64]
    """Least gain margin above 1 (inf: no such phase crossover)."""
    gain_margin_lower: NDArray[np.float64]
    """Largest gain margin below 1 (0: none)."""
    phase_margin: NDArray[np.float64]
    """Least two-sided phase margin, min |PM| over every gain crossover [deg] (inf: no crossover)."""
    worst_point: NDArray[np.int64]
    """Index of the point with the least two-sided gain margin or phase margin ratio (see :meth:`LoopScreen.figures`)."""

    def row(self, k: int) -> dict[str, float]:
        """The figures of gain set ``k`` as a dict (inf as None).

        Parameters
        ----------
        k : int
            Index of the gain set.

        Returns
        -------
        dict
            spectral_radius, gain_margin, gain_margin_upper, gain_margin_lower, phase_margin.
        """
        return {name: _finite(float(getattr(self, name)[k])) for name in
                ("spectral_radius", "gain_margin", "gain_margin_upper", "gain_margin_lower", "phase_margin")}


@lru_cache(maxsize=16)
def _law_jacobians(spec: ControllerSpec, n: int) -> ca.Function:
    e, ed = ca.SX.sym("e", n), ca.SX.sym("ed", n)
    p = ca.SX.sym("p", len(PARAMETER_NAMES))
    tau = control_torque(spec, e, ed, p)
    return ca.Function("law_jacobians", [e, ed, p], [ca.jacobian(tau, e), ca.jacobian(tau, ed)])


def linear_gain_arrays(gains: Sequence[Gains], spec: ControllerSpec | None = None, n: int = 3
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The diagonals of :func:`linear_gains` (switching term excluded) for many gain sets at once.

    Parameters
    ----------
    gains : sequence of Gains
        The gain sets, in order.
    spec : ControllerSpec, optional
        The law (default NPD-SMC with sign).
    n : int
        Number of joints.

    Returns
    -------
    (ndarray, ndarray), each shape (len(gains), n)
        K_p and K_d of every set [N m/rad], [N m s/rad].

    Raises
    ------
    ConfigError
        If a law's linear part is not diagonal (the screen scales the loop's rows).
    """
    spec = spec or ControllerSpec()
    if not gains:
        return np.zeros((0, n)), np.zeros((0, n))
    P = np.array([parameter_vector(g, spec.boundary_layer) for g in gains], dtype=float)
    P[:, PARAMETER_NAMES.index("h")] = 0.0
    N = P.shape[0]
    jp, jd = _law_jacobians(spec, n).map(N)(np.zeros(n), np.zeros(n), P.T)  # each (n, n N)
    kp, kd = (np.asarray(a, dtype=float).reshape(n, N, n).transpose(1, 0, 2) for a in (jp, jd))
    diag_p, diag_d = np.einsum("kii->ki", kp), np.einsum("kii->ki", kd)
    if np.any(kp - diag_p[:, :, None] * np.eye(n)) or np.any(kd - diag_d[:, :, None] * np.eye(n)):
        raise ConfigError("the law's linear part is not diagonal: the screen scales the loop's rows per joint")
    return diag_p, diag_d


def grid_margins(resp: ArrayLike, nyquist: ArrayLike | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Gain and phase margins of many loops from their responses on one grid, vectorised.

    The crossings of :func:`margins_from_response` (python-control's ``stability_margins``)
    bracketed on the grid the same way (a sign change of log |L| for a gain crossover; of
    the angle of -L, with Re L <= 0 at the bracket's start, for a phase crossover), then
    interpolated linearly between the two grid points (log |L| and the phase; linear in log
    frequency on :func:`frequency_grid`) instead of by a spline and brentq.

    Parameters
    ----------
    resp : array_like of complex, shape (..., W)
        L(exp(j w T)) on increasing frequencies below the Nyquist frequency.
    nyquist : array_like of complex, shape (...), optional
        L(-1): a phase crossover when real and negative.

    Returns
    -------
    (ndarray, ndarray, ndarray), each shape (...)
        The least gain margin above 1 (inf: none), the largest below 1 (0: none), and the least
        |PM| over the gain crossovers [deg] (PM in [-180, 180) as python-control's; inf: none).
    """
    L = np.asarray(resp, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        f = np.log(np.abs(L))
        f0, f1 = f[..., :-1], f[..., 1:]
        gc = np.sign(f0) != np.sign(f1)
        t = np.where(gc, f0 / np.where(gc, f0 - f1, 1.0), 0.0)
        phase = np.angle(L[..., :-1]) + t * np.angle(L[..., 1:] / L[..., :-1])
        pm = np.where(gc, np.abs(np.remainder(np.degrees(phase), 360.0) - 180.0), np.inf)
        g = np.angle(-L)
        g0, g1 = g[..., :-1], g[..., 1:]
        pc = (np.sign(g0) != np.sign(g1)) & (L[..., :-1].real <= 0) & (np.abs(g0 - g1) < math.pi)
        s = np.where(pc, g0 / np.where(pc, g0 - g1, 1.0), 0.0)
        gm = np.where(pc, np.exp(-(f0 + s * (f1 - f0))), np.nan)
    if nyquist is not None:
        Ln = np.asarray(nyquist, dtype=complex)
        neg = (Ln.real < 0) & (np.abs(Ln.imag) <= 1e-9 * np.abs(Ln))
        with np.errstate(divide="ignore"):
            gm = np.concatenate([gm, np.where(neg, 1.0 / np.abs(Ln), np.nan)[..., None]], axis=-1)
    up = np.min(np.where(gm > 1.0, gm, np.inf), axis=-1)
    low = np.max(np.where(gm < 1.0, gm, 0.0), axis=-1)
    return up, low, np.min(pm, axis=-1)


#: (upper gain margin, lower gain margin, phase margin [deg]) the screen gives an unstable loop:
#: no margin at all.
UNSTABLE_MARGINS = (1.0, 1.0, 0.0)


class LoopScreen:
    """The sampled loop at fixed operating points for many (K_p, K_d) at once: the tuner's stability check.

    Built once per plant and set of points from :func:`build_loop` with unit gains, i.e.
    the loop ``delta-ctrl linear`` analyses. The closed-loop state matrix is affine in the
    gains, ``A = A_0 + sum_j K_p,j A_p,j + K_d,j A_d,j`` (the feedback part's C and D are
    linear in them and the forward path has no feedthrough), and the return ratio at the
    torque is ``L = diag(K_p) L_p + diag(K_d) L_d`` (row i of the feedback part is
    ``K_p,i q_i + K_d,i v_i``). Per gain set the spectral radius is the largest |eigenvalue|
    of a stack of matrices, and the margins those of the joint loops (:func:`loops_at_a_time`)
    on :func:`frequency_grid` by :func:`grid_margins`.

    Parameters
    ----------
    plants : sequence of LinearPlant
        The plant linearised at each point (and realisation).
    chain : SensorChain
        Velocity estimate and computation delay.
    dt : float
        Control period [s].
    names : sequence of str, optional
        Names of the points (messages).

    Raises
    ------
    ConfigError
        On no point, plants of different sizes, or a bad period.
    """

    def __init__(self, plants: Sequence[LinearPlant], chain: SensorChain, dt: float,
                 names: Sequence[str] | None = None) -> None:
        if not plants:
            raise ConfigError("a loop screen needs at least one operating point")
        n = plants[0].n
        if any(lp.n != n for lp in plants):
            raise ConfigError("every plant of a loop screen needs the same number of joints")
        self.n, self.dt, self.chain = n, float(dt), chain
        self.names = tuple(names) if names is not None else tuple(f"point {k + 1}" for k in range(len(plants)))
        self.omega = frequency_grid(dt)
        w = np.append(self.omega, math.pi / dt)
        Z, I = np.zeros((n, n)), np.eye(n)

        def unit(kp: NDArray[np.float64], kd: NDArray[np.float64]) -> LinearGains:
            return LinearGains(kp, kd, "unit", "excluded")

        def E(j: int) -> NDArray[np.float64]:
            m = np.zeros((n, n))
            m[j, j] = 1.0
            return m

        A0, Ap, Ad, Lp, Ld = [], [], [], [], []
        with single_blas_thread():
            for lp in plants:
                a0 = np.asarray(build_loop(lp, unit(Z, Z), chain, dt).closed_loop().A)
                A0.append(a0)
                Ap.append([np.asarray(build_loop(lp, unit(E(j), Z), chain, dt).closed_loop().A) - a0 for j in range(n)])
                Ad.append([np.asarray(build_loop(lp, unit(Z, E(j)), chain, dt).closed_loop().A) - a0 for j in range(n)])
                for K, out in (((I, Z), Lp), ((Z, I), Ld)):
                    out.append(state_space_response(build_loop(lp, unit(*K), chain, dt).open_loop(), w))  # (W + 1, n, n)
        self.A0, self.Ap, self.Ad = np.array(A0), np.array(Ap), np.array(Ad)
        self.Lp, self.Ld = np.array(Lp), np.array(Ld)

    @classmethod
    def at_points(cls, model: DeltaModel, plants: Sequence[PlantSpec], points: Sequence[Any],
                  dt: float = 1e-3) -> "LoopScreen":
        """The screen of ``plants`` (one sensor chain) linearised at each of ``points``.

        Parameters
        ----------
        model : DeltaModel
            The nominal model.
        plants : sequence of PlantSpec
            Realisations sharing one sensor chain and delay.
        points : sequence of OperatingPoint
            From :func:`operating_points`.
        dt : float
            Control period [s].

        Returns
        -------
        LoopScreen
            One screen over every (plant, point) pair.

        Raises
        ------
        ConfigError
            If the plants' sensor chains differ.
        """
        chains = {SensorChain.from_plant(p) for p in plants}
        if len(chains) != 1:
            raise ConfigError("the plants of one loop screen must share their velocity estimate and delay")
        lin = [linearise_plant(model, pl, pt.q, pt.qd, pt.qdd) for pl in plants for pt in points]
        names = [pt.name if len(plants) == 1 else f"{pt.name} ({pl.name})" for pl in plants for pt in points]
        return cls(lin, chains.pop(), dt, names)

    def figures(self, kp: ArrayLike, kd: ArrayLike,
                requirement: StabilityRequirement | None = None) -> tuple[StabilityFigures, NDArray[np.float64]]:
        """The worst figures of each gain set over the points and joints, and the requirement's violation.

        Parameters
        ----------
        kp, kd : array_like, shape (C, n)
            The diagonals of K_p and K_d (:func:`linear_gain_arrays`).
        requirement : StabilityRequirement, optional
            Default :class:`StabilityRequirement` ().

        Returns
        -------
        (StabilityFigures, ndarray of shape (C,))
            ``worst_point`` is the point of the largest violation (of the least phase margin
            when every point meets the requirement). Where a loop is unstable (spectral
            radius >= 1) its margins are not computed and read :data:`UNSTABLE_MARGINS`.
        """
        req = requirement or StabilityRequirement()
        kp, kd = np.atleast_2d(np.asarray(kp, dtype=float)), np.atleast_2d(np.asarray(kd, dtype=float))
        C, P = kp.shape[0], len(self.names)
        rho, up, low, pm = np.empty((C, P)), np.empty((C, P)), np.empty((C, P)), np.empty((C, P))
        with single_blas_thread():
            for k in range(P):
                A = self.A0[k] + np.einsum("cj,jab->cab", kp, self.Ap[k]) + np.einsum("cj,jab->cab", kd, self.Ad[k])
                rho[:, k] = np.max(np.abs(np.linalg.eigvals(A)), axis=-1)
                # margins of the loops stable here only (an unstable loop fails whatever its margins)
                ok = np.flatnonzero(rho[:, k] < 1.0)
                up[:, k], low[:, k], pm[:, k] = UNSTABLE_MARGINS
                if ok.size:
                    Lw = kp[ok, None, :, None] * self.Lp[k] + kd[ok, None, :, None] * self.Ld[k]  # (c, W + 1, n, n)
                    Li = np.moveaxis(loops_at_a_time(Lw), -1, 1)  # (c, n, W + 1)
                    u, lo, ph = grid_margins(Li[..., :-1], Li[..., -1])
                    up[ok, k], low[ok, k], pm[ok, k] = u.min(axis=1), lo.max(axis=1), ph.min(axis=1)
        with np.errstate(divide="ignore"):
            two = np.minimum(up, np.where(low > 0, 1.0 / low, np.inf))
        v = req.violation(rho, two, pm)  # (C, P)
        worst = np.where(v.max(axis=1) > 0, np.argmax(v, axis=1), np.argmin(pm, axis=1))
        figs = StabilityFigures(rho.max(axis=1), two.min(axis=1), up.min(axis=1), low.max(axis=1), pm.min(axis=1),
                                worst.astype(np.int64))
        return figs, req.violation(figs.spectral_radius, figs.gain_margin, figs.phase_margin)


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
        """The joint loop with the smallest delay margin (None if margins were not computed).

        Joints whose delay margins agree to 1e-9 relative (symmetric ones, e.g. joints 1 and 2
        at a point half-way between their arms) are a tie, broken by the lowest index, not by
        round-off."""
        if not self.margins:
            return None
        least = min(m.delay_margin for m in self.margins)
        return next(m for m in self.margins if m.delay_margin <= least + 1e-9 * abs(least))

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
                  omega: NDArray[np.float64] | None = None, known: dict[Any, PointResult] | None = None) -> PointResult:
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
    known : dict, optional
        Results of earlier calls by their inputs (:func:`_point_key`: the model's parameters,
        the plant, the linear gains, the period and frequencies, the point's name, kind,
        configuration, velocity and acceleration, and what is computed): the result is
        taken from it when every input is equal (it is a function of them alone), else
        computed and added. Analyses of two cases of one robot share their home, corners
        and beta2's argmax (a bound of the workspace alone) this way.

    Returns
    -------
    PointResult
        The point's poles, least damping, spectral radius, joint margins and (with ``limits``) T_max, delay_max.
    """
    w = frequency_grid(dt) if omega is None else np.asarray(omega, dtype=float)
    key = _point_key(model, plant, gains, point, dt, limits, margins, w) if known is not None else None
    if known is not None and key in known:
        return known[key]
    with single_blas_thread():
        result = _analyse_point(model, plant, gains, point, dt, limits, margins, omega)
    if known is not None:
        known[key] = result
    return result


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
    known: dict[Any, PointResult] | None = None,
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
    known : dict, optional
        Point results of earlier analyses, taken where every input is equal
        (:func:`analyse_point`'s ``known``); this analysis adds its own. The report passes
        one dict to both cases, whose home and corners (and beta2's argmax) are the same
        loops: each is analysed once.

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
    named = tuple(analyse_point(model, plant, lin, p, dt, omega=omega, known=known) for p in pts
                  if p.kind != "trajectory")
    along = tuple(analyse_point(model, plant, lin, p, dt, limits=False, margins=trajectory_margins, omega=omega,
                                known=known) for p in pts if p.kind == "trajectory")
    return LinearAnalysis(case, plant.name, spec, gains_source, lin, SensorChain.from_plant(plant), dt, named, along,
                          seconds=time.perf_counter() - t0)


def _point_key(model: DeltaModel, plant: PlantSpec, gains: LinearGains, point: OperatingPoint, dt: float,
               limits: bool, margins: bool, omega: NDArray[np.float64]) -> tuple[Any, ...]:
    """Every input of :func:`analyse_point` (its result is a function of them alone), as a dict key."""
    def arr(a: Any) -> tuple[Any, ...] | None:
        return None if a is None else (np.shape(a), np.asarray(a, dtype=float).tobytes())

    return (model.params, plant, arr(gains.kp), arr(gains.kd), gains.law, gains.switching, point.name, point.kind,
            arr(point.q), arr(point.qd), arr(point.qdd), arr(point.x), point.t, float(dt), bool(limits), bool(margins),
            arr(omega))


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
    known: dict[Any, PointResult] = {}  # the points both cases share are analysed once
    for c, cs in study.cases.items():
        an = analyse(c, study.gains, study.plant, model=study.model, trajectory=cs.trajectories["paper"],
                     bounds=cs.certificate.bounds, workspace=study.workspace,
                     trajectory_points=REPORT_TRAJECTORY_POINTS, trajectory_margins=False,
                     gains_source=str(study.gains_file), known=known)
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
