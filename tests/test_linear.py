"""Sampled-data linear analysis (delta_ctrl.linear): against a closed form, the simulator, python-control.

The one-joint case is computed by hand: a double integrator 1/(m s^2) under ZOH at T, with
a PD on the sampled position and velocity and a one-sample computation delay,

    L(z) = z^-1 [K_p T^2 (z + 1) / 2 + K_d T (z - 1)] / (m (z - 1)^2),

so that on z = exp(j theta), with c = cos(theta/2), s = sin(theta/2),

    L = -T exp(-3 j theta / 2) (K_p T c + 2 j K_d s) / (4 m s^2),
    |L| = T sqrt(K_p^2 T^2 c^2 + 4 K_d^2 s^2) / (4 m s^2),
    phase margin = phi(theta_c) - 3 theta_c / 2,   phi = atan2(2 K_d s, K_p T c).

|L| = 1 is a quadratic in u = s^2: 16 m^2 u^2 - T^2 (4 K_d^2 - K_p^2 T^2) u - K_p^2 T^4 = 0.
The phase is -180 deg where phi = 3 theta / 2, i.e. tan(3x) = k tan(x) with x = theta/2,
k = 2 K_d / (K_p T): tan^2 x = (k - 3) / (3 k - 1). The characteristic polynomial
z^d m (z - 1)^2 + K_p T^2 (z + 1) / 2 + K_d T (z - 1) gives the largest stable period and delay.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from delta_ctrl import linear as L
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.errors import ConfigError, SimulationError
from delta_ctrl.gains import Gains
from delta_ctrl.model import DeltaModel
from delta_ctrl.plant import PlantSpec, load_plant
from delta_ctrl.simulate import Reference, Simulator

M1, KP1, KD1, T1 = 0.005, 3.0, 0.5767, 1e-3


def _one_joint(dt: float = T1, delay: int = 1) -> L.SampledLoop:
    plant = L.LinearPlant(np.array([[M1]]), np.zeros((1, 1)), np.zeros((1, 1)))
    gains = L.LinearGains(np.array([[KP1]]), np.array([[KD1]]), "pd", "excluded")
    return L.build_loop(plant, gains, L.SensorChain(delay_samples=delay), dt)


def _closed_form(m: float, kp: float, kd: float, T: float) -> dict[str, float]:
    b = T**2 * (4 * kd**2 - kp**2 * T**2)
    u = (b + math.sqrt(b**2 + 64 * m**2 * kp**2 * T**4)) / (32 * m**2)
    th_c = 2 * math.asin(math.sqrt(u))
    phi = math.atan2(2 * kd * math.sin(th_c / 2), kp * T * math.cos(th_c / 2))
    pm = phi - 1.5 * th_c
    k = 2 * kd / (kp * T)
    th_p = 2 * math.atan(math.sqrt((k - 3) / (3 * k - 1)))
    c, s = math.cos(th_p / 2), math.sin(th_p / 2)
    mag_p = T * math.sqrt(kp**2 * T**2 * c**2 + 4 * kd**2 * s**2) / (4 * m * s**2)
    return {"wc": th_c / T, "pm_deg": math.degrees(pm), "dm": pm / (th_c / T), "wp": th_p / T, "gm": 1 / mag_p}


def _char_radius(T: float, d: int) -> float:
    """Spectral radius from the closed-form characteristic polynomial."""
    poly = np.zeros(d + 3)
    poly[: 3] = M1 * np.array([1.0, -2.0, 1.0])  # z^d m (z - 1)^2
    poly[-2:] += [KP1 * T**2 / 2 + KD1 * T, KP1 * T**2 / 2 - KD1 * T]
    return float(np.max(np.abs(np.roots(poly))))


def test_one_joint_margins_match_the_closed_form() -> None:
    ref = _closed_form(M1, KP1, KD1, T1)
    with L.single_blas_thread():
        (m,) = L.joint_margins(_one_joint())
    # frd method on 500 log-spaced frequencies: spline interpolation, then brentq (measured 1e-8)
    assert m.gain_crossover == pytest.approx(ref["wc"], rel=1e-6)
    assert m.phase_margin == pytest.approx(ref["pm_deg"], rel=1e-6)
    assert m.delay_margin == pytest.approx(ref["dm"], rel=1e-6)
    assert m.phase_crossover == pytest.approx(ref["wp"], rel=1e-6)
    assert m.gain_margin == pytest.approx(ref["gm"], rel=1e-6)


def test_one_joint_period_and_delay_limits_match_the_characteristic_polynomial() -> None:
    from scipy.optimize import brentq

    with L.single_blas_thread():
        loop = _one_joint()
        plant = L.LinearPlant(np.array([[M1]]), np.zeros((1, 1)), np.zeros((1, 1)))
        T_max = L.largest_stable_period(plant, loop.gains, loop.chain, T1)
        d_max = L.largest_stable_delay(plant, loop.gains, L.SensorChain(delay_samples=1), T1)
        (m,) = L.joint_margins(loop)
        assert loop.spectral_radius() == pytest.approx(_char_radius(T1, 1), rel=1e-9)
    T_ref = brentq(lambda T: _char_radius(T, 1) - 1.0, 2e-3, 0.1, xtol=1e-12)
    assert _char_radius(0.5 * T_ref, 1) < 1.0  # the first loss of stability from below
    assert T_max == pytest.approx(T_ref, rel=L.PERIOD_RTOL)
    d_ref = max(d for d in range(0, 60) if all(_char_radius(T1, k) < 1 for k in range(d + 1)))
    assert d_max == d_ref
    # the delay margin says the same in whole samples: total delay d stable iff (d - 1) T < DM
    assert d_max == 1 + math.floor(m.delay_margin / T1)




FILTERED = PlantSpec(name="filtered", velocity_filter_hz=100.0, delay_samples=1)


def test_linear_gains_are_the_small_error_values_of_13_14() -> None:
    g = Gains.paper()
    lin = L.linear_gains(g)
    kp = min(max(g.kp0 * g.delta1 ** (g.alpha1 - 1), g.kp_min), g.kp_max)
    kd = min(max(g.kd0 * g.delta2 ** (g.alpha2 - 1), g.kd_min), g.kd_max)
    np.testing.assert_allclose(lin.kp, kp * np.eye(3), rtol=1e-14, atol=0)
    np.testing.assert_allclose(lin.kd, kd * np.eye(3), rtol=1e-14, atol=0)
    pd = L.linear_gains(g, ControllerSpec("pd-smc"))
    np.testing.assert_allclose(np.diag(pd.kp), g.kp0, rtol=1e-14)
    np.testing.assert_allclose(np.diag(pd.kd), g.kd0, rtol=1e-14)
    phi = 0.8
    tl = L.linear_gains(g, ControllerSpec("npd-smc", "tanh", phi), switching="linearised")
    np.testing.assert_allclose(np.diag(tl.kd), kd + g.h / phi, rtol=1e-14)
    np.testing.assert_allclose(np.diag(tl.kp), kp + g.lam * g.h / phi, rtol=1e-14)
    with pytest.raises(ConfigError, match="sign"):
        L.linear_gains(g, ControllerSpec("npd-smc", "sign"), switching="linearised")


def test_joint_loops_from_the_mimo_response_equal_python_control_feedback(model: DeltaModel) -> None:
    with L.single_blas_thread():
        lp = L.linearise_plant(model, load_plant("lab"), model.ik([0.1, -0.05, -0.44]))
        loop = L.build_loop(lp, L.linear_gains(Gains.paper()), L.SensorChain.from_plant(load_plant("lab")), 1e-3)
        w = np.array([0.3, 7.0, 80.0, 900.0, 3000.0])
        fast = L.joint_responses(loop, w)
        for i in range(3):
            ref = np.asarray(loop.joint_loop(i).frequency_response(w).frdata).ravel()
            np.testing.assert_allclose(fast[i], ref, rtol=1e-9, atol=0)


def test_state_space_response_is_python_controls_frequency_response(model: DeltaModel) -> None:
    """The batched response against python-control's ``frequency_response`` of the same loop: bit for bit
    (tolerance 0) where python-control solves per frequency (no Slycot), else to 1e-10 relative."""
    import control as ct

    try:
        import slycot  # noqa: F401

        exact = False
    except ImportError:
        exact = True
    plant = load_plant("lab")
    with L.single_blas_thread():
        lp = L.linearise_plant(model, plant, model.ik([0.1, -0.05, -0.44]))
        loop = L.build_loop(lp, L.linear_gains(Gains.paper()), L.SensorChain.from_plant(plant), 1e-3)
        w = np.append(L.frequency_grid(1e-3), math.pi / 1e-3)
        for sys in (loop.open_loop(), loop.closed_loop()):
            fast = L.state_space_response(sys, w)
            ref = np.moveaxis(np.asarray(sys.frequency_response(w).frdata), -1, 0)
            assert fast.shape == (len(w), sys.noutputs, sys.ninputs)
            if exact:
                np.testing.assert_array_equal(fast, ref)
            else:
                np.testing.assert_allclose(fast, ref, rtol=1e-10, atol=0)
    # python-control's own paths: one state; a frequency on a pole (z = 1 of a double integrator)
    one = ct.ss([[0.5]], [[1.0]], [[2.0]], [[0.0]], 1e-3)
    np.testing.assert_allclose(L.state_space_response(one, [0.0, 10.0])[:, 0, 0], 2.0 / (np.exp(1j * np.array(
        [0.0, 10.0]) * 1e-3) - 0.5), rtol=1e-14, atol=0)
    dbl = ct.ss([[1.0, 1e-3], [0.0, 1.0]], [[0.0], [1e-3]], [[1.0, 0.0]], [[0.0]], 1e-3)
    with pytest.warns(RuntimeWarning, match="singular"):
        at_pole = L.state_space_response(dbl, [0.0, 5.0])
    assert np.isinf(at_pole[0, 0, 0].real)
    np.testing.assert_allclose(at_pole[1, 0, 0], np.asarray(dbl.frequency_response([5.0]).frdata).ravel()[0],
                               rtol=1e-12, atol=0)
    with pytest.raises(ConfigError, match="discrete-time"):
        L.state_space_response(ct.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), [1.0])


def test_gain_margin_puts_the_robot_loop_on_the_stability_boundary(model: DeltaModel) -> None:
    """Scaling one joint's gains by its gain margin makes the MIMO loop marginally stable."""
    plant = load_plant("lab")
    chain = L.SensorChain.from_plant(plant)
    with L.single_blas_thread():
        lp = L.linearise_plant(model, plant, model.ik([0.15, 0.0, -0.47]))
        lin = L.linear_gains(Gains.paper())
        m = L.joint_margins(L.build_loop(lp, lin, chain, 1e-3))[0]
        assert 1.0 < m.gain_margin < math.inf

        def rho(k: float) -> float:
            S = np.diag([k, 1.0, 1.0])
            return L.build_loop(lp, L.LinearGains(S @ lin.kp, S @ lin.kd, "npd", "excluded"), chain,
                                1e-3).spectral_radius()

        assert rho(m.gain_margin * (1 - 1e-4)) < 1.0 < rho(m.gain_margin * (1 + 1e-4))


