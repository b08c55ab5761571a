"""The tuner: a problem with a known optimum found another way, the search box and the law's
well-formedness, the hold rule, divergence as infeasibility, reproducibility, Ctrl-C, and the
certificate's pre-check."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sl
from scipy.optimize import minimize

from delta_ctrl import ConfigError, DeltaModel
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.gains import Gains
from delta_ctrl.plant import PlantSpec
from delta_ctrl.simulate import Reference
from delta_ctrl.tuning import (
    DEFAULT_BOUNDS,
    TuningProblem,
    decision_variables,
    search_box,
    search_hold,
    tune,
)

PAPER = Gains.paper()
#: NPD as a linear PD: alpha = 1 makes (13)-(14) K_p0 and K_d0, the clips far outside.
LINEAR_PD = dict(alpha1=1.0, alpha2=1.0, kp_min=0.2, kp_max=1e4, kd_min=0.01, kd_max=1e3, delta1=0.1, delta2=0.1)
DELAYED = PlantSpec(name="delayed", delay_samples=1)  # exact sensors, the computation delay, no limit


@pytest.fixture(scope="module")
def vm_model() -> DeltaModel:
    # CasADi's virtual machine: no compile for this structure, quick for runs this short
    return DeltaModel(jit=False)


def _bump(model: DeltaModel, a: float = 2e-3, duration: float = 0.3) -> tuple[Reference, np.ndarray]:
    """Joint 1 moves by a (1 - cos) bump of ``a`` rad at the home position; the others hold."""
    q0 = model.home()
    t = np.arange(0.0, duration + 1e-12, 1e-3)
    Q = np.tile(q0, (len(t), 1))
    QD = np.zeros_like(Q)
    Q[:, 0] += a * (1 - np.cos(2 * np.pi * t / duration)) / 2
    QD[:, 0] = a * np.pi / duration * np.sin(2 * np.pi * t / duration)
    return Reference(t, Q, QD, model.batch("fk", Q)), q0


def _linear_rmse(model: DeltaModel, ref: Reference, q0: np.ndarray, kp: float, kd: float) -> tuple[float, float]:
    """RMSE (34) and peak torque of the PD with a one-sample delay on the model linearised at q0.

    Written apart from the simulator: M(q0), G(q0) and dG/dq (central differences) give
    ``M0 dq'' = u - G0 - Gq dq``, discretised exactly with a zero-order hold (matrix
    exponential); the Cartesian error is J(q0) (dq_d - dq).
    """
    M0, G0, J0 = model.mass_matrix(q0), model.gravity(q0), model.jacobian(q0)
    eps = 1e-6
    Gq = np.column_stack([(model.gravity(q0 + eps * e) - model.gravity(q0 - eps * e)) / (2 * eps) for e in np.eye(3)])
    Mi = np.linalg.inv(M0)
    big = np.zeros((10, 10))
    big[:3, 3:6] = np.eye(3)
    big[3:6, :3] = -Mi @ Gq
    big[3:6, 6:9] = Mi
    big[3:6, 9] = -Mi @ G0
    E = sl.expm(big * ref.dt)
    Ad, Bd = E[:6, :6], E[:6, 6:]
    x = np.concatenate([np.zeros(3), ref.qd[0]])
    u_prev, err2, peak = np.zeros(3), 0.0, 0.0
    for k in range(len(ref.t)):
        e, ed = ref.q[k] - q0 - x[:3], ref.qd[k] - x[3:]
        err2 += float(np.sum((J0 @ e) ** 2))
        tau = kp * e + kd * ed
        peak = max(peak, float(np.abs(tau).max()))
        x = Ad @ x + Bd @ np.append(u_prev, 1.0)
        u_prev = tau
    return float(np.sqrt(err2 / len(ref.t))), peak


def test_finds_the_known_optimum_of_a_linear_pd(vm_model: DeltaModel) -> None:
    # The best PD gains for a small motion near a fixed point, with the one-sample delay
    # that makes high gains oscillate: an interior optimum. Found another way: Nelder-Mead
    # on the linearised, exactly discretised model above (independent of the simulator and
    # of differential evolution), from a coarse grid's best point.
    ref, q0 = _bump(vm_model)

    def f(u: np.ndarray) -> float:
        r, peak = _linear_rmse(vm_model, ref, q0, 10 ** u[0], 10 ** u[1])
        return r if np.isfinite(r) and peak <= vm_model.params.torque_limit else 1.0

    grid = [(a, b) for a in np.linspace(2.0, 4.5, 6) for b in np.linspace(-1.0, 1.0, 5)]
    start = min(grid, key=lambda u: f(np.array(u)))
    opt = minimize(f, start, method="Nelder-Mead", options={"xatol": 1e-4, "fatol": 1e-13})
    kp_best, kd_best = 10 ** opt.x
    # without the sampled-loop stability constraint: the optimum Nelder-Mead finds is the unconstrained one
    problem = TuningProblem(vm_model, DELAYED, ref, ControllerSpec("npd"), fixed=LINEAR_PD,
                            bounds={"kp0": (1.0, 1e5), "kd0": (0.01, 10.0)}, lead_in=0.0, stability=None)
    assert problem.names == ("kp0", "kd0")
    res = tune(problem, 320, seed=1, show_progress=False)
    best = res.best
    assert best is not None and best.feasible
    # the optimum is interior (not on the box) and the tuner finds it: gains within 3 %,
    # the RMSE within 0.5 % of the linear optimum (the linearisation itself is good to ~1e-4)
    assert 1.0 < kp_best < 1e5 and 0.01 < kd_best < 10.0
    assert best.gains.kp0 == pytest.approx(kp_best, rel=0.03)
    assert best.gains.kd0 == pytest.approx(kd_best, rel=0.03)
    assert best.summary["rmse"] == pytest.approx(opt.fun, rel=5e-3)
    lin_at_tuned, _ = _linear_rmse(vm_model, ref, q0, best.gains.kp0, best.gains.kd0)
    assert best.summary["rmse"] == pytest.approx(lin_at_tuned, rel=1e-3)  # simulator vs linear model


def test_same_seed_same_result_and_divergence_is_infeasible(vm_model: DeltaModel) -> None:
    ref, _ = _bump(vm_model, duration=0.1)
    # no stability screen: the diverging candidate must be run (the screen would reject it unrun)
    kw = dict(fixed=LINEAR_PD, bounds={"kp0": (1.0, 1e5), "kd0": (0.01, 50.0)}, lead_in=0.0, stability=None)
    a = tune(TuningProblem(vm_model, DELAYED, ref, ControllerSpec("npd"), **kw), 48, seed=3, show_progress=False)
    b = tune(TuningProblem(vm_model, DELAYED, ref, ControllerSpec("npd"), **kw), 48, seed=3, show_progress=False)
    assert a.best.gains == b.best.gains
    assert [e.objective for e in a.history] == [e.objective for e in b.history]
    # K_d = 50 N m s/rad at T = 1 ms diverges: infeasible, ranked last, never an exception
    problem = TuningProblem(vm_model, DELAYED, ref, ControllerSpec("npd"), **kw)
    stiff = problem.evaluate([(Gains(**{**PAPER.as_dict(), **LINEAR_PD, "kp0": 10.0, "kd0": 50.0}), 1.0)])[0]
    assert stiff.diverged and not stiff.feasible
    assert stiff.objective > max(e.objective for e in a.history if e.diverged is None)


def test_ctrl_c_returns_the_best_so_far(vm_model: DeltaModel, monkeypatch: pytest.MonkeyPatch) -> None:
    ref, _ = _bump(vm_model, duration=0.1)
    problem = TuningProblem(vm_model, DELAYED, ref, ControllerSpec("npd"), fixed=LINEAR_PD, lead_in=0.0, stability=None)
    calls = {"n": 0}
    real = problem.evaluate

    def interrupted(cands):  # the third generation is interrupted
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(cands)

    monkeypatch.setattr(problem, "evaluate", interrupted)
    res = tune(problem, 1000, seed=0, popsize=8, show_progress=False)
    assert res.interrupted and res.status == "interrupted"
    assert len(res.history) == 16 and res.best is not None
    assert res.best.summary["rmse"] <= min(e.objective for e in res.history) * 1.5


def test_decoded_gains_keep_the_law_well_formed(vm_model: DeltaModel) -> None:
    ref, _ = _bump(vm_model, duration=0.05)
    problem = TuningProblem(vm_model, DELAYED, ref, ControllerSpec("npd-smc", "sat"))
    assert problem.names == decision_variables(ControllerSpec("npd-smc", "sat"))
    assert problem.names[-1] == "phi" and len(problem.names) == 13
    rng = np.random.default_rng(0)
    lo, hi = np.array(problem.scipy_bounds).T
    for u in rng.uniform(lo, hi, (200, len(lo))):
        g, phi = problem.decode(u)  # Gains validates > 0 and kp_min <= kp_max, kd_min <= kd_max
        assert g.kp_min <= g.kp_max and g.kd_min <= g.kd_max and phi > 0
        for name in problem.names:
            value = phi if name == "phi" else getattr(g, name)
            assert DEFAULT_BOUNDS[name][0] <= value <= DEFAULT_BOUNDS[name][1] * (1 + 1e-12), name
    g, phi = problem.decode(problem.encode(PAPER, 0.7))
    for name, value in PAPER.as_dict().items():
        assert getattr(g, name) == pytest.approx(value, rel=1e-12)
    assert phi == pytest.approx(0.7, rel=1e-12)


@pytest.mark.parametrize("spec, fixed, bounds, match", [
    (ControllerSpec("npd-smc"), {}, {"lam": (5.0, 1.0)}, r"bounds of 'lam': min 5 > max 1"),
    (ControllerSpec("npd-smc"), {}, {"kp_min": (1.0, 500.0)}, r"'kp_min' .* must lie at or below"),
    (ControllerSpec("npd-smc"), {}, {"h": (1.0, 5.0)}, r"exceeds tau_max = 3.5 N m"),
    (ControllerSpec("npd-smc"), {}, {"gamma": (1.0, 5.0)}, r"unknown variable 'gamma'"),
    (ControllerSpec("npd"), {}, {"kp0": (1.0, 1e6)}, r"bounds of 'kp0' \(1, 1e\+06\) leave the gain's range \(0, 100000\]"),
    (ControllerSpec("npd-smc"), {"kp0": -1.0}, {}, r"fixed gain 'kp0' must be a number > 0"),
    (ControllerSpec("pd-smc"), {"kp0": 1.0, "kd0": 0.1, "lam": 2.0, "h": 1.0}, {}, r"is fixed: nothing to tune"),
])
def test_bad_search_box_is_refused(spec: ControllerSpec, fixed: dict, bounds: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        search_box(spec, fixed, bounds, 3.5)


def test_search_hold_follows_the_measured_rule() -> None:
    smc, npd = ControllerSpec("npd-smc"), ControllerSpec("npd")
    assert search_hold(PAPER, smc) == 8.0  # 4 / 0.5 = 8 s
    assert search_hold(PAPER.replace(lam=20.0), smc) == 0.25  # 0.2 s -> the 0.25 s floor
    assert search_hold(PAPER.replace(lam=3.0), smc) == 2.0  # 1.33 s -> 2 s
    assert search_hold(PAPER, npd) == 4.0  # 4 K_dmax / K_pmin = 2.33 s -> 4 s
    assert search_hold(PAPER.replace(lam=0.01), smc) == 20.0  # at most 20 s


def test_verification_taking_the_comparisons_runs_equals_running_them(model: DeltaModel) -> None:
    """With ``known`` the paper's row takes compare's NPD-SMC runs (the same protocol, first 2 of 3 offsets) and
    every figure of the row is what it is when they run again (tolerance 0); other gains run afresh."""
    from delta_ctrl.compare import compare
    from delta_ctrl.plant import load_plant
    from delta_ctrl.trajectory import case_trajectory

    lab = load_plant("lab")
    cmp = compare(1, plant=lab, model=model, ensemble=3)
    traj = case_trajectory(1, model=model)
    took, ran = (TuningProblem(model, lab, traj, ControllerSpec("npd-smc", "sign"), verify_ensemble=2, stability=None,
                               known=k) for k in (cmp, None))
    a, b = took.verify(PAPER, keep_runs=True), ran.verify(PAPER, keep_runs=True)
    assert a.runs is not None and all(r is s for r, s in zip(a.runs, cmp.runs["npd-smc"][:2]))
    assert a.as_dict() == b.as_dict()
    for x, y in zip(a.runs, b.runs):
        np.testing.assert_array_equal(x.q, y.q)
        np.testing.assert_array_equal(x.tau, y.tau)
    other = took.verify(PAPER.replace(h=1.9), keep_runs=True)
    assert other.runs is not None and not any(r is s for r in other.runs for s in cmp.runs["npd-smc"])
