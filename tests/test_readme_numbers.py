"""Golden values: the README's headline numbers against the commands' JSON.

Each entry quotes a passage of README.md with ``{}`` where a number stands; the test
finds the passage (whitespace-insensitive, so a reflowed paragraph still matches), reads
the numbers printed there and compares them with what the command computes now. So a
number that drifts fails here, and so does a README edit that drops the passage.

Tolerances: half a unit of the last digit the README prints (the README rounds), plus,
for the lab plant's ensemble means, three standard errors of the mean (std / sqrt(n) of
the 16 encoder realisations, from the same JSON): the sampled sign loop is discontinuous
(simulate.py's docstring), so another CPU's round-off may move single realisations by
several per cent and the mean within its spread. The bounds are computed at 10^4 Sobol
samples instead of the README's 10^6: the README quotes the values after the IPOPT
refinement, which starts from the best samples and reaches the same maxima to the printed
digits (the certify table of the README shows them equal).
"""

from __future__ import annotations

from typing import Any

import pytest

from delta_ctrl.controllers import CONTROL_LAWS, LAW_TITLES

from .readme_quotes import README, SAMPLES, cached_command_json, check, command_json, normalised, parse, readme_block, readme_numbers


def _pct(x: float) -> float:
    return 100.0 * x


# ---------------------------------------------------------------------- certificate
@pytest.fixture(scope="module")
def cert() -> dict[int, dict[str, Any]]:
    """``certify --case N --synthesize`` of both cases (exit 1: the paper's gains are not certified)."""
    return {c: command_json(["certify", "--case", str(c), "--samples", SAMPLES, "--synthesize"], expect=1)
            for c in (1, 2)}


def _ineq(d: dict[str, Any], k: int) -> dict[str, Any]:
    return d["inequalities"][k]


def test_verdicts_and_margins(cert: dict[int, dict[str, Any]]) -> None:
    for c in (1, 2):
        assert cert[c]["certified"] is False
        assert [_ineq(cert[c], k)["holds"] for k in range(3)] == [False, True, True]
    check("(15) fails by {} % (case 1) and {} % (case 2); (16) and (17) hold.",
          [-_pct(_ineq(cert[c], 0)["relative_margin"]) for c in (1, 2)])
    rows = {1: ["(15) H > αβ₂ + K_cV_m² + λβ₂V_m + K_G + l_d", "(16) 2λK_pmin > 2λμ + 2λ²μ + λK_dmax",
                "(17) 2K_dmin > 2λμ + 2μ + λK_dmax"], 2: ["(15)", "(16)", "(17)"]}
    for c in (1, 2):
        for k, (label, lhs, unit, sign) in enumerate(zip(rows[c], ("2", "1.2", "0.6"), (" N m", "", ""),
                                                         ("−", "+", "+"))):
            row = _ineq(cert[c], k)
            holds = "yes" if row["holds"] else "no"
            check(f"| {c} | {label} | {lhs} | {{}} | {sign}{{}}{unit} | {sign}{{}} % | {holds} |",
                  [row["rhs"], abs(row["margin"]), abs(_pct(row["relative_margin"]))])
    # the certify block of the README (case 1, the table the command prints)
    r15 = _ineq(cert[1], 0)
    check("(15) H 2 {} {} {} % fails", [r15["rhs"], r15["margin"], _pct(r15["relative_margin"])],
          after="$ delta-ctrl certify --case 1")
    check("NOT CERTIFIED: (15) fails by {} N m ({} %).", [-r15["margin"], _pct(r15["relative_margin"])])


