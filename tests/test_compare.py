"""The comparison of Tables 2-3: the paper's printed values, the choice of sub-steps on
the paper's cases, and ``delta-ctrl compare``."""

from __future__ import annotations

import json

import pytest

from delta_ctrl import DeltaModel
from delta_ctrl.cli import main
from delta_ctrl.compare import PAPER_QUOTED_IMPROVEMENT, PAPER_TABLES, compare, improvement
from delta_ctrl.controllers import CONTROL_LAWS, ControllerSpec
from delta_ctrl.gains import Gains
from delta_ctrl.plant import load_plant
from delta_ctrl.simulate import DEFAULT_SUBSTEPS, substep_study
from delta_ctrl.trajectory import case_trajectory


@pytest.mark.parametrize("case", [1, 2])
def test_paper_tables_are_consistent_with_eq_34_and_the_quoted_improvements(case: int) -> None:
    for law, (x, y, z, total) in PAPER_TABLES[case].items():
        from_axes = (x * x + y * y + z * z) ** 0.5
        if (case, law) == (1, "npd-smc"):
            # The paper's Table 2 is inconsistent here: eq. (34) on its RMSE_x, _y, _z
            # gives 5.2851e-4, not the printed 5.0485e-4 (4.7 % less).
            assert from_axes == pytest.approx(5.2851e-4, rel=1e-4)
            continue
        # eq. (34) on the printed per-axis values, to the printed 5 digits
        assert from_axes == pytest.approx(total, rel=1e-4), law
    t = PAPER_TABLES[case]
    for other, quoted in PAPER_QUOTED_IMPROVEMENT[case].items():
        # the text rounds the tables' improvement to whole per cent
        assert improvement(t["npd-smc"][3], t[other][3]) == pytest.approx(quoted, abs=0.6)


@pytest.mark.parametrize("case", [1, 2])
@pytest.mark.parametrize("plant, switches", [("nominal", ("sign", "sat", "tanh")), ("lab", ("sat",))])
def test_default_substeps_meet_the_convergence_criterion(model: DeltaModel, case: int, plant: str, switches) -> None:
    # Halving the RK4 step changes every RMSE by < 0.1 % (the simulator's docstring says
    # why the lab plant with sign switching is not in this list).
    traj = case_trajectory(case, model=model)
    for sw in switches:
        rows = substep_study(model, load_plant(plant), traj, Gains.paper(),
                             [ControllerSpec(law, sw) for law in CONTROL_LAWS],
                             (DEFAULT_SUBSTEPS, 2 * DEFAULT_SUBSTEPS), jit=False)
        assert rows[1]["max_rel_change"] < 1e-3, (plant, sw, rows)


def test_compare_json_has_every_rmse_for_all_three_controllers(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["compare", "--case", "2", "--plant", "nominal", "--lead-in", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["controllers"]) == {"npd", "pd-smc", "npd-smc"}
    for law, row in data["controllers"].items():
        for key in ("rmse_x", "rmse_y", "rmse_z", "rmse", "max_error", "rms_torque_all", "chattering"):
            assert row[key] > 0, (law, key)
        assert row["rmse"] == pytest.approx((row["rmse_x"] ** 2 + row["rmse_y"] ** 2 + row["rmse_z"] ** 2) ** 0.5, rel=1e-12)
        assert row["paper"]["rmse"] == PAPER_TABLES[2][law][3]
    assert set(data["improvement"]) == {"npd", "pd-smc"}
    rk = data["ranking"]
    assert rk["ours"] == sorted(CONTROL_LAWS, key=lambda law: data["controllers"][law]["rmse"])
    assert rk["paper"] == sorted(CONTROL_LAWS, key=lambda law: PAPER_TABLES[2][law][3])
    assert rk["ties"] == []  # exact sensors: one run per law, no spread, no tie
    # without ties the paper's ranking holds exactly when the orders are equal (here they are not:
    # PD+SMC beats NPD on the nominal plant, the paper has it the other way round)
    assert rk["paper_ranking_holds"] is (rk["ours"] == rk["paper"])
    assert rk["paper_ranking_holds"] is False


def test_compare_table_and_lab_ensemble(model: DeltaModel) -> None:
    c = compare(1, plant="lab", model=model, ensemble=3, lead_in=1.0)
    assert all(len(c.runs[law]) == 3 for law in CONTROL_LAWS)
    assert c.runs["npd"][0].t[0] == pytest.approx(0.0, abs=1e-12)  # metrics on the motion only
    table = c.table()
    assert table.column("")[:4] == ["RMSE_x [mm]", "RMSE_y [mm]", "RMSE_z [mm]", "RMSE [mm]"]
    # the paper's column holds its printed values in mm; ours the ensemble means in mm
    assert table.rows[3][2] == pytest.approx(1e3 * PAPER_TABLES[1]["npd"][3], rel=1e-12)
    assert table.rows[0][1] == pytest.approx(1e3 * c.statistics("npd")["rmse_x"], rel=1e-12)
    assert all(cell for row in table.cells() for cell in row)  # no empty cell
    text = c.text()
    for word in ("RMSE_x [mm]", "RMSE [mm]", "NPD+SMC", "PD+SMC", "paper", "ranking", "±"):
        assert word in text


def test_paired_improvement_and_ties_against_a_direct_computation(model: DeltaModel) -> None:
    """The paired improvement's mean and 95 % interval, recomputed from the runs with scipy."""
    from scipy import stats

    c = compare(1, plant="lab", model=model, ensemble=4, lead_in=1.0)
    a = [r.metrics().rmse for r in c.runs["npd-smc"]]
    b = [r.metrics().rmse for r in c.runs["npd"]]
    d = [100 * (y - x) / y for x, y in zip(a, b)]
    lo, hi = stats.t.interval(0.95, len(d) - 1, loc=sum(d) / len(d), scale=stats.sem(d))
    mean, half = c.paired_improvement("npd")
    assert mean == pytest.approx(sum(d) / len(d), rel=1e-12)
    assert half == pytest.approx((hi - lo) / 2, rel=1e-9)
    best, tied = c.winner()
    assert best == c.ranking()[0][0]
    assert set(tied) <= set(CONTROL_LAWS) - {best}


def test_compare_bad_input_exits_2(capsys: pytest.CaptureFixture[str], tmp_path) -> None:
    assert main(["compare", "--case", "1", "--plant", "moon"]) == 2
    assert "unknown plant 'moon'" in capsys.readouterr().err
    bad = tmp_path / "g.toml"
    bad.write_text("[gains]\nkp0 = 1\n")
    assert main(["compare", "--case", "1", "--gains", str(bad)]) == 2
    assert "missing key" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:  # argparse: the type states the range
        main(["compare", "--case", "1", "--ensemble", "0"])
    assert exc.value.code == 2


def test_mean_interval_is_students_t_interval() -> None:
    """The half-width against scipy.stats.t.ppf (the independent reference), tolerance 0:
    mean_interval evaluates the same quantile through scipy.special."""
    import numpy as np
    from scipy.stats import t as student_t

    from delta_ctrl.compare import mean_interval

    rng = np.random.default_rng(3)
    for n in (2, 3, 16, 101):
        x = rng.normal(1.0, 0.2, n)
        for level in (0.9, 0.95, 0.99):
            mean, hw = mean_interval(x, level)
            assert mean == float(x.mean())
            assert hw == float(student_t.ppf(0.5 + level / 2.0, n - 1) * x.std(ddof=1) / np.sqrt(n))
    assert mean_interval([2.5]) == (2.5, 0.0)
