"""The design report: a :class:`~delta_ctrl.casestudy.DesignStudy` rendered as HTML and PDF.

The computation lives in :mod:`delta_ctrl.casestudy` (an object a notebook can reuse);
this module turns a study into :class:`~delta_ctrl.tables.Section` objects and renders
them. :func:`build_report` computes the study and builds every section of
:data:`SECTIONS`; :func:`render_html` renders them as one self-contained HTML file
(figures inline as SVG, from :mod:`delta_ctrl.plotting`); :func:`render_pdf` renders the
same HTML as PDF with WeasyPrint, so both formats have one source. :func:`write_report`
writes them atomically into a directory (default ``reports/latest``): a failed run leaves
the previous report as it was, and no partial files.

Adding a section (for another module: tuning, rigorous bounds, linear analysis, sweeps)
----------------------------------------------------------------------------------------
1. Keep the computation and its rows in your module's result object: a method returning a
   :class:`~delta_ctrl.tables.Table` (structured rows, python-control style), a
   ``.plot()`` returning a matplotlib figure, and sentences.
2. Write one function in your module, ``def report_section(study: DesignStudy) ->
   list[Block]``, that computes what it needs from the study (``study.cases[c]``,
   ``study.model``, ``study.gains``, ``study.settings``; keep the default cheap: the whole
   ``make report`` stays under 60 s) and returns blocks: :class:`~delta_ctrl.tables.Heading`,
   :class:`~delta_ctrl.tables.Paragraph`, :class:`~delta_ctrl.tables.Bullets`,
   :class:`~delta_ctrl.tables.Table`, :class:`~delta_ctrl.tables.Figure` (``make`` draws it
   when rendered; the caption explains every curve).
3. Add ``ReportSection("anchor", "Heading", "delta_ctrl.yourmodule:report_section")`` to
   :data:`SECTIONS` where it belongs. The builder is imported only when the report is
   built; its wall time is recorded in the provenance. Nothing else changes: numbering,
   navigation, HTML, PDF and the tests' checks (no empty cell, no combining characters)
   apply to it.

The assumptions are generated from the inputs (the robot file's values and sources, the
case files' limits, the mismatch and plant files): a report on another robot states that
robot, not the paper's.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import html
import importlib
import math
import platform
import re
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any, TextIO

from .casestudy import CASES, DesignStudy, StudySettings
from .controllers import CONTROL_LAWS, LAW_TITLES
from .errors import ConfigError
from .fileio import atomic_directory, atomic_write, check_directory_target
from .numeric import thread_limit
from .params import LUMPED, PAPER_ROBOT_FILE, SYMBOLS, DeltaParams
from .paths import paper_path
from .tables import Block, Bullets, Cell, Column, Figure, Heading, Paragraph, Section, Table
from .trajectory import case_file, load_case, peaks_table

__all__ = [
    "SECTIONS",
    "FORMATS",
    "PDF_HINT",
    "pdf_problem",
    "DEFAULT_OUT",
    "ReportSection",
    "ReportSettings",
    "Provenance",
    "DesignReport",
    "build_report",
    "elsewhere_note",
    "render_html",
    "render_pdf",
    "figure_pages_pdf",
    "write_report",
    "parse_formats",
    "terminal_progress",
    "sha256_file",
    "PAPER_CITATION",
]

#: The report's settings are the study's (sample counts, ensembles).
ReportSettings = StudySettings

#: The paper, in full (the report's and the README's citation).
PAPER_CITATION = ("Nonlinear PD plus sliding mode control with application to a parallel delta robot. "
                  "Received 29 July 2018; work supported by the Laboratoire de Commande des Processus (LCP), "
                  "Ecole Nationale Polytechnique, Algiers. (The copy followed here names neither the authors "
                  "nor the journal.)")


@dataclass(frozen=True)
class ReportSection:
    """One section of the report: its anchor, heading, and builder ``"module:function"``.

    The builder takes the :class:`~delta_ctrl.casestudy.DesignStudy` and returns a list of
    blocks (see the module docstring).
    """

    anchor: str
    heading: str
    builder: str | None
    """``"module:function"``; None for the provenance, which :func:`build_report` builds last."""

    def build(self, study: DesignStudy) -> Section:
        """Import the builder and build the section.

        Parameters
        ----------
        study : DesignStudy
            The computed case study.

        Returns
        -------
        Section
            The section's heading and blocks.
        """
        if self.builder is None:
            raise ConfigError(f"section {self.anchor!r} is built by build_report")
        module, _, name = self.builder.partition(":")
        fn = getattr(importlib.import_module(module), name)
        return Section(self.anchor, self.heading, list(fn(study)))


#: The sections of the report, in order.
SECTIONS: tuple[ReportSection, ...] = (
    ReportSection("summary", "Summary", "delta_ctrl.report:summary_section"),
    ReportSection("robot", "Robot parameters and assumptions", "delta_ctrl.report:robot_section"),
    ReportSection("bounds", "Bounds of P1-P2 and A1-A3", "delta_ctrl.report:bounds_section"),
    ReportSection("certificate", "Certificate (15)-(17)", "delta_ctrl.report:certificate_section"),
    ReportSection("rigorous", "Certified bounds (interval branch-and-bound)", "delta_ctrl.rigorous:report_section"),
    ReportSection("synthesis", "Synthesised gains and envelope", "delta_ctrl.report:synthesis_section"),
    ReportSection("trajectories", "Trajectories", "delta_ctrl.report:trajectories_section"),
    ReportSection("comparison", "Comparison with the paper's Tables 2-3", "delta_ctrl.report:comparison_section"),
    ReportSection("sensitivity", "Sensitivity to what the paper leaves open",
                  "delta_ctrl.sensitivity:report_section"),
    ReportSection("tuning", "Tuned gains", "delta_ctrl.tuning:report_section"),
    ReportSection("figures", "Closed-loop figures", "delta_ctrl.report:figures_section"),
    ReportSection("sampled-data", "Sampled-data margins", "delta_ctrl.linear:report_section"),
    ReportSection("lyapunov", "The Lyapunov function (18) along the runs", "delta_ctrl.lyapunov:report_section"),
    ReportSection("robustness", "Robustness over the plant's uncertainty", "delta_ctrl.sweep.analysis:report_section"),
    ReportSection("provenance", "Provenance", None),
)

#: The output formats, and the file each is written to.
FORMATS: dict[str, str] = {"html": "report.html", "pdf": "report.pdf"}

#: Where ``delta-ctrl report`` writes by default (relative to the working directory).
DEFAULT_OUT = Path("reports/latest")

#: Packages whose versions the provenance lists.
_PACKAGES: tuple[str, ...] = ("delta_ctrl", "casadi", "numpy", "scipy", "matplotlib", "control", "weasyprint")


@dataclass(frozen=True)
class Provenance:
    """Where the report came from: inputs with their hashes, versions, settings, date."""

    date: str
    """ISO 8601 date and time (UTC) of the run."""
    versions: dict[str, str]
    """Package (and Python, platform) versions."""
    inputs: dict[str, tuple[str, str]]
    """Role (robot, gains, plant, case 1, ...) to (file, SHA-256)."""
    settings: dict[str, Any]
    """The :class:`StudySettings` used."""
    timings: dict[str, float] = field(default_factory=dict)
    """Wall time of each stage [s], rendering included once the report is written."""
    command: str = ""
    """The command line, when run from the CLI."""
    started: float | None = None
    """``time.perf_counter()`` when the wall time began (the CLI's start, else the build's)."""
    elsewhere: dict[str, float] = field(default_factory=dict)
    """Stages run meanwhile in the second process that builds sections [s] (not in
    :attr:`timings`, whose rows add up to the wall time)."""

    def timing_rows(self) -> list[tuple[str, float]]:
        """Every stage, then ``other`` (what no stage covers) and the wall time so far.

        Returns
        -------
        list of (str, float)
            ``(stage, seconds)``; the stages and ``other`` add up to the last row, the wall
            time (without :attr:`started`, the stages only).
        """
        rows = list(self.timings.items())
        if self.started is None:
            return rows
        wall = time.perf_counter() - self.started
        return rows + [("other (start, checks, gaps between stages)", max(wall - sum(self.timings.values()), 0.0)),
                       ("wall time", wall)]


@dataclass(frozen=True)
class DesignReport:
    """The computed report: the study, its built sections, the provenance."""

    study: DesignStudy
    sections: list[Section]
    provenance: Provenance
    svg: dict[int, str] = field(default_factory=dict, repr=False, compare=False)
    """The figures rendered so far (SVG by figure id): a second rendering reuses them."""
    pdf_helper: "_Partner | None" = field(default=None, repr=False, compare=False)
    """The second process, kept to draw the figures of the PDF while this one draws the rest
    (:func:`write_report`, once; it exits when the report is written or collected)."""

    @property
    def cases(self) -> dict[int, Any]:
        """The case studies (``study.cases``)."""
        return self.study.cases

    def section(self, anchor: str) -> Section:
        """The built section called ``anchor``.

        Parameters
        ----------
        anchor : str
            The section's anchor (e.g. ``"certificate"``).

        Returns
        -------
        Section
            The section.
        """
        for s in self.sections:
            if s.anchor == anchor:
                return s
        raise KeyError(anchor)

    def html(self) -> str:
        """The report as one self-contained HTML document (see :func:`render_html`).

        Returns
        -------
        str
            The HTML text.
        """
        return render_html(self)

    def write(self, out: str | Path = DEFAULT_OUT, formats: Iterable[str] = tuple(FORMATS)) -> dict[str, Path]:
        """Write the report into directory ``out`` (see :func:`write_report`).

        Parameters
        ----------
        out : str | Path, optional
            The directory to write (replaced atomically).
        formats : Iterable[str], optional
            ``"html"`` and/or ``"pdf"``.

        Returns
        -------
        dict[str, Path]
            Format to the file written.
        """
        return write_report(self, out, formats)


# ---------------------------------------------------------------------------- computing
def sha256_file(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, in hex.

    Parameters
    ----------
    path : str | Path
        The file.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 16), b""):
            h.update(block)
    return h.hexdigest()


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "platform": platform.platform()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def terminal_progress(stream: TextIO | None = None, *, start: float | None = None) -> Callable[[str], None] | None:
    """A progress printer on ``stream`` (stderr) when it is a terminal, else None (quiet).

    Parameters
    ----------
    stream : TextIO, optional
        Where to print (default ``sys.stderr``).
    start : float, optional
        ``time.perf_counter()`` the elapsed time counts from (default: now). The clock is
        the system's monotonic clock, the same in every process of the machine: a second
        process's printer given the first one's start shows the same elapsed times.

    Returns
    -------
    Callable[[str], None] | None
        The printer (one line per stage, with the elapsed time), or None.
    """
    out = stream if stream is not None else sys.stderr
    if not (hasattr(out, "isatty") and out.isatty()):
        return None
    start = time.perf_counter() if start is None else start

    def show(msg: str) -> None:
        out.write(f"\r[{time.perf_counter() - start:5.1f} s] {msg}".ljust(70) + "\n")
        out.flush()

    return show


def build_report(
    robot: str | Path | None = None,
    gains: str | Path | None = None,
    plant: str | Path = "lab",
    *,
    mismatch: str | Path | None = None,
    settings: StudySettings | None = None,
    progress: Callable[[str], None] | None = None,
    command: str = "",
    sections: Iterable[ReportSection] = SECTIONS,
    started: float | None = None,
    processes: int | None = None,
) -> DesignReport:
    """Compute the study and build every section of the report.

    Parameters
    ----------
    robot : str or Path, optional
        Robot file (default: the paper's robot).
    gains : str or Path, optional
        Gains file (default: the paper's gains).
    plant : str or Path, optional
        Plant preset (``"nominal"``, ``"lab"``, the default) or a plant file.
    mismatch : str or Path, optional
        Mismatch file behind l_d (default ``configs/mismatch_default.toml``; the lab
        plant's ranges are in ``configs/mismatch_lab.toml``).
    settings : StudySettings, optional
        Sample counts and ensemble sizes (default :class:`StudySettings`).
    progress : callable, optional
        Called with a line at the start of each stage (e.g. :func:`terminal_progress`);
        the bounds' own progress is shown too when given.
    command : str, optional
        The command line, recorded in the provenance.
    sections : iterable of ReportSection, optional
        The sections to build (default :data:`SECTIONS`).
    started : float, optional
        ``time.perf_counter()`` at the start of the wall time the timing table adds up to
        (default: now).
    processes : int, optional
        Processes that compute the report: 2 (default where the machine has two cores): a
        second process, started at the start (forked, or spawned where other threads run),
        computes case 2 while this one computes case 1, and the two share the sections and
        their figures (one thread each); 1 computes everything here, one after the other.
        The report is the same.

    Returns
    -------
    DesignReport
        The study and its built sections.

    Raises
    ------
    ConfigError
        On a malformed input file.
    WorkspaceError
        If the robot cannot reach the paper's path or the workspace.
    """
    started = time.perf_counter() if started is None else started
    say = progress if progress is not None else (lambda msg: None)
    specs = list(sections)
    todo = [spec for spec in specs if spec.builder is not None]
    n = processes if processes is not None else _default_processes()
    partner = (_Partner(dict(robot=robot, gains=gains, plant=plant, mismatch=mismatch, settings=settings), CASES[1:],
                        todo, show=progress is not None, started=started) if n >= 2 and len(CASES) > 1 else None)
    # two processes: one thread each (numeric.thread_limit), the other core is the other's
    threads = thread_limit(1) if partner is not None else contextlib.nullcontext()
    helper = None  # the partner, kept to draw the PDF's figures once the sections are built
    try:
        with threads:
            study = DesignStudy.compute(robot, gains, plant, mismatch=mismatch, settings=settings, progress=progress,
                                        cases=CASES if partner is None else CASES[:1])
            timings = study.timings  # the report's stages follow the study's
            if partner is not None and partner.forked:  # the modules loaded before the fork come first
                stages = dict(timings)
                timings.clear()
                timings[_PRELOAD_STAGE] = partner.preload_seconds
                timings.update(stages)
            if partner is not None:
                study = partner.complete(study, progress)
            inputs = {role: (str(p), sha256_file(p)) for role, p in study.inputs().items()}
            prov = Provenance(date=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                              versions=_versions(), inputs=inputs, settings=study.settings.as_dict(), timings=timings,
                              command=command, started=started)
            if partner is not None:
                prov.elsewhere.update(partner.timings)  # its cases' stages, then its sections'
            svg: dict[int, str] = {}
            built = _build_sections(todo, study, timings, prov.elsewhere, svg, say, partner)
            helper = partner if partner is not None and partner.drawing else None
    finally:
        if partner is not None and partner is not helper:
            partner.close()
    for spec in specs:
        if spec.builder is None:
            built.append(Section(spec.anchor, spec.heading, provenance_blocks(study, prov)))
    report = DesignReport(study, built, prov, svg=svg, pdf_helper=helper)
    if helper is not None:
        import weakref  # noqa: PLC0415

        weakref.finalize(report, helper.close)  # a report never written lets it go too
    return report


def _default_processes() -> int:
    """Processes that compute the report: two on a machine of two cores or more, else one."""
    from .numeric import MAP_THREADS  # noqa: PLC0415

    return 2 if MAP_THREADS >= 2 else 1


class _RenderedElsewhere:
    """The ``make`` of a figure whose SVG a second process rendered (it is in the report's cache)."""

    def __call__(self) -> Any:
        raise RuntimeError("this figure was rendered to SVG by the process that built its section; "
                           "its SVG is in DesignReport.svg")


def _build_one(spec: ReportSection, study: DesignStudy, say: Callable[[str], None],
               render: bool = True) -> tuple[Section, list[str], float, float]:
    """Build one section and (``render``) its figures' SVG: (section, SVGs, build seconds, SVG seconds)."""
    say(f"section '{spec.heading}'")
    t0 = time.perf_counter()
    section = spec.build(study)
    t1 = time.perf_counter()
    if not render:
        return section, [], t1 - t0, 0.0
    from .plotting import figure_svg  # noqa: PLC0415

    svgs = [figure_svg(b.make()) for b in section.blocks if isinstance(b, Figure)]
    return section, svgs, t1 - t0, time.perf_counter() - t1


def _claim(counter: Any, n: int) -> int | None:
    """The next unclaimed index below ``n`` of a shared counter, or None when all are claimed."""
    with counter.get_lock():
        i = counter.value
        if i >= n:
            return None
        counter.value = i + 1
        return i


#: Sections built by one process, one after the other, because they share a result that
#: the study keeps (:attr:`DesignStudy.results`): the summary and the tuning section both
#: read the re-verified tuned gains (:func:`delta_ctrl.tuning.verified_tuned`, about 2 s a
#: case), which two processes would each compute.
_BUILT_TOGETHER: tuple[tuple[str, ...], ...] = (("summary", "tuning"),)


#: The sections whose units are claimed first, the longest first, so that the two processes
#: end together (the last units claimed are the short ones). Seconds on the idle machine with
#: both processes at work, figures' SVG included (issue 16): summary and tuning 8.5,
#: sampled-data 3.2, sensitivity 2.6, figures 2.5, robustness 1.5-2.5, rigorous 1.7, the rest
#: under 0.6 each. Only the order of the work depends on it, not the report.
_CLAIMED_FIRST: tuple[str, ...] = ("summary", "sampled-data", "sensitivity", "figures", "robustness", "rigorous",
                                   "trajectories", "lyapunov", "synthesis")


def _units(todo: list[ReportSection]) -> list[list[int]]:
    """The sections ``todo`` (indices) in the units a process claims, in the order claimed:
    one section each, except :data:`_BUILT_TOGETHER`, one unit; :data:`_CLAIMED_FIRST`
    first, then the others in the report's order."""
    index = {spec.anchor: i for i, spec in enumerate(todo)}
    units: list[list[int]] = []
    placed: set[int] = set()
    for i, spec in enumerate(todo):
        if i in placed:
            continue
        group = next((g for g in _BUILT_TOGETHER if spec.anchor in g), (spec.anchor,))
        unit = [index[a] for a in group if a in index and index[a] not in placed]
        placed.update(unit)
        units.append(unit)
    rank = {a: k for k, a in enumerate(_CLAIMED_FIRST)}
    return sorted(units, key=lambda u: min(rank.get(todo[i].anchor, len(rank)) for i in u))


def _build_sections(todo: list[ReportSection], study: DesignStudy, timings: dict[str, float],
                    elsewhere: dict[str, float], svg: dict[int, str], say: Callable[[str], None],
                    partner: "_Partner | None") -> list[Section]:
    """Build the sections ``todo`` in order, each with its figures rendered to SVG (into ``svg``).

    With a ``partner`` (the second process, which holds the same study) the two processes
    take the next unbuilt unit of sections (:func:`_units`) in turn, so that the two cores
    share the work; the partner sends its sections back (figures as SVG). The stages of
    this process go into ``timings`` (they add up to its wall time, with the wait for the
    partner); those of the partner into ``elsewhere``. A section the partner could not build
    (or send) is built here, so that its error, if any, is raised here.
    """
    results: dict[int, tuple[Section, list[str], float, float]] = {}
    own: set[int] = set()
    units = _units(todo)
    shared = partner is not None and partner.building
    if shared:
        assert partner is not None
        while (u := _claim(partner.counter, len(units))) is not None:
            for i in units[u]:
                results[i] = _build_one(todo[i], study, say)
                own.add(i)
        t0 = time.perf_counter()
        remote = partner.sections()
        timings["waiting for the second process (building sections)"] = time.perf_counter() - t0
        for i, (section, svgs, t_build, t_svg) in remote.items():
            results[i] = (section, svgs, t_build, t_svg)
            elsewhere[f"section {todo[i].anchor}"] = t_build
            elsewhere["rendering: figures (SVG)"] = elsewhere.get("rendering: figures (SVG)", 0.0) + t_svg
    for i, spec in enumerate(todo):
        if i not in results:  # one process: the figures are rendered when the HTML is
            results[i] = _build_one(spec, study, say, render=shared)
            own.add(i)
    built = []
    for i, spec in enumerate(todo):
        section, svgs, t_build, t_svg = results[i]
        figures = [b for b in section.blocks if isinstance(b, Figure)]
        for fig, text in zip(figures, svgs):
            svg[id(fig)] = text
        if i in own:
            timings[f"section {spec.anchor}"] = t_build
            if t_svg:
                timings["rendering: figures (SVG)"] = timings.get("rendering: figures (SVG)", 0.0) + t_svg
        built.append(section)
    return built


class _Partner:
    """The second process of :func:`build_report`, started (forked or spawned) at the start of the run.

    It loads the same inputs and computes the cases ``cases`` (the second) while this process
    computes the first; each process then sends the other the cases it computed, so that both
    hold the whole study, and the two build the sections (:func:`_build_sections`). Each
    process builds its models, bounds engine and simulators with one thread
    (:func:`~delta_ctrl.numeric.thread_limit`): the other core is the other process's, and
    with two threads each they waited on each other (the whole report 29.8 s against 25.8 s
    with one, when measured). It is started before any computation: forked when this process
    runs no other thread (the CLI), after :func:`_preload` has loaded the modules both use, so
    that it starts with them loaded (about 3 s of CPU a report spent loading them twice);
    spawned otherwise (e.g. under a test runner or a notebook with threads of its own), so
    that it never inherits a lock another thread holds. Either way it shares no solver or
    thread with this process, which starts CasADi's and the refinement's threads only later.
    Every case and section is computed the same way in either process (the tests and the
    report's text hold the numbers the same).
    A case or a section the partner could not compute or send is computed here, so that
    errors are raised here as before.
    """

    def __init__(self, inputs: dict[str, Any], cases: tuple[int, ...], todo: list[ReportSection], *,
                 show: bool, started: float) -> None:
        import multiprocessing  # noqa: PLC0415

        # forked where nothing but this thread runs (the CLI at this point), after loading the
        # modules both use: the partner starts with them loaded instead of loading them again
        self.forked = _start_method() == "fork"
        t0 = time.perf_counter()
        if self.forked:
            _preload(todo)
        self.preload_seconds = time.perf_counter() - t0 if self.forked else 0.0
        """Time spent here loading :func:`_preload`'s modules before the fork [s] (0 when spawned)."""
        ctx = multiprocessing.get_context("fork" if self.forked else "spawn")
        self.cases = tuple(cases)
        self.counter = ctx.Value("i", 0)
        self.timings: dict[str, float] = {}
        """The partner's stages [s] (the report's :attr:`Provenance.elsewhere`)."""
        self.building = False
        """Whether the partner builds sections (it holds the whole study)."""
        self.drawing = False
        """Whether the partner, its sections sent, waits to draw the PDF's figures (:meth:`figures`)."""
        self._finished = False
        self._conn, child = ctx.Pipe()
        self._process = ctx.Process(target=_partner_main, args=(child, self.counter, inputs, self.cases, todo,
                                                                 show, started, self._conn if self.forked else None),
                                    daemon=True)
        self._process.start()
        child.close()

    def _receive(self) -> Any:
        try:
            return self._conn.recv()
        except (EOFError, OSError):  # the partner died: what it had to do is done here
            return None

    def complete(self, study: DesignStudy, progress: Callable[[str], None] | None) -> DesignStudy:
        """``study`` (the first case's) with the partner's cases, which it waits for; sends it ours.

        Parameters
        ----------
        study : DesignStudy
            The study of the cases computed here.
        progress : callable or None
            Progress printer (for a case computed here after all).

        Returns
        -------
        DesignStudy
            The same inputs with every case, in :data:`CASES` order.
        """
        import dataclasses  # noqa: PLC0415

        from .casestudy import CaseStudy  # noqa: PLC0415

        t0 = time.perf_counter()
        message = self._receive()
        study.timings["waiting for the second process (case " + ", ".join(map(str, self.cases)) + ")"] = (
            time.perf_counter() - t0)
        got: dict[int, Any] = {}
        if message is not None:
            got, stages = message
            self.timings.update(stages)
        for c in self.cases:
            if c not in got:  # computed here (and its error, if any, raised here)
                got[c] = CaseStudy.compute(c, model=study.model, gains=study.gains, plant=study.plant,
                                           engine=study.engine, settings=study.settings, progress=progress,
                                           timings=study.timings)
        mine = dict(study.cases)
        whole = dataclasses.replace(study, cases={c: mine[c] if c in mine else got[c] for c in CASES})
        if message is not None:
            try:
                self._conn.send(mine)
                self.building = True
            except (OSError, ValueError):
                self.building = False
        return whole

    def sections(self) -> dict[int, tuple[Section, list[str], float, float]]:
        """The sections the partner built, once it is done (none if it died).

        Returns
        -------
        dict
            Index in the sections to build to (section, SVGs, build seconds, SVG seconds).
        """
        message = self._receive()
        self.building = False  # done: it draws the PDF's figures if asked (figures), else exits
        self._finished = True
        if message is None:
            return {}
        self.drawing = True
        done, stages = message
        self.timings.update(stages)
        return done  # type: ignore[no-any-return]

    def figures(self, svgs: list[str], pv: "Provenance | None" = None) -> Callable[[], bytes | None]:
        """Have the partner draw ``svgs`` as PDF pages (:func:`figure_pages_pdf`), meanwhile.

        Parameters
        ----------
        svgs : list of str
            The report's figures, in order.
        pv : Provenance, optional
            Where the wait (a stage of this process) and the partner's time (elsewhere) go.

        Returns
        -------
        callable
            Waits for the pages and returns them (None if the partner could not draw them).
        """
        self.drawing = False  # once
        try:
            self._conn.send(svgs)
        except (OSError, ValueError):
            return lambda: None

        def wait() -> bytes | None:
            t0 = time.perf_counter()
            message = self._receive()
            if pv is not None:
                pv.timings[_WAIT_FIGURES] = pv.timings.get(_WAIT_FIGURES, 0.0) + time.perf_counter() - t0
            if message is None:
                return None
            pages, seconds = message
            if pv is not None:
                pv.elsewhere["rendering: PDF figures (WeasyPrint)"] = seconds
            return pages  # type: ignore[no-any-return]

        return wait

    def close(self) -> None:
        """Wait for the partner to exit; end it at once if it is still at work (the report failed)."""
        self._conn.close()
        self._process.join(timeout=5.0 if self._finished else 0.0)
        if self._process.is_alive():
            self._process.terminate()
            self._process.join()


def _start_method() -> str:
    """How :class:`_Partner` starts: ``"fork"`` where the platform forks and no other thread of
    this process runs (none can hold a lock the child would inherit), else ``"spawn"``."""
    import multiprocessing  # noqa: PLC0415
    import threading  # noqa: PLC0415

    return "fork" if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1 else "spawn"


def _preload(todo: list[ReportSection]) -> None:
    """Load the modules both processes of a report use, before the second is forked from this one.

    The section builders' modules and what they load when they run: python-control (with
    scipy.signal, about 0.5-1 s), matplotlib through :mod:`delta_ctrl.plotting` (about
    0.5 s), pypdf (which places the PDF's figures). This process would load each later;
    loaded before the fork, the partner does not load them a second time.
    """
    names = [spec.builder.partition(":")[0] for spec in todo if spec.builder]
    for name in dict.fromkeys([*names, "control", "delta_ctrl.plotting", "matplotlib.backends.backend_svg",
                               "threadpoolctl", "pypdf"]):
        with contextlib.suppress(ImportError):  # an optional one (pypdf) missing: loaded where needed, as before
            importlib.import_module(name)


def _partner_main(conn: Any, counter: Any, inputs: dict[str, Any], cases: tuple[int, ...],
                  todo: list[ReportSection], show: bool, started: float, parents_end: Any = None) -> None:
    """The partner process (:class:`_Partner`): compute ``cases``, receive the others, build sections.

    Forked, it closes its copy of the first process's end of the pipe (``parents_end``), so that
    it sees the end of the pipe when the first process is gone. It ignores SIGINT, and ends
    quietly on an interrupt that reaches it anyway (a CasADi solve installs its own handler):
    Ctrl-C, which the terminal sends to both processes, is the first process's to handle, which
    ends this one (:meth:`_Partner.close`) and exits with status 130; no traceback from here.
    """
    import dataclasses  # noqa: PLC0415
    import pickle  # noqa: PLC0415
    import signal  # noqa: PLC0415

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parents_end is not None:
        parents_end.close()
    t0 = time.perf_counter()
    printer = terminal_progress(start=started) if show else None
    say = (lambda msg: printer("(second process) " + msg)) if printer is not None else (lambda msg: None)
    stages: dict[str, float] = {"second process: start-up": t0 - started}
    with thread_limit(1):  # one thread: the other core is the first process's
        try:
            try:
                study = DesignStudy.compute(progress=say, cases=cases, show_progress=False, **inputs)
            except Exception:  # noqa: BLE001 - computed again by the first process, which raises it
                conn.send(({}, stages))
                return
            stages.update(study.timings)
            conn.send((dict(study.cases), stages))
            theirs = conn.recv()
            whole = dataclasses.replace(study, cases={c: study.cases[c] if c in study.cases else theirs[c]
                                                      for c in CASES}, timings={})
            done: dict[int, tuple[Section, list[str], float, float]] = {}
            units = _units(todo)
            while (u := _claim(counter, len(units))) is not None:
                try:
                    for i in units[u]:
                        section, svgs, t_build, t_svg = _build_one(todo[i], whole, say)
                        section.blocks = [Figure(_RenderedElsewhere(), b.caption, b.wide) if isinstance(b, Figure)
                                          else b for b in section.blocks]
                        try:
                            pickle.dumps(section)
                        except Exception:  # noqa: BLE001 - not transferable: the first process builds it again
                            continue
                        done[i] = (section, svgs, t_build, t_svg)
                except Exception:  # noqa: BLE001 - rebuilt by the first process, which raises it
                    break
            conn.send((done, {}))
            with contextlib.suppress(ConfigError):  # loaded meanwhile; without it no figures are asked for
                _weasyprint_html()
            svgs = conn.recv()  # the PDF's figures, or the end (the report is written or dropped)
            t0 = time.perf_counter()
            try:
                pages = figure_pages_pdf(svgs)
            except Exception:  # noqa: BLE001 - drawn by the first process instead
                pages = None
            conn.send((pages, time.perf_counter() - t0))
        except (EOFError, OSError, KeyboardInterrupt):  # the first process is gone, has closed the pipe, or
            return  # is interrupted (Ctrl-C reaches a CasADi solve here despite SIG_IGN): nothing is awaited
        finally:
            conn.close()


# ---------------------------------------------------------------------------- sections
def _mm(x: float) -> str:
    return f"{1e3 * x:.2f} mm"


def summary_section(study: DesignStudy) -> list[Block]:
    """The answers: per case the verdict and its failing term, the winner with its interval,
    the paired improvements, the ratio to the paper, torque and chattering, the synthesised
    gains, and what would certify the given gains."""
    sums = {c: cs.summary() for c, cs in study.cases.items()}
    cols = (Column("question"), *[Column(f"case {c}") for c in sums])

    def row(label: str, fn: Callable[[dict[str, Any]], str]) -> tuple[Any, ...]:
        return (label, *[fn(s) for s in sums.values()])

    def verdict(s: dict[str, Any]) -> Cell:
        if s["certified"]:
            return Cell("certified", "ok")
        parts = [f"({k}) fails; largest term {t} = {v:.3g}" for k, (t, v) in s["failing"].items()]
        return Cell("not certified: " + "; ".join(parts), "fail")

    def winner(s: dict[str, Any]) -> str:
        w = s["winner"]
        ci = "" if s["deterministic"] else f" ± {s['rmse_ci95_mm'][w]:.2f}"
        tie = (" (tied with " + ", ".join(LAW_TITLES[t] for t in s["tied_with"]) + ")") if s["tied_with"] else ""
        return f"{s['winner_title']}{tie}: RMSE {s['rmse_mm'][w]:.2f}{ci} mm, {s['ratio_to_paper'][w]:.0f}x the paper's"

    def imp(other: str) -> Callable[[dict[str, Any]], str]:
        def f(s: dict[str, Any]) -> str:
            i = s["improvement"][other]
            ci = "" if s["deterministic"] else f" ± {i['ours_ci95']:.1f}"
            return f"{i['ours']:+.1f}{ci} % (paper {i['paper_quoted']:.0f} %)"
        return f

    def holds(s: dict[str, Any]) -> str:
        verdict = {True: "holds", False: "does not hold", None: "not resolved (a tie)"}[s["paper_ranking_holds"]]
        # "ranking, best first: ours A < B ~ C; paper A < B < C: ..." -> "ours A < B ~ C; paper A < B < C"
        line = s["ranking"].split(": ", 1)[-1].rsplit(": the paper's ranking", 1)[0]
        return f"{verdict}: {line} (~: tied)"

    def torque(s: dict[str, Any]) -> str:
        return "; ".join(f"{LAW_TITLES[law]} {s['torque_rms'][law]:.2f} / {s['torque_peak'][law]:.2f}" for law in CONTROL_LAWS)

    def chat(s: dict[str, Any]) -> str:
        return "; ".join(f"{LAW_TITLES[law]} {s['chattering'][law]:.3f}" for law in CONTROL_LAWS)

    def synth(s: dict[str, Any]) -> Cell:
        v = s["synthesised"]
        if v is None:
            return Cell("not computed")
        text = f"H {v['h']:.3g}, K_pmin {v['kp_min']:.3g}, K_dmin {v['kd_min']:.3g}"
        if s["synthesis_status"] != "ok":
            return Cell(text + f": {s['synthesis_headline']}; not realisable", "fail")
        if s["h_over_torque_limit"]:
            return Cell(text + f"; certified, but H > the torque limit {s['torque_limit']:.3g} N m: not realisable",
                        "fail")
        return Cell(text + ("; certified" if s["synthesised_certified"] else "; not certified"),
                    "ok" if s["synthesised_certified"] else "fail")

    def would(s: dict[str, Any]) -> str:
        a = s["accel_scale"]
        acc = ("no scaling of the accelerations" if not a else f"accelerations scaled by {a:.3g}")
        return f"{acc}; or H > {s['h_needed']:.3g} N m (given {study.gains.h:.3g})"

    from .tuning import tuned_summary  # noqa: PLC0415

    tuned = {c: tuned_summary(study, c) for c in sums}

    def tuned_cell(c: int) -> Cell:
        items = tuned[c]
        if not items:
            return Cell("no tuned gains shipped for this case")
        det = sums[c]["deterministic"]

        def pm(x: float, fmt: str) -> str:
            return "" if det else f" ± {x:{fmt}}"

        first = next((t for t in items.values() if "paper_rmse_mm" in t), None)
        parts = [] if first is None else [
            f"paper gains {first['paper_rmse_mm']:.2f}{pm(first['paper_rmse_ci95_mm'], '.2f')} mm"]
        ok = True
        for label, t in items.items():
            if t["diverged"] or "rmse_mm" not in t:
                parts.append(f"{label} ({t['file']}): diverged")
                ok = False
                continue
            word = "lower" if t["improvement"] >= 0 else "higher"
            parts.append(f"{label} ({t['file']}): {t['rmse_mm']:.2f}{pm(t['rmse_ci95_mm'], '.2f')} mm, "
                         f"{abs(t['improvement']):.1f}{pm(t['improvement_ci95'], '.1f')} % {word} (paired), "
                         f"{t['verdict']}, peak command {t['peak_command']:.2f} N m")
        return Cell("; ".join(parts), "" if ok else "fail")

    rows = (row("certificate (15)-(17), given gains", verdict),
            row("lowest RMSE (95 % interval)", winner),
            row("NPD+SMC vs NPD: RMSE improvement, paired", imp("npd")),
            row("NPD+SMC vs PD+SMC: RMSE improvement, paired", imp("pd-smc")),
            row("the paper's ranking", holds),
            row("RMS / peak torque [N m]", torque),
            row("chattering [N m/step]", chat),
            ("tuned gains: RMSE of NPD+SMC (sign), same protocol (95 % interval)", *[tuned_cell(c) for c in sums]),
            row(f"synthesised gains ({100 * study.settings.synthesis_margin:g} % margin)", synth),
            row("what would certify the given gains", would))
    out: list[Block] = []
    if study.settings.quick:
        out.append(Paragraph("Quick run (--quick): reduced sample counts and ensembles; not for design decisions.",
                             "fail"))
    n = study.settings.ensemble
    out.append(Paragraph(
        f"The gains of {study.gains_file.name} on the robot of {study.robot_file.name}, for the paper's two cases: "
        "the verdict of the theorem's conditions, and the three controllers simulated on the plant "
        f"'{study.plant.name}' ({n} encoder realisations each where the sensor quantises; intervals are 95 % "
        "intervals of the mean, improvements paired realisation by realisation). A tie is a paired interval "
        "that contains 0."))
    out.append(Table(cols, rows))
    return out


def _robot_sources(path: Path) -> dict[str, str]:
    """The comment after each ``key = value`` of the robot file's [robot] table (its source)."""
    out: dict[str, str] = {}
    table = ""
    for line in path.read_text(encoding="utf-8").splitlines():
        head = re.match(r"\s*\[([^\]]+)\]", line)
        if head:
            table = head.group(1).strip()
            continue
        m = re.match(r"\s*([A-Za-z_][\w]*)\s*=\s*[^#]*#\s*(.*)$", line)
        if m and table == "robot":
            out[m.group(1)] = m.group(2).strip()
    return out


def _strip_unit(comment: str, unit: str) -> str:
    """A robot-file comment without its leading unit (``"m, R: ..."`` -> ``"R: ..."``)."""
    for lead in (f"{unit}, ", f"{unit},", unit):
        if comment.startswith(lead) and (len(comment) == len(lead) or lead.endswith(" ") or lead.endswith(",")):
            return comment[len(lead):].strip()
    return comment


def assumptions(study: DesignStudy) -> list[Block]:
    """The assumptions of the study, generated from its inputs (robot, cases, mismatch, plant)."""
    p = study.params
    paper_robot = study.robot_file.resolve() == PAPER_ROBOT_FILE.resolve()
    items = [f"Arm lengths from {study.robot_file.name}: upper arm L_A = {p.upper_arm_length:g} m, forearm "
             f"L_B = {p.forearm_length:g} m"
             + (" (the paper's Table 1 with its two length labels read as swapped: with the printed ones the "
                "paper's start point is barely reachable; docs/conventions.md)." if paper_robot else ".")]
    if paper_robot:
        items.append("Base radius, plate radius, rotor inertia and the joint torque limit are not given by the paper: "
                     "they are assumptions, with their sources in the robot file (table above).")
    items.append(f"Workspace of the bounds: {study.workspace.describe()}.")
    limits = "; ".join(f"case {c}: v_max {spec.v_max:g} m/s, a_max {spec.a_max:g} m/s^2, joint speed limit "
                       f"{spec.joint_speed_limit:g} rad/s"
                       for c, spec in ((c, load_case(case_file(c))) for c in study.cases))
    reached = "; ".join(f"case {c} reaches {cs.trajectories['paper'].peaks()['speed']:.3g} m/s"
                        for c, cs in study.cases.items())
    items.append(f"Limits of the case files: {limits}. Peak path speed of the paper's profile: {reached}.")
    g = study.gains
    if g.alpha1 < 1 or g.alpha2 < 1:
        items.append(f"The nonlinear gains (13)-(14) are implemented as printed: with alpha1 = {g.alpha1:g}, "
                     f"alpha2 = {g.alpha2:g} < 1 they grow as the error shrinks, the reverse of the paper's "
                     "Remark 3 (see the gain curves).")
    items.append(f"Simulated plant '{study.plant.name}' ({study.plant_file.name}): {study.plant.description}. "
                 "It was never tuned to the paper's tables.")
    cmp = next(iter(study.cases.values())).comparison
    items.append(f"Comparison protocol: the robot holds the start point for {cmp.lead_in:g} s (4/lambda, "
                 f"lambda = {g.lam:g} 1/s) under each controller before the motion; the RMSE covers the motion "
                 f"only; {study.settings.ensemble} encoder-offset realisations per controller, paired across "
                 "controllers (the same offsets), their mean compared.")
    path = paper_path()
    segs = [line.strip() for line in path.describe().splitlines()[1:]]
    return [Heading("Assumptions"), Bullets(tuple(items)),
            Paragraph(f"Path ({path.name}; the paper's Fig. 2 is missing, docs/conventions.md gives the reading), "
                      "each segment with the paper's parabolic position profile, rest to rest:"),
            Bullets(tuple(segs)),
            Table(study.mismatch.table().columns, study.mismatch.table().rows,
                  title=f"Mismatch behind d(t) of eq. (3), for l_d ({study.mismatch_file.name})")]


def robot_section(study: DesignStudy) -> list[Block]:
    """The robot file's values with their sources, the lumped model, the gains, the assumptions."""
    p = study.params
    sources = _robot_sources(study.robot_file)
    rows = tuple((f"{name} ({SYMBOLS[name]})", value, DeltaParams.unit(name),
                  _strip_unit(sources.get(name, ""), DeltaParams.unit(name)) or "robot file")
                 for name, value in p.as_dict().items())
    robot = Table((Column("parameter"), Column("value", fmt=".6g"), Column("unit"), Column("source (robot file)")),
                  rows, title=f"Robot file: {study.robot_file}")
    lumped = Table((Column("quantity"), Column("value", fmt=".6g"), Column("unit"), Column("formula")),
                   tuple((title, getattr(p, prop), unit, formula) for prop, (title, unit, formula) in LUMPED.items()),
                   title="Lumped model (Codourey, the paper's ref. [13])")
    gains = Table((Column("gain"), Column("value", fmt=".6g")), tuple(study.gains.as_dict().items()),
                  title=f"Gains: {study.gains_file}")
    return [robot, lumped, gains, *assumptions(study)]


def bounds_section(study: DesignStudy) -> list[Block]:
    """Each case's bounds with their convergence and where they are attained."""
    out: list[Block] = [Paragraph(
        "Each bound is the extreme of a scrambled Sobol sample over the workspace (and the auxiliary variables), "
        "recorded after 10^4, 10^5 and 10^6 samples, then refined by IPOPT from the best samples; the point where "
        "it is attained reproduces its value. beta1, beta2, K_c and K_G depend on the workspace only; V_m, mu, "
        "alpha and l_d on the case's trajectory.")]
    for c, cs in study.cases.items():
        b = cs.certificate.bounds
        n = study.settings.replace(samples=b.samples).rows()[0][1]
        out += [Heading(f"Case {c} ({n} samples per bound, {b.seconds:.1f} s)"), b.table()]
    return out


def certificate_section(study: DesignStudy) -> list[Block]:
    """The inequalities (15)-(17) of each case with margins and terms, and the verdict."""
    out: list[Block] = [Paragraph(
        "The theorem (section 3.2) guarantees that the tracking errors converge to zero when "
        "(15) H > alpha beta2 + K_c V_m^2 + lambda beta2 V_m + K_G + l_d, "
        "(16) 2 lambda K_pmin > 2 lambda mu + 2 lambda^2 mu + lambda K_dmax and "
        "(17) 2 K_dmin > 2 lambda mu + 2 mu + lambda K_dmax. The verdict is given as it is: "
        "nothing is adjusted to make it pass.")]
    for c, cs in study.cases.items():
        t = cs.certificate.trajectory
        out.append(Heading(f"Case {c}"))
        if t is not None:
            out.append(Paragraph(
                f"Trajectory: law '{t.law}', {t.duration:.4g} s; peak speed {t.peak_cartesian_speed:.4g} m/s, "
                f"acceleration {t.peak_cartesian_accel:.4g} m/s^2, largest joint speed |qd_d,i| "
                f"{t.peaks['joint_speed']:.4g} rad/s (V_m comes from the peak norm ||qd_d|| = "
                f"{t.peak_joint_speed:.4g} rad/s, see the bounds)."))
        tab = cs.certificate.table()
        out.append(Table(tab.columns, tab.rows, title=tab.title))
        out.append(Paragraph(cs.certificate.verdict(), "ok" if cs.certificate.certified else "fail"))
    return out


def synthesis_section(study: DesignStudy) -> list[Block]:
    """Synthesised gains (certified again) and the envelope of the given gains, with the margin curve."""
    out: list[Block] = [Paragraph(
        f"The smallest H, K_pmin and K_dmin (lambda and K_dmax kept) that meet (15)-(17) with a relative margin of "
        f"{100 * study.settings.synthesis_margin:g} %, certified again with the same bounds; and the envelope of the "
        "given gains: the largest joint speed bound V_m, and the largest scaling of the trajectory's accelerations "
        "(speeds with its square root), under which they still certify.")]
    for c, cs in study.cases.items():
        cert, syn, env = cs.certificate, cs.certificate.synthesis, cs.certificate.envelope
        out.append(Heading(f"Case {c}"))
        if syn is not None:
            out.append(syn.table(cert.gains))
            if syn.gains is not None and syn.values["h"] > cs.torque_limit:
                out.append(Paragraph(
                    f"H = {syn.values['h']:.3g} N m exceeds the joint torque limit {cs.torque_limit:.3g} N m: the "
                    "sliding term alone saturates the actuator, which the theorem does not model. These gains are "
                    "not realisable on this robot, whatever the certificate below says.", "fail"))
            if cs.synthesised is not None:
                usable = syn.feasible and syn.values["h"] <= cs.torque_limit
                lead = ("Synthesised gains with the same bounds: " if usable else
                        "The synthesised gains, not realisable on this robot, with the same bounds: ")
                out.append(Paragraph(lead + cs.synthesised.verdict(),
                                     "ok" if cs.synthesised.certified and usable else "fail"))
        if env is not None:
            out.append(Bullets(tuple(env.lines(cert.bounds.V_m.value if cert.bounds.V_m is not None else None))))
    curves = {f"case {c}": cs.margins for c, cs in study.cases.items()}

    def make() -> Any:
        from .plotting import plot_margins  # noqa: PLC0415

        return plot_margins(curves)

    out.append(Figure(make, "Margins lhs - rhs of (15), (16) and (17) for the given gains against the joint speed "
                            "bound V_m (mu scaled exactly, l_d recomputed at each V_m, alpha of the case's trajectory "
                            "kept); a condition holds above zero. The dot is the trajectory's V_m."))
    return out


def trajectories_section(study: DesignStudy) -> list[Block]:
    """The paper's profile against the time-optimal laws, each peak against its limit, with figures."""
    out: list[Block] = [Paragraph(
        "The paper's parabolic profile (per segment, rest to rest) against the time-optimal laws (TOPP-RA "
        "reachability; jerk-bounded) on the same path, each peak against its limit. The paper's profile imposes "
        "only v_max and a tangential a_max.")]
    for c, cs in study.cases.items():
        trajs = list(cs.trajectories.values())
        out += [Heading(f"Case {c}"), peaks_table(trajs)]

        def make(trajs: list[Any] = trajs, c: int = c) -> Any:
            from .plotting import plot_trajectories  # noqa: PLC0415

            return plot_trajectories(trajs, title=f"Case {c}: time laws")

        out.append(Figure(make, f"Case {c}: path speed, acceleration, joint speeds and torques of each time law "
                                "against the limits."))
    return out


def comparison_section(study: DesignStudy) -> list[Block]:
    """NPD, PD-SMC and NPD-SMC of each case beside the paper's Tables 2-3."""
    out: list[Block] = [Paragraph(
        f"NPD, PD-SMC and NPD-SMC on the plant '{study.plant.name}', the paper's time law; ours beside the paper's "
        "printed values, RMSE of eqs. (34)-(35) over the motion, in mm.")]
    for c, cs in study.cases.items():
        out += [Heading(f"Case {c} (the paper's Table {({1: 2, 2: 3}).get(c, '')})"), cs.comparison.table()]
    return out


def figures_section(study: DesignStudy) -> list[Block]:
    """The closed-loop figures of the paper's section 4 from our simulation, and the gain curves."""
    paper_figs = {1: ("2", "3-5", "6-8"), 2: ("2", "9-11", "12-14")}
    out: list[Block] = [Paragraph("The closed-loop figures of the paper's section 4, from our simulation (the first "
                                  "encoder realisation of each controller).")]
    limit = study.params.torque_limit
    for c, cs in study.cases.items():
        runs = [cs.comparison.runs[law][0] for law in CONTROL_LAWS]
        f2, ferr, ftau = paper_figs.get(c, ("", "", ""))
        from . import plotting  # noqa: PLC0415

        out.append(Heading(f"Case {c}"))
        out.append(Figure(lambda runs=runs, c=c: plotting.plot_paths_3d(runs, title=f"Case {c}: plate path, desired "
                                                                                   "and actual"),
                          f"Case {c}: desired and actual plate paths (the paper's Fig. {f2})."))
        out.append(Figure(lambda runs=runs, c=c: plotting.plot_tracking_errors(runs, title=f"Case {c}: tracking "
                                                                                          "errors"),
                          f"Case {c}: x, y and z tracking errors x_d - x of the three controllers "
                          f"(the paper's Figs. {ferr})."))
        out.append(Figure(lambda runs=runs, c=c: plotting.plot_torques(runs, title=f"Case {c}: joint torques",
                                                                       limit=limit),
                          f"Case {c}: joint torques of the three controllers, with the torque limit "
                          f"(the paper's Figs. {ftau})."))
    out.append(Heading("Gains"))
    g = study.gains

    def gains_fig() -> Any:
        from .plotting import plot_gain_curves  # noqa: PLC0415

        return plot_gain_curves(g)

    out.append(Figure(gains_fig, "The nonlinear gains K_p of eq. (13) and K_d of eq. (14) for the given gains, "
                                 "with the fixed gains of PD-SMC."))
    return out


def provenance_blocks(study: DesignStudy, pv: Provenance) -> list[Block]:
    """Inputs with their SHA-256, versions, settings, wall time of each stage."""
    out: list[Block] = [
        Paragraph(f"Generated {pv.date}" + (f" by {pv.command}" if pv.command else "") + "."),
        Paragraph("The paper: " + PAPER_CITATION),
        Table((Column("input"), Column("file"), Column("SHA-256")),
              tuple((role, Path(path).name, Cell(digest, "hash")) for role, (path, digest) in pv.inputs.items()),
              title="Input files (SHA-256; the full paths are in the robot and gains headings above)"),
        Table((Column("package"), Column("version")), tuple(pv.versions.items()), title="Versions"),
        Table((Column("setting"), Column("value"), Column("name (StudySettings)")), tuple(study.settings.rows()),
              title="Settings"),
        Paragraph(f"The workspace is the built-in default (no file): {study.workspace.describe()}.", "note"),
    ]
    if pv.timings:
        out.append(timing_table(pv))
    return out


_TIMING_TITLE = "Wall time of each stage"


def timing_table(pv: Provenance, note: str = "") -> Table:
    """The timing table: every stage (rendering included once written), other, the wall time.

    The stages under 0.05 s are summed in one row, so that the rows still add up to the
    wall time (the CLI prints each of them).
    """
    rows = pv.timing_rows()
    stages, tail = (rows[:-2], rows[-2:]) if pv.started is not None else (rows, [])
    small = [v for _, v in stages if v < 0.05]
    shown = [(k, v) for k, v in stages if v >= 0.05]
    if small:
        shown.append((f"{len(small)} stages under 0.05 s each", sum(small)))
    title = _TIMING_TITLE + " (rendering included; the rows add up to the wall time)"
    notes = (elsewhere_note(pv),) if pv.elsewhere else ()
    return Table((Column("stage"), Column("seconds", fmt=".2f")), (*shown, *tail),
                 title=title + (f"; {note}" if note else ""), notes=notes)


def elsewhere_note(pv: Provenance) -> str:
    """The stages a second process ran meanwhile, in one sentence (empty when there were none).

    Parameters
    ----------
    pv : Provenance
        The report's provenance (its :attr:`Provenance.elsewhere`).

    Returns
    -------
    str
        E.g. "Meanwhile a second process built section sensitivity 5.80 s, ...".
    """
    if not pv.elsewhere:
        return ""
    parts = ", ".join(f"{k} {v:.2f} s" for k, v in pv.elsewhere.items())
    return (f"Meanwhile a second process ran (not in the rows, which add up to the wall time; the wait "
            f"for it is): {parts}.")


def _refresh_timing_table(report: DesignReport, note: str = "") -> None:
    """Replace the timing table of the built sections by the current one."""
    for section in report.sections:
        for k, b in enumerate(section.blocks):
            if isinstance(b, Table) and (b.title or "").startswith(_TIMING_TITLE):
                section.blocks[k] = timing_table(report.provenance, note)


# ---------------------------------------------------------------------------- HTML
_CSS = """
@page { size: A4; margin: 16mm 14mm 18mm 14mm;
        @bottom-right { content: "page " counter(page) " of " counter(pages); font-size: 8pt; color: #666; }
        @bottom-left { content: "delta_ctrl design report"; font-size: 8pt; color: #666; } }
body { font-family: "DejaVu Sans", Helvetica, Arial, sans-serif; font-size: 9.5pt; line-height: 1.35;
       max-width: 190mm; margin: 0 auto; color: #111; }
h1 { font-size: 17pt; margin-bottom: 2pt; }
h2 { font-size: 13pt; border-bottom: 1px solid #999; margin-top: 16pt; page-break-after: avoid; }
h3 { font-size: 10.5pt; margin-top: 10pt; page-break-after: avoid; }
table { border-collapse: collapse; margin: 4pt 0 8pt 0; font-size: 8pt; page-break-inside: avoid; }
th, td { border: 1px solid #bbb; padding: 1.5pt 4pt; vertical-align: top; }
th { background: #eee; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.point { font-size: 7pt; }
td.unit { white-space: nowrap; }
.ok { color: #176117; font-weight: bold; }
.fail { color: #a31515; font-weight: bold; }
.note { color: #444; font-size: 8.5pt; }
figure { margin: 6pt 0 10pt 0; page-break-inside: avoid; }
figure svg, figure img { max-width: 100%; height: auto; }
figcaption { font-size: 8.5pt; color: #333; }
nav ol { columns: 2; font-size: 9pt; }
code { font-size: 8.5pt; }
.keep { page-break-inside: avoid; }
.table-title { font-weight: bold; margin: 6pt 0 2pt 0; page-break-after: avoid; }
table { max-width: 100%; }
table.long { page-break-inside: auto; }
table.long tr { page-break-inside: avoid; }
table.compact { font-size: 6.8pt; }
table.compact td { white-space: nowrap; padding: 1pt 3pt; }
table.compact th { padding: 1pt 3pt; }
td { overflow-wrap: break-word; }
td.hash { font-family: "DejaVu Sans Mono", monospace; font-size: 6.5pt; word-break: break-all; }
figure.half svg, figure.half img { max-height: 106mm; width: auto; max-width: 100%; display: block; margin: 0 auto; }
ul.note { margin-top: 0; }
p.lead { page-break-after: avoid; break-after: avoid; }
#summary ~ table { table-layout: fixed; width: 100%; }
#summary ~ table td:first-child, #summary ~ table th:first-child { width: 20%; }
"""


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


class _Figures:
    """Numbers the figures and renders them inline as SVG (each once: ``cache`` keeps them)."""

    def __init__(self, cache: dict[int, str] | None = None) -> None:
        self.count = 0
        self.cache = {} if cache is None else cache
        self.seconds = 0.0
        """Time spent rendering figures not in the cache [s]."""

    def __call__(self, fig: Figure) -> str:
        from .plotting import figure_svg  # noqa: PLC0415

        self.count += 1
        svg = self.cache.get(id(fig))
        if svg is None:
            t0 = time.perf_counter()
            svg = self.cache[id(fig)] = figure_svg(fig.make())
            self.seconds += time.perf_counter() - t0
        return (f'<figure id="fig-{self.count}" class="{"wide" if fig.wide else "half"}">{svg}'
                f"<figcaption><b>Figure {self.count}.</b> {_e(fig.caption)}</figcaption></figure>")


def _blocks_html(blocks: list[Block], figures: _Figures) -> str:
    """The blocks as HTML. A sub-heading travels with the next block in one unbreakable
    block; a paragraph right after a heading is marked ``lead`` (no page break after it), so
    that no heading or introduction is left alone at the foot of a page."""
    out = []
    pending = ""
    after_heading = True  # the section's own heading precedes the first block
    for b in blocks:
        if isinstance(b, Heading):
            pending += f"<h3>{_e(b.text)}</h3>"
            after_heading = True
            continue
        if isinstance(b, Paragraph):
            cls = " ".join(c for c in (b.kind, "lead" if after_heading else "") if c)
            body = f'<p class="{cls}">{_e(b.text)}</p>' if cls else f"<p>{_e(b.text)}</p>"
        elif isinstance(b, Bullets):
            body = "<ul>" + "".join(f"<li>{_e(i)}</li>" for i in b.items) + "</ul>"
        elif isinstance(b, Table):
            body = b.html()
        else:
            body = figures(b)
        long_table = isinstance(b, Table) and len(b.rows) > Table.LONG
        out.append(f'<div class="keep">{pending}{body}</div>' if pending and not long_table else pending + body)
        pending = ""
        after_heading = isinstance(b, Paragraph) and after_heading
    out.append(pending)
    return "".join(out)


def render_html(report: DesignReport) -> str:
    """The report as one self-contained HTML document (CSS and SVG figures inline).

    Parameters
    ----------
    report : DesignReport
        The built report.

    Returns
    -------
    str
        The document; every section is an ``<h2 id=...>``, numbered in order.
    """
    figures = _Figures(report.svg)
    nav = "<nav><ol>" + "".join(f'<li><a href="#{s.anchor}">{_e(s.heading)}</a></li>' for s in report.sections) + "</ol></nav>"
    sections = []
    for k, s in enumerate(report.sections, start=1):
        body = _blocks_html(s.blocks, figures)
        sections.append(f'<section><h2 id="{s.anchor}">{k}. {_e(s.heading)}</h2>{body}</section>')
    report.provenance.timings["rendering: figures (SVG)"] = (
        report.provenance.timings.get("rendering: figures (SVG)", 0.0) + figures.seconds)
    st = report.study
    title = "Delta robot controller design report"
    sub = (f"robot {_e(st.robot_file.name)}, gains {_e(st.gains_file.name)}, plant "
           f"'{_e(st.plant.name)}', {_e(report.provenance.date)}")
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{_e(title)}</h1><p class=\"note\">{sub}. NPD-SMC (nonlinear PD plus sliding mode control) "
            f"after the paper: {_e(PAPER_CITATION)} Computed by delta_ctrl.</p>{nav}{''.join(sections)}</body></html>\n")


#: How to get the PDF renderer: the optional extra, and what the system must provide.
PDF_HINT = "pip install 'delta_ctrl[pdf]' (WeasyPrint; it needs the system's Pango library)"


def pdf_problem() -> str | None:
    """Why the PDF cannot be rendered here (WeasyPrint or Pango missing), or None if it can.

    Returns
    -------
    str or None
        The reason, with :data:`PDF_HINT`; None when WeasyPrint loads.
    """
    try:
        _weasyprint_html()
    except ConfigError as exc:
        return str(exc)
    return None


def _weasyprint_html() -> Any:
    """WeasyPrint's ``HTML`` class (imported on first use), or ConfigError naming the extra."""
    import warnings  # noqa: PLC0415

    with warnings.catch_warnings():
        # WeasyPrint's notice that a future version will need the system's HarfBuzz-Subset
        # (it subsets fonts with fontTools meanwhile): nothing the user of a report can act on.
        warnings.filterwarnings("ignore", message=".*HarfBuzz-Subset", category=DeprecationWarning)
        try:
            from weasyprint import HTML  # noqa: PLC0415
        except (ImportError, OSError) as exc:  # OSError: Pango missing
            raise ConfigError(f"cannot render the PDF: WeasyPrint is not usable ({exc}); {PDF_HINT}") from None
    return HTML


def render_pdf(html_text: str, figures: Callable[[list[str]], Callable[[], bytes | None]] | None = None) -> bytes:
    """The PDF of an HTML document, rendered by WeasyPrint (the same source as the HTML file).

    Parameters
    ----------
    html_text : str
        The HTML document (:func:`render_html`).
    figures : callable, optional
        Renders the document's figures elsewhere (another process), meanwhile: called with
        the inline ``<svg>`` figures in order, it returns a function that waits for the PDF
        of those figures, one page each (:func:`figure_pages_pdf`), or None when it failed.
        The document is then laid out and drawn here with empty figures of the same size,
        and each figure's page is placed where its figure is (:func:`_place_figures`): the
        pages are the same, pixel for pixel, as drawn in one piece. Without it, or should
        anything fail, everything is drawn here.

    Returns
    -------
    bytes
        The PDF file's content.

    Raises
    ------
    ConfigError
        If WeasyPrint (or its system libraries, Pango) cannot be loaded.
    """
    with _quiet_weasyprint() as HTML:
        if figures is not None:
            svgs = _INLINE_SVG.findall(html_text)
            placed = _render_around_figures(HTML, html_text, svgs, figures) if svgs else None
            if placed is not None:
                return placed
        return HTML(string=_svg_as_images(html_text)).write_pdf()  # type: ignore[no-any-return]


@contextlib.contextmanager
def _quiet_weasyprint() -> Any:
    """WeasyPrint's ``HTML`` class, its log at ERROR level meanwhile."""
    import logging  # noqa: PLC0415

    HTML = _weasyprint_html()
    log = logging.getLogger("weasyprint")
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield HTML
    finally:
        log.setLevel(level)


def _svg_size(svg: str) -> tuple[str, str, str | None] | None:
    """The ``width``, ``height`` (with units) and ``viewBox`` of an ``<svg>`` element, or None
    when it lacks a width or height in units :func:`_css_px` reads."""
    head = svg[: svg.index(">")]
    got = [re.search(rf'\s{name}="([^"]*)"', head) for name in ("width", "height", "viewBox")]
    if got[0] is None or got[1] is None or _css_px(got[0].group(1)) is None or _css_px(got[1].group(1)) is None:
        return None
    return got[0].group(1), got[1].group(1), got[2].group(1) if got[2] is not None else None


def _svg_image(svg: str, attributes: str = "") -> str:
    """An ``<img>`` of an SVG document (a base64 data URI), with the extra ``attributes`` (e.g. `` id="x"``)."""
    import base64  # noqa: PLC0415

    return (f'<img alt=""{attributes} src="data:image/svg+xml;base64,'
            + base64.b64encode(svg.encode("utf-8")).decode("ascii") + '">')


def _css_px(length: str) -> float | None:
    """A length of ``pt``, ``px`` or no unit in CSS pixels (96 per inch), or None."""
    m = re.fullmatch(r"\s*([\d.]+)\s*(pt|px|)\s*", length)
    if m is None:
        return None
    return float(m.group(1)) * (4.0 / 3.0 if m.group(2) == "pt" else 1.0)


def _render_around_figures(HTML: Any, html_text: str, svgs: list[str],
                           figures: Callable[[list[str]], Callable[[], bytes | None]]) -> bytes | None:
    """The PDF with its figures drawn elsewhere and placed here (see :func:`render_pdf`); None on failure."""
    from weasyprint.layout.replaced import replacedbox_layout  # noqa: PLC0415

    sizes = [_svg_size(svg) for svg in svgs]
    if any(size is None for size in sizes):
        return None
    wait = figures(svgs)  # drawn elsewhere while this process lays out and draws the rest
    count = iter(range(len(svgs)))

    def empty(m: re.Match[str]) -> str:  # the same intrinsic size, nothing to draw
        k = next(count)
        width, height, box = sizes[k]  # type: ignore[misc]
        view = f' viewBox="{box}"' if box else ""
        return _svg_image(f'<svg xmlns="{_SVG_NS}" width="{width}" height="{height}"{view}></svg>',
                          f' id="pdf-figure-{k}"')

    document = HTML(string=_INLINE_SVG.sub(empty, html_text)).render()
    places: dict[int, tuple[int, float, float, float, float]] = {}  # figure: page, x, y, width, height [px]
    for p, page in enumerate(document.pages):
        for box in page._page_box.descendants():
            element = getattr(box, "element", None)
            ident = element.get("id", "") if element is not None and getattr(box, "replacement", None) else ""
            if ident.startswith("pdf-figure-"):
                width, height, x, y = replacedbox_layout(box)
                places[int(ident[len("pdf-figure-"):])] = (p, x, y, width, height)
    body = document.write_pdf()
    pages = wait()
    if pages is None or sorted(places) != list(range(len(svgs))):
        return None
    return _place_figures(body, pages, [places[k] for k in range(len(svgs))],
                          [(_css_px(s[0]), _css_px(s[1])) for s in sizes])  # type: ignore[index,misc]


def figure_pages_pdf(svgs: list[str]) -> bytes | None:
    """One PDF page per figure, each the figure at its own size (the pages :func:`render_pdf` places).

    Parameters
    ----------
    svgs : list of str
        ``<svg>`` figures (:func:`~delta_ctrl.plotting.figure_svg`), each with a width and
        height in pt or px.

    Returns
    -------
    bytes or None
        The PDF, page k the k-th figure filling the page; None if a figure has no size or the
        pages did not come out one per figure.

    Raises
    ------
    ConfigError
        If WeasyPrint cannot be loaded.
    """
    sizes = [_svg_size(svg) for svg in svgs]
    if any(size is None for size in sizes):
        return None
    px = [(_css_px(s[0]), _css_px(s[1])) for s in sizes]  # type: ignore[index]
    parse = _declarations_parser()
    css = ["html, body { margin: 0; padding: 0; } img { display: block; }"]
    body = []
    for k, (svg, (w, h)) in enumerate(zip(svgs, px)):
        css.append(f"@page f{k} {{ size: {w!r}px {h!r}px; margin: 0; }} div.f{k} {{ page: f{k}; }}")
        img = _svg_image(_svg_for_weasyprint(svg, parse), f' style="width: {w!r}px; height: {h!r}px"')
        body.append(f'<div class="f{k}">{img}</div>')
    with _quiet_weasyprint() as HTML:
        document = HTML(string=f"<!DOCTYPE html><html><head><style>{' '.join(css)}</style></head>"
                               f"<body>{''.join(body)}</body></html>").render()
        if len(document.pages) != len(svgs):
            return None
        return document.write_pdf()  # type: ignore[no-any-return]


def _place_figures(body: bytes, pages: bytes, places: list[tuple[int, float, float, float, float]],
                   sizes: list[tuple[float, float]]) -> bytes | None:
    """``body`` with page k of ``pages`` drawn at ``places[k]`` (page, x, y, width, height [CSS px]).

    Each figure page becomes a form XObject (its content stream and resources as they are,
    nothing re-parsed), drawn on its page scaled from its own size ``sizes[k]`` [px] to the
    place's. WeasyPrint's pages draw in CSS pixels with y downwards under one transform at
    the start of their content; that content is wrapped in q/Q, so that the placement is in
    the page's own points. None when pypdf is not installed or a figure would be distorted.
    """
    import io  # noqa: PLC0415

    try:
        from pypdf import PdfReader, PdfWriter  # noqa: PLC0415
        from pypdf.generic import ArrayObject, DecodedStreamObject, DictionaryObject, NameObject  # noqa: PLC0415
    except ImportError:
        return None
    figs = PdfReader(io.BytesIO(pages))
    writer = PdfWriter(clone_from=PdfReader(io.BytesIO(body)))
    if len(figs.pages) != len(places):
        return None
    draws: dict[int, list[str]] = {}
    for k, ((p, x, y, width, height), (w0, h0)) in enumerate(zip(places, sizes)):
        sx, sy = width / w0, height / h0
        if abs(sx - sy) > 1e-9 * sx:  # not the figure's own shape: would be drawn otherwise
            return None
        form = _form_xobject(figs.pages[k], writer)
        if form is None:
            return None
        form = writer._add_object(form)
        page = writer.pages[p]
        resources = page["/Resources"].get_object()
        xobjects = resources.get("/XObject")
        if xobjects is None:
            xobjects = DictionaryObject()
            resources[NameObject("/XObject")] = xobjects
        xobjects = xobjects.get_object()
        name = f"/DeltaCtrlFigure{k}"
        xobjects[NameObject(name)] = form
        top = float(page.mediabox.top)
        draws.setdefault(p, []).append(f"q {sx:.9g} 0 0 {sy:.9g} {0.75 * x:.9g} "
                                       f"{top - 0.75 * (y + height):.9g} cm {name} Do Q")
    for p, ops in draws.items():
        page = writer.pages[p]
        before, after = DecodedStreamObject(), DecodedStreamObject()
        before.set_data(b"q\n")
        after.set_data(("\nQ\n" + "\n".join(ops) + "\n").encode("ascii"))
        old = page["/Contents"]
        old = list(old.get_object()) if isinstance(old.get_object(), ArrayObject) else [old]
        page[NameObject("/Contents")] = ArrayObject([writer._add_object(before), *old, writer._add_object(after)])
    out = io.BytesIO()
    writer.write(out)
    return out.getvalue()


def _form_xobject(page: Any, writer: Any) -> Any | None:
    """A PDF page as a form XObject of ``writer`` (pypdf): its content stream as it is
    (compressed, not re-parsed), its resources and its box; None for content in pieces."""
    from pypdf.generic import ArrayObject, FloatObject, NameObject, NumberObject, StreamObject  # noqa: PLC0415

    raw = page["/Contents"].get_object()
    if not isinstance(raw, StreamObject):
        return None
    form = raw.clone(writer)
    box = page.mediabox
    form.update({
        NameObject("/Type"): NameObject("/XObject"),
        NameObject("/Subtype"): NameObject("/Form"),
        NameObject("/FormType"): NumberObject(1),
        NameObject("/BBox"): ArrayObject([FloatObject(box.left), FloatObject(box.bottom),
                                          FloatObject(box.right), FloatObject(box.top)]),
        NameObject("/Resources"): page["/Resources"].get_object().clone(writer),
    })
    return form


_INLINE_SVG = re.compile(r"<svg\b.*?</svg>", re.S)


def _svg_as_images(html_text: str) -> str:
    """The HTML with each inline ``<svg>`` as an ``<img>`` of the same figure (a data URI).

    WeasyPrint draws both with the same SVG renderer, and the pages come out the same (checked
    pixel by pixel on the design report); but an inline SVG's elements also go through the
    HTML style cascade (about 15 000 of them in the report), which the image skips: a quarter
    of the PDF's time. The figure CSS applies to ``figure img`` as to ``figure svg``. Each
    image is the figure in the form WeasyPrint reads fastest (:func:`_svg_for_weasyprint`).
    """
    parse = _declarations_parser()
    return _INLINE_SVG.sub(lambda m: _svg_image(_svg_for_weasyprint(m.group(0), parse)), html_text)


_SVG_NS = "http://www.w3.org/2000/svg"


def _declarations_parser() -> Callable[[str], tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]] | None:
    """WeasyPrint's own parser of CSS declarations (``style`` attributes), memoised; None if absent.

    Matplotlib writes a few dozen distinct ``style`` strings over thousands of elements; the
    memo parses each once. Being WeasyPrint's parser, it gives the values WeasyPrint's SVG
    cascade would give.
    """
    import functools  # noqa: PLC0415

    try:
        from weasyprint.svg.css import parse_declarations  # noqa: PLC0415
    except ImportError:  # another WeasyPrint: the figures go as they are
        return None

    @functools.lru_cache(maxsize=None)
    def parse(text: str) -> tuple[tuple[tuple[str, str], ...], tuple[tuple[str, str], ...]]:
        normal, important = parse_declarations(text)
        return tuple(normal), tuple(important)

    return parse


def _svg_for_weasyprint(svg: str, parse: Callable[[str], Any] | None = None) -> str:
    """A matplotlib SVG as WeasyPrint draws it fastest, with every element drawn the same.

    WeasyPrint's SVG renderer (pure Python) spends most of a figure's time per element:
    parsing each element's ``style`` attribute, matching the document's stylesheet against
    it, walking groups that carry nothing. Here each element's declarations are written as
    presentation attributes, in the order of precedence of WeasyPrint's cascade (the
    element's attributes, then the stylesheet's rules, then its ``style``), so that the
    cascade finds the same values without parsing anything; then the stylesheet, the
    metadata (never drawn) and the groups without attributes (matplotlib's ``<g id=...>``
    around each artist; they set no state, and nothing refers to them) are dropped, their
    children taking their place.
    The figure in the HTML is not touched. Drawn, the pages are the same pixel for pixel (the
    design report's 29 pages at 110 dpi were compared), and a test holds WeasyPrint's
    cascaded attributes of every drawn element equal.

    Anything this does not recognise (a stylesheet other than rules for ``*``, an
    ``!important``, WeasyPrint without its declarations parser) leaves the SVG as it is.

    Parameters
    ----------
    svg : str
        One ``<svg>...</svg>`` element, as :func:`~delta_ctrl.plotting.figure_svg` writes it.
    parse : callable, optional
        :func:`_declarations_parser` (memoised across the figures of a report).

    Returns
    -------
    str
        The SVG document (with its namespace declaration).
    """
    import xml.etree.ElementTree as ET  # noqa: PLC0415

    if 'xmlns="http://www.w3.org/2000/svg"' not in svg[: svg.index(">")]:
        svg = svg.replace("<svg", '<svg xmlns="http://www.w3.org/2000/svg"', 1)
    parse = parse if parse is not None else _declarations_parser()
    if parse is None:
        return svg
    try:
        root = ET.fromstring(svg)
    except ET.ParseError:
        return svg
    q = {tag: f"{{{_SVG_NS}}}{tag}" for tag in ("style", "metadata", "g", "text")}
    rules: list[tuple[str, str]] = []
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag == q["style"]:
                m = re.fullmatch(r"\s*\*\s*\{([^{}]*)\}\s*", child.text or "")
                if m is None or child.get("type", "text/css") != "text/css":
                    return svg
                normal, important = parse(m.group(1))
                if important:
                    return svg
                rules += normal
                parent.remove(child)
            elif child.tag == q["metadata"]:
                parent.remove(child)
    names = {name for name, _ in rules}
    referenced = set(re.findall(r"#([^\s\"')]+)", svg))  # ids a <use> or url(#...) may name

    def lean(e: Any) -> bool:
        style = e.attrib.pop("style", None)
        normal, important = parse(style) if style else ((), ())
        if important:
            return False
        for name, value in (*rules, *normal):
            e.set(name, value)
        kids = list(e)
        if not all(lean(k) for k in kids):
            return False
        if e.tag != q["text"]:  # text keeps its structure (whitespace, tspans)
            flat, hoisted = [], False
            for k in kids:
                bare = (k.tag == q["g"] and set(k.attrib) <= names | {"id"} and k.get("id") not in referenced
                        and not (k.text or "").strip()
                        and all(k.get(n) == v for n, v in rules if n in k.attrib))
                flat.extend(list(k) if bare else [k])
                hoisted = hoisted or bare
            if hoisted:
                for k in kids:
                    e.remove(k)
                e.extend(flat)
        return True

    if not lean(root):
        return svg
    prefix = f"{{{_SVG_NS}}}"
    for e in root.iter():  # SVG's namespace as the default one (ElementTree would write ns0: before each tag)
        if e.tag.startswith(prefix):
            e.tag = e.tag[len(prefix):]
    root.set("xmlns", _SVG_NS)
    return ET.tostring(root, encoding="unicode")


def parse_formats(formats: str | Iterable[str]) -> tuple[str, ...]:
    """``"html,pdf"`` (or a sequence) to a tuple of known formats, in order, without repeats.

    Parameters
    ----------
    formats : str | Iterable[str]
        Comma-separated names or a sequence of them.

    Returns
    -------
    tuple[str, ...]
        E.g. ``("html", "pdf")``.

    Raises
    ------
    ConfigError
        On an unknown or empty format list.
    """
    items = [f.strip().lower() for f in (formats.split(",") if isinstance(formats, str) else formats)]
    items = [f for f in items if f]
    bad = [f for f in items if f not in FORMATS]
    if bad or not items:
        raise ConfigError(f"unknown format {bad[0]!r}: use {', '.join(FORMATS)}" if bad else
                          f"no format given: use {', '.join(FORMATS)}")
    return tuple(dict.fromkeys(items))


def write_report(report: DesignReport, out: str | Path = DEFAULT_OUT,
                 formats: str | Iterable[str] = tuple(FORMATS), *, force: bool = False) -> dict[str, Path]:
    """Render the report and write it into the directory ``out``, atomically.

    Everything is rendered in memory first; the directory is then filled beside ``out``
    and renamed into place (:func:`~delta_ctrl.fileio.atomic_directory`). The directory
    holds exactly the formats written: a previous report's files are replaced as a whole.

    Parameters
    ----------
    report : DesignReport
        The built report.
    out : str or Path
        The report directory (default ``reports/latest``); its parent must exist.
    formats : str or iterable of str
        ``"html"``, ``"pdf"`` or both (default).
    force : bool, optional
        Replace ``out`` even if it is a non-empty directory that is not a previous output.

    Returns
    -------
    dict of str to Path
        Format to the file written.

    Raises
    ------
    ConfigError
        On an unknown format, or a directory that cannot be written or that holds files
        but is not a previous output (without ``force``).
    """
    fmts = parse_formats(formats)
    target = check_directory_target(out, force=force)
    pv = getattr(report, "provenance", None)  # None: a bare object with .html() (tests)
    content = {}
    helper = getattr(report, "pdf_helper", None)
    try:
        if "pdf" in fmts:  # the PDF's own table cannot hold the PDF's time: the HTML's and the CLI's do
            text = _timed(pv, "rendering: HTML", lambda: _render_with_table(report, "in the PDF, set before the PDF was rendered: its time is in the HTML's table"))
            figures = (lambda svgs: helper.figures(svgs, pv)) if helper is not None and helper.drawing else None
            content["pdf"] = _timed(pv, "rendering: PDF (WeasyPrint)",
                                    lambda: render_pdf(text) if figures is None else render_pdf(text, figures),
                                    besides=(_WAIT_FIGURES,))
    finally:
        if helper is not None:
            helper.close()
    text = _timed(pv, "rendering: HTML", lambda: _render_with_table(report))
    content["html"] = text.encode("utf-8")

    def fill(tmp: Path) -> None:
        for f in fmts:
            atomic_write(tmp / FORMATS[f], lambda fh, data=content[f]: fh.write(data), binary=True)

    _timed(pv, "writing files", lambda: atomic_directory(target, fill, force=force))
    return {f: target / FORMATS[f] for f in fmts}


def _render_with_table(report: DesignReport, note: str = "") -> str:
    """The HTML with the timing table as it stands (its SVG figures rendered once only)."""
    if getattr(report, "provenance", None) is not None:
        _refresh_timing_table(report, note)
    return report.html()


#: The stage of waiting for the second process to draw the PDF's figures.
_WAIT_FIGURES = "waiting for the second process (figures of the PDF)"
_PRELOAD_STAGE = "modules both processes use (loaded before the second is forked)"


def _timed(pv: Provenance | None, stage: str, fn: Callable[[], Any], besides: tuple[str, ...] = ()) -> Any:
    """``fn()``, its wall time added to ``stage`` (less the figures it rendered and the stages
    ``besides`` it recorded meanwhile, which are rows of their own)."""
    if pv is None:
        return fn()
    others = ("rendering: figures (SVG)", *besides)
    before = [pv.timings.get(k, 0.0) for k in others]
    t0 = time.perf_counter()
    out = fn()
    spent = time.perf_counter() - t0 - sum(pv.timings.get(k, 0.0) - b for k, b in zip(others, before))
    pv.timings[stage] = pv.timings.get(stage, 0.0) + spent
    return out