def test_terms_of_15_bounds_synthesis_envelope(cert: dict[int, dict[str, Any]]) -> None:
    names = ("alpha*beta2", "K_c*V_m^2", "lambda*beta2*V_m", "K_G", "l_d")
    for c in (1, 2):
        terms = _ineq(cert[c], 0)["terms"]
        check(f"| {c} | {{}} | {{}} | {{}} | {{}} | {{}} | {{}} |", [*(terms[n] for n in names), _ineq(cert[c], 0)["rhs"]],
              after="The right side of (15), term by term")
    check("without any disturbance (l_d = 0) the right side is still {} N m (case 1) and {} N m (case 2)",
          [_ineq(cert[c], 0)["rhs"] - _ineq(cert[c], 0)["terms"]["l_d"] for c in (1, 2)])
    b1, b2 = cert[1]["bounds"], cert[2]["bounds"]
    v = lambda b, name: b[name]["value"]  # noqa: E731
    check("β₁ = {} kg m², β₂ = {} kg m², K_c = {} kg m², K_G = {} N m; "
          "case 1: V_m = {} rad/s, μ = {} N m s/rad, α = {} rad/s², l_d = {} N m; "
          "case 2: V_m = {} rad/s, μ = {} N m s/rad, α = {} rad/s², l_d = {} N m.",
          [v(b1, "beta1"), v(b1, "beta2"), v(b1, "K_c"), v(b1, "K_G"),
           *(v(b, n) for b in (b1, b2) for n in ("V_m", "mu", "alpha", "l_d"))])
    for c in (1, 2):  # the case-independent bounds are the same in both runs
        for name in ("beta1", "beta2", "K_c", "K_G"):
            assert v(cert[c]["bounds"], name) == pytest.approx(v(b1, name), rel=1e-12)
    syn = [cert[c]["synthesis"]["values"] for c in (1, 2)]
    # case 2: the H that (15) needs exceeds the actuators' limit, so the synthesis says so
    assert [cert[c]["synthesis"]["status"] for c in (1, 2)] == ["ok", "infeasible_torque_limit"]
    check("H = {} N m, K_pmin = {}, K_dmin = {} (case 1) and H = {} N m, K_pmin = {}, K_dmin = {} (case 2)",
          [s[k] for s in syn for k in ("h", "kp_min", "kd_min")])
    assert syn[1]["h"] > 3.5  # "in case 2 the required H exceeds the actuators' 3.5 N m"
    check("scaled by at most {} (case 1) or {} (case 2)", [cert[c]["envelope"]["accel_scale_max"] for c in (1, 2)])
    assert all(cert[c]["envelope"]["V_m_max"] == 0.0 for c in (1, 2))  # "no V_m certifies"


def test_lab_mismatch_model(cert: dict[int, dict[str, Any]]) -> None:
    d = command_json(["certify", "--case", "1", "--samples", SAMPLES, "--mismatch",
                      str(README.parent / "delta_ctrl" / "configs" / "mismatch_lab.toml")], expect=1)
    check("gives l_d = {} N m and (15) fails by {} % in case 1",
          [d["bounds"]["l_d"]["value"], -_pct(_ineq(d, 0)["relative_margin"])])


# ---------------------------------------------------------------------- trajectories
def test_durations_and_the_paper_profiles_acceleration() -> None:
    laws = [("paper", "norm"), ("optimal", "norm"), ("optimal", "tangential"), ("optimal", "axis"),
            ("optimal-jerk", "norm")]
    durations = {}
    for c in (1, 2):
        runs = [command_json(["trajectory", "--case", str(c), "--law", law, "--accel-limit", lim]) for law, lim in laws]
        durations[c] = [r["duration"] for r in runs]
        check(f"| case {c} | {{}} | {{}} | {{}} | {{}} | {{}} |", durations[c], after="Durations [s] on the paper's path")
        peaks = runs[0]["peaks"]["accel_norm"]
        if c == 1:
            check("{} m/s² in case 1 (limit {}, +{} %)", [peaks["peak"], peaks["limit"], _pct(peaks["ratio"] - 1)])
        else:
            check("and {} m/s² in case 2 (limit {}, +{} %)", [peaks["peak"], peaks["limit"], _pct(peaks["ratio"] - 1)])
    check("the optimum is {} % longer than the paper's profile, which breaks that limit by {} %",
          [_pct(durations[1][1] / durations[1][0] - 1), 64.0 + 0 * durations[1][0]])


