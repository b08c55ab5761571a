"""The sampled-data closed loop: integrator order, sampled sliding band, divergence,
batched runs against single runs, the per-step Python loop against the compiled run,
and the metrics of eqs. (34)-(35) against a direct numpy computation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from delta_ctrl import DeltaModel, SimulationError
from delta_ctrl.errors import ConfigError
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.gains import Gains
from delta_ctrl.plant import load_plant
from delta_ctrl.simulate import Reference, Simulator
from tests.data.simulator_baseline import STRIDE, baseline_settings

PAPER = Gains.paper()
NOMINAL = load_plant("nominal")
LAB = load_plant("lab")


def smooth_reference(model: DeltaModel, dt: float = 1e-3, duration: float = 0.3) -> Reference:
    """A rest-to-rest motion through the workspace (cosine blends, peak ~ 12 m/s^2)."""
    t = np.arange(0.0, duration + 1e-12, dt)
    w = np.pi / duration
    blend = (1 - np.cos(2 * w * t)) / 2
    x = np.column_stack([0.05 * blend, 0.03 * blend, -0.37 - 0.06 * (1 - np.cos(w * t)) / 2])
    q = model.check_x_batch(x)
    # analytic joint rates: qd = J^-1 xd
    xd = np.column_stack([0.05 * w * np.sin(2 * w * t), 0.03 * w * np.sin(2 * w * t),
                          -0.06 * w * np.sin(w * t) / 2])
    qd = np.array([np.linalg.solve(model.jacobian(qk), v) for qk, v in zip(q, xd)])
    return Reference(t, q, qd, x)


@pytest.fixture(scope="module")
def ref(model: DeltaModel) -> Reference:
    return smooth_reference(model)


@pytest.mark.parametrize("spec", [ControllerSpec("npd"), ControllerSpec("npd-smc", "tanh", 1.0)])
def test_rk4_error_falls_16x_per_halving(model: DeltaModel, spec: ControllerSpec) -> None:
    # A 4 ms period makes the integration error large against round-off; laws that are
    # continuous in the state, so the controller does not hide the integrator's order.
    # Short runs: the CasADi VM (jit=False) is quicker here than compiling each variant.
    ref = smooth_reference(model, dt=4e-3)
    exact = Simulator(model, NOMINAL, dt=4e-3, substeps=64, jit=False).run(ref, PAPER, spec).q
    errors = [
        np.abs(Simulator(model, NOMINAL, dt=4e-3, substeps=n, jit=False).run(ref, PAPER, spec).q - exact).max()
        for n in (1, 2, 4)
    ]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    for r in ratios:
        assert 12.0 < r < 20.0, (errors, ratios)  # 2^4 = 16 for a fourth-order method


def test_set_point_band_shrinks_with_the_control_period(model: DeltaModel) -> None:
    # Sampled sign switching cannot reach zero: the error settles into a band whose width
    # is of the order of the control period. lambda = 20 1/s (instead of the paper's 0.5)
    # makes the sliding phase settle within the 0.6 s hold; H = 1 N m.
    gains = PAPER.replace(lam=20.0, h=1.0)
    bands = []
    for dt in (2e-3, 1e-3, 5e-4):
        ref = Reference.hold(model, [0.02, -0.03, -0.42], 0.6, dt)
        res = Simulator(model, NOMINAL, dt=dt, jit=False).run(ref, gains, ControllerSpec("npd-smc", "sign"))
        err = np.abs(res.joint_errors)
        n = len(err)
        settled = err[n // 2:].max()
        assert err[int(0.8 * n):].max() == pytest.approx(settled, rel=0.1)  # settled: same band
        assert settled > 0  # never exactly zero
        bands.append(settled)
    assert bands[1] < bands[0] / 1.5 and bands[2] < bands[1] / 1.5, bands


def test_diverging_gain_raises_with_the_time(model: DeltaModel) -> None:
    # K_d = 60 N m s/rad at T = 1 ms: K_d T / lambda_min(M) ~ 12 > 2, unstable sampled loop.
    ref = Reference.hold(model, [0.0, 0.0, -0.40], 0.5)
    stiff = PAPER.replace(kd0=60.0, kd_min=60.0, kd_max=60.0)
    with pytest.raises(SimulationError, match=r"diverged \(PD\+SMC\) at t = 0\.0\d\d\d s: .*q = \(.*\) rad, qd = ") as exc:
        Simulator(model, NOMINAL).run(ref, stiff, ControllerSpec("pd-smc"))
    # caught while the state is still finite: a joint a quarter turn off, or the workspace left
    assert "nan" not in str(exc.value)


@pytest.mark.parametrize("threads", [1, 2])
def test_run_many_equals_single_runs(model: DeltaModel, ref: Reference, threads: int) -> None:
    # threads = 1 (a sweep's worker): one call of the single-run function per run;
    # 2: a mapped call, on threads or serial as measured. Either is the single run, bitwise.
    sim = Simulator(model, LAB)
    sim.threads = threads
    specs = [ControllerSpec("npd"), ControllerSpec("pd-smc"), ControllerSpec("npd-smc", "sat", 0.5)]
    gains = [PAPER, PAPER.replace(h=1.5), PAPER.replace(kp0=2.0)]
    offsets = sim.encoder_offsets(3, seed=4)
    many = sim.run_many(ref, gains, specs, encoder_offsets=list(offsets))
    for res, g, s, o in zip(many, gains, specs, offsets):
        one = sim.run_many(ref, [g], [s], encoder_offsets=[o])[0]
        np.testing.assert_allclose(res.q, one.q, rtol=0, atol=0)
        np.testing.assert_allclose(res.tau, one.tau, rtol=0, atol=0)


@pytest.mark.parametrize("split", [137, 256, 400])
def test_a_run_continued_from_its_end_state_is_the_unsplit_run(model: DeltaModel, ref: Reference, split: int) -> None:
    """A hold, then the motion from the hold's end state (what a sweep shares between cases),
    equals the run of hold and motion in one piece, bit for bit (rtol = atol = 0): the same
    compiled step on the same numbers, wherever the chunks of samples begin. The lab plant
    with sign switching, whose RMSE moves by per cent at a perturbation of 1e-6 N m, makes
    any difference in the carried state (encoder memory, filter, delayed torque) visible;
    the split falls inside a 256-sample chunk, on its boundary and in the short chunks."""
    sim = Simulator(model, LAB)
    full_ref = ref.with_lead_in(0.4)  # 400 samples of hold, then the 301 of the motion
    specs = [ControllerSpec("npd"), ControllerSpec("pd-smc"), ControllerSpec("npd-smc", "sign")]
    offsets = list(sim.encoder_offsets(3, seed=2))
    whole = sim.run_many(full_ref, [PAPER], specs, encoder_offsets=offsets)
    cut = [Reference(*(getattr(full_ref, k)[sl] for k in ("t", "q", "qd", "x")))
           for sl in (slice(None, split), slice(split, None))]
    first = sim.run_many(cut[0], [PAPER], specs, encoder_offsets=offsets)
    second = sim.run_many(cut[1], [PAPER], specs, encoder_offsets=offsets,
                          initial_states=[r.end_state for r in first])
    for w, a, b in zip(whole, first, second):
        for name in ("q", "qd", "tau", "x", "tau_command"):
            np.testing.assert_array_equal(np.vstack([getattr(a, name), getattr(b, name)]), getattr(w, name),
                                          err_msg=name)
        np.testing.assert_array_equal(b.end_state, w.end_state)
        assert w.after(0.0).metrics().rmse == b.after(0.0).metrics().rmse  # the motion's metrics: rtol = 0
    # the sign loop does depend on where it starts: from rest, the second part is another run
    fresh = sim.run_many(cut[1], [PAPER], specs[2:], encoder_offsets=offsets[2:])[0]
    assert np.abs(fresh.q - second[2].q).max() > 1e-6
    with pytest.raises(ConfigError, match="initial state must have 15 entries"):
        sim.run_many(cut[1], [PAPER], specs[:1], initial_states=[np.zeros(6)])


def test_python_loop_over_the_step_equals_the_compiled_run(model: DeltaModel, ref: Reference) -> None:
    sim = Simulator(model, LAB)
    spec = ControllerSpec("npd-smc", "sign")
    compiled = sim.run(ref, PAPER, spec)
    looped = sim.run_python_loop(ref, PAPER, spec)
    np.testing.assert_allclose(looped, compiled.q, rtol=0, atol=1e-12)


def test_lab_plant_saturates_delays_and_quantises(model: DeltaModel, ref: Reference) -> None:
    sim = Simulator(model, LAB)
    res = sim.run(ref, PAPER.replace(h=10.0), ControllerSpec("npd-smc", "sign"))
    assert np.abs(res.tau).max() == pytest.approx(model.params.torque_limit, rel=1e-12)
    assert np.all(res.tau[0] == 0.0)  # one-sample delay: nothing applied at t = 0


def test_ensemble_realisations(model: DeltaModel, ref: Reference) -> None:
    specs = [ControllerSpec("npd"), ControllerSpec("npd-smc")]
    lab = Simulator(model, LAB).ensemble(ref, PAPER, specs, n=4, seed=1)
    assert [len(r) for r in lab] == [4, 4]
    assert len({round(r.metrics().rmse, 15) for r in lab[1]}) > 1  # realisations differ
    nominal = Simulator(model, NOMINAL).ensemble(ref, PAPER, specs, n=4)
    assert [len(r) for r in nominal] == [1, 1]  # an exact sensor has one realisation


def test_metrics_against_numpy_on_the_exported_series(model: DeltaModel, ref: Reference, tmp_path: Path) -> None:
    res = Simulator(model, LAB).run(ref, PAPER, ControllerSpec("pd-smc"))
    path = res.to_npz(tmp_path / "run.npz")
    data = np.load(path)
    err = data["x"] - data["x_des"]
    m = res.metrics()
    # eq. (35) per axis and eq. (34), by hand
    n = err.shape[0]
    for k, name in enumerate(("rmse_x", "rmse_y", "rmse_z")):
        assert getattr(m, name) == pytest.approx(np.sqrt(np.sum(err[:, k] ** 2) / n), rel=1e-13)
    assert m.rmse == pytest.approx(np.sqrt(m.rmse_x**2 + m.rmse_y**2 + m.rmse_z**2), rel=1e-14)
    assert m.max_error == pytest.approx(max(np.sqrt(e @ e) for e in err), rel=1e-14)
    tau = data["tau"]
    assert m.rms_torque_all == pytest.approx(np.sqrt(np.sum(tau**2) / tau.size), rel=1e-13)
    assert m.chattering == pytest.approx(np.abs(tau[1:] - tau[:-1]).sum() / (3 * (n - 1)), rel=1e-13)
    np.testing.assert_allclose(data["x"], model.batch("fk", data["q"]), rtol=0, atol=1e-15)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temporary left


def test_reference_sample_time_must_match(model: DeltaModel) -> None:
    from delta_ctrl import ConfigError

    ref = Reference.hold(model, [0, 0, -0.4], 0.1, dt=2e-3)
    with pytest.raises(ConfigError, match="reference sampled every 0.002 s, the controller runs every 0.001 s"):
        Simulator(model, NOMINAL).run(ref, PAPER)


# ---------------------------------------------------------------- run-time plant parameters
BASELINE = Path(__file__).parent / "data" / "simulator_baseline.npz"


def test_run_time_plant_path_reproduces_the_compiled_in_plant(model: DeltaModel) -> None:
    # Results of the simulator before the plant became a run-time input (masses, friction,
    # filter and encoder compiled into the step; tests/data/simulator_baseline.py).
    # Here one Simulator of the lab structure runs the lab plant and a heavier, more
    # frictional, coarser-encoder, disturbed realisation in ONE batched call.
    s = baseline_settings(model)
    ref, gains, specs, offset, plants = s["reference"], s["gains"], s["specs"], s["offset"], s["plants"]
    old = np.load(BASELINE)
    pairs = [(g, s) for g in gains for s in specs]
    sim = Simulator(model, plants["lab"])
    lab_like = [plants["lab"], plants["lab_heavy"]]
    runs = sim.run_many(ref, [g for _ in lab_like for g, _ in pairs], [s for _ in lab_like for _, s in pairs],
                        encoder_offsets=[offset], plants=[pl for pl in lab_like for _ in pairs])
    k = len(pairs)
    for j, name in enumerate(("lab", "lab_heavy")):
        got = runs[j * k:(j + 1) * k]
        assert [r.plant for r in got] == [name] * k
        np.testing.assert_allclose(np.stack([r.q[::STRIDE] for r in got]), old[name + "_q"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.stack([r.tau[::STRIDE] for r in got]), old[name + "_tau"], rtol=0, atol=1e-12)
    nominal = Simulator(model, NOMINAL).run_many(ref, [g for g, _ in pairs], [s for _, s in pairs])
    np.testing.assert_allclose(np.stack([r.q[::STRIDE] for r in nominal]), old["nominal_q"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.stack([r.tau[::STRIDE] for r in nominal]), old["nominal_tau"], rtol=0, atol=1e-12)


def test_one_compile_serves_every_realisation(model: DeltaModel) -> None:
    import dataclasses

    first = Simulator(model, LAB)
    other = Simulator(model, dataclasses.replace(LAB, name="other", payload_mass=0.3, viscous_friction=0.2,
                                                 velocity_filter_hz=20.0, encoder_counts=4096))
    assert other.step_function is first.step_function  # the same compiled function, not a copy
    np.testing.assert_allclose(other.plant_vector()[[3, 5]], [0.2, 0.05], rtol=1e-15)


def test_plant_vector_holds_the_true_robot(model: DeltaModel) -> None:
    # The lumped masses of the vector against DeltaParams' own, and the filter's coefficient.
    sim = Simulator(model, LAB)
    from delta_ctrl.simulate import PLANT_VECTOR_NAMES

    v = dict(zip(PLANT_VECTOR_NAMES, sim.plant_vector()))
    true = LAB.true_params(model.params)
    assert v["travelling_mass"] == pytest.approx(true.plate_mass + 0.010 + 3 * (1 - 2 / 3) * true.forearm_mass, rel=1e-14)
    assert v["arm_inertia"] == pytest.approx(true.arm_inertia, rel=1e-15)
    assert v["filter_coefficient"] == pytest.approx(np.exp(-2 * np.pi * 100.0 * 1e-3), rel=1e-15)
    assert v["encoder_resolution"] == pytest.approx(2 * np.pi / 24000, rel=1e-15)
    assert v["torque_limit"] == model.params.torque_limit


@pytest.mark.parametrize("change, field", [
    ({"saturate": False}, "saturate"), ({"delay_samples": 0}, "delay_samples"),
    ({"encoder_counts": 0}, "quantised"), ({"encoder_counts": 0, "velocity_filter_hz": 0.0}, "ideal_sensors"),
])
def test_plant_of_another_structure_is_refused_naming_the_field(model: DeltaModel, ref: Reference,
                                                               change: dict, field: str) -> None:
    import dataclasses

    from delta_ctrl import ConfigError

    sim = Simulator(model, LAB)
    with pytest.raises(ConfigError, match=f"'{field}'"):
        sim.run_many(ref, [PAPER], [ControllerSpec()], plants=[dataclasses.replace(LAB, name="x", **change)])


def test_true_robot_dynamics_against_a_model_of_the_true_robot(model: DeltaModel, rng: np.random.Generator) -> None:
    # forward_dynamics_vr_theta at the lab robot's lumped masses against the AD dynamics
    # of a DeltaModel built for those masses: a wrong mass in the run-time path fails here.
    true = LAB.true_params(model.params)
    true_model = DeltaModel(true, jit=False)
    theta = np.array(true.inertial_vector())
    q0 = model.home()
    for _ in range(5):
        q = q0 + rng.uniform(-0.2, 0.2, 3)
        qd, tau = rng.uniform(-3, 3, 3), rng.uniform(-2, 2, 3)
        got = np.asarray(model.functions.forward_dynamics_vr_theta(q, qd, tau, theta)).ravel()
        np.testing.assert_allclose(got, true_model.forward_dynamics(q, qd, tau), rtol=1e-10, atol=1e-9)
        assert not np.allclose(got, model.forward_dynamics(q, qd, tau), rtol=1e-3)  # the mismatch is visible


def test_commanded_torque_is_the_applied_one_before_the_limit_and_the_delay(model: DeltaModel, ref: Reference) -> None:
    spec = ControllerSpec("npd-smc", "sign")
    hard = PAPER.replace(h=3.4, kp0=30.0, kp_min=30.0, kp_max=30.0)  # asks for more than 3.5 N m
    nominal = Simulator(model, NOMINAL).run(ref, hard, spec)
    np.testing.assert_array_equal(nominal.tau_command, nominal.tau)  # no limit, no delay
    lab = Simulator(model, LAB).run(ref, hard, spec)
    assert np.abs(lab.tau_command).max() > model.params.torque_limit  # the limit is reached
    # one-sample delay, then the clip to +-3.5 N m (the first sample applies the motors-off torque 0)
    np.testing.assert_array_equal(lab.tau[1:], np.clip(lab.tau_command[:-1], -3.5, 3.5))
    np.testing.assert_array_equal(lab.after(0.1).tau_command, lab.tau_command[100:])


def test_diverging_run_is_reported_not_raised_when_asked(model: DeltaModel) -> None:
    ref = Reference.hold(model, [0.0, 0.0, -0.40], 0.5)
    stiff = PAPER.replace(kd0=60.0, kd_min=60.0, kd_max=60.0)
    runs = Simulator(model, NOMINAL).run_many(ref, [PAPER, stiff], [ControllerSpec("pd-smc")], check=False)
    assert runs[0].info["diverged"] is None
    assert runs[1].info["diverged"].startswith("simulation diverged (run 1, PD+SMC) at t = ")
