"""Certified bounds by interval branch-and-bound (delta_ctrl.rigorous).

Independent checks: a closed-form maximum; 10^6 Sobol samples of the model never exceed a
certified bound; the verdict uses the certified side.
"""

from __future__ import annotations

import dataclasses
import json
import math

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


def _stand_in(name: str, value: float) -> RigorousBound:
    """A bound taken as enclosed at ``value`` (stands in for an enclosure the test does not compute)."""
    return RigorousBound(name, "max", value, value, 0, 0.0, True, 0.02, "stand-in for the test")


def test_gains_passing_the_sampled_certificate_but_not_the_rigorous_one_are_not_certified(
        engine: BoundsEngine, certified: dict[str, RigorousBound]) -> None:
    """H sits between the right side of (15) with sampled and with certified beta2, K_G: sampled passes, rigorous fails."""
    traj_qd = np.array([[2.0, -1.0, 0.5], [3.0, 1.0, -2.0]])
    traj_qdd = np.array([[50.0, -20.0, 10.0], [-60.0, 30.0, 5.0]])
    bounds = compute_bounds(MODEL, engine.workspace, qd_d=traj_qd, qdd_d=traj_qdd, lam=0.5, samples=2**12,
                            engine=engine, show_progress=False)
    sampled = bounds.values()
    rig_values = {**sampled, "beta2": certified["beta2"].certified, "K_G": certified["K_G"].certified}
    base = Gains.paper()
    rhs_s = inequalities(base, sampled)[0].rhs
    rhs_r = inequalities(base, rig_values)[0].rhs
    assert rhs_r > rhs_s  # the certified side is larger: there is a gap to put H into
    gains = base.replace(h=0.5 * (rhs_s + rhs_r), kp_min=2.0, kd_min=0.69, kd_max=0.7, kp_max=3.0)
    cert = certify(gains, bounds)
    assert cert.certified, cert.verdict()
    rig = RigorousBounds({"beta1": certified["beta1"], "beta2": certified["beta2"], "K_G": certified["K_G"],
                          **{n: _stand_in(n, sampled[n]) for n in ("K_c", "mu", "alpha", "l_d")}}, 0.02)
    verdict = rigorous_verdict(gains, sampled, rig)
    assert not verdict.certified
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
def coriolis_and_disturbance(engine: BoundsEngine) -> dict[str, RigorousBound | float]:
    """K_c (tolerance 10 %), beta1, beta2 (20 %) enclosed, and l_d bounded from them; V_m of case 1.

    Looser tolerances than the CLI's 2 % keep the test short: the enclosures are as
    rigorous, only wider.
    """
    rig = RigorousEngine(engine)
    sampled = engine.compute(["beta1", "beta2", "K_c"], 10**4, refine=False, show_progress=False)
    out: dict[str, RigorousBound | float] = {
        n: rig.compute(n, sampled=sampled[n], tol=0.1 if n == "K_c" else 0.2) for n in sampled}
    traj = case_trajectory(1, model=MODEL)
    out["V_m"] = speed_bound(engine.workspace, traj.qd).value
    out["l_d"] = rig.disturbance_bound(out["beta1"].certified, out["beta2"].certified, out["K_c"].certified,
                                       out["V_m"])[0]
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
    (workspace, joint speed ball, mass vertices, torque and Coulomb vertices, w_ext on its sphere)."""
    V = coriolis_and_disturbance["V_m"]
    record, _ = engine.sample(["l_d"], 10**6, V_m=V, seed=3, show_progress=False)["l_d"]
    assert record[-1][0] == str(10**6)
    assert record[-1][1] <= coriolis_and_disturbance["l_d"]


def test_cli_rejects_bad_rigorous_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--rigorous", "--tolerance", "2"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["certify", "--rigorous", "--max-boxes", "0"])
    assert exc.value.code == 2