def _equilibrium_reference(model: DeltaModel, lin: L.LinearGains, q0: np.ndarray, T: float, n: int,
                           step: float, k_step: int) -> tuple[Reference, np.ndarray]:
    """A set-point whose NPD equilibrium is q0, starting there, with a step on joint 1.

    The simulator starts on the reference's first sample (q0, at rest); the set-point is
    q0 + K_p^-1 G(q0) from the next sample on, and a disturbance w = -G(q0) holds the arm
    during the two samples before the delayed torque arrives, so the run starts exactly
    at the equilibrium.
    """
    G = model.gravity(q0)
    qref = np.tile(q0 + np.linalg.solve(lin.kp, G), (n, 1))
    qref[0] = q0
    qref[k_step:, 0] += step
    x = np.tile(model.fk(q0), (n, 1))
    w = np.zeros((n, 3))
    w[:2] = -G
    return Reference(np.arange(n) * T, qref, np.zeros((n, 3)), x), w


def test_small_step_linear_and_nonlinear_agree(model: DeltaModel) -> None:
    import control as ct

    g, spec = Gains.paper(), ControllerSpec("npd")
    lin = L.linear_gains(g, spec)
    q0 = model.ik([0.05, -0.08, -0.42])
    n, k0, step, T = 400, 10, 1e-3, 1e-3
    ref, w = _equilibrium_reference(model, lin, q0, T, n, step, k0)
    res = Simulator(model, FILTERED, dt=T).run(ref, g, spec, disturbance=w)
    with L.single_blas_thread():
        loop = L.build_loop(L.linearise_plant(model, FILTERED, q0), lin, L.SensorChain.from_plant(FILTERED), T)
        u = np.zeros((3, n - k0))
        u[0] = step
        lin_q = ct.forced_response(loop.reference_response(), T=np.arange(n - k0) * T, U=u).outputs.T
    sim_q = res.q[k0:] - q0
    assert np.abs(sim_q).max() > 0.5 * step  # the step moved the arm
    # the difference is second order in the step (measured 2e-5 of it)
    np.testing.assert_allclose(sim_q, lin_q, rtol=0, atol=1e-3 * step)


