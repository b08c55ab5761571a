"""``delta-ctrl trajectory``: all laws for both cases, JSON, outputs, bad input (exit 2, no traceback)."""

from __future__ import annotations

import json

import pytest

from delta_ctrl.cli import main


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(["trajectory", *argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("case", ["1", "2"])
@pytest.mark.parametrize("law", ["paper", "optimal", "optimal-jerk"])
def test_every_case_and_law(capsys, case: str, law: str) -> None:
    rc, out, _ = _run(capsys, "--case", case, "--law", law, "--json")
    assert rc == 0
    doc = json.loads(out)
    assert doc["law"] == law and doc["accel_limit"] == "norm"
    assert 0.3 < doc["duration"] < 0.7
    assert set(doc["peaks"]) >= {"speed", "accel_tangential", "accel_norm", "joint_speed", "torque"}


def test_table_and_csv(capsys, tmp_path) -> None:
    out_file = tmp_path / "c1.csv"
    rc, out, _ = _run(capsys, "--case", "1", "--law", "optimal", "--accel-limit", "axis", "--out", str(out_file))
    assert rc == 0
    assert "duration" in out and "accel_axis" in out and "torque" in out
    assert out_file.read_text().startswith("t,s,sd")


def test_path_file(capsys, tmp_path) -> None:
    f = tmp_path / "line.toml"
    f.write_text('[[segment]]\nkind = "line"\nstart = [0, 0, -0.37]\nend = [0, 0, -0.45]\n')
    rc, out, _ = _run(capsys, "--case", "1", "--law", "optimal", "--path", str(f), "--json")
    assert rc == 0
    assert json.loads(out)["path"] == "line"


@pytest.mark.parametrize("argv, match", [
    (["--case", "1", "--path", "nowhere.toml"], "no such file"),
    (["--case", "1", "--out", "x.txt"], "unknown extension"),
])
def test_bad_input(capsys, argv, match: str) -> None:
    rc, _, err = _run(capsys, *argv)
    assert rc == 2 and match in err and "Traceback" not in err


def test_path_outside_workspace(capsys, tmp_path) -> None:
    f = tmp_path / "deep.toml"
    f.write_text('[[segment]]\nkind = "line"\nstart = [0, 0, -0.40]\nend = [0, 0, -0.80]\n')
    out_file = tmp_path / "never.csv"
    rc, _, err = _run(capsys, "--case", "1", "--path", str(f), "--out", str(out_file))
    assert rc == 2 and "leaves the workspace at s = " in err
    assert not out_file.exists()


def test_infeasible_torque_limit(capsys, tmp_path) -> None:
    from delta_ctrl.params import PAPER_ROBOT_FILE

    robot = tmp_path / "weak.toml"
    robot.write_text(PAPER_ROBOT_FILE.read_text().replace("torque_limit = 3.5", "torque_limit = 0.05"))
    rc, _, err = _run(capsys, "--case", "1", "--law", "optimal", "--robot", str(robot))
    assert rc == 2 and "cannot be met" in err and "gravity alone" in err


def test_bad_case_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["trajectory", "--case", "3"])
    assert exc.value.code == 2
