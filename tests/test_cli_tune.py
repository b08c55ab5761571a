"""``delta-ctrl tune``: bad input exits 2 with one line, an infeasible certified run exits 1
and writes nothing, a small tune writes a gains file that ``compare`` reproduces."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from delta_ctrl.cli import main
from delta_ctrl.gains import load_gains


def _run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    try:
        code = main(["tune", *args])
    except SystemExit as exc:  # argparse's usage errors
        code = int(exc.code)
    out, err = capsys.readouterr()
    return code, out, err


def _one_line_error(err: str, *words: str) -> None:
    lines = [ln for ln in err.strip().splitlines() if "error" in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_bounds_with_min_above_max_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.toml"
    f.write_text("[bounds]\nlam = [5.0, 1.0]\n")
    code, _, err = _run(capsys, "--case", "1", "--gains", str(f))
    assert code == 2
    _one_line_error(err, "'lam'", "min 5 > max 1")


def test_unknown_controller_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "--case", "1", "--controller", "pid")
    assert code == 2
    _one_line_error(err, "--controller", "'pid'")


@pytest.mark.parametrize("budget", ["0", "-5"])
def test_budget_not_positive_exits_2(budget: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, "--case", "1", "--budget", budget)
    assert code == 2
    _one_line_error(err, "--budget", budget)


def test_gains_file_fixing_every_variable_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.toml"
    f.write_text("[gains]\nkp0 = 2.0\nkd0 = 0.5\nlam = 3.0\nh = 1.0\n")
    code, _, err = _run(capsys, "--case", "1", "--controller", "pd-smc", "--gains", str(f))
    assert code == 2
    _one_line_error(err, "is fixed: nothing to tune")


def test_certified_case_2_is_infeasible_within_tau_max(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # (15) needs H > 3.88 N m at every lambda of the box: no certified gains the robot can apply
    out_file = tmp_path / "g.toml"
    code, out, _ = _run(capsys, "--case", "2", "--certified", "--out", str(out_file), "--json", "--budget", "50")
    assert code == 1 and not out_file.exists()
    data = json.loads(out)
    assert data["status"] == "infeasible" and data["best"] is None and data["gains_file"] is None
    assert "infeasible within tau_max = 3.5 N m" in data["message"]
    assert data["evaluations"] == 0  # decided from the certificate's bounds, before any run


def test_small_tune_writes_gains_that_compare_reproduces(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out_file = tmp_path / "g.toml"
    code, out, _ = _run(capsys, "--case", "1", "--budget", "32", "--seed", "2", "--out", str(out_file), "--json")
    assert code == 0
    data = json.loads(out)
    assert data["status"] == "ok" and data["gains_file"] == str(out_file)
    tuned = load_gains(out_file)  # the file every command loads
    assert tuned.as_dict() == pytest.approx(data["best"]["gains"], rel=1e-15)
    rows = data["rows"]
    assert list(rows) == ["paper", "synthesised", "tuned"]
    assert rows["tuned"]["rmse"] < rows["paper"]["rmse"]
    assert rows["tuned"]["peak_command"] <= 3.5 and rows["tuned"]["diverged"] is None
    # compare --gains runs the same protocol: the same figures, to round-off
    assert main(["compare", "--case", "1", "--gains", str(out_file), "--json"]) == 0
    cmp = json.loads(capsys.readouterr().out)["controllers"]["npd-smc"]
    for key in ("rmse", "max_error", "rms_torque_all", "chattering"):
        assert cmp[key] == pytest.approx(rows["tuned"][key], rel=1e-12), key
    # and it meets the stability requirement in delta-ctrl linear (python-control), not only on the screen
    from .test_tuning_stability import assert_meets_requirement

    assert data["stability_check"]["passed"] and rows["tuned"]["stability"]["violation"] == 0.0
    assert main(["linear", "--case", "1", "--plant", "lab", "--gains", str(out_file), "--json"]) == 0
    assert_meets_requirement(json.loads(capsys.readouterr().out))


@pytest.mark.parametrize("flag, value, words", [("--gain-margin", "0.5", "gain margin must be a number >= 1"),
                                                 ("--phase-margin", "200", "phase margin must be in [0, 180)"),
                                                 ("--spectral-radius", "1.5", "spectral radius must be in (0, 1]")])
def test_bad_stability_requirement_exits_2(capsys: pytest.CaptureFixture[str], flag: str, value: str, words: str) -> None:
    code, _, err = _run(capsys, "--case", "1", flag, value)
    assert code == 2
    _one_line_error(err, words)
