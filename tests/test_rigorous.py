"""Certified bounds by interval branch-and-bound (delta_ctrl.rigorous).

Independent checks: a closed-form maximum; 10^6 Sobol samples of the model never exceed a
certified bound; the verdict uses the certified side.
"""

from __future__ import annotations

import dataclasses
import json
import math
from typing import Any

import casadi as ca
import numpy as np
import pytest

from delta_ctrl.bounds import BoundsEngine, compute_bounds, speed_bound
from delta_ctrl.certificate import certify, inequalities
from delta_ctrl.cli import main
from delta_ctrl.errors import ConfigError
from delta_ctrl.gains import Gains
from delta_ctrl.interval import MeanValueForm
from delta_ctrl.model import DeltaModel
from delta_ctrl.rigorous import (
    MAX_BOXES_LIMIT,
    RigorousBound,
    RigorousBounds,
    RigorousEngine,
    alpha_between_samples,
    branch_and_bound,
    eig_enclosure,
    rigorous_bounds,
    rigorous_verdict,
    spectral_norm_upper,
)
from delta_ctrl.trajectory import case_trajectory
from delta_ctrl.workspace import Workspace

MODEL = DeltaModel()


@pytest.fixture(scope="module")
def engine() -> BoundsEngine:
    return BoundsEngine(MODEL, Workspace.default())


@pytest.fixture(scope="module")
def certified(engine: BoundsEngine) -> dict[str, RigorousBound]:
    sampled = engine.compute(["beta1", "beta2", "K_G"], 10**4)
    rig = RigorousEngine(engine)
    return {n: rig.compute(n, sampled=sampled[n], tol=0.05 if n == "beta1" else 0.02) for n in sampled}


def test_closed_form_maximum_is_enclosed_within_the_tolerance() -> None:
    """max of cos(u0 - 0.7) cos(u1 + 0.4) + 0.1 u2 over [-2, 2]^2 x [0, 1] is 1.1 at (0.7, -0.4, 1)."""
    u = ca.SX.sym("u", 3)
    mv = MeanValueForm(ca.Function("f", [u], [ca.cos(u[0] - 0.7) * ca.cos(u[1] + 0.4) + 0.1 * u[2]]))

    def upper(lo, hi):
        f_lo, f_hi, ok, mag = mv(lo, hi)
        return f_hi[:, 0], ok, MeanValueForm.contributions(mag, hi - lo)

    def point(P):
        return np.cos(P[:, 0] - 0.7) * np.cos(P[:, 1] + 0.4) + 0.1 * P[:, 2]

    res = branch_and_bound(upper, point, [-2, -2, 0], [2, 2, 1], tol=0.02)
    assert res.converged
    assert res.certified >= 1.1  # an enclosure: never below the true maximum
    assert res.certified <= 1.1 * 1.02 + 1e-12 and res.best <= 1.1 + 1e-15
    assert res.gap <= 0.02


def test_matrix_bounds_enclose_every_member() -> None:
    """Eigenvalue and norm bounds of interval matrices against random members (exact containment)."""
    rng = np.random.default_rng(3)
    c = rng.normal(size=(200, 3, 3))
    c = c + np.swapaxes(c, 1, 2)
    r = rng.uniform(0, 0.2, (200, 3, 3))
    r = r + np.swapaxes(r, 1, 2)
    lmin, lmax = eig_enclosure(c - r, c + r)
    nrm = spectral_norm_upper(c - r, c + r)
    for _ in range(50):
        E = rng.uniform(-1, 1, (200, 3, 3)) * r
        A = c + 0.5 * (E + np.swapaxes(E, 1, 2))
        ev = np.linalg.eigvalsh(A)
        assert np.all(lmin <= ev[:, 0]) and np.all(ev[:, -1] <= lmax)
        assert np.all(np.linalg.norm(c + E, 2, axis=(1, 2)) <= nrm)


