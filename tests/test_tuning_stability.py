"""The tuner's stability constraint (delta_ctrl.linear.LoopScreen) against independent checks.

- The screen's spectral radius against the eigenvalues of a closed loop written here from
  scratch (ZOH by a matrix exponential, the delay and the velocity filter as states), and
  its margins against python-control's ``stability_margins`` (``delta-ctrl linear``'s path).
- Known-marginal gains (the tuned gains shipped before the constraint existed: case 2 has a
  spectral radius of 1.008 on the lab plant, case 1 a gain margin of 1.15 and a phase margin
  of 6 deg) are rejected, and never simulated.
- The shipped tuned gains meet the default requirement at every point ``delta-ctrl linear``
  analyses.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sl

from delta_ctrl import linear as L
from delta_ctrl.cli import main
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.errors import ConfigError
from delta_ctrl.gains import Gains, load_gains
from delta_ctrl.model import DeltaModel
from delta_ctrl.plant import load_plant
from delta_ctrl.trajectory import case_trajectory
from delta_ctrl.tuning import SHIPPED_TUNED, TuningProblem

CONFIGS = Path(__file__).resolve().parents[1] / "delta_ctrl" / "configs"
#: The tuned gains shipped before the stability constraint (issue 11, session 1).
MARGINAL = {
    1: dict(kp0=201.88766915144998, kd0=0.0913510989704283, kp_min=250.45582922498977, kp_max=250.45582922498977,
            kd_min=2.0150139793297117, kd_max=2.0150139793297117, lam=141.48716443824478, alpha1=0.45178953623614654,
            alpha2=0.9295800135177493, delta1=0.014269006535236708, delta2=0.8954729975208595, h=0.16203254117742275),
    2: dict(kp0=5.528619363811311, kd0=1.2555427120974139, kp_min=276.543681475017, kp_max=276.543681475017,
            kd_min=0.5685175832313306, kd_max=2.2840360415327843, lam=130.62702031122626, alpha1=1.0809607145186284,
            alpha2=0.42032477904499205, delta1=0.024265025250572777, delta2=0.009605292894004145,
            h=0.12514328652805423),
}

#: The certified case-1 gains shipped before it (pass delta-ctrl certify; phase margin 6.4 deg on the case-1 points).
MARGINAL_CERTIFIED = dict(
    kp0=1.3251156343385233, kd0=1.7503703718320796, kp_min=1.200964346637177, kp_max=19.38888638709933,
    kd_min=0.08897777171380813, kd_max=0.08897777171380813, lam=0.58635776974465, alpha1=0.6367052666888233,
    alpha2=0.8646780771203119, delta1=0.00108260831022514, delta2=0.002963647678686198, h=3.1667798724788874)


@pytest.fixture(scope="module")
def model() -> DeltaModel:
    return DeltaModel()


@pytest.fixture(scope="module")
def lab_case2(model: DeltaModel) -> TuningProblem:
    return TuningProblem(model, load_plant("lab"), case_trajectory(2, model=model), ControllerSpec("npd-smc"))


def _hand_radius(model: DeltaModel, q: np.ndarray, kp: float, kd: float, T: float = 1e-3) -> float:
    """Spectral radius of the lab loop at rest at q, written apart from delta_ctrl.linear.

    True robot of the lab plant, M(q) and the gravity stiffness dG/dq (central differences),
    viscous friction b; ZOH by the exponential of [[A, B], [0, 0]] T; states
    (q, qd, applied torque, v_(k-1), q_(k-1)); tau_k = -(K_p q_k + K_d v_k) with the filtered
    difference v_k = a v_(k-1) + (1 - a)(q_k - q_(k-1)) / T, a = exp(-2 pi 100 Hz T), applied
    one sample later.
    """
    plant = load_plant("lab")
    true = DeltaModel(plant.true_params(model.params), jit=False)
    M = true.mass_matrix(q)
    eps = 1e-6
    K = np.column_stack([(true.gravity(q + eps * e) - true.gravity(q - eps * e)) / (2 * eps) for e in np.eye(3)])
    Mi, I, Z = np.linalg.inv(M), np.eye(3), np.zeros((3, 3))
    A = np.block([[Z, I], [-Mi @ K, -Mi * plant.viscous_friction]])
    B = np.vstack([Z, Mi])
    E = sl.expm(np.block([[A, B], [np.zeros((3, 9))]]) * T)
    Ad, Bd = E[:6, :6], E[:6, 6:]
    a = math.exp(-2 * math.pi * 100.0 * T)
    c = (1 - a) / T
    # rows: x (6), u (3), v (3), q_prev (3); v_k = a v + c q_k - c q_prev
    P = np.hstack([I, Z])  # q_k from x
    top = np.hstack([Ad, Bd, np.zeros((6, 6))])
    v_row = np.hstack([c * P, Z, a * I, -c * I])
    u_row = -kp * np.hstack([P, Z, Z, Z]) - kd * v_row
    q_row = np.hstack([P, Z, Z, Z])
    Acl = np.vstack([top, u_row, v_row, q_row])
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


def test_screen_radius_equals_a_loop_written_by_hand(model: DeltaModel, lab_case2: TuningProblem) -> None:
    screen = lab_case2.screen
    points = lab_case2.screen_points()
    rng = np.random.default_rng(1)
    kp = 10 ** rng.uniform(0.0, 2.6, 4)
    kd = 10 ** rng.uniform(-1.5, 0.5, 4)
    rest = [k for k, p in enumerate(points) if p.kind in ("home", "corners")]
    for i in rest:
        one = L.LoopScreen([screen_plant(model, points[i])], screen.chain, 1e-3)
        figs, _ = one.figures(np.repeat(kp[:, None], 3, 1), np.repeat(kd[:, None], 3, 1))
        for j in range(4):
            # same loop, two constructions: to 1e-9 relative (eigenvalues of 15 x 15 matrices)
            assert figs.spectral_radius[j] == pytest.approx(_hand_radius(model, points[i].q, kp[j], kd[j]), rel=1e-9)


def screen_plant(model: DeltaModel, point: L.OperatingPoint) -> L.LinearPlant:
    return L.linearise_plant(model, load_plant("lab"), point.q, point.qd, point.qdd)


def test_screen_margins_agree_with_python_control(model: DeltaModel, lab_case2: TuningProblem) -> None:
    # random gain sets at four points; python-control's frd method (spline + brentq) against
    # the screen's linear interpolation on the same 500-point grid: measured <= 4e-5 relative
    # on the gain margins and <= 0.002 deg on the phase margins here, 7e-4 near a resonance
    # (the marginal case-1 gains): asserted to 2e-3 and 0.05 deg
    points = [p for p in lab_case2.screen_points() if p.kind != "trajectory"][:3] + lab_case2.screen_points()[-1:]
    chain = L.SensorChain.from_plant(load_plant("lab"))
    screen = L.LoopScreen([screen_plant(model, p) for p in points], chain, 1e-3)
    rng = np.random.default_rng(2)
    sets = [Gains.paper().replace(kp_min=v, kp_max=v, kd_min=w, kd_max=w)
            for v, w in zip(10 ** rng.uniform(0.3, 2.3, 5), 10 ** rng.uniform(-1.0, 0.3, 5))]
    kp, kd = L.linear_gain_arrays(sets)
    figs, _ = screen.figures(kp, kd)
    for j, g in enumerate(sets):
        lin = L.linear_gains(g)
        assert np.diag(lin.kp) == pytest.approx(kp[j], rel=1e-12) and np.diag(lin.kd) == pytest.approx(kd[j], rel=1e-12)
        res = [L.analyse_point(model, load_plant("lab"), lin, p, 1e-3, limits=False) for p in points]
        rho = max(r.spectral_radius for r in res)
        assert figs.spectral_radius[j] == pytest.approx(rho, rel=1e-12)
        if rho >= 1.0:
            continue
        up = min(m.gain_margin for r in res for m in r.margins)
        low = max(m.gain_margin_lower for r in res for m in r.margins)
        pm = min(abs(m.phase_margin) for r in res for m in r.margins)  # two-sided: |PM| of each crossover
        assert figs.gain_margin_upper[j] == pytest.approx(up, rel=2e-3)
        assert figs.gain_margin_lower[j] == pytest.approx(low, rel=2e-3, abs=1e-9)
        assert figs.phase_margin[j] == pytest.approx(pm, abs=0.05)


@pytest.mark.parametrize("case", [1, 2])
def test_the_marginal_gains_are_rejected_and_not_run(model: DeltaModel, lab_case2: TuningProblem, case: int) -> None:
    problem = lab_case2 if case == 2 else TuningProblem(model, load_plant("lab"), case_trajectory(1, model=model),
                                                        ControllerSpec("npd-smc"))
    g = Gains(**MARGINAL[case])
    ev = problem.evaluate([(g, 1.0)])[0]
    assert not ev.feasible and not ev.stable and not ev.simulated and ev.objective > 1.0
    st = ev.stability
    # independently: python-control's margins (delta-ctrl linear) and, for case 2, a loop by hand
    check = problem.stability_check(g)
    assert not check["passed"]
    if case == 2:
        assert st["spectral_radius"] > 1.0 and check["spectral_radius"] > 1.0
        worst = next(p for p in problem.screen_points() if p.name == st["point"])
        assert worst.kind == "corners"  # at rest: the hand-written loop applies
        assert _hand_radius(model, worst.q, 276.543681475017, 2.2840360415327843) == pytest.approx(
            st["spectral_radius"], rel=1e-9)
        assert st["spectral_radius"] > 1.008  # unstable: the sampled loop diverges however well a short run tracks
    else:
        assert st["spectral_radius"] < 1.0  # stable, but at the edge
        assert check["gain_margin"] == pytest.approx(1.145, abs=2e-3) and check["phase_margin"] < 7.0
        assert st["gain_margin"] == pytest.approx(check["gain_margin"], rel=2e-3)


def test_requirement_is_validated_and_graded() -> None:
    req = L.StabilityRequirement()
    assert (req.gain_margin, req.phase_margin, req.spectral_radius) == (2.0, 30.0, 0.9999)
    v = req.violation([0.99, 0.99, 1.01, 0.99], [2.5, 1.5, 2.5, 2.5], [40.0, 40.0, 40.0, 20.0])
    assert v[0] == 0.0 and all(x > 0 for x in v[1:])
    assert req.violation(0.99, 1.0, 40.0) > req.violation(0.99, 1.5, 40.0)  # graded
    for bad in (dict(gain_margin=0.5), dict(phase_margin=-1.0), dict(spectral_radius=1.5)):
        with pytest.raises(ConfigError):
            L.StabilityRequirement(**bad)


def _linear_json(capsys: pytest.CaptureFixture[str], case: int, gains: Path) -> dict:
    assert main(["linear", "--case", str(case), "--plant", "lab", "--gains", str(gains), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def assert_meets_requirement(d: dict, req: L.StabilityRequirement = L.StabilityRequirement()) -> None:
    """Every point and joint of a ``delta-ctrl linear --json`` output meets ``req``."""
    pts = d["points"] + d["trajectory"]
    assert max(p["spectral_radius"] for p in pts) <= req.spectral_radius
    for p in pts:
        for m in p["margins"]:
            gm = math.inf if m["gain_margin"] is None else m["gain_margin"]
            assert gm >= req.gain_margin and m["gain_margin_lower"] <= 1 / req.gain_margin, (p["name"], m)
            assert m["phase_margin"] is None or abs(m["phase_margin"]) >= req.phase_margin, (p["name"], m)


@pytest.mark.parametrize("case, label", [(c, lab) for c, files in SHIPPED_TUNED.items() for lab in files])
def test_shipped_tuned_gains_meet_the_requirement(capsys: pytest.CaptureFixture[str], case: int, label: str) -> None:
    assert_meets_requirement(_linear_json(capsys, case, CONFIGS / SHIPPED_TUNED[case][label]))


def test_stability_checks_sharing_points_equal_checks_on_their_own(model: DeltaModel, lab_case2: TuningProblem) -> None:
    """Two cases' checks of the same gains with one ``known_points`` dict (as the report's tuning section): the
    second takes the points the cases share (home, 4 corners, beta2's argmax) and gives what it gives alone."""
    known: dict = {}
    one = TuningProblem(model, load_plant("lab"), case_trajectory(1, model=model), ControllerSpec("npd-smc"),
                        known_points=known)
    two = TuningProblem(model, load_plant("lab"), case_trajectory(2, model=model), ControllerSpec("npd-smc"),
                        known_points=known)
    g = Gains.paper()
    one.stability_check(g)
    n1 = len(known)
    shared = two.stability_check(g)
    assert n1 == len(one.screen_points()) and len(known) == n1 + len(two.screen_points()) - 6
    assert shared == lab_case2.stability_check(g)  # every figure, tolerance 0
