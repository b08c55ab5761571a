"""Tests of delta_ctrl.report and ``delta-ctrl report``: the report end to end, atomic writing."""

from __future__ import annotations

import html
import io
import re
import unicodedata
from pathlib import Path

import numpy as np
import pypdf
import pytest

from delta_ctrl.certificate import at_speed
from delta_ctrl.cli import main
from delta_ctrl.errors import ConfigError
from delta_ctrl.fileio import MARKER
from delta_ctrl.params import PAPER_ROBOT_FILE
from delta_ctrl.report import FORMATS, SECTIONS, ReportSettings, parse_formats, write_report

#: Figures the report inlines: margins, 2 x trajectories, 2 x (3D path, errors, torques), gain curves,
#: 2 x (Bode/Nyquist, poles) of the sampled-data margins, robustness x 4, Lyapunov x 2, tuning 3 per case.
N_FIGURES = 1 + 2 + 2 * 3 + 1 + 2 * 2 + 4 + 2 + 2 * 3


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``delta-ctrl report --quick`` run once; the report directory."""
    out = tmp_path_factory.mktemp("report") / "latest"
    assert main(["report", "--quick", "--out", str(out)]) == 0
    return out


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _section_html(text: str, anchor: str) -> str:
    start = text.index(f'<h2 id="{anchor}">')
    end = text.find("<section>", start)
    return text[start:end if end >= 0 else len(text)]


def test_writes_both_files_and_nothing_else(quick_report: Path) -> None:
    assert sorted(p.name for p in quick_report.iterdir()) == sorted([*FORMATS.values(), MARKER])
    assert not [p for p in quick_report.parent.iterdir() if p.name.startswith(".")], "temporary entries left"


def test_html_has_every_section_and_its_figures_inline(quick_report: Path) -> None:
    text = (quick_report / "report.html").read_text(encoding="utf-8")
    for sec in SECTIONS:
        assert f'<h2 id="{sec.anchor}">' in text and sec.heading.replace("'", "&#x27;") in text, sec.heading
    assert text.count("<svg") == N_FIGURES
    assert text.count("<figure") == N_FIGURES
    # self-contained: no external images, style sheets or scripts
    assert not re.search(r"<img|<link|<script|src=", text)
    for anchor, figures in (("synthesis", 1), ("trajectories", 2), ("figures", 7), ("sampled-data", 4),
                            ("robustness", 4), ("lyapunov", 2), ("rigorous", 0), ("tuning", 6)):
        assert _section_html(text, anchor).count("<svg") == figures, anchor
    # the figures' labels are text (searchable), not glyph paths
    assert "V_m [rad/s]" in _section_html(text, "synthesis")
    # the verdicts: the paper's gains fail (15) in both cases; the synthesised gains hold
    # with the requested 10 % margin (the README's finding); and the paper's printed values
    verdicts = re.findall(r"NOT CERTIFIED: \(15\) fails by [\d.]+ N m \(-[\d.]+ %\)\.", _section_html(text, "certificate"))
    assert len(verdicts) == 2, verdicts
    assert _section_html(text, "synthesis").count(
        "CERTIFIED: (15), (16) and (17) hold; the smallest relative margin is 10.0 %") == 2
    robust = html.unescape(_section_html(text, "robustness"))
    assert "paired difference per scenario" in robust and "of the scenarios: it " in robust
    assert "0.60481" in _section_html(text, "comparison")  # Table 2, NPD, RMSE [mm]
    assert "1.56430" in _section_html(text, "comparison")  # Table 3, NPD, RMSE [mm]
    prov = _section_html(text, "provenance")
    assert re.search(r"<td class=\"hash\">[0-9a-f]{64}</td>", prov)
    for role in ("robot", "gains", "plant (lab)", "mismatch", "case 1", "case 2"):
        assert f"<td>{role}</td>" in prov, role


def test_summary_names_a_winner_with_an_interval(quick_report: Path) -> None:
    summary = html.unescape(re.sub(r"<[^>]+>", " ", _section_html((quick_report / "report.html").read_text(
        encoding="utf-8"), "summary")))
    # per case: the law with the lowest RMSE, its mean and 95 % interval in mm, the ratio to the paper
    winners = re.findall(r"(NPD\+SMC|PD\+SMC|NPD)(?: \(tied with [^)]*\))?: RMSE (\d+\.\d+) ± (\d+\.\d+) mm, "
                         r"(\d+)x the paper's", summary)
    assert len(winners) == 2, summary
    for _, mean, half, _ in winners:
        assert float(mean) > 0 and float(half) > 0
    # the paired improvements carry their interval too
    assert len(re.findall(r"[+-]\d+\.\d ± \d+\.\d % \(paper \d+ %\)", summary)) == 4, summary
    assert "largest certified V_m: 0" not in summary
    # the shipped tuned gains per case beside the paper's, both with their interval, the paired
    # improvement with its interval; and the paper gains' figure there is the comparison's NPD+SMC,
    # computed apart (compare() against the tuner's verification, same protocol)
    tuned = re.findall(r"paper gains (\d+\.\d+) ± (\d+\.\d+) mm; tuned \(tuned_case(\d)\.toml\): (\d+\.\d+) ± "
                       r"(\d+\.\d+) mm, (\d+\.\d) ± (\d+\.\d) % (lower|higher) \(paired\)", summary)
    assert [t[2] for t in tuned] == ["1", "2"], summary
    npd_smc = [float(w[1]) for w in re.findall(r"(NPD\+SMC)(?: \(tied with [^)]*\))?: RMSE (\d+\.\d+) ±", summary)]
    comparison = html.unescape(_section_html((quick_report / "report.html").read_text(encoding="utf-8"), "comparison"))
    ours = [float(x) for x in re.findall(r"<td>RMSE \[mm\]</td>(?:<td[^>]*>[^<]*</td>){4}<td[^>]*>(\d+\.\d+) ±", comparison)]
    assert len(ours) == 2, comparison
    for (paper, paper_ci, _, rmse, rmse_ci, imp, imp_ci, word), cmp_rmse in zip(tuned, ours):
        assert float(paper) == pytest.approx(cmp_rmse, abs=0.006)  # both printed to 0.01 mm
        assert float(rmse) > 0 and float(rmse_ci) > 0 and float(paper_ci) > 0 and float(imp_ci) > 0
        assert (word == "lower") == (float(rmse) < float(paper))
    assert npd_smc == [] or all(x > 0 for x in npd_smc)
    # statuses in words, not the code's keys
    assert "infeasible_torque_limit" not in summary and "kd_min_above_kd_max" not in summary


def test_sensitivity_section_is_present_with_every_reading_and_its_conclusions(quick_report: Path) -> None:
    text = html.unescape(_section_html((quick_report / "report.html").read_text(encoding="utf-8"), "sensitivity"))
    # 4 holds x 2 gain readings x 3 switches per case, one row each, one of them the default
    for case in (1, 2):
        assert f"Case {case}: the comparison under each reading" in text
    assert text.count("<td>default</td>") + text.count('<td class="ok">default</td>') == 2, "one default per case"
    rows = re.findall(r"<tr><td[^>]*>(0|0\.5|2|8)</td><td[^>]*>(joint|motor)</td><td[^>]*>(sign|sat|tanh)</td>", text)
    assert len(rows) == 2 * 4 * 2 * 3, len(rows)
    assert "Survives every reading" in text or "Holds under every reading" in text or "Depends on the reading" in text


def test_no_interval_is_printed_with_an_infinite_end(quick_report: Path) -> None:
    """Order-statistic intervals undefined at the report's small N read "n too small", not [-inf, x]."""
    cells = _cells((quick_report / "report.html").read_text(encoding="utf-8"))
    assert not [c for c in cells if re.search(r"\binf\b", c)], [c for c in cells if re.search(r"\binf\b", c)]
    robust = html.unescape(_section_html((quick_report / "report.html").read_text(encoding="utf-8"), "robustness"))
    assert "n too small" in robust and re.search(r"needs? at least \d+ scenarios", robust), robust