def test_certified_bounds_hold_at_a_million_samples(engine: BoundsEngine, certified: dict[str, RigorousBound]) -> None:
    """beta1 >= certified lower, beta2 and K_G <= certified upper at 10^6 Sobol points of the whole cylinder."""
    X = engine.workspace.sample(10**6, seed=11)
    Q = MODEL.check_x_batch(X)
    ev = np.linalg.eigvalsh(MODEL.batch("mass_matrix", Q, check=False))
    g = np.linalg.norm(MODEL.batch("gravity", Q, check=False), axis=1)
    assert ev[:, 0].min() >= certified["beta1"].certified
    assert ev[:, -1].max() <= certified["beta2"].certified
    assert g.max() <= certified["K_G"].certified
    for name, b in certified.items():
        assert b.converged and b.gap <= b.tolerance, name
    # and a point value attains the bound to within the tolerance (the samples miss the corner where it lies)
    assert certified["beta2"].best >= ev[:, -1].max()


def test_alpha_between_samples_covers_the_continuous_maximum() -> None:
    """qd = sin(w t) e1 sampled at h: the certified alpha bounds the maximum on a 100x finer grid."""
    w, lam, h = 40.0, 0.5, 1e-3
    t = np.arange(0, 0.5, h) + 0.37e-3  # samples that miss the peaks
    qd = np.column_stack([np.sin(w * t), np.zeros_like(t), np.zeros_like(t)])
    qdd = np.column_stack([w * np.cos(w * t), np.zeros_like(t), np.zeros_like(t)])
    best, cert, L = alpha_between_samples(qd, qdd, lam, h)
    tf = np.linspace(t[0], t[-1], 100 * len(t))
    exact = np.abs(w * np.cos(w * tf) + lam * np.sin(w * tf)).max()
    assert best <= exact <= cert
    assert L >= w * w  # the true Lipschitz constant is about w^2


def test_gains_passing_the_sampled_certificate_but_not_the_rigorous_one_are_not_certified(
        engine: BoundsEngine, certified: dict[str, RigorousBound], coriolis_and_disturbance: dict[str, Any]) -> None:
    """Case 1's bounds: H between the right side of (15) with the sampled and with the certified bounds
    (every one a real enclosure: beta1, beta2, K_G, K_c, mu = K_c V_m, l_d and alpha between samples):
    the sampled certificate passes, the rigorous one does not."""
    traj = case_trajectory(1, model=MODEL)
    bounds = compute_bounds(MODEL, engine.workspace, qd_d=traj.qd, qdd_d=traj.qdd, t=traj.t, lam=0.5, samples=2**12,
                            engine=engine, show_progress=False)
    assert bounds.V_m.value == coriolis_and_disturbance["V_m"]  # the same V_m as the certified K_c, mu, l_d
    sampled = bounds.values()
    fine = case_trajectory(1, model=MODEL, dt=traj.dt / 20)
    alpha = rigorous_bounds(bounds, engine, names=("alpha",), alpha_fine=(fine.qd, fine.qdd, fine.dt),
                            show_progress=False).get("alpha")
    kc = coriolis_and_disturbance["K_c"]
    mu = RigorousEngine(engine).compute("mu", V_m=bounds.V_m.value, K_c=kc)
    rig = RigorousBounds({"beta1": certified["beta1"], "beta2": certified["beta2"], "K_G": certified["K_G"],
                          "K_c": kc, "mu": mu, "alpha": alpha, "l_d": coriolis_and_disturbance["l_d_bound"]}, 0.02)
    for name, b in rig.bounds.items():  # each certified side is on the safe side of the sampled value (rel. 1e-12)
        side = -1.0 if name == "beta1" else 1.0
        assert side * b.certified >= side * sampled[name] * (1 - 1e-12), name
    base = Gains.paper()
    rhs_s = inequalities(base, sampled)[0].rhs
    rhs_r = inequalities(base, rig.certified_values() | {"V_m": sampled["V_m"]})[0].rhs
    assert rhs_r > rhs_s  # the certified side is larger: there is a gap to put H into
    gains = base.replace(h=0.5 * (rhs_s + rhs_r), kp_min=2.0, kd_min=0.69, kd_max=0.7, kp_max=3.0)
    cert = certify(gains, bounds)
    assert cert.certified, cert.verdict()
    verdict = rigorous_verdict(gains, sampled, rig)
    assert not verdict.certified and verdict.missing == ()
    assert [i.id for i in verdict.inequalities if not i.holds] == ["15"]
    assert "NOT CERTIFIED" in verdict.verdict() and "certified bounds used" in verdict.verdict()
    # a bound without an enclosure: never certified, whatever the margins
    rig_missing = dataclasses.replace(rig, bounds={k: v for k, v in rig.bounds.items() if k != "l_d"})
    generous = gains.replace(h=100.0)
    assert not rigorous_verdict(generous, sampled, rig_missing).certified
    assert rigorous_verdict(generous, sampled, rig).certified


