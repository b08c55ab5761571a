"""The exact symbolic model of the Delta robot, in CasADi (paper, section 4 and eq. (1)).

Kinematics (conventions of docs/conventions.md, 'Frames and kinematics'): arm i lies at azimuth phi_i = 0, 120, 240 deg
with unit vector u_i; q_i is the angle of upper arm i below the horizontal; the elbow
is at ``(R + L_A cos q_i) u_i - L_A sin q_i e_z`` and forearm i ends at ``x + r u_i``.
With the sphere centres ``c_i(q_i) = elbow_i - r u_i`` the loop-closure constraints are
``||x - c_i(q_i)|| = L_B``, i = 1, 2, 3.

- Forward kinematics: the intersection of the three spheres, in closed form
  (trilateration), keeping the solution below the elbows.
- Inverse kinematics, per arm: ``a cos q + z sin q = k`` with ``a = R - r - x.u_i`` and
  ``k = (L_B^2 - L_A^2 - a^2 - (x.v_i)^2 - z^2) / (2 L_A)``, solved on the elbow-out branch
  ``q = atan2(z, a) + acos(k / sqrt(a^2 + z^2))``.
- Velocity relation ``A xdot = B qdot`` with rows ``A_i = (x - c_i)^T`` and
  ``B = diag((x - c_i) . c_i'(q_i))``; ``det A = 0`` is the parallel singularity,
  ``B_ii = 0`` the serial singularity of arm i. J = dx/dq (= A^-1 B) and Jdot are
  obtained by algorithmic differentiation of the closed-form forward kinematics.

Dynamics, Codourey's lumped-mass form (the paper's ref. [13]; docs/conventions.md, 'The model'), written as
the paper's eq. (1) without disturbance, ``M(q) qdd + C(q, qd) qd + G(q) = tau``:

- ``M(q) = I_b 1 + m_nt J^T J``,
- ``C(q, qd) = m_nt J^T Jdot`` (so that ``Mdot - 2C`` is skew-symmetric, property P3),
- ``G(q) = dV/dq``, V the potential energy of the upper arms (uniform rods), the
  elbow masses (with their share of the forearms) and the travelling mass.

M, C and G are written once, parametric in the lumped masses theta = (m_nt, I_b, m_g)
(:data:`~delta_ctrl.params.INERTIAL_PARAMETERS`), given J and Jdot qd. J and Jdot come
either by AD of the closed-form forward kinematics or, about four times cheaper, from
the differentiated velocity relation (``*_vr``, used by the simulator); the tests hold
the two equal. The model's functions fix theta at its own parameters;
``forward_dynamics_vr_theta`` keeps it as an input, so that the simulator's true robot
(masses, payload, rotor inertia) is a run-time input of one compiled step.

Everything is built once per parameter set as ``casadi.Function`` objects
(:attr:`DeltaModel.functions`), with numpy wrappers that refuse unreachable and
near-singular points (:class:`~delta_ctrl.errors.WorkspaceError`, never a NaN) and a
batched path (:meth:`DeltaModel.batch`) through ``Function.map``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import as_array
from .errors import ConfigError, WorkspaceError
from .numeric import compile_functions, evaluate_blocks, evaluate_dense, jit_enabled, map_points, merge_subexpressions
from .params import INERTIAL_PARAMETERS, DeltaParams

__all__ = ["DeltaModel", "ModelFunctions", "ARM_AZIMUTHS", "HOME_POSITION"]

#: Azimuths phi_i of the three arms [rad].
ARM_AZIMUTHS: tuple[float, float, float] = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)

#: The home position of the plate [m] (the ``model`` command).
HOME_POSITION: tuple[float, float, float] = (0.0, 0.0, -0.40)


#: Largest magnitude accepted for the numpy wrappers' arguments (far beyond any robot: a joint
#: speed of 1e6 rad/s, an acceleration or torque of 1e9); within them the results stay finite.
_MAX_ABS: dict[str, float] = {"qd": 1e6, "qdd": 1e9, "tau": 1e9, "x": 100.0, "q": 100.0}
_UNIT: dict[str, str] = {"qd": "rad/s", "qdd": "rad/s^2", "tau": "N m", "x": "m", "q": "rad"}
#: Which argument of a batched function is a speed, an acceleration or a torque.
_ARG_KIND: dict[tuple[str, int], str] = {
    ("jacobian_dot", 1): "qd", ("coriolis_matrix", 1): "qd", ("kinetic_energy", 1): "qd",
    ("inverse_dynamics", 1): "qd", ("inverse_dynamics", 2): "qdd",
    ("forward_dynamics", 1): "qd", ("forward_dynamics", 2): "tau",
}
#: Larger batches are evaluated in blocks of this many points through one map (see
#: DeltaModel._evaluate_blocks); a divisor of the bounds' sampling chunks (20000).
_BLOCK = 10_000

#: Default lower limit of the normalised kinematic conditioning measures.
DEFAULT_SINGULARITY_TOLERANCE = 1e-2


@dataclass(frozen=True)
class ModelFunctions:
    """The model's ``casadi.Function`` objects (SX, built once per parameter set).

    Inputs and outputs are column vectors of length 3 and 3x3 matrices. They evaluate
    without any check: outside the workspace they return NaN. Use them to build
    larger expressions (bounds, trajectory optimisation, simulation, C export); use the
    numpy wrappers of :class:`DeltaModel` for checked evaluation.
    """

    fk: ca.Function
    """x = fk(q): closed-form forward kinematics."""
    ik: ca.Function
    """q = ik(x): closed-form inverse kinematics, elbow-out branch."""
    jacobian: ca.Function
    """J = jacobian(q) = dx/dq."""
    jacobian_dot: ca.Function
    """Jdot = jacobian_dot(q, qd) = d/dt J along qd."""
    mass_matrix: ca.Function
    """M = mass_matrix(q) = I_b 1 + m_nt J^T J."""
    coriolis_matrix: ca.Function
    """C = coriolis_matrix(q, qd) = m_nt J^T Jdot."""
    gravity: ca.Function
    """G = gravity(q) = dV/dq."""
    potential_energy: ca.Function
    """V = potential_energy(q) [J], zero with the arms horizontal and the plate at z = 0."""
    kinetic_energy: ca.Function
    """T = kinetic_energy(q, qd) = qd^T M qd / 2 [J]."""
    inverse_dynamics: ca.Function
    """tau = inverse_dynamics(q, qd, qdd) = M qdd + C qd + G."""
    forward_dynamics: ca.Function
    """qdd = forward_dynamics(q, qd, tau) = M^-1 (tau - C qd - G)."""
    inverse_dynamics_vr: ca.Function
    """tau = inverse_dynamics_vr(q, qd, qdd): the same, built through the velocity relation."""
    forward_dynamics_vr: ca.Function
    """qdd = forward_dynamics_vr(q, qd, tau): the same, built through the velocity relation
    A xdot = B qdot instead of AD (about a quarter of the operations; equal to
    ``forward_dynamics`` to round-off, which the tests check)."""
    forward_dynamics_vr_theta: ca.Function
    """qdd = forward_dynamics_vr_theta(q, qd, tau, theta): ``forward_dynamics_vr`` of a robot
    of this geometry with the lumped masses theta = (m_nt, I_b, m_g)
    (:data:`~delta_ctrl.params.INERTIAL_PARAMETERS`) as an input: the simulator's true
    robot, whose masses are run-time inputs of the compiled step."""
    mass_matrix_theta: ca.Function
    """M = mass_matrix_theta(q, theta): ``mass_matrix`` of a robot of this geometry with the
    lumped masses theta = (m_nt, I_b, m_g) as an input (linear in theta): the bounds'
    true robot of a mismatch model (:mod:`delta_ctrl.bounds`, l_d)."""
    coriolis_matrix_theta: ca.Function
    """C = coriolis_matrix_theta(q, qd, theta): likewise for ``coriolis_matrix``."""
    gravity_theta: ca.Function
    """G = gravity_theta(q, theta): likewise for ``gravity``."""
    mass_matrix_xq: ca.Function
    """M = mass_matrix_xq(q, x): M through the velocity relation at a given plate position x
    (equal to ``mass_matrix(q)`` where x = fk(q), e.g. q = ik(x)). Without the forward
    kinematics inside, its interval enclosures over boxes of (q, x) stay tight
    (:mod:`delta_ctrl.rigorous`)."""
    gravity_xq: ca.Function
    """G = gravity_xq(q, x): likewise for G."""
    mass_matrix_xq_theta: ca.Function
    """M = mass_matrix_xq_theta(q, x, theta): ``mass_matrix_xq`` with the lumped masses theta
    as an input (linear in theta), as ``mass_matrix_theta``: the certified l_d's true robot."""
    gravity_xq_theta: ca.Function
    """G = gravity_xq_theta(q, x, theta): likewise for ``gravity_xq``."""
    coriolis_matrix_xq: ca.Function
    """C = coriolis_matrix_xq(q, x, qd): likewise for C = m_nt J^T Jdot, with
    ``Jdot = A^-1 (Bdot - Adot J)`` from differentiating ``A J = B``."""
    conditioning: ca.Function
    """(disc, kappa_A, kappa_B) = conditioning(q): see :meth:`DeltaModel.conditioning`."""
    ik_conditioning: ca.Function
    """(ratio, side) = ik_conditioning(x): per-arm |k|/sqrt(a^2+z^2), and the side of x."""