def _cells(text: str) -> list[str]:
    return [html.unescape(re.sub(r"<[^>]+>", "", c)).strip()
            for c in re.findall(r"<td[^>]*>(.*?)</td>", text, flags=re.S)]


def test_no_table_cell_is_empty(quick_report: Path) -> None:
    cells = _cells((quick_report / "report.html").read_text(encoding="utf-8"))
    assert len(cells) > 200
    assert all(cells), [k for k, c in enumerate(cells) if not c]
    # no e-notation metres in the comparison: mm with fixed decimals
    comparison = _cells(_section_html((quick_report / "report.html").read_text(encoding="utf-8"), "comparison"))
    assert not [c for c in comparison if re.fullmatch(r"-?\d\.\d+e[-+]\d+", c)], comparison


def test_figure_text_has_no_combining_characters(quick_report: Path) -> None:
    text = (quick_report / "report.html").read_text(encoding="utf-8")
    svg_text = " ".join(re.findall(r"<text[^>]*>(.*?)</text>", " ".join(re.findall(r"<svg.*?</svg>", text, re.S)),
                                   re.S))
    assert svg_text, "no text in the figures"
    bad = sorted({ch for ch in html.unescape(svg_text) if unicodedata.combining(ch)})
    assert not bad, [unicodedata.name(ch) for ch in bad]
    assert not [ch for ch in html.unescape(text) if unicodedata.combining(ch)]