# ---------------------------------------------------------------------- comparison
@pytest.fixture(scope="module")
def comparisons() -> dict[tuple[int, str], dict[str, Any]]:
    # cached: tests/test_readme.py reads the same runs
    return {(c, plant): cached_command_json(("compare", "--case", str(c), "--plant", plant))
            for c in (1, 2) for plant in ("lab", "nominal")}


def _se(row: dict[str, Any]) -> float:
    return 3.0 * row["rmse_std"] / row["realisations"] ** 0.5


@pytest.mark.parametrize("case", [1, 2])
def test_lab_rmse_tables_improvements_and_ranking(comparisons: dict, case: int) -> None:
    d = comparisons[(case, "lab")]
    after = f"$ delta-ctrl compare --case {case}"
    rows = [d["controllers"][law] for law in CONTROL_LAWS]
    assert all(r["realisations"] == 16 for r in rows)
    # the table is in mm: RMSE_x, _y, _z as numbers, the total RMSE with its 95 % interval
    for key, label in (("rmse_x", "RMSE_x [mm]"), ("rmse_y", "RMSE_y [mm]"), ("rmse_z", "RMSE_z [mm]")):
        printed = readme_numbers(f"{label} {{}} {{}} {{}} {{}} {{}} {{}}", after)
        for k, r in enumerate(rows):
            ours, half = parse(printed[2 * k])
            assert abs(1e3 * r[key] - ours) <= half + 1e3 * _se(r), (case, key, CONTROL_LAWS[k], r[key], printed[2 * k])
            paper, half = parse(printed[2 * k + 1])
            assert abs(1e3 * r["paper"][key] - paper) <= half, (case, key, CONTROL_LAWS[k])
    printed = readme_numbers("RMSE [mm] {} ± {} {} {} ± {} {} {} ± {} {}", after)
    for k, r in enumerate(rows):
        (mean, h1), (ci, h2), (paper, h3) = (parse(x) for x in printed[3 * k:3 * k + 3])
        assert abs(1e3 * r["rmse"] - mean) <= h1 + 1e3 * _se(r), (case, CONTROL_LAWS[k])
        # an interval estimated from 16 runs: +-50 %
        assert abs(1e3 * r["rmse_ci95"] - ci) <= h2 + 0.5 * 1e3 * r["rmse_ci95"] + 1e-3, (case, CONTROL_LAWS[k])
        assert abs(1e3 * r["paper"]["rmse"] - paper) <= h3, (case, CONTROL_LAWS[k])
    imp = d["improvement"]
    for other, title, quoted in (("npd", "NPD", imp["npd"]), ("pd-smc", "PD+SMC", imp["pd-smc"])):
        check(f"NPD+SMC vs {title}: RMSE {{}} % ± {{}} % lower; the paper quotes {{}} % (its table gives {{}} %).",
              [quoted["ours"], quoted["ours_ci95"], quoted["paper_quoted"], quoted["paper_tables"]], after=after,
              extra=max(1.0, 0.5 * quoted["ours_ci95"]))
    rk = d["ranking"]
    # the README's ranking line, and the JSON's: NPD-SMC best, NPD and PD-SMC tied within the spread
    assert rk["ours"][0] == "npd-smc" and rk["paper"] == ["npd-smc", "npd", "pd-smc"]
    assert rk["ties"] == [["npd", "pd-smc"]] and rk["paper_ranking_holds"] is None
    line = ("Ranking, best first: ours NPD+SMC < NPD ~ PD+SMC; paper NPD+SMC < NPD < PD+SMC: "
            "the paper's ranking is not resolved (a tie)")
    assert line in readme_block(after), line
    assert "NPD and PD-SMC tie within the ensemble spread" in normalised(README.read_text(encoding="utf-8"))