def test_largest_stable_period_matches_the_simulator_within_one_bisection_step(model: DeltaModel) -> None:
    g, spec = Gains.paper(), ControllerSpec("npd")
    lin = L.linear_gains(g, spec)
    q0 = model.home()
    with L.single_blas_thread():
        T_lin = L.largest_stable_period(L.linearise_plant(model, FILTERED, q0), lin,
                                        L.SensorChain.from_plant(FILTERED), 1e-3)

    def diverges(T: float, n: int = 1200, k0: int = 10) -> bool:
        ref, w = _equilibrium_reference(model, lin, q0, T, n, 1e-4, k0)
        try:
            r = Simulator(model, FILTERED, dt=T, jit=False).run(ref, g, spec, disturbance=w)
        except SimulationError:
            return True
        d2 = np.abs(np.diff(r.q[k0:], 2, axis=0)).max(axis=1)  # the oscillation after the step
        k = len(d2) // 4
        # stable: the last quarter has decayed (by rho^900 << 0.5); unstable: it grows, or
        # saturates in a limit cycle once K_d(q~dot) of (14) shrinks at large rates
        return bool(d2[-k:].max() > 0.5 * d2[:k].max())

    lo, hi = 2e-3, 20e-3  # independent of the prediction
    assert not diverges(lo) and diverges(hi)
    for _ in range(8):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if diverges(mid) else (mid, hi)
    assert lo - (hi - lo) <= T_lin <= hi + (hi - lo), (lo, hi, T_lin)