def test_pdf_opens_has_pages_and_every_heading(quick_report: Path) -> None:
    reader = pypdf.PdfReader(io.BytesIO((quick_report / "report.pdf").read_bytes()))
    assert len(reader.pages) >= 8
    text = " ".join(" ".join(page.extract_text().split()) for page in reader.pages)
    for k, sec in enumerate(SECTIONS, start=1):
        assert f"{k}. {sec.heading}" in text, sec.heading
    assert "Figure 10." in text


def test_failing_runs_leave_the_previous_report(quick_report: Path, tmp_path: Path) -> None:
    before = _snapshot(quick_report)
    bad_robot = tmp_path / "robot.toml"
    bad_robot.write_text(PAPER_ROBOT_FILE.read_text(encoding="utf-8").replace("gravity = 9.81", "gravity = -1"))
    assert main(["report", "--quick", "--robot", str(bad_robot), "--out", str(quick_report)]) == 2
    # a robot that cannot reach the paper's path fails in the middle of the computation
    short = tmp_path / "short.toml"
    short.write_text(PAPER_ROBOT_FILE.read_text(encoding="utf-8").replace(
        "forearm_length = 0.380", "forearm_length = 0.250"))
    assert main(["report", "--quick", "--robot", str(short), "--out", str(quick_report)]) == 2
    assert _snapshot(quick_report) == before
    assert not [p for p in quick_report.parent.iterdir() if p.name.startswith(".")]


def test_unreachable_output_is_refused_before_computing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["report", "--quick", "--out", str(blocker / "latest")]) == 2
    assert main(["report", "--quick", "--out", str(tmp_path / "missing" / "latest")]) == 2
    assert main(["report", "--quick", "--out", str(blocker)]) == 2
    err = capsys.readouterr().err
    assert err.count("delta-ctrl report: error: cannot write") == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_failure_while_writing_leaves_the_previous_report(quick_report: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    before = _snapshot(quick_report)

    class Stub:
        def html(self) -> str:
            return "<html><body>new</body></html>"

    def broken(html_text: str) -> bytes:
        raise ConfigError("cannot render the PDF: broken on purpose")

    monkeypatch.setattr("delta_ctrl.report.render_pdf", broken)
    with pytest.raises(ConfigError, match="on purpose"):
        write_report(Stub(), quick_report)  # type: ignore[arg-type]
    assert _snapshot(quick_report) == before
    assert not [p for p in quick_report.parent.iterdir() if p.name.startswith(".")]


def test_html_only_replaces_the_directory(tmp_path: Path) -> None:
    class Stub:
        def html(self) -> str:
            return "<html><body>só html</body></html>"

    out = tmp_path / "r"
    out.mkdir()
    (out / "report.pdf").write_bytes(b"old")
    (out / MARKER).write_text("a previous report\n")
    written = write_report(Stub(), out, "html")  # type: ignore[arg-type]
    assert written == {"html": out / "report.html"}
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "report.html"])
    assert (out / "report.html").read_text(encoding="utf-8") == "<html><body>só html</body></html>"


def test_parse_formats() -> None:
    assert parse_formats("html,pdf") == ("html", "pdf")
    assert parse_formats(" PDF , html,pdf") == ("pdf", "html")
    assert parse_formats(["html"]) == ("html",)
    with pytest.raises(ConfigError, match="'docx'"):
        parse_formats("html,docx")
    with pytest.raises(ConfigError, match="no format"):
        parse_formats(",")


def test_settings_are_validated() -> None:
    quick = ReportSettings.quick_settings()
    assert quick.quick and quick.samples < ReportSettings().samples
    with pytest.raises(ConfigError, match="'samples'"):
        ReportSettings(samples=0)
    with pytest.raises(ConfigError, match="'margin_points'"):
        ReportSettings(margin_points=1)


