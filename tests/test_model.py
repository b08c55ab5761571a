"""The symbolic Delta model against independent checks.

Kinematics: fk and ik against each other, J against finite differences of fk and
against the velocity relation A xdot = B qdot, Jdot against finite differences of J.
Dynamics: M symmetric positive definite (P1), Mdot - 2C skew-symmetric (P3),
Lagrange's equations, the power balance along an integrated motion, ID against FD,
and every value at the symmetric home position against a closed form derived by hand.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_ctrl import DeltaModel, DeltaParams, WorkspaceError
from delta_ctrl.model import ARM_AZIMUTHS, HOME_POSITION

from .strategies import joint_rates, workspace_points

SETTINGS = settings(max_examples=60, deadline=None)


# ---------------------------------------------------------------- kinematics
@SETTINGS
@given(x=workspace_points())
def test_fk_of_ik_is_identity(model: DeltaModel, x: np.ndarray) -> None:
    np.testing.assert_allclose(model.fk(model.ik(x)), x, rtol=0, atol=1e-12)


@SETTINGS
@given(x=workspace_points(), dq=st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3))
def test_ik_of_fk_is_identity(model: DeltaModel, x: np.ndarray, dq: list[float]) -> None:
    # q drawn around the workspace: ik of a workspace point, perturbed per joint.
    q = model.ik(x) + np.array(dq)
    np.testing.assert_allclose(model.ik(model.fk(q)), q, rtol=0, atol=1e-12)


def test_loop_closure_holds_at_fk(model: DeltaModel, params: DeltaParams, rng: np.random.Generator) -> None:
    # Independent of the trilateration: each forearm has length L_B (1e-12 m).
    for x in _cylinder(rng, 50):
        q = model.ik(x)
        xf = model.fk(q)
        for i, phi in enumerate(ARM_AZIMUTHS):
            u = np.array([math.cos(phi), math.sin(phi), 0.0])
            elbow = (params.base_radius + params.upper_arm_length * math.cos(q[i])) * u - params.upper_arm_length * math.sin(q[i]) * np.array([0, 0, 1.0])
            assert np.linalg.norm(elbow - (xf + params.platform_radius * u)) == pytest.approx(params.forearm_length, abs=1e-12)
        # below the elbows
        assert xf[2] < -params.upper_arm_length * np.sin(q).max()


@SETTINGS
@given(x=workspace_points())
def test_jacobian_against_central_differences(model: DeltaModel, x: np.ndarray) -> None:
    q = model.ik(x)
    h = 1e-6
    fd = np.column_stack([(model.fk(q + h * e) - model.fk(q - h * e)) / (2 * h) for e in np.eye(3)])
    # truncation ~ h^2 |x'''| ~ 1e-12, round-off ~ eps/h ~ 1e-10
    np.testing.assert_allclose(model.jacobian(q), fd, rtol=0, atol=1e-8)


def test_jacobian_solves_velocity_relation(model: DeltaModel, params: DeltaParams, rng: np.random.Generator) -> None:
    # A J = B with A_i = (x - c_i)^T and B_ii = (x - c_i) . c_i'(q_i), written here in numpy.
    R, r, la = params.base_radius, params.platform_radius, params.upper_arm_length
    for x in _cylinder(rng, 30):
        q = model.ik(x)
        A = np.zeros((3, 3))
        B = np.zeros((3, 3))
        for i, phi in enumerate(ARM_AZIMUTHS):
            u = np.array([math.cos(phi), math.sin(phi), 0.0])
            c = (R - r + la * math.cos(q[i])) * u - la * math.sin(q[i]) * np.array([0, 0, 1.0])
            dc = -la * math.sin(q[i]) * u - la * math.cos(q[i]) * np.array([0, 0, 1.0])
            A[i] = x - c
            B[i, i] = (x - c) @ dc
        np.testing.assert_allclose(A @ model.jacobian(q), B, rtol=0, atol=1e-13)


@SETTINGS
@given(x=workspace_points(), qd=joint_rates())
def test_jacobian_dot_against_differences_of_j(model: DeltaModel, x: np.ndarray, qd: np.ndarray) -> None:
    q = model.ik(x)
    h = 1e-6
    fd = (model.jacobian(q + h * qd) - model.jacobian(q - h * qd)) / (2 * h)
    scale = max(1.0, float(np.abs(qd).max()))
    np.testing.assert_allclose(model.jacobian_dot(q, qd), fd, rtol=0, atol=1e-7 * scale)


# ---------------------------------------------------------------- dynamics
@SETTINGS
@given(x=workspace_points())
def test_mass_matrix_symmetric_positive_definite(model: DeltaModel, x: np.ndarray) -> None:
    M = model.mass_matrix(model.ik(x))
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-15)
    # P1: M >= I_b > 0, since m_nt J^T J is positive semidefinite (rel. 1e-12)
    assert np.linalg.eigvalsh(M).min() >= model.params.arm_inertia * (1 - 1e-12)


def _mdot(model: DeltaModel) -> ca.Function:
    q = ca.SX.sym("q", 3)
    qd = ca.SX.sym("qd", 3)
    M = model.functions.mass_matrix(q)
    return ca.Function("Mdot", [q, qd], [ca.reshape(ca.jtimes(ca.vec(M), q, qd), 3, 3)])


@SETTINGS
@given(x=workspace_points(), qd=joint_rates())
def test_mdot_minus_2c_is_skew_symmetric(model: DeltaModel, x: np.ndarray, qd: np.ndarray) -> None:
    q = model.ik(x)
    mdot = np.asarray(_mdot(model)(q, qd))
    S = mdot - 2 * model.coriolis_matrix(q, qd)
    np.testing.assert_allclose(S + S.T, 0.0, rtol=0, atol=1e-10)
    # P3, eq. (6), for an arbitrary vector
    v = np.array([0.3, -1.1, 0.7])
    assert v @ S @ v == pytest.approx(0.0, abs=1e-10)


def test_mdot_against_finite_differences(model: DeltaModel, rng: np.random.Generator) -> None:
    f = _mdot(model)
    for x in _cylinder(rng, 20):
        q = model.ik(x)
        qd = rng.uniform(-10, 10, 3)
        h = 1e-6
        fd = (model.mass_matrix(q + h * qd) - model.mass_matrix(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(np.asarray(f(q, qd)), fd, rtol=0, atol=1e-8)


@SETTINGS
@given(x=workspace_points(), qd=joint_rates())
def test_lagrange_equations(model: DeltaModel, x: np.ndarray, qd: np.ndarray) -> None:
    # C qd = Mdot qd - 1/2 d(qd^T M qd)/dq, the gradient by central differences.
    q = model.ik(x)
    h = 1e-6
    grad = np.array([
        (qd @ model.mass_matrix(q + h * e) @ qd - qd @ model.mass_matrix(q - h * e) @ qd) / (2 * h)
        for e in np.eye(3)
    ])
    mdot = np.asarray(_mdot(model)(q, qd))
    lhs = model.coriolis_matrix(q, qd) @ qd
    np.testing.assert_allclose(lhs, mdot @ qd - 0.5 * grad, rtol=0, atol=1e-7 * max(1.0, float(qd @ qd)))


def _energy(model: DeltaModel, q: np.ndarray, qd: np.ndarray) -> float:
    return float(model.functions.kinetic_energy(q, qd)) + float(model.functions.potential_energy(q))


def _rk4_step(model: DeltaModel, q, qd, tau, h):
    f = model.functions.forward_dynamics

    def rhs(q, qd):
        return qd, np.asarray(f(q, qd, tau)).ravel()

    k1 = rhs(q, qd)
    k2 = rhs(q + h / 2 * k1[0], qd + h / 2 * k1[1])
    k3 = rhs(q + h / 2 * k2[0], qd + h / 2 * k2[1])
    k4 = rhs(q + h * k3[0], qd + h * k3[1])
    return (q + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
            qd + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))


def test_power_balance_along_integrated_motion(model: DeltaModel, rng: np.random.Generator) -> None:
    # d/dt (T + V) = qd^T tau. With a constant torque the work is exactly tau . (q(t) - q(0)),
    # so the energy change along an RK4-integrated motion must equal it (RK4 error only).
    for x in _cylinder(rng, 6):
        q, qd = model.ik(x), rng.uniform(-5, 5, 3)
        tau = rng.uniform(-1, 1, 3)
        q0, e0 = q.copy(), _energy(model, q, qd)
        for _ in range(100):
            q, qd = _rk4_step(model, q, qd, tau, 1e-4)
        work = float(tau @ (q - q0))
        assert _energy(model, q, qd) - e0 == pytest.approx(work, rel=1e-8, abs=1e-12)


@SETTINGS
@given(x=workspace_points(), qd=joint_rates(), tau=st.lists(st.floats(-3.5, 3.5), min_size=3, max_size=3).map(np.array))
def test_inverse_dynamics_inverts_forward_dynamics(model: DeltaModel, x, qd, tau) -> None:
    q = model.ik(x)
    qdd = model.forward_dynamics(q, qd, tau)
    np.testing.assert_allclose(model.inverse_dynamics(q, qd, qdd), tau, rtol=0, atol=1e-11)


@SETTINGS
@given(x=workspace_points(), qd=joint_rates(), tau=st.lists(st.floats(-3.5, 3.5), min_size=3, max_size=3).map(np.array))
def test_velocity_relation_dynamics_equal_the_ad_dynamics(model: DeltaModel, x, qd, tau) -> None:
    # Two derivations of the same model: AD through the closed-form FK, and the
    # differentiated velocity relation A xdot = B qdot with G by the chain rule.
    q = model.ik(x)
    f = model.functions
    qdd = np.asarray(f.forward_dynamics(q, qd, tau)).ravel()
    qdd_vr = np.asarray(f.forward_dynamics_vr(q, qd, tau)).ravel()
    np.testing.assert_allclose(qdd_vr, qdd, rtol=1e-10, atol=1e-10)
    tau_vr = np.asarray(f.inverse_dynamics_vr(q, qd, qdd)).ravel()
    np.testing.assert_allclose(tau_vr, tau, rtol=0, atol=1e-11)


def test_gravity_is_gradient_of_potential_by_differences(model: DeltaModel, rng: np.random.Generator) -> None:
    for x in _cylinder(rng, 20):
        q = model.ik(x)
        h = 1e-6
        fd = np.array([(float(model.functions.potential_energy(q + h * e)) - float(model.functions.potential_energy(q - h * e))) / (2 * h) for e in np.eye(3)])
        np.testing.assert_allclose(model.gravity(q), fd, rtol=0, atol=1e-9)


# ---------------------------------------------------------------- closed form at home
def test_home_position_against_hand_derived_closed_form(model: DeltaModel, params: DeltaParams) -> None:
    """At x = (0, 0, z0) all three arms are equal; derived by hand (see below)."""
    R, r = params.base_radius, params.platform_radius
    la, lb, g = params.upper_arm_length, params.forearm_length, params.gravity
    z0 = HOME_POSITION[2]
    a0 = R - r
    # IK: a0 cos q + z0 sin q = k
    k = (lb**2 - la**2 - a0**2 - z0**2) / (2 * la)
    qh = math.atan2(z0, a0) + math.acos(k / math.hypot(a0, z0))
    # A_i = -w u_i^T + h e_z^T, B = b 1 with w = a0 + L_A cos q, h = z0 + L_A sin q,
    # b = L_A (a0 sin q - z0 cos q). Since sum(u_i) = 0 and u_i.u_j = -1/2 (i != j):
    # A A^T = 3/2 w^2 (1 - P) + 3 h^2 P, P = 11^T/3, J^T J = b^2 (A A^T)^-1,
    # and dz/dq_i = b / (3 h).
    w = a0 + la * math.cos(qh)
    hh = z0 + la * math.sin(qh)
    b = la * (a0 * math.sin(qh) - z0 * math.cos(qh))
    P = np.full((3, 3), 1.0 / 3.0)
    M = params.arm_inertia * np.eye(3) + params.travelling_mass * b**2 * (
        2.0 / (3.0 * w**2) * (np.eye(3) - P) + 1.0 / (3.0 * hh**2) * P
    )
    G = -g * la * math.cos(qh) * (params.upper_arm_mass / 2 + params.elbow_lumped_mass) + params.travelling_mass * g * b / (3 * hh)

    q = model.home()
    np.testing.assert_allclose(q, qh, rtol=0, atol=1e-14)
    np.testing.assert_allclose(model.fk(q), HOME_POSITION, rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.jacobian(q)[2], b / (3 * hh), rtol=1e-13)
    np.testing.assert_allclose(model.mass_matrix(q), M, rtol=1e-13)
    np.testing.assert_allclose(model.gravity(q), G, rtol=1e-13)
    # at rest there is no Coriolis term
    np.testing.assert_allclose(model.coriolis_matrix(q, np.zeros(3)), 0.0, atol=0)


# ---------------------------------------------------------------- batched path
def test_batch_equals_loop(model: DeltaModel, rng: np.random.Generator) -> None:
    X = _cylinder(rng, 64)
    Q = model.check_x_batch(X)
    Qd = rng.uniform(-10, 10, (64, 3))
    np.testing.assert_allclose(Q, np.array([model.ik(x) for x in X]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(model.batch("fk", Q), X, rtol=0, atol=1e-12)
    for name, args, single in [
        ("mass_matrix", (Q,), model.mass_matrix),
        ("gravity", (Q,), model.gravity),
        ("jacobian", (Q,), model.jacobian),
        ("coriolis_matrix", (Q, Qd), model.coriolis_matrix),
        ("jacobian_dot", (Q, Qd), model.jacobian_dot),
    ]:
        out = model.batch(name, *args)
        ref = np.array([single(*row) for row in zip(*args)])
        assert out.shape == ref.shape
        np.testing.assert_allclose(out, ref, rtol=1e-15, atol=1e-15)
    V = model.batch("potential_energy", Q)
    assert V.shape == (64,)


def test_batch_names_the_first_bad_point(model: DeltaModel) -> None:
    X = np.array([[0, 0, -0.4], [0, 0, -0.41], [0.6, 0.0, -0.4], [0, 0, -0.9]])
    with pytest.raises(WorkspaceError, match=r"point 2: x = \(0.6, 0, -0.4\) m is not reachable"):
        model.check_x_batch(X)
    with pytest.raises(WorkspaceError, match="point 1: argument 1 .* is not finite"):
        model.batch("mass_matrix", [[0.6, 0.6, 0.6], [np.nan, 0, 0]])


# ---------------------------------------------------------------- bad input
def test_unreachable_point(model: DeltaModel) -> None:
    with pytest.raises(WorkspaceError, match=r"x = \(0.5, 0, -0.4\) m is not reachable: arm 2"):
        model.ik([0.5, 0.0, -0.4])
    with pytest.raises(WorkspaceError, match="not reachable"):
        model.ik([0.0, 0.0, -0.9])


def test_near_serial_singularity_at_full_stretch(model: DeltaModel) -> None:
    # On the axis the arms straighten at z = -0.578035 m; 5 um above it the
    # forearm is almost aligned with the upper arm's motion: B_ii ~ 0.
    with pytest.raises(WorkspaceError, match="serial singularity of arm"):
        model.ik([0.0, 0.0, -0.57803])


def test_near_parallel_singularity(model: DeltaModel) -> None:
    # Found by minimising |det A| (arms raised, forearms coplanar): det A ~ 6e-14.
    q = np.array([-2.34903342, -2.02530886, -2.02530886])
    with pytest.raises(WorkspaceError, match=r"parallel singularity \(det A ~ 0\)"):
        model.fk(q)
    with pytest.raises(WorkspaceError, match="parallel singularity"):
        model.mass_matrix(q)


def test_loop_cannot_close(model: DeltaModel) -> None:
    with pytest.raises(WorkspaceError, match="forearm spheres do not meet"):
        # three sphere centres almost on a line: their circumcircle exceeds L_B
        model.fk([0.86, -1.45, -2.88])


def test_not_finite_and_wrong_shape(model: DeltaModel) -> None:
    with pytest.raises(WorkspaceError, match="not finite"):
        model.gravity([np.nan, 0.5, 0.5])
    with pytest.raises(WorkspaceError, match=r"must have shape \(3,\)"):
        model.fk([0.5, 0.5])
    with pytest.raises(WorkspaceError, match="qd = .* not finite"):
        model.coriolis_matrix(model.home(), [np.inf, 0, 0])


def test_no_nan_is_ever_returned(model: DeltaModel, rng: np.random.Generator) -> None:
    # Random joint angles all over the circle: either finite values or WorkspaceError.
    for q in rng.uniform(-math.pi, math.pi, (300, 3)):
        try:
            out = [model.fk(q), model.mass_matrix(q), model.gravity(q)]
        except WorkspaceError:
            continue
        assert all(np.all(np.isfinite(o)) for o in out)


def _cylinder(rng: np.random.Generator, n: int) -> np.ndarray:
    rho = 0.15 * np.sqrt(rng.random(n))
    th = 2 * np.pi * rng.random(n)
    return np.column_stack([rho * np.cos(th), rho * np.sin(th), rng.uniform(-0.47, -0.33, n)])


def test_mass_parametric_dynamics_equal_a_model_built_for_those_masses(model: DeltaModel, params: DeltaParams,
                                                                       rng: np.random.Generator) -> None:
    """M, C, G with the lumped masses as an input (``*_theta``), at another robot's lumped
    masses, against a model built for that robot; at the model's own masses, against itself."""
    other_params = params.replace(plate_mass=1.3 * params.plate_mass, payload_mass=0.2, forearm_mass=0.8 * params.forearm_mass,
                                  motor_inertia=1.5 * params.motor_inertia)
    other = DeltaModel(other_params, jit=False)
    f = model.functions
    for x in ([0.05, -0.03, -0.42], [-0.1, 0.02, -0.36], [0.0, 0.0, -0.40]):
        q, qd = model.ik(np.array(x)), rng.normal(size=3)
        for th, ref in ((other_params.inertial_vector(), other), (params.inertial_vector(), model)):
            # equal to round-off (the same expressions, theta substituted at run time): 1e-12 relative
            np.testing.assert_allclose(np.array(f.mass_matrix_theta(q, th)), ref.mass_matrix(q), rtol=1e-12, atol=0)
            np.testing.assert_allclose(np.array(f.coriolis_matrix_theta(q, qd, th)), ref.coriolis_matrix(q, qd),
                                       rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(np.array(f.gravity_theta(q, th)).ravel(), ref.gravity(q), rtol=1e-12, atol=0)