def test_nominal_plant_rmse_and_ranking(comparisons: dict) -> None:
    rows = [comparisons[(1, "nominal")]["controllers"][law] for law in CONTROL_LAWS]
    check("the total RMSE is {} / {} / {} mm (NPD / PD+SMC / NPD+SMC) in case 1",
          [1e3 * r["rmse"] for r in rows])
    assert [LAW_TITLES[law] for law in CONTROL_LAWS] == ["NPD", "PD+SMC", "NPD+SMC"]
    for c in (1, 2):
        rk = comparisons[(c, "nominal")]["ranking"]
        assert rk["paper_ranking_holds"] is True and rk["ours"] == rk["paper"]  # "holds in both cases"
    lab, nom = comparisons[(1, "lab")]["controllers"], comparisons[(1, "nominal")]["controllers"]
    for law in ("pd-smc", "npd-smc"):  # "PD-SMC and NPD-SMC chatter by ... (lo-hi on the nominal one)"
        printed = readme_numbers("chatter by {} N·m per sample on the lab plant ({}–{} on the nominal one), NPD by {}")
        lab_q, half = parse(printed[0])
        assert abs(lab[law]["chattering"] - lab_q) <= half
        assert parse(printed[1])[0] - 0.05 <= nom[law]["chattering"] <= parse(printed[2])[0] + 0.05
        check("on the nominal one), NPD by {}", [lab["npd"]["chattering"]])


def test_headline_findings(comparisons: dict) -> None:
    # "NPD-SMC's improvements (10-13 % over NPD, 13-25 % over PD-SMC)": every case and plant
    lo_npd, hi_npd, lo_pd, hi_pd = (parse(s)[0] for s in readme_numbers(
        "NPD-SMC's improvements ({}–{} % over NPD, {}–{} % over PD-SMC)"))
    for d in comparisons.values():
        assert lo_npd - 0.5 <= d["improvement"]["npd"]["ours"] <= hi_npd + 0.5
        assert lo_pd - 0.5 <= d["improvement"]["pd-smc"]["ours"] <= hi_pd + 0.5
    # Table 2's NPD+SMC RMSE from its own axes, eq. (34)
    d = comparisons[(1, "lab")]["controllers"]["npd-smc"]["paper"]
    check("gives {} m, not the printed {} m", [d["rmse_from_axes"], d["rmse"]])


# ---------------------------------------------------------------------- sampled-data margins
LINEAR_BLOCK = "$ delta-ctrl linear --case 2 --plant lab --trajectory-points 8"


@pytest.fixture(scope="module")
def linear_runs() -> dict[str, dict[str, Any]]:
    """``delta-ctrl linear`` as the README quotes it (the table's other rows on the named points:
    the worst point, T_max and d_max are taken over those)."""
    named = ["--points", "home,corners,argmax"]
    return {
        "block": command_json(LINEAR_BLOCK.split()[2:]),
        "1 lab": command_json(["linear", "--case", "1", "--plant", "lab", *named]),
        "1 nominal": command_json(["linear", "--case", "1", "--plant", "nominal", *named]),
        "1 lab sat": command_json(["linear", "--case", "1", "--plant", "lab", "--switch", "sat",
                                   "--switching", "linearised", *named]),
    }


def _summary_row(s: dict[str, Any]) -> list[float]:
    return [s["gain_margin_db"], s["phase_margin_deg"], 1e3 * s["delay_margin"], 1e3 * s["period_max"],
            s["delay_max_samples"]]