def test_branch_and_bound_rejects_bad_settings() -> None:
    f = lambda lo, hi: (hi[:, 0], np.ones(len(lo), bool), hi - lo)  # noqa: E731
    with pytest.raises(ConfigError, match="tolerance"):
        branch_and_bound(f, lambda P: P[:, 0], [0.0], [1.0], tol=0.0)
    with pytest.raises(ConfigError, match="budget"):
        branch_and_bound(f, lambda P: P[:, 0], [0.0], [1.0], max_boxes=0)
    with pytest.raises(ConfigError, match="1e\\+07"):
        branch_and_bound(f, lambda P: P[:, 0], [0.0], [1.0], max_boxes=MAX_BOXES_LIMIT + 1)


def test_branch_and_bound_keeps_to_its_budget() -> None:
    """A budget that stops the search is never exceeded (the last round splits only what it allows)."""
    def f(lo, hi):  # an upper bound that never meets the tolerance: 2 on every box, max of x is 1
        return np.full(len(lo), 2.0), np.ones(len(lo), bool), hi - lo
    for budget in (1, 2, 1001, 5000):
        res = branch_and_bound(f, lambda P: P[:, 0], [0.0], [1.0], tol=1e-9, max_boxes=budget, batch=512)
        assert res.boxes <= budget and not res.converged


def test_cli_certify_rigorous_json(capsys: pytest.CaptureFixture[str]) -> None:
    """certify --rigorous --json: certified and gap next to each sampled value; the verdict is the rigorous one."""
    code = main(["certify", "--case", "1", "--samples", "4096", "--rigorous", "--max-boxes", "3000", "--json"])
    doc = json.loads(capsys.readouterr().out)
    for name in ("beta1", "beta2", "K_c", "K_G", "mu", "alpha", "l_d"):
        entry = doc["bounds"][name]
        assert {"value", "certified", "gap"} <= set(entry), name
        side = -1 if name == "beta1" else 1
        if entry["certified"] is None:  # no finite enclosure within the small budget (JSON null, never a number)
            assert entry["converged"] is False, name
            continue
        assert side * entry["certified"] >= side * entry["value"] * (1 - 1e-12), name
    assert doc["rigorous"]["used"] == "certified"
    assert doc["certified"] is False and code == 1  # (15) fails with the paper's gains, or a bound is missing
    for name in doc["rigorous"]["missing"]:  # missing only where no finite enclosure was found
        assert doc["bounds"][name]["certified"] is None or not math.isfinite(doc["bounds"][name]["certified"])
    assert math.isfinite(doc["bounds"]["K_G"]["gap"])