def test_analyses_sharing_known_points_equal_analyses_on_their_own(model: DeltaModel) -> None:
    """Two cases' analyses with one ``known`` dict (as the report's section) give what each gives alone
    (every number, tolerance 0); the points the cases share are analysed once, and other gains share none."""
    plant = load_plant("lab")
    kw = dict(model=model, kinds=("home", "corners", "trajectory"), trajectory_points=3, trajectory_margins=False)

    def numbers(an: L.LinearAnalysis) -> dict:
        d = an.as_dict()
        d.pop("seconds")
        return d

    known: dict = {}
    shared = [L.analyse(c, Gains.paper(), plant, known=known, **kw) for c in (1, 2)]
    alone = [L.analyse(c, Gains.paper(), plant, **kw) for c in (1, 2)]
    for a, b in zip(shared, alone):
        assert json.dumps(numbers(a), sort_keys=True) == json.dumps(numbers(b), sort_keys=True)
    # home and the 4 corners are the same loops in both cases: taken, not recomputed; the motions differ
    assert all(p is q for p, q in zip(shared[0].points, shared[1].points))
    assert not any(p is q for p, q in zip(shared[0].trajectory, shared[1].trajectory))
    assert len(known) == 2 * 3 + 5
    other = Gains.paper().replace(kd0=0.4)  # K_d 0.46 instead of 0.58 (K_p0 alone may be clipped to the same K_p)
    mixed = L.analyse(1, other, plant, known=known, **kw)
    assert len(known) == 2 * 3 + 5 + 5 + 3
    assert json.dumps(numbers(mixed), sort_keys=True) == json.dumps(numbers(L.analyse(1, other, plant, **kw)),
                                                                    sort_keys=True)


def test_cli_linear_json_and_bad_input(tmp_path, capsys) -> None:
    from delta_ctrl.cli import main

    rc = main(["linear", "--case", "2", "--plant", "lab", "--points", "home,corners", "--json",
               "--figures", str(tmp_path)])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    assert [p["name"] for p in out["points"]] == ["home", "corner 1", "corner 2", "corner 3", "corner 4"]
    assert out["delay_samples"] == 1 and out["velocity"] == "filtered" and out["trajectory"] == []
    s = out["summary"]
    worst = next(p for p in out["points"] if p["name"] == s["worst_point"])
    j = worst["margins"][s["worst_joint"] - 1]
    assert s["delay_margin"] == j["delay_margin"] == min(m["delay_margin"] for p in out["points"]
                                                          for m in p["margins"])
    assert s["period_max"] == min(p["period_max"] for p in out["points"])
    assert (tmp_path / "loop_case2.png").stat().st_size > 0
    for bad in (["--points", "home,nowhere"], ["--case", "3"], ["--plant", "moon"],
                ["--figures", str(tmp_path / "no" / "dir")]):
        try:
            rc = main(["linear", "--points", "home", *bad])
        except SystemExit as exc:  # argparse's usage errors
            rc = exc.code
        assert rc == 2, bad
    err = capsys.readouterr().err
    assert "nowhere" in err and "moon" in err and "Traceback" not in err