def test_sampled_data_margins(linear_runs: dict[str, dict[str, Any]]) -> None:
    for label, key in (("1, lab, excluded", "1 lab"), ("2, lab, excluded", "block"),
                       ("1, nominal, excluded", "1 nominal"), ("1, lab, sat linearised (φ = 1)", "1 lab sat")):
        s = linear_runs[key]["summary"]
        check(f"| {label} | {s['worst_point']} | {{}} | {{}} | {{}} | {{}} | {{}} |", _summary_row(s))
    b = linear_runs["block"]
    s = b["summary"]
    check(f"worst point: {s['worst_point']} (joint {s['worst_joint']}): GM {{}} ({{}} dB), PM {{}} deg, DM {{}} ms",
          [s["gain_margin"], s["gain_margin_db"], s["phase_margin_deg"], 1e3 * s["delay_margin"]], after=LINEAR_BLOCK)
    check("largest stable control period: {} ms", [1e3 * s["period_max"]], after=LINEAR_BLOCK)
    check("largest stable computation delay (the same on every joint): {} samples = {} ms",
          [s["delay_max_samples"], 1e3 * s["delay_max"]], after=LINEAR_BLOCK)
    for p in b["points"]:
        j = min(p["margins"], key=lambda m: m["delay_margin"])
        check(f"{p['name']} {{}} {{}} {j['joint'] + 1} {{}} {{}} {{}} {{}} {{}} {{}}",
              [p["spectral_radius"], p["min_damping"], j["gain_margin"], j["phase_margin"], 1e3 * j["delay_margin"],
               j["stability_margin"], 1e3 * p["period_max"], p["delay_max_samples"]], after=LINEAR_BLOCK)
    traj = b["trajectory"]
    assert len(traj) == 8
    check("along the trajectory (8 points): spectral radius up to {}, damping down to {}, delay margin down to {} ms",
          [max(p["spectral_radius"] for p in traj), min(p["min_damping"] for p in traj),
           1e3 * min(m["delay_margin"] for p in traj for m in p["margins"])], after=LINEAR_BLOCK)
    lab, nom, sat = (linear_runs[k]["summary"] for k in ("1 lab", "1 nominal", "1 lab sat"))
    check("halve the largest stable period (from {} ms to {} ms;", [1e3 * nom["period_max"], 1e3 * lab["period_max"]])
    check("but leave {} dB of gain margin and {} ms of delay margin", [lab["gain_margin_db"], 1e3 * lab["delay_margin"]])
    check("the loop then has {} dB, {}°, and becomes unstable above T = {} ms",
          [sat["gain_margin_db"], sat["phase_margin_deg"], 1e3 * sat["period_max"]])
    assert sat["delay_max_samples"] == 1  # "or with one more sample of delay"
    check("({} ms on top of the present sample, against {} samples in all)",
          [1e3 * lab["delay_margin"], lab["delay_max_samples"]])


# ---------------------------------------------------------------------- certified bounds (issue 13)
@pytest.fixture(scope="module")
def rigorous() -> dict[int, dict[str, Any]]:
    """``certify --case N --rigorous`` for the quick bounds the README quotes (beta1, beta2, K_G depend on
    the workspace only: case 1; alpha of both cases). A few seconds."""
    names = {1: "beta1,beta2,K_G,alpha", 2: "alpha"}
    return {c: command_json(["certify", "--case", str(c), "--samples", SAMPLES, "--rigorous", "--rigorous-bounds",
                             names[c]], expect=1) for c in (1, 2)}


def test_certified_bounds(rigorous: dict[int, dict[str, Any]]) -> None:
    b1, b2 = rigorous[1]["bounds"], rigorous[2]["bounds"]
    check("certified upper bounds β₂ ≤ {} kg m² and K_G ≤ {} N m (gaps {} % and {} %)",
          [b1["beta2"]["certified"], b1["K_G"]["certified"], _pct(b1["beta2"]["gap"]), _pct(b1["K_G"]["gap"])])
    check("α ≤ {} rad/s² (case 1) and {} rad/s² (case 2)", [b1["alpha"]["certified"], b2["alpha"]["certified"]])
    check("certified lower bound β₁ ≥ {} kg m² (gap {} %, after {} boxes)",
          [b1["beta1"]["certified"], _pct(b1["beta1"]["gap"]), b1["beta1"]["boxes"]])
    from delta_ctrl.rigorous import MAX_BOXES_LIMIT  # noqa: PLC0415

    check("`--max-boxes` is at most {} per bound", [MAX_BOXES_LIMIT])