def _arm_vectors() -> tuple[list[ca.DM], list[ca.DM]]:
    u = [ca.DM([math.cos(p), math.sin(p), 0.0]) for p in ARM_AZIMUTHS]
    v = [ca.DM([-math.sin(p), math.cos(p), 0.0]) for p in ARM_AZIMUTHS]
    return u, v


class DeltaModel:
    """The symbolic and numeric model of one Delta robot.

    Parameters
    ----------
    params : DeltaParams, optional
        The robot; :meth:`DeltaParams.paper` when omitted.
    singularity_tolerance : float, optional
        Lower limit of the normalised conditioning measures ``|det A| / L_B^3`` and
        ``|B_ii| / (L_A L_B)`` (both in [0, 1]: 1 is best, 0 singular) below which the
        numpy wrappers raise :class:`WorkspaceError`. Default 1e-2, i.e. a Jacobian
        at most about a hundred times worse conditioned than at its best.
    jit : bool, optional
        Generate C code for the batched functions and compile it with the system
        compiler (about 0.3 s per function the first time; the library is cached on
        disk, see :func:`delta_ctrl.numeric.compile_functions`). Default: on when a C
        compiler is found and the environment variable ``DELTA_CTRL_JIT`` is not ``0``;
        if compilation fails the CasADi virtual machine is used.

    Notes
    -----
    The numpy wrappers take and return arrays of shape (3,) and (3, 3). The batched
    path, :meth:`batch`, takes arrays of shape (N, 3) and returns (N, 3) or (N, 3, 3).
    """

    def __init__(
        self,
        params: DeltaParams | None = None,
        *,
        singularity_tolerance: float = DEFAULT_SINGULARITY_TOLERANCE,
        jit: bool | None = None,
    ) -> None:
        self.params = params if params is not None else DeltaParams.paper()
        if not 0.0 < singularity_tolerance < 1.0:
            raise ValueError(f"singularity_tolerance must be in (0, 1), got {singularity_tolerance!r}")
        self.singularity_tolerance = float(singularity_tolerance)
        self.functions = self._build()
        self.jit = _jit_default() if jit is None else bool(jit)
        self._mapped: dict[tuple[str, int], ca.Function] = {}
        self._compiled_cache: dict[str, ca.Function] = {}

    # ------------------------------------------------------------------ building
    def _build(self) -> ModelFunctions:
        p = self.params
        R, r, la, lb = p.base_radius, p.platform_radius, p.upper_arm_length, p.forearm_length
        g = p.gravity
        u, v = _arm_vectors()
        ez_base = ca.DM([0.0, 0.0, 1.0])

        q = ca.SX.sym("q", 3)
        qd = ca.SX.sym("qd", 3)
        qdd = ca.SX.sym("qdd", 3)
        tau = ca.SX.sym("tau", 3)
        x = ca.SX.sym("x", 3)

        def centre(i: int, qi: ca.SX) -> ca.SX:
            return (R - r + la * ca.cos(qi)) * u[i] - la * ca.sin(qi) * ez_base

        c = [centre(i, q[i]) for i in range(3)]

        # Forward kinematics: trilateration of three spheres of equal radius L_B.
        d_vec = c[1] - c[0]
        d = ca.norm_2(d_vec)
        ex = d_vec / d
        w = c[2] - c[0]
        i_w = ca.dot(ex, w)
        ey_raw = w - i_w * ex
        j_w = ca.norm_2(ey_raw)
        ey = ey_raw / j_w
        ez = ca.cross(ex, ey)
        X = d / 2.0
        Y = (i_w * i_w + j_w * j_w - 2.0 * i_w * X) / (2.0 * j_w)
        disc = lb * lb - X * X - Y * Y
        x_fk = c[0] + X * ex + Y * ey - ca.sqrt(disc) * ez  # below the elbows

        # Velocity relation A xdot = B qdot, evaluated at x = fk(q).
        rows = [x_fk - c[i] for i in range(3)]
        A = ca.horzcat(*rows).T
        dc = [ca.jacobian(c[i], q[i]) for i in range(3)]
        b_diag = ca.vertcat(*[ca.dot(rows[i], dc[i]) for i in range(3)])
        kappa_a = ca.fabs(ca.det(A)) / lb**3
        kappa_b = ca.fabs(b_diag) / (la * lb)

        # Inverse kinematics per arm, elbow-out branch.
        q_ik = []
        ratio = []
        for i in range(3):
            rho = ca.dot(x, u[i])
            perp = ca.dot(x, v[i])
            a = R - r - rho
            z = x[2]
            k = (lb * lb - la * la - a * a - perp * perp - z * z) / (2.0 * la)
            rad = ca.sqrt(a * a + z * z)
            ratio.append(k / rad)
            q_ik.append(ca.atan2(z, a) + ca.acos(k / rad))
        q_ik_v = ca.vertcat(*q_ik)
        c_ik = [centre(i, q_ik_v[i]) for i in range(3)]
        n_ik = ca.cross(c_ik[1] - c_ik[0], c_ik[2] - c_ik[0])
        side = ca.dot(x - c_ik[0], n_ik / ca.norm_2(n_ik)) / lb

        # Differential kinematics by AD.
        J = ca.jacobian(x_fk, q)
        Jdot = ca.reshape(ca.jtimes(ca.vec(J), q, qd), 3, 3)

        # Dynamics (Codourey's lumped-mass model), parametric in the lumped masses
        # theta = (m_nt, I_b, m_g) of params.INERTIAL_PARAMETERS: one definition of M, C
        # and G serves the nominal model (theta of its own parameters) and the simulator's
        # true robot (theta a run-time input).
        theta = ca.SX.sym("theta", len(INERTIAL_PARAMETERS))
        m_nt, I_b, m_g = theta[0], theta[1], theta[2]
        heights = -la * ca.sin(q)  # elbow heights; the upper arm's centre of mass is at half
        V_arms = g * m_g * ca.sum1(heights)
        V = V_arms + g * m_nt * x_fk[2]

        def dynamics(J_: ca.SX, jdot_qd: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX]:
            """M, C qd, G and the bias h = C qd + G, given J and Jdot qd.

            G = dV/dq: the arms' part by AD, the plate's by the chain rule,
            d(x_fk[2])/dq = J[2, :] (J = dx/dq, by either derivation).
            """
            M_ = I_b * ca.SX.eye(3) + m_nt * (J_.T @ J_)
            cqd = m_nt * (J_.T @ jdot_qd)
            G_ = ca.gradient(V_arms, q) + g * m_nt * J_[2, :].T
            return M_, cqd, G_, cqd + G_

        # (a) J and Jdot by AD through the closed-form forward kinematics.
        M, Cqd, G, h_ad = dynamics(J, Jdot @ qd)
        C = m_nt * (J.T @ Jdot)
        T = 0.5 * ca.dot(qd, M @ qd)
        tau_id = M @ qdd + h_ad
        qdd_fd = ca.solve(M, tau - h_ad)

        # (b) The same dynamics through the velocity relation, without AD (about 4x fewer
        # operations; the simulator's plant uses it): J = A^-1 B and, differentiating
        # A xdot = B qdot, Jdot qdot = A^-1 beta with
        # beta_i = Bdot_ii qdot_i - Adot_i xdot, Adot_i = (xdot - c_i' qdot_i)^T,
        # Bdot_ii = Adot_i c_i' + (x - c_i) . c_i'' qdot_i.
        J_vr = ca.solve(A, ca.diag(b_diag))
        xd_vr = J_vr @ qd
        beta = []
        for i in range(3):
            ddc = ca.jacobian(dc[i], q[i])
            a_dot = xd_vr - dc[i] * qd[i]
            b_dot = ca.dot(a_dot, dc[i]) + ca.dot(rows[i], ddc) * qd[i]
            beta.append(b_dot * qd[i] - ca.dot(a_dot, xd_vr))
        M_vr, _, _, h_vr = dynamics(J_vr, ca.solve(A, ca.vertcat(*beta)))
        qdd_vr = ca.cse(ca.solve(M_vr, tau - h_vr))

        # (c) The velocity relation at a free plate position x (on q = ik(x) it is the
        # relation at x_fk): the form the interval bounds enclose tightly.
        rows_x = [x - c[i] for i in range(3)]
        A_x = ca.horzcat(*rows_x).T
        b_x = ca.vertcat(*[ca.dot(rows_x[i], dc[i]) for i in range(3)])
        J_x = ca.solve(A_x, ca.diag(b_x))
        M_xq, _, G_xq, _ = dynamics(J_x, ca.SX.zeros(3))
        xd_x = J_x @ qd
        A_x_dot = ca.horzcat(*[xd_x - dc[i] * qd[i] for i in range(3)]).T
        B_x_dot = ca.diag(ca.vertcat(*[ca.dot(A_x_dot[i, :].T, dc[i])
                                       + ca.dot(rows_x[i], ca.jacobian(dc[i], q[i])) * qd[i]
                                       for i in range(3)]))
        C_xq = m_nt * (J_x.T @ ca.solve(A_x, B_x_dot - A_x_dot @ J_x))
        tau_vr = ca.cse(M_vr @ qdd + h_vr)

        F = ca.Function
        fd_vr_theta = F("forward_dynamics_vr_theta", [q, qd, tau, theta], [qdd_vr],
                        ["q", "qd", "tau", "theta"], ["qdd"])
        nominal = ca.DM(p.inertial_vector())
        parametric: dict[str, ca.Function] = {}

        def fixed(name: str, args: list[ca.SX], names: list[str], out: ca.SX, out_name: str) -> ca.Function:
            """A Function of ``args`` with theta fixed at the model's own parameters."""
            with_theta = parametric[name] = F(name + "_theta", [*args, theta], [out], [*names, "theta"], [out_name])
            return F(name, args, [with_theta(*args, nominal)], names, [out_name])

        mass_matrix = fixed("mass_matrix", [q], ["q"], M, "M")
        coriolis_matrix = fixed("coriolis_matrix", [q, qd], ["q", "qd"], C, "C")
        gravity = fixed("gravity", [q], ["q"], G, "G")
        return ModelFunctions(
            fk=F("fk", [q], [x_fk], ["q"], ["x"]),
            ik=F("ik", [x], [q_ik_v], ["x"], ["q"]),
            jacobian=F("jacobian", [q], [J], ["q"], ["J"]),
            jacobian_dot=F("jacobian_dot", [q, qd], [Jdot], ["q", "qd"], ["Jdot"]),
            mass_matrix=mass_matrix,
            coriolis_matrix=coriolis_matrix,
            gravity=gravity,
            potential_energy=fixed("potential_energy", [q], ["q"], V, "V"),
            kinetic_energy=fixed("kinetic_energy", [q, qd], ["q", "qd"], T, "T"),
            inverse_dynamics=fixed("inverse_dynamics", [q, qd, qdd], ["q", "qd", "qdd"], tau_id, "tau"),
            forward_dynamics=fixed("forward_dynamics", [q, qd, tau], ["q", "qd", "tau"], qdd_fd, "qdd"),
            inverse_dynamics_vr=fixed("inverse_dynamics_vr", [q, qd, qdd], ["q", "qd", "qdd"], tau_vr, "tau"),
            forward_dynamics_vr=fixed("forward_dynamics_vr", [q, qd, tau], ["q", "qd", "tau"], qdd_vr, "qdd"),
            forward_dynamics_vr_theta=fd_vr_theta,
            mass_matrix_theta=parametric["mass_matrix"],
            coriolis_matrix_theta=parametric["coriolis_matrix"],
            gravity_theta=parametric["gravity"],
            mass_matrix_xq=fixed("mass_matrix_xq", [q, x], ["q", "x"], M_xq, "M"),
            gravity_xq=fixed("gravity_xq", [q, x], ["q", "x"], G_xq, "G"),
            coriolis_matrix_xq=fixed("coriolis_matrix_xq", [q, x, qd], ["q", "x", "qd"], C_xq, "C"),
            mass_matrix_xq_theta=parametric["mass_matrix_xq"],
            gravity_xq_theta=parametric["gravity_xq"],
            conditioning=F(
                "conditioning", [q], [disc / (lb * lb), kappa_a, kappa_b],
                ["q"], ["disc", "kappa_A", "kappa_B"],
            ),
            ik_conditioning=F(
                "ik_conditioning", [x], [ca.vertcat(*ratio), side], ["x"], ["ratio", "side"]
            ),
        )

    # ------------------------------------------------------------------ checks
    @staticmethod
    def _vec3(value: ArrayLike, name: str) -> NDArray[np.float64]:
        return as_array(value, name, (3,), max_abs=_MAX_ABS.get(name, math.inf), unit=_UNIT.get(name, ""),
                        error=WorkspaceError)

    @staticmethod
    def _finite(out: NDArray[np.float64], what: str, **inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        """``out``, unless it is not finite: then a WorkspaceError naming the inputs."""
        if not np.all(np.isfinite(out)):
            args = ", ".join(f"{k} = {_fmt(v)}" for k, v in inputs.items())
            raise WorkspaceError(f"{what} is not finite at {args}: the inputs are beyond double precision")
        return out

    def _q_problem(
        self, q: NDArray[np.float64], disc: float, kappa_a: float, kappa_b: NDArray[np.float64]
    ) -> str | None:
        """What is wrong with configuration ``q`` given its conditioning, or None."""
        tol = self.singularity_tolerance
        if not disc > 0.0:
            return (
                f"q = {_fmt(q)} rad is not reachable: the three forearm spheres do not meet "
                f"(discriminant {disc:.3g} <= 0)"
            )
        if not kappa_a >= tol:
            return (
                f"q = {_fmt(q)} rad is at or near a parallel singularity (det A ~ 0): "
                f"|det A|/L_B^3 = {kappa_a:.3g} < {tol:g}"
            )
        worst = int(np.argmin(kappa_b))
        if not kappa_b[worst] >= tol:
            return (
                f"q = {_fmt(q)} rad is at or near a serial singularity of arm {worst + 1} "
                f"(det B ~ 0): |B_{worst + 1}{worst + 1}|/(L_A L_B) = {kappa_b[worst]:.3g} < {tol:g}"
            )
        return None

    def check_q(self, q: ArrayLike) -> NDArray[np.float64]:
        """Validate a joint configuration; return it as an array.

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.

        Returns
        -------
        ndarray
            ``q`` as a float array of shape (3,) [rad].

        Raises
        ------
        WorkspaceError
            If the forearms cannot close the loop at ``q``, or ``q`` is at or near a
            parallel (det A ~ 0) or serial (det B ~ 0) singularity.
        """
        qa = self._vec3(q, "q")
        problem = self._problem_at(qa)
        if problem:
            raise WorkspaceError(problem)
        return qa

    def _problem_at(self, q: NDArray[np.float64]) -> str | None:
        """What is wrong with configuration ``q`` (evaluating its conditioning), or None."""
        disc, ka, kb = self.functions.conditioning(q)
        return self._q_problem(q, float(disc), float(ka), np.asarray(kb).ravel())

    @staticmethod
    def _x_problem(x: NDArray[np.float64], ratio: NDArray[np.float64], side: float) -> str | None:
        """What is wrong with plate position ``x`` given its IK conditioning, or None."""
        worst = int(np.argmax(np.abs(ratio)))
        if not abs(ratio[worst]) < 1.0:
            return (
                f"x = {_fmt(x)} m is not reachable: arm {worst + 1} cannot reach it "
                f"(|k|/sqrt(a^2+z^2) = {abs(ratio[worst]):.6g} >= 1)"
            )
        if not side < 0.0:
            return f"x = {_fmt(x)} m is not below the elbows (it is the upper assembly mode)"
        return None

    def conditioning(self, q: ArrayLike) -> tuple[float, float, NDArray[np.float64]]:
        """Normalised conditioning measures of the kinematics at ``q``.

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.

        Returns
        -------
        disc : float
            Discriminant of the sphere intersection over L_B^2 (> 0 where reachable).
        kappa_A : float
            ``|det A| / L_B^3`` in [0, 1]; 0 at a parallel singularity.
        kappa_B : ndarray, shape (3,)
            ``|B_ii| / (L_A L_B)`` in [0, 1]; 0 at a serial singularity of arm i.
        """
        qa = self._vec3(q, "q")
        disc, ka, kb = self.functions.conditioning(qa)
        return float(disc), float(ka), np.asarray(kb).ravel()

    # ------------------------------------------------------------------ numpy wrappers
    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Forward kinematics: plate position x [m] for joint angles q [rad].

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.

        Returns
        -------
        ndarray
            Shape (3,): the plate centre [m] in the base frame.
        """
        return self._at_point("fk", "x", q)

    def ik(self, x: ArrayLike) -> NDArray[np.float64]:
        """Inverse kinematics (elbow-out branch): q [rad] for plate position x [m].

        Parameters
        ----------
        x : array_like
            Plate position [m], 3 entries.

        Returns
        -------
        ndarray
            Shape (3,): the joint angles [rad].

        Raises
        ------
        WorkspaceError
            If an arm cannot reach ``x``, ``x`` is above the elbows, or the resulting
            configuration is at or near a singularity.
        """
        xa = self._vec3(x, "x")
        ratio, side = self.functions.ik_conditioning(xa)
        problem = self._x_problem(xa, np.asarray(ratio).ravel(), float(side))
        if problem:
            raise WorkspaceError(problem)
        q = _vec(self.functions.ik(xa))
        problem = self._problem_at(q)
        if problem:
            raise WorkspaceError(f"x = {_fmt(xa)} m: {problem}")
        return q

    def _at_point(self, fn: str, what: str, q: ArrayLike, **others: ArrayLike) -> NDArray[np.float64]:
        """Model function ``fn`` at one point: q checked (:meth:`check_q`), the other arguments
        as 3-vectors, the result (a vector, or a matrix) checked finite, naming the inputs."""
        inputs = {"q": self.check_q(q), **{k: self._vec3(v, k) for k, v in others.items()}}
        out = np.asarray(getattr(self.functions, fn)(*inputs.values()), dtype=float)
        return self._finite(out.ravel() if out.shape[1] == 1 else out, what, **inputs)

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """J(q) = dx/dq [m/rad], so that xdot = J qdot.

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.

        Returns
        -------
        ndarray
            Shape (3, 3): column i is the plate velocity [m/s] per unit rate of joint i.
        """
        return self._at_point("jacobian", "J", q)

    def jacobian_dot(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]:
        """Jdot(q, qd) [m/rad/s], so that xddot = J qdd + Jdot qd.

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.
        qd : array_like
            Joint rates [rad/s], 3 entries.

        Returns
        -------
        ndarray
            Shape (3, 3), the time derivative of J along qd [m/rad/s].
        """
        return self._at_point("jacobian_dot", "Jdot", q, qd=qd)

    def mass_matrix(self, q: ArrayLike) -> NDArray[np.float64]:
        """M(q) = I_b 1 + m_nt J^T J [kg m^2].

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.

        Returns
        -------
        ndarray
            Shape (3, 3), symmetric positive definite [kg m^2].
        """
        return self._at_point("mass_matrix", "M", q)

    def coriolis_matrix(self, q: ArrayLike, qd: ArrayLike) -> NDArray[np.float64]:
        """C(q, qd) = m_nt J^T Jdot [kg m^2/s].

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.
        qd : array_like
            Joint rates [rad/s], 3 entries.

        Returns
        -------
        ndarray
            Shape (3, 3), linear in ``qd``; C qd is the Coriolis and centrifugal torque [N m].
        """
        return self._at_point("coriolis_matrix", "C", q, qd=qd)

    def gravity(self, q: ArrayLike) -> NDArray[np.float64]:
        """G(q) = dV/dq [N m].

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.

        Returns
        -------
        ndarray
            Shape (3,): the joint torques [N m] that hold the robot still at ``q``.
        """
        return self._at_point("gravity", "G", q)

    def inverse_dynamics(self, q: ArrayLike, qd: ArrayLike, qdd: ArrayLike) -> NDArray[np.float64]:
        """tau = M(q) qdd + C(q, qd) qd + G(q) [N m], eq. (1) with w = 0.

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.
        qd : array_like
            Joint rates [rad/s], 3 entries.
        qdd : array_like
            Joint accelerations [rad/s^2], 3 entries.

        Returns
        -------
        ndarray
            Shape (3,): the joint torques [N m] that produce ``qdd``.
        """
        return self._at_point("inverse_dynamics", "tau", q, qd=qd, qdd=qdd)

    def forward_dynamics(self, q: ArrayLike, qd: ArrayLike, tau: ArrayLike) -> NDArray[np.float64]:
        """qdd = M(q)^-1 (tau - C(q, qd) qd - G(q)) [rad/s^2], eq. (1) with w = 0.

        Parameters
        ----------
        q : array_like
            Joint angles [rad], 3 entries.
        qd : array_like
            Joint rates [rad/s], 3 entries.
        tau : array_like
            Joint torques [N m], 3 entries.

        Returns
        -------
        ndarray
            Shape (3,): the joint accelerations [rad/s^2] under ``tau``.
        """
        return self._at_point("forward_dynamics", "qdd", q, qd=qd, tau=tau)

    def home(self) -> NDArray[np.float64]:
        """Joint angles [rad] of the home position x = (0, 0, -0.40) m.

        Returns
        -------
        ndarray
            Shape (3,) [rad].
        """
        return self.ik(HOME_POSITION)

    # ------------------------------------------------------------------ batched path
    def _compiled(self, name: str) -> ca.Function:
        """The Function ``name`` (a model function or a fused checked one), JIT-compiled when enabled."""
        fn = self._compiled_cache.get(name)
        if fn is not None:
            return fn
        merge = name.endswith("#checked")  # the fused checks share subexpressions with the function
        if merge:
            base_name = name[: -len("#checked")]
            base: ca.Function = getattr(self.functions, base_name)
            syms = [ca.SX.sym(base.name_in(i), base.size_in(i)) for i in range(base.n_in())]
            expr_fn = ca.Function(base_name + "_checked", syms, self.checked_outputs(base_name, syms))
        else:
            expr_fn = getattr(self.functions, name)
        if self.jit:
            fn = compile_functions([expr_fn], f"delta_ctrl_{expr_fn.name()}", ("-O2",), merge=merge)[0]
        else:
            fn = merge_subexpressions(expr_fn) if merge else expr_fn
        self._compiled_cache[name] = fn
        return fn

    def checked_outputs(self, name: str, args: list[ca.SX]) -> list[ca.SX]:
        """The outputs of ``functions.<name>`` at ``args`` followed by those that validate the points.

        For ``ik``: ``ratio, side`` and the conditioning at the solution; otherwise the
        conditioning of the first argument (joint angles). :meth:`batch_result` checks them.

        Parameters
        ----------
        name : str
            A field of :class:`ModelFunctions`.
        args : list of casadi.SX
            Its inputs.

        Returns
        -------
        list of casadi.SX
            The function's outputs, then the validating ones.
        """
        outs = list(getattr(self.functions, name).call(args))
        if name == "ik":
            outs += list(self.functions.ik_conditioning(args[0]))
            outs += list(self.functions.conditioning(outs[0]))
        else:
            outs += list(self.functions.conditioning(args[0]))
        return outs

    def mapped(self, name: str, n: int, *, checked: bool = False) -> ca.Function:
        """``self.functions.<name>`` mapped over ``n`` points on two threads (cached).

        Parameters
        ----------
        name : str
            A field of :class:`ModelFunctions`.
        n : int
            The number of points (columns of each input).
        checked : bool, optional
            Append the conditioning outputs of the evaluated points (for ``ik``:
            ``ratio, side`` and the conditioning at the solution).

        Returns
        -------
        casadi.Function
            The mapped Function: each input and output has ``n`` columns.
        """
        key = (name + ("#checked" if checked else ""), int(n))
        fn = self._mapped.get(key)
        if fn is None:
            fn = self._mapped[key] = map_points(self._compiled(key[0]), n)
        return fn

    def batch(self, name: str, *args: ArrayLike, check: bool = True) -> NDArray[np.float64]:
        """Evaluate one of :attr:`functions` at many points at once.

        Parameters
        ----------
        name : str
            A field of :class:`ModelFunctions`, e.g. ``"mass_matrix"``.
        *args : array_like, shape (N, 3)
            One row per point for each input of the function.
        check : bool, optional
            Validate every point (default), in the same compiled call as the
            evaluation; the first bad point raises :class:`WorkspaceError` naming
            its index.

        Returns
        -------
        ndarray
            Shape (N, 3) for vector outputs, (N, 3, 3) for matrices, (N,) for scalars.
        """
        arrays = self.batch_inputs(name, args)
        res = evaluate_blocks(lambda k: self.mapped(name, k, checked=check), arrays, _BLOCK)
        return self.batch_result(name, arrays, res, check=check)

    def batch_inputs(self, name: str, args: Sequence[ArrayLike]) -> list[NDArray[np.float64]]:
        """The inputs of :meth:`batch` as (N, 3) float arrays, validated.

        Parameters
        ----------
        name : str
            A field of :class:`ModelFunctions` taking (n, 3) arrays.
        args : sequence of array_like, shape (N, 3)
            One row per point for each input of the function.

        Returns
        -------
        list of ndarray
            The inputs, shape (N, 3) each.

        Raises
        ------
        ConfigError
            For an unknown function, or one that does not take (n, 3) arrays only.
        WorkspaceError
            For inputs of the wrong shape, not finite or out of range (naming the point).
        """
        names = [f.name for f in dataclasses.fields(ModelFunctions)]
        if not isinstance(name, str) or name not in names:
            raise ConfigError(f"batch: unknown function {name!r} (known: {', '.join(names)})")
        f = getattr(self.functions, name)
        if any(f.size_in(i) != (3, 1) for i in range(f.n_in())):
            raise ConfigError(f"batch: {name} does not take (n, 3) arrays only")
        if len(args) != f.n_in():
            raise ConfigError(f"batch: {name} takes {f.n_in()} array(s) of shape (n, 3), got {len(args)}")
        arrays = []
        for k, a in enumerate(args):
            try:
                arr = np.asarray(a, dtype=float)
            except (TypeError, ValueError, OverflowError):
                raise WorkspaceError(f"argument {k + 1} of {name} must be an array of numbers, "
                                     f"got {type(a).__name__}") from None
            arrays.append(np.atleast_2d(arr) if arr.ndim == 1 else arr)
        n = arrays[0].shape[0] if arrays[0].ndim == 2 else 0
        if n == 0:
            raise WorkspaceError(f"argument 1 of {name} must have shape (n, 3) with n >= 1, got {arrays[0].shape}")
        for k, a in enumerate(arrays):
            if a.shape != (n, 3):
                raise WorkspaceError(f"argument {k + 1} of {name} must have shape ({n}, 3), got {a.shape}")
            bad = ~np.all(np.isfinite(a), axis=1)
            if bad.any():
                i = int(np.argmax(bad))
                reason = f"argument {k + 1} = {_fmt(a[i])} is not finite"
                raise WorkspaceError(f"point {i}: {reason}", index=i, reason=reason)
            kind = _ARG_KIND.get((name.removesuffix("_vr"), k))
            if kind is not None and np.max(np.abs(a)) > _MAX_ABS[kind]:
                i = int(np.argmax(np.max(np.abs(a), axis=1)))
                reason = (f"argument {k + 1} ({kind}) = {_fmt(a[i])} is outside "
                          f"[-{_MAX_ABS[kind]:g}, {_MAX_ABS[kind]:g}] {_UNIT[kind]}")
                raise WorkspaceError(f"point {i}: {reason}", index=i, reason=reason)
        return arrays

    def batch_result(self, name: str, arrays: list[NDArray[np.float64]], res: list[NDArray[np.float64]], *,
                     check: bool = True) -> NDArray[np.float64]:
        """:meth:`batch`'s result from the mapped outputs ``res``, the points validated when ``check``.

        Parameters
        ----------
        name : str
            A field of :class:`ModelFunctions`.
        arrays : list of ndarray
            The inputs (:meth:`batch_inputs`).
        res : list of ndarray
            The outputs of the mapped function (points side by side), with the validating
            ones of :meth:`checked_outputs` after them when ``check``.
        check : bool, optional
            Validate every point: the first bad one raises.

        Returns
        -------
        ndarray
            Shape (N, 3) for vector outputs, (N, 3, 3) for matrices, (N,) for scalars.

        Raises
        ------
        WorkspaceError
            Naming the first point that is unreachable, near a singularity or not finite.
        """
        n = arrays[0].shape[0]
        n_out = getattr(self.functions, name).n_out()
        if check:
            diag = res[n_out:]
            if name == "ik":
                ratio, side = diag[0].T, diag[1].ravel()
                bad = ~(np.all(np.abs(ratio) < 1.0, axis=1) & (side < 0))
                if bad.any():
                    i = int(np.argmax(bad))
                    reason = self._x_problem(arrays[0][i], ratio[i], float(side[i]))
                    raise WorkspaceError(f"point {i}: {reason}", index=i, reason=reason)
                diag = diag[2:]
            found = self.conditioning_problem(res[0].T if name == "ik" else arrays[0], *diag)
            if found:
                i, problem = found
                prefix = f"x = {_fmt(arrays[0][i])} m: " if name == "ik" else ""
                raise WorkspaceError(f"point {i}: {prefix}{problem}", index=i, reason=prefix + problem)
        out = _unstack(res[0], n)
        finite = np.isfinite(out.reshape(n, -1)).all(axis=1)
        if not finite.all():
            i = int(np.argmin(finite))
            reason = f"{name} is not finite at " + ", ".join(f"argument {k + 1} = {_fmt(a[i])}"
                                                              for k, a in enumerate(arrays))
            raise WorkspaceError(f"point {i}: {reason}", index=i, reason=reason)
        return out

    def conditioning_problem(
        self, Q: NDArray[np.float64], disc: NDArray[np.float64], ka: NDArray[np.float64], kb: NDArray[np.float64]
    ) -> tuple[int, str] | None:
        """The first configuration whose conditioning (outputs of ``functions.conditioning``) is bad.

        Parameters
        ----------
        Q : ndarray, shape (N, 3)
            The configurations, for the message.
        disc, ka : ndarray, N entries
            Discriminant and kappa_A of each configuration.
        kb : ndarray, shape (3, N)
            kappa_B of each arm and configuration.

        Returns
        -------
        (int, str) or None
            Index and reason of the first bad one, or None if all are valid.
        """
        disc = disc.ravel()
        ka = ka.ravel()
        kb = kb.T
        tol = self.singularity_tolerance
        bad = ~((disc > 0) & (ka >= tol) & np.all(kb >= tol, axis=1))
        if not bad.any():
            return None
        i = int(np.argmax(bad))
        return i, str(self._q_problem(Q[i], float(disc[i]), float(ka[i]), kb[i]))

    def check_q_batch(self, Q: ArrayLike) -> None:
        """Validate many configurations (rows of ``Q``); raise on the first bad one.

        Parameters
        ----------
        Q : array_like
            Joint angles [rad], shape (N, 3).

        Raises
        ------
        WorkspaceError
            Naming the index of the first bad row and what is wrong with it.
        """
        self.batch("conditioning", Q)

    def check_x_batch(self, X: ArrayLike) -> NDArray[np.float64]:
        """Validate many plate positions (rows of ``X``); return their joint angles (N, 3).

        Parameters
        ----------
        X : array_like
            Plate positions [m], shape (N, 3).

        Returns
        -------
        ndarray
            Joint angles [rad], shape (N, 3), elbow-out branch.

        Raises
        ------
        WorkspaceError
            Naming the index of the first unreachable or near-singular row.
        """
        return self.batch("ik", X)


def _jit_default() -> bool:
    return jit_enabled()


def _unstack(out: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """Mapped output (rows x n*cols, points side by side) to (n,), (n, rows) or (n, rows, cols)."""
    rows = out.shape[0]
    if rows == 1 and out.shape[1] == n:
        return out.ravel().copy()
    if out.shape[1] == n:
        return out.T.copy()
    return out.reshape(rows, n, out.shape[1] // n).transpose(1, 0, 2).copy()


def _vec(dm: ca.DM) -> NDArray[np.float64]:
    return np.asarray(dm, dtype=float).ravel()


def _fmt(a: NDArray[np.float64]) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in np.asarray(a).ravel()) + ")"
