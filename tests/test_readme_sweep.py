"""The README's sweep numbers against ``delta-ctrl sweep --json`` (the mechanism of test_readme_numbers).

The N = 40 example block is recomputed in the default run (a few seconds); the N = 2000
findings take minutes and run with ``pytest -m slow``. Tolerance: half a unit of the last
digit printed (the sweep is deterministic: the same scenarios, the same compiled loop).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.readme_quotes import check, command_json

EXAMPLE = "$ delta-ctrl sweep --n 40"


def _mm(v: dict) -> list[float]:
    """Value, low and high end [mm] (an infinite end is null in the JSON: None)."""
    return [None if x is None else 1e3 * x for x in (v["value"], *v["ci"])]


def test_example_block(tmp_path: Path) -> None:
    d = command_json(["sweep", "--n", "40", "--out", str(tmp_path / "out")])
    assert d["scenarios_done"] == 40
    c1 = d["cases"]["1"]
    for law, title in (("npd", "NPD"), ("pd-smc", "PD+SMC"), ("npd-smc", "NPD+SMC")):
        s = c1["controllers"][law]
        # at N = 40 the 5 % and 95 % quantiles' intervals are one-sided (null in the JSON): "n too small"
        assert s["rmse"]["q05"]["ci"][0] is None and s["rmse"]["q95"]["ci"][1] is None
        check(f"{title} {{}} [n too small] {{}} [{{}}, {{}}] {{}} [n too small] {{}} [n too small] {{}} {{}}",
              [_mm(s["rmse"]["q05"])[0], *_mm(s["rmse"]["q50"]), _mm(s["rmse"]["q95"])[0],
               _mm(s["max_error"]["q95"])[0], 100 * s["failure_rate"]["value"], 100 * s["saturation_rate"]["value"]],
              after=EXAMPLE)
    for key, title in (("npd-smc - npd", "NPD+SMC - NPD"), ("npd-smc - pd-smc", "NPD+SMC - PD+SMC")):
        p = c1["paired"][key]
        check(f"{title} {{}} [{{}}, {{}}] {{}} [{{}}, {{}}] {{}} [{{}}, {{}}] {{}} [{{}}, {{}}] {{}}",
              [*_mm(p["mean"]), *_mm(p["median"]), p["relative_mean_percent"]["value"],
               *p["relative_mean_percent"]["ci"], *(100 * x for x in [p["better_share"]["value"],
                                                                     *p["better_share"]["ci"]]), p["pairs"]],
              after=EXAMPLE)
    r = c1["ranking"]["share"]
    check("(NPD+SMC < NPD < PD+SMC) occurs in {} % [{}, {}] of the scenarios",
          [100 * r["value"], 100 * r["ci"][0], 100 * r["ci"][1]], after=EXAMPLE)


@pytest.mark.slow
def test_findings_at_n_2000(tmp_path: Path) -> None:
    d = command_json(["sweep", "--n", "2000", "--out", str(tmp_path / "out")])
    c = {k: d["cases"][k] for k in ("1", "2")}
    better = [100 * c[k]["paired"]["npd-smc - npd"]["better_share"]["value"] for k in c]
    check("NPD-SMC beats NPD in {} % (case 1) and {} % (case 2) of the scenarios", better)
    means = [x for k in c for x in _mm(c[k]["paired"]["npd-smc - npd"]["mean"])]
    check("by {} mm [{}, {}] and {} mm [{}, {}] on average", means)
    pd = [c[k]["paired"]["npd-smc - pd-smc"] for k in c]
    check("and beats PD-SMC in {} % and {} % of them, by {} mm [{}, {}] and {} mm [{}, {}]",
          [100 * p["better_share"]["value"] for p in pd] + [x for p in pd for x in _mm(p["mean"])])
    shares = [c[k]["ranking"]["share"] for k in c]
    check("occurs in only {} % [{}, {}] (case 1) and {} % [{}, {}] (case 2) of the scenarios",
          [100 * x for s in shares for x in (s["value"], *s["ci"])])
    assert all(c[k]["ranking"]["holds_in_most"] is False for k in c)
    s1 = c["1"]["controllers"]
    check("(PD-SMC {}–{} mm between its 5 and 95 % quantiles in case 1, NPD-SMC {}–{} mm)",
          [1e3 * s1[law]["rmse"][q]["value"] for law in ("pd-smc", "npd-smc") for q in ("q05", "q95")])
    check("NPD's is narrow ({}–{} mm)", [1e3 * s1["npd"]["rmse"][q]["value"] for q in ("q05", "q95")])
    check("mostly by the velocity filter's cut-off (rank correlation {} with both)",
          [c["1"]["sensitivity"]["pd-smc"]["velocity_filter_hz"]])
    assert abs(c["1"]["sensitivity"]["npd-smc"]["velocity_filter_hz"] - c["1"]["sensitivity"]["pd-smc"]["velocity_filter_hz"]) < 0.01
    m = c["1"]["margin15"]
    check("The margin of (15) is negative in every scenario ({} to {} N m in case 1)", [m["min"], m["max"]])
    assert all(c[k]["margin15"]["max"] < 0 for k in c)
    assert max(abs(v) for k in c for v in c[k]["margin15"]["spearman_rmse"].values()) <= 0.13 + 0.005
    assert all(s["failed"] == 0 and s["saturation_rate"]["value"] == 0 for k in c for s in c[k]["controllers"].values())


def test_shared_hold_share_of_the_samples() -> None:
    """The README's share of the samples a sweep simulates with the hold shared by the cases:
    (hold + each case's motion) / (each case's hold and motion in one piece), from the
    default file's references (exact counts; the 0.5-unit rounding of the printed %)."""
    from delta_ctrl.params import DeltaParams
    from delta_ctrl.sweep import SWEEP_DEFAULT_FILE, load_scenarios
    from delta_ctrl.sweep.runner import _context

    ctx = _context(load_scenarios(SWEEP_DEFAULT_FILE), DeltaParams.paper())
    (hold, cases), = ctx.groups  # one hold, shared by both cases
    assert sorted(cases) == [1, 2]
    shared = len(hold.t) + sum(len(ctx.motions[c].t) for c in cases)
    whole = sum(len(ctx.references[c].t) for c in cases)
    check("which is the run in one piece bit for bit, with {} % of its samples", [100 * shared / whole])
