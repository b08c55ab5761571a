"""The comparison's sensitivity: the motor-side reading of the gains, the batched runs, the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from delta_ctrl import DeltaModel
from delta_ctrl.cli import main
from delta_ctrl.compare import compare
from delta_ctrl.controllers import CONTROL_LAWS, DEFAULT_BOUNDARY_LAYER, ControllerSpec, evaluate
from delta_ctrl.errors import ConfigError
from delta_ctrl.gains import Gains
from delta_ctrl.sensitivity import Reading, reading_gains, sensitivity

R = 12.0


@pytest.mark.parametrize("law", CONTROL_LAWS)
@pytest.mark.parametrize("switch", ["sign", "sat", "tanh"])
def test_motor_side_reading_is_the_law_applied_to_r_times_the_error(law: str, switch: str) -> None:
    """tau(r e, r e_dot) with the gains as given == tau(e, e_dot) with the equivalent joint-side gains
    (and phi / r): the transformation of eqs. (13)-(14) is exact, checked by evaluating the law."""
    g = Gains.paper()
    rng = np.random.default_rng(1)
    e = np.concatenate([rng.normal(0, 0.3, 200), np.linspace(-0.05, 0.05, 101)])  # both branches of (13)
    ed = np.concatenate([rng.normal(0, 2.0, 200), np.linspace(-0.3, 0.3, 101)])
    motor = evaluate("tau", g, R * e, R * ed, spec=ControllerSpec(law, switch, DEFAULT_BOUNDARY_LAYER))
    gj, phi_factor = reading_gains(g, law, "motor", R)
    joint = evaluate("tau", gj, e, ed, spec=ControllerSpec(law, switch, DEFAULT_BOUNDARY_LAYER * phi_factor))
    np.testing.assert_allclose(joint, motor, rtol=1e-12, atol=1e-12)
    assert reading_gains(g, law, "joint", R) == (g, 1.0)
    with pytest.raises(ConfigError, match="degrees"):
        reading_gains(g, law, "degrees", R)


def test_one_reading_equals_the_comparison_run_on_its_own(model: DeltaModel) -> None:
    """A reading of the batched sensitivity equals compare() with the same hold and switch (another path)."""
    res = sensitivity(1, plant="nominal", model=model, holds=(1.0,), readings=("joint",), switches=("sat", "sign"),
                      ensemble=1)
    assert set(res.comparisons) == {Reading(1.0, "joint", "sat"), Reading(1.0, "joint", "sign")}
    for sw in ("sat", "sign"):
        ref = compare(1, plant="nominal", model=model, switch=sw, lead_in=1.0, ensemble=1)
        got = res.comparisons[Reading(1.0, "joint", sw)]
        for law in CONTROL_LAWS:
            assert got.statistics(law)["rmse"] == pytest.approx(ref.statistics(law)["rmse"], rel=1e-9, abs=0)
    table = res.table()
    assert all(c for row in table.cells() for c in row)
    assert [c.text for c in table.column("default")] == ["no", "no"]  # the default holds 8 s, not 1 s
    lines = res.conclusion_lines()
    assert len(lines) == len(res.conclusions()) and all(line.endswith(".") for line in lines)


def test_sensitivity_taking_the_comparisons_runs_equals_running_them(model: DeltaModel) -> None:
    """With ``known`` (compare's own runs, 3 realisations) the default reading takes the comparison's first 2
    runs of each law, and every number of the sensitivity is what it is when they run again (tolerance 0)."""
    cmp = compare(1, plant="lab", model=model, ensemble=3)
    kw = dict(plant="lab", model=model, holds=(0.5, 8.0), readings=("joint", "motor"), switches=("sign", "sat"),
              ensemble=2)
    took = sensitivity(1, known=cmp, **kw)
    ran = sensitivity(1, **kw)
    assert json.dumps(took.as_dict(), sort_keys=True) == json.dumps(ran.as_dict(), sort_keys=True)
    default = took.comparisons[Reading(8.0, "joint", "sign")]
    for law in CONTROL_LAWS:
        assert all(a is b for a, b in zip(default.runs[law], cmp.runs[law][:2]))  # taken, not run
    assert not any(r is s for rs in took.comparisons[Reading(0.5, "joint", "sign")].runs.values()
                   for r in rs for s in cmp.runs["npd-smc"])  # another hold: run
    # the comparison's runs serve only their own protocol: other seed, gains or a longer ensemble run afresh
    for other in (sensitivity(1, known=cmp, seed=1, **{**kw, "holds": (8.0,)}),
                  sensitivity(1, known=cmp, gains=Gains.paper().replace(h=1.9), **{**kw, "holds": (8.0,)}),
                  sensitivity(1, known=cmp, **{**kw, "holds": (8.0,), "ensemble": 4})):
        assert not any(r is s for rs in other.comparisons[Reading(8.0, "joint", "sign")].runs.values()
                       for r in rs for law in CONTROL_LAWS for s in cmp.runs[law])


def test_holds_run_one_after_the_other_equal_each_hold_run_from_rest(model: DeltaModel) -> None:
    """The sensitivity holds each controller once, hold after hold (0.5 s, then 1.5 s more, ...), and runs the
    motion from each hold's state: every motion sample equals the run of that hold from rest (tolerance 0)."""
    from delta_ctrl.simulate import Reference, Simulator
    from delta_ctrl.trajectory import case_trajectory

    res = sensitivity(1, plant="lab", model=model, holds=(2.0, 0.0, 0.5), readings=("joint", "motor"),
                      switches=("sat",), ensemble=2)
    sim = Simulator(model, res.comparisons[Reading(0.0, "joint", "sat")].plant)
    traj = case_trajectory(1, "paper", model=model)
    offsets = list(sim.encoder_offsets(2, 0))
    for rd in ("joint", "motor"):
        for hold in (0.0, 0.5, 2.0):
            got = res.comparisons[Reading(hold, rd, "sat")]
            for law in CONTROL_LAWS:
                g, f = reading_gains(Gains.paper(), law, rd, R)
                ref = Reference.from_trajectory(traj).with_lead_in(hold)
                alone = sim.run_many(ref, [g], [ControllerSpec(law, "sat", DEFAULT_BOUNDARY_LAYER * f)],
                                     encoder_offsets=offsets)
                for a, b in zip(got.runs[law], alone):
                    b = b.after(float(traj.t[0]))
                    for name in ("t", "q", "qd", "tau", "x", "tau_command"):
                        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=(rd, hold, law, name))


def test_compare_sensitivity_cli(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "--case", "2", "--plant", "nominal", "--sensitivity", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert len(d["readings"]) == 4 * 2 * 3
    assert sum(r["default"] for r in d["readings"]) == 1
    default = next(r for r in d["readings"] if r["default"])
    assert (default["hold"], default["gains"], default["switch"]) == (8.0, "joint", "sign")
    assert {c["of"] for c in d["conclusions"]} == {24}
    assert main(["compare", "--case", "1", "--sensitivity", "--lead-in", "1"]) == 2
    assert "--sensitivity runs every hold" in capsys.readouterr().err