@pytest.fixture(scope="module")
def rigorous_all() -> dict[int, dict[str, Any]]:
    """``certify --case N --rigorous`` with every bound (K_c's branch-and-bound: a minute per case)."""
    return {c: command_json(["certify", "--case", str(c), "--samples", SAMPLES, "--rigorous"], expect=1)
            for c in (1, 2)}


@pytest.mark.slow
def test_certified_coriolis_disturbance_and_verdicts(rigorous_all: dict[int, dict[str, Any]]) -> None:
    b1, b2 = rigorous_all[1]["bounds"], rigorous_all[2]["bounds"]
    check("K_c ≤ {} kg m² (gap {} %, after {} boxes), so μ = K_c V_m ≤ {} N m s/rad",
          [b1["K_c"]["certified"], _pct(b1["K_c"]["gap"]), b1["K_c"]["boxes"], b1["mu"]["certified"]])
    check("(case 1) and {} N m s/rad (case 2);", [b2["mu"]["certified"]])
    check("l_d ≤ {} N m (case 1) and {} N m (case 2), gaps {} % and {} % to the sampled {} N m and {} N m "
          "(after {} boxes)", [b1["l_d"]["certified"], b2["l_d"]["certified"], _pct(b1["l_d"]["gap"]),
                               _pct(b2["l_d"]["gap"]), b1["l_d"]["value"], b2["l_d"]["value"], b1["l_d"]["boxes"]])
    assert b1["l_d"]["converged"] and b2["l_d"]["converged"]  # every gap within 2 %
    assert all(b["converged"] for r in rigorous_all.values() for b in r["bounds"].values() if "converged" in b)
    i1 = rigorous_all[1]["rigorous"]["inequalities"][0]
    i2 = rigorous_all[2]["rigorous"]["inequalities"][0]
    check("the paper's gains fail (15) by {} N m (−{} %)", [-i1["margin"], -_pct(i1["relative_margin"])])
    check("in case 1 and by {} N m (−{} %) in case 2", [-i2["margin"], -_pct(i2["relative_margin"])])
    assert rigorous_all[1]["rigorous"]["missing"] == [] and rigorous_all[2]["rigorous"]["missing"] == []


# ---------------------------------------------------------------------- tuning
CONFIGS = README.parent / "delta_ctrl" / "configs"


def _row(label: str, st: dict[str, Any]) -> None:
    """A row of the tuning table: RMSE +- CI, max error, RMS torque [mm, mm, mm, N m]."""
    check(label + " {} ± {} | {} | {} |",
          [1e3 * st["rmse"], 1e3 * st["rmse_ci95"], 1e3 * st["max_error"], st["rms_torque_all"]],
          after="### `delta-ctrl tune", extra=3 * 1e3 * st["rmse_std"] / st["realisations"] ** 0.5)


def _stability(d: dict[str, Any]) -> tuple[float, float]:
    """Least two-sided gain margin and |phase margin| over every point of ``delta-ctrl linear --json``."""
    gm, pm = float("inf"), float("inf")
    for p in d["points"] + d["trajectory"]:
        for m in p["margins"]:
            up = float("inf") if m["gain_margin"] is None else m["gain_margin"]
            low = 1 / m["gain_margin_lower"] if m["gain_margin_lower"] else float("inf")
            gm, pm = min(gm, up, low), min(pm, float("inf") if m["phase_margin"] is None else abs(m["phase_margin"]))
    return gm, pm