def test_cli_rejects_a_box_budget_beyond_the_limit(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--rigorous", "--max-boxes", "2e7"])
    assert exc.value.code == 2
    assert "exceeds the limit of 1e+07 boxes per bound" in capsys.readouterr().err


@pytest.fixture(scope="module")
def coriolis_and_disturbance(engine: BoundsEngine) -> dict[str, Any]:
    """K_c (tolerance 10 %), beta1, beta2 (20 %) enclosed, and l_d (10 %) bounded from them; V_m of case 1.

    Looser tolerances than the CLI's 2 % keep the test short: the enclosures are as
    rigorous, only wider.
    """
    rig = RigorousEngine(engine)
    sampled = engine.compute(["beta1", "beta2", "K_c"], 10**4, refine=False, show_progress=False)
    out: dict[str, Any] = {n: rig.compute(n, sampled=sampled[n], tol=0.1 if n == "K_c" else 0.2) for n in sampled}
    traj = case_trajectory(1, model=MODEL)
    out["V_m"] = speed_bound(engine.workspace, traj.qd).value
    out["l_d_bound"] = rig.disturbance_bound(out["beta1"].certified, out["beta2"].certified, out["K_c"].certified,
                                             out["V_m"], tol=0.1)
    out["l_d"] = out["l_d_bound"].certified
    return out


def test_certified_K_c_holds_at_a_million_samples(engine: BoundsEngine, coriolis_and_disturbance) -> None:
    """||C(q, v)||_2 <= certified K_c at 10^6 points of the whole cylinder and random unit v."""
    kc = coriolis_and_disturbance["K_c"]
    assert kc.converged and kc.gap <= 0.1
    X = engine.workspace.sample(10**6, seed=5)
    Q = MODEL.check_x_batch(X)
    v = np.random.default_rng(5).normal(size=(10**6, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    norms = np.linalg.svd(MODEL.batch("coriolis_matrix", Q, v, check=False), compute_uv=False)[:, 0]
    assert norms.max() <= kc.certified
    assert kc.best >= 0.9 * kc.certified  # and a point value within the tolerance


def test_certified_l_d_holds_at_a_million_samples(engine: BoundsEngine, coriolis_and_disturbance) -> None:
    """||d|| of eq. (3), through the engine's own expression of d, <= the certified l_d at 10^6 samples
    (workspace, joint speed ball, mass vertices, torque and Coulomb vertices, w_ext on its sphere), and
    <= it at the sampled bound's IPOPT-refined local maxima; the gap reaches the fixture's 10 %."""
    V = coriolis_and_disturbance["V_m"]
    record, _ = engine.sample(["l_d"], 10**6, V_m=V, seed=3, show_progress=False)["l_d"]
    assert record[-1][0] == str(10**6)
    assert record[-1][1] <= coriolis_and_disturbance["l_d"]
    refined = engine.compute(["l_d"], 10**4, V_m=V, seed=4, show_progress=False)["l_d"].value
    assert refined <= coriolis_and_disturbance["l_d"]
    ld = coriolis_and_disturbance["l_d_bound"]
    assert ld.best <= ld.certified and ld.converged and ld.gap <= 0.1


def test_disturbance_decomposition_that_the_certified_l_d_rests_on(engine: BoundsEngine) -> None:
    """The engine's d (the true robot's dynamics solved for qdd, eq. (3)) equals
    Phi tau + (1 - Phi) w_f + kappa M_t^-1 (G_1 + C_1 qd) + (dm_g - m_g,t Phi) G_3 built from the unit-mass
    M, C, G (to 1e-12 N m; |d| <= 1 N m, so this is round-off), and ||Phi tau|| never exceeds the
    lowest-mass corner's max_v ||phi_lo(S) tau_v|| (relative 1e-12), at 2000 random states."""
    from delta_ctrl.params import lumped_masses  # noqa: PLC0415

    n = 2000
    rng = np.random.default_rng(11)
    mm, par = engine.mismatch, MODEL.params
    t_lo, t_hi = engine._box
    X = engine.workspace.sample(n, seed=11)
    Q = MODEL.check_x_batch(X)
    TH = rng.uniform(t_lo, t_hi, (n, len(t_lo)))
    TH[:8] = t_lo  # and the corner where l_d lies
    tl, V = par.torque_limit, 8.0
    TAU = rng.uniform(-tl, tl, (n, 3))
    CC = rng.uniform(-mm.coulomb_friction, mm.coulomb_friction, (n, 3))
    W = rng.normal(size=(n, 3))
    W *= mm.disturbance_bound * rng.uniform(0, 1, (n, 1)) / np.linalg.norm(W, axis=1, keepdims=True)
    QD = rng.normal(size=(n, 3))
    QD *= V * rng.uniform(0, 1, (n, 1)) / np.linalg.norm(QD, axis=1, keepdims=True)
    d = engine._disturbance(Q, QD, TH, TAU, CC, W)
    raw = dict(zip(mm.parameter_names, TH.T))
    mt, It, mgt = (np.asarray(v) for v in lumped_masses(
        raw["plate_mass"], raw["payload_mass"], raw["upper_arm_mass"], raw["forearm_mass"], raw["elbow_mass"],
        raw["motor_inertia"], upper_arm_length=par.upper_arm_length, gear_ratio=par.gear_ratio,
        share=par.forearm_elbow_share))
    m0, I0, g0 = par.inertial_vector()
    e = lambda k: np.tile(np.eye(3)[k], (n, 1))  # noqa: E731 - unit lumped masses
    S = MODEL.batch("mass_matrix_theta", Q, e(0))
    G1, G3 = MODEL.batch("gravity_theta", Q, e(0)), MODEL.batch("gravity_theta", Q, e(2))
    C1qd = np.einsum("nij,nj->ni", MODEL.batch("coriolis_matrix_theta", Q, QD, e(0)), QD)
    eye = np.eye(3)
    Mt = It[:, None, None] * eye + mt[:, None, None] * S
    Mt_inv = np.linalg.inv(Mt)
    Phi = ((It - I0)[:, None, None] * eye + (mt - m0)[:, None, None] * S) @ Mt_inv
    wf = mm.viscous_friction * QD + CC + W
    kappa = mt * I0 - m0 * It
    mv = lambda A, v: np.einsum("nij,nj->ni", A, v)  # noqa: E731
    pred = (mv(Phi, TAU) + mv(eye - Phi, wf) + kappa[:, None] * mv(Mt_inv, G1 + C1qd)
            + (mgt - g0)[:, None] * G3 - mgt[:, None] * mv(Phi, G3))
    assert np.abs(pred - d).max() <= 1e-12
    mt_lo, It_lo, _ = lumped_masses(*(t_lo[mm.parameter_names.index(k)] for k in (
        "plate_mass", "payload_mass", "upper_arm_mass", "forearm_mass", "elbow_mass", "motor_inertia")),
        upper_arm_length=par.upper_arm_length, gear_ratio=par.gear_ratio, share=par.forearm_elbow_share)
    M_lo = It_lo * eye + mt_lo * S
    phi_lo = ((It_lo - I0) * eye + (mt_lo - m0) * S) @ np.linalg.inv(M_lo)
    verts = tl * np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    corner = np.linalg.norm(np.einsum("nij,vj->nvi", phi_lo, verts), axis=2).max(axis=1)
    assert np.all(np.linalg.norm(mv(Phi, TAU), axis=1) <= corner * (1 + 1e-12))


def test_dominant_corner_check_agrees_with_point_values(engine: BoundsEngine) -> None:
    """The interval check of which mass corner's |phi(lam)| dominates agrees with a grid of 10^4 point values."""
    rig = RigorousEngine(engine)
    m0, I0, _ = MODEL.params.inertial_vector()
    lam = np.linspace(0.012, 0.114, 10**4)

    def phi(d):
        return 1.0 - (I0 + m0 * lam) / (I0 + d[1] + (m0 + d[0]) * lam)

    symmetric = (np.array([-0.0035, -2.1e-4, 0.0]), np.array([0.0035, 2.1e-4, 0.0]))
    crossing = (np.array([-0.0035, 2.1e-4, 0.0]), np.array([0.0035, -2.1e-4, 0.0]))  # phi changes sign in lam
    for lo, hi in (symmetric, symmetric[::-1], crossing):
        diff = np.abs(phi(lo)) - np.abs(phi(hi))
        expect = "lo" if diff.min() >= 0 else "hi" if diff.max() <= 0 else None
        assert rig._dominant_corner(0.012, 0.114, lo, hi) == expect
    assert rig._dominant_corner(0.012, 0.114, *symmetric) == "lo"


def test_cli_rejects_bad_rigorous_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--rigorous", "--tolerance", "2"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--rigorous", "--max-boxes", "0"])
    assert exc.value.code == 2