def test_margin_curve_against_the_paper_formulas() -> None:
    """(16) and (17) are affine in V_m through mu = mu0 V_m / V0; checked against the paper's lines."""
    from delta_ctrl.certificate import inequalities  # noqa: PLC0415
    from delta_ctrl.gains import Gains  # noqa: PLC0415

    g = Gains.paper()
    base = {"beta2": 0.011, "K_c": 0.0036, "K_G": 0.38, "mu": 0.03, "V_m": 8.0, "alpha": 180.0, "l_d": 0.5}
    for V in (0.8, 4.0, 8.0, 12.0):
        b = at_speed(base, V)
        mu = 0.03 * V / 8.0
        i15, i16, i17 = inequalities(g, b)
        lam = g.lam
        np.testing.assert_allclose(b["mu"], mu, rtol=1e-12, atol=0)
        np.testing.assert_allclose(i16.margin, 2 * lam * g.kp_min - (2 * lam * mu + 2 * lam**2 * mu + lam * g.kd_max),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(i17.margin, 2 * g.kd_min - (2 * lam * mu + 2 * mu + lam * g.kd_max),
                                   rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(i15.rhs, 180.0 * 0.011 + 0.0036 * V**2 + lam * 0.011 * V + 0.38 + 0.5,
                                   rtol=1e-12, atol=0)


def test_plot_margins_draws_three_conditions() -> None:
    from delta_ctrl.certificate import MarginCurve  # noqa: PLC0415
    from delta_ctrl.plotting import figure_svg, plot_margins  # noqa: PLC0415

    V = np.linspace(1.0, 10.0, 4)
    curve = MarginCurve(V, {k: V - 5.0 for k in ("15", "16", "17")}, {k: V for k in ("15", "16", "17")},
                        0.5 * V, 6.0, {"15": "N m", "16": "N m/(rad s)", "17": "N m s/rad"})
    fig = plot_margins({"case 1": curve})
    assert len(fig.axes) == 3
    svg = figure_svg(fig)
    assert svg.startswith("<svg") and svg.rstrip().endswith("</svg>")
    assert "margin (15)" in svg


def test_timing_table_has_every_stage_and_adds_up_to_the_wall_time(quick_report: Path) -> None:
    """Rendering is in the timing table, and the stages (with 'other') add up to the wall time.

    Each cell is rounded to 0.01 s, so the sum may differ from the wall time by half a
    hundredth per row.
    """
    import re

    text = (quick_report / FORMATS["html"]).read_text()
    start = text.index("Wall time of each stage")
    table = text[start:text.index("</table>", start)]
    rows = re.findall(r"<tr><td[^>]*>([^<]+)</td><td[^>]*>([\d.]+)</td></tr>", table)
    stages = {name: float(v) for name, v in rows}
    for stage in ("rendering: figures (SVG)", "rendering: PDF (WeasyPrint)"):  # (HTML: under 0.05 s)
        assert stage in stages
    wall = stages.pop("wall time")
    assert sum(stages.values()) == pytest.approx(wall, abs=0.005 * (len(stages) + 1))


def test_without_the_pdf_renderer_the_report_is_html_with_a_note() -> None:
    from delta_ctrl.cli.report import default_formats

    missing = lambda: "cannot render the PDF: WeasyPrint is not usable (No module named 'weasyprint')"  # noqa: E731
    assert default_formats(None, missing) == (("html",), "note: HTML only, no PDF: " + missing())
    assert default_formats(None, lambda: None) == (("html", "pdf"), "")
    assert default_formats(("pdf",), missing) == (("pdf",), "")  # asked for: an error when rendering
    assert "\n" not in default_formats(None, missing)[1]  # one line


def test_pdf_problem_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    from delta_ctrl.report import pdf_problem

    real = builtins.__import__

    def no_weasyprint(name: str, *args: object, **kwargs: object) -> object:
        if name == "weasyprint":
            raise ImportError("No module named 'weasyprint'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_weasyprint)
    why = pdf_problem()
    assert why is not None and "pip install 'delta_ctrl[pdf]'" in why and "Pango" in why
    monkeypatch.undo()
    assert pdf_problem() is None  # installed here (the test extra has it)


def test_sample_counts_are_written_as_powers() -> None:
    from delta_ctrl.tables import count_text

    assert [count_text(n) for n in (1, 16, 1000, 10**4, 10**6, 1024, 8192, 5000)] == [
        "1", "16", "10^3", "10^4", "10^6", "2^10", "2^13", "5000"]


def _visible_text_without_timings(text: str) -> list[str]:
    """The report's visible text (figures' text included), without what is a time or a date:
    the timing tables and the note on the second process, the columns headed by a time, the
    bounds' "(N samples per bound, T s)" headings, ISO dates and the command line."""
    from html.parser import HTMLParser

    class Cells(HTMLParser):
        def __init__(self) -> None:
            super().__init__()
            self.out: list[str] = []
            self.skip = 0
            self.row: list[str] = []
            self.header: list[str] = []
            self.timed: set[int] = set()
            self.cell: list[str] | None = None

        def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
            if tag == "style":
                self.skip += 1
            elif tag == "tr":
                self.row = []
            elif tag in ("td", "th"):
                self.cell = []

        def handle_endtag(self, tag: str) -> None:
            if tag == "style":
                self.skip -= 1
            elif tag == "table":
                self.header, self.timed = [], set()
            elif tag in ("td", "th") and self.cell is not None:
                self.row.append(" ".join(self.cell))
                self.cell = None
            elif tag == "tr":
                if not self.header:
                    self.header = self.row
                    self.timed = {k for k, h in enumerate(self.row) if h in ("time [s]", "seconds")}
                self.out.append(" | ".join("T" if k in self.timed and self.row is not self.header else c
                                           for k, c in enumerate(self.row)))

        def handle_data(self, data: str) -> None:
            if self.skip or not data.strip():
                return
            if self.cell is not None:
                self.cell.append(data.strip())
            else:
                self.out.append(data.strip())

    text = re.sub(r'<p class="table-title">Wall time of each stage.*?</table>', "", text, flags=re.S)
    parser = Cells()
    parser.feed(text)
    out = []
    for line in parser.out:
        if line.startswith("Meanwhile a second process ran") or line.startswith("Wall time of each stage"):
            continue
        line = re.sub(r"\d{4}-\d\d-\d\dT[\d:.+]+", "DATE", line)
        line = re.sub(r"^Generated DATE by .*", "Generated DATE", line)  # the command line
        out.append(re.sub(r"samples per bound, [\d.]+ s\)", "samples per bound, T s)", line))
    return out


def test_one_process_builds_the_same_report_as_two(quick_report: Path, tmp_path: Path) -> None:
    """The second process (which computes case 2 and half of the sections) changes no number:
    the report built in one process has the same visible text, figures' text included, as
    the fixture's (built by the CLI in two processes on this 2-core machine), except times."""
    from delta_ctrl.report import build_report

    one = build_report(settings=ReportSettings.quick_settings(), processes=1)
    write_report(one, tmp_path / "one", ("html",))
    a = _visible_text_without_timings((quick_report / "report.html").read_text(encoding="utf-8"))
    b = _visible_text_without_timings((tmp_path / "one" / "report.html").read_text(encoding="utf-8"))
    assert len(a) > 1000
    assert a == b


def test_sections_sharing_a_result_are_claimed_together() -> None:
    """The summary and the tuning section read the same re-verified tuned gains: one process
    builds both (so that they are computed once); every other section is a unit of its own."""
    from delta_ctrl.report import _units

    todo = [s for s in SECTIONS if s.builder is not None]
    units = _units(todo)
    assert sorted(i for u in units for i in u) == list(range(len(todo)))
    anchors = [[todo[i].anchor for i in u] for u in units]
    assert ["summary", "tuning"] in anchors
    assert all(len(u) == 1 for u in anchors if u != ["summary", "tuning"])


def test_the_partner_is_forked_only_where_no_other_thread_runs() -> None:
    """A thread of this process could hold a lock a forked child inherits: then the partner is spawned."""
    import threading

    from delta_ctrl.report import _start_method

    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        assert _start_method() == "spawn"
    finally:
        stop.set()
        other.join()
    if threading.active_count() == 1:  # (another test may have left a thread of its own)
        assert _start_method() == "fork"


def test_a_spawned_partner_builds_the_same_sections_as_one_process(tmp_path: Path) -> None:
    """With another thread running, the partner is spawned (it loads every module itself): the sections it
    shares change no number against one process (visible text, times aside)."""
    import threading

    from delta_ctrl.report import build_report

    picked = [s for s in SECTIONS if s.anchor in ("certificate", "comparison", "synthesis", "provenance")]
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    other.start()
    try:
        two = build_report(settings=ReportSettings.quick_settings(), sections=picked, processes=2)
    finally:
        stop.set()
        other.join()
    one = build_report(settings=ReportSettings.quick_settings(), sections=picked, processes=1)
    for name, rep in (("two", two), ("one", one)):
        write_report(rep, tmp_path / name, ("html",))
    assert "second process: start-up" in " ".join(two.provenance.elsewhere)  # the partner ran
    a, b = (_visible_text_without_timings((tmp_path / n / "report.html").read_text(encoding="utf-8"))
            for n in ("two", "one"))
    assert len(a) > 100 and a == b