def test_tuned_gains_table(cert: dict[int, dict[str, Any]], tmp_path: Path) -> None:
    # the tuner's table rows are compare's runs (same protocol, seeds and ensemble); GM / PM
    # are delta-ctrl linear's (python-control) least margins over its points
    for c in (1, 2):
        files = {"paper": None, "tuned": CONFIGS / f"tuned_case{c}.toml", "synthesised": tmp_path / f"syn{c}.toml"}
        files["synthesised"].write_text("[gains]\n" + "".join(f"{k} = {v!r}\n"
                                                              for k, v in cert[c]["synthesis"]["gains"].items()))
        rmse = {}
        for label, f in files.items():
            gains = [] if f is None else ["--gains", str(f)]
            st = command_json(["compare", "--case", str(c), *gains])["controllers"]["npd-smc"]
            _row(f"| {c} | {label} |", st)
            gm, pm = _stability(command_json(["linear", "--case", str(c), "--plant", "lab", *gains]))
            check(f"| {c} | {label} | {{}} ± {{}} | {{}} | {{}} | {{}} / {{}}° |",
                  [1e3 * st["rmse"], 1e3 * st["rmse_ci95"], 1e3 * st["max_error"], st["rms_torque_all"], gm, pm],
                  after="### `delta-ctrl tune", extra=3 * 1e3 * st["rmse_std"] / st["realisations"] ** 0.5)
            rmse[label] = st["rmse"]
        assert rmse["tuned"] < rmse["paper"]  # better than the paper's gains


def test_tuned_gains_stability_prose(tmp_path: Path) -> None:
    from delta_ctrl.controllers import ControllerSpec
    from delta_ctrl.plant import load_plant
    from delta_ctrl.tuning import case_problem

    from .test_tuning_stability import MARGINAL, MARGINAL_CERTIFIED

    files = {}
    for name, g in {**{c: MARGINAL[c] for c in (1, 2)}, "certified": MARGINAL_CERTIFIED}.items():
        files[name] = tmp_path / f"old_{name}.toml"
        files[name].write_text("[gains]\n" + "".join(f"{k} = {v!r}\n" for k, v in g.items()))
    old = [command_json(["compare", "--case", str(c), "--gains", str(files[c])])["controllers"]["npd-smc"]["rmse"]
           for c in (1, 2)]
    check("the constraint tracked to {} mm and {} mm in the comparison's runs", [1e3 * r for r in old])
    check("without it the search found {} mm and {} mm", [1e3 * r for r in old])
    lin = {c: command_json(["linear", "--case", str(c), "--plant", "lab", "--gains", str(files[c])]) for c in (1, 2)}
    rho2 = max(p["spectral_radius"] for p in lin[2]["points"] + lin[2]["trajectory"])
    gm1, pm1 = _stability(lin[1])
    check("yet their sampled loop had a spectral radius of {} in case 2 and a gain margin of {} (phase margin {}°) "
          "in case 1", [rho2, gm1, pm1])
    _, pm_cert = _stability(command_json(["linear", "--case", "1", "--plant", "lab", "--gains", str(files["certified"])]))
    check("it returned gains with a {}° phase margin", [pm_cert])
    lam, h = case_problem(1, ControllerSpec("npd-smc"), plant=load_plant("lab"), certified=True).least_h()
    check("(15) needs H > {} N·m at any λ (its least, at λ = {} 1/s), which leaves the PD part less than {} N·m",
          [h, lam, 3.5 - h])
    paper = [command_json(["compare", "--case", str(c)])["controllers"]["npd-smc"]["rmse"] for c in (1, 2)]
    tuned = [command_json(["compare", "--case", str(c), "--gains", str(CONFIGS / f"tuned_case{c}.toml")])[
        "controllers"]["npd-smc"]["rmse"] for c in (1, 2)]
    check("(about {}× and {}× lower RMSE)", [p / t for p, t in zip(paper, tuned)], extra=0.5)


def test_tuned_gains_prose() -> None:
    from delta_ctrl.compare import PAPER_TABLES
    from delta_ctrl.gains import load_gains

    check("its Tables 2–3: {} mm in case 1, {} mm in case 2", [1e3 * PAPER_TABLES[c]["npd-smc"][3] for c in (1, 2)])
    for c in (1, 2):  # "K_pmin above 120 N m/rad, lambda above 150 1/s, H below 0.5 N m"
        g = load_gains(CONFIGS / f"tuned_case{c}.toml")
        assert g.kp_min > 120.0 and g.lam > 150.0 and g.h < 0.5
