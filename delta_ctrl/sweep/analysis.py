"""Statistics of a sweep: distributions, failure rates, paired differences, sensitivity, margin.

Per case and controller, over the scenarios:

- quantiles 5/50/95 % of the RMSE (34) and of the maximum error, each with a
  distribution-free 95 % confidence interval (order statistics: ranks from the binomial
  distribution of the number of samples below the quantile, no resampling, so the same
  table whatever ran the sweep); a diverged run counts as an infinite error;
- the failure rate (diverged runs) and the saturation rate (runs whose applied torque
  reaches the limit at some sample of the motion), with Wilson 95 % intervals;
- the paired difference RMSE(NPD-SMC) - RMSE(other) per scenario (the same plant, gains
  and encoder offsets), the question of the paper's Tables 2-3: mean (Student t
  interval), median (order-statistic interval), the share of scenarios where NPD-SMC is
  better (Wilson interval); and the share of scenarios ranked as the paper ranks them;
- the sensitivity of the RMSE to each varied parameter: Spearman's rank correlation
  (robust to the parameters' scales, and monotone effects are what a designer asks for);
- the RMSE against the scenario's margin of the certificate's inequality (15):
  ``H - (alpha beta2 + K_c V_m^2 + lambda beta2 V_m + K_G + l_d)``, with the scenario's
  gains (H, lambda and so alpha) and the bounds over the sweep's mismatch model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from ..compare import PAPER_TABLES
from ..controllers import LAW_TITLES
from .scenarios import SweepSpec

__all__ = ["SweepAnalysis", "analyse", "quantile_ci", "wilson", "QUANTILES", "CONFIDENCE", "report_section",
           "REPORT_SCENARIOS"]

#: The quantiles reported.
QUANTILES: tuple[float, ...] = (0.05, 0.50, 0.95)
#: Confidence level of every interval.
CONFIDENCE = 0.95


def quantile_ci(x: NDArray[np.float64], p: float, level: float = CONFIDENCE) -> tuple[float, float, float]:
    """The ``p`` quantile of ``x`` and a distribution-free confidence interval.

    The interval is ``[x_(l), x_(u)]`` (order statistics, 1-based) with l, u the
    ``(1 -+ level) / 2`` quantiles of Binomial(n, p) (u + 1): it covers the true quantile
    with probability >= ``level`` (up to the discreteness of the binomial).

    Parameters
    ----------
    x : ndarray
        Samples (may hold +inf).
    p : float
        The quantile, in (0, 1).
    level : float
        Confidence level.

    Returns
    -------
    (value, low, high) : tuple of float
        NaN when ``x`` is empty; an end is +-inf when n is too small for it.
    """
    xs = np.sort(np.asarray(x, dtype=float))
    n = len(xs)
    if n == 0:
        return math.nan, math.nan, math.nan
    value = float(np.quantile(xs, p, method="inverted_cdf"))
    lo, hi = _order_ranks(n, p, level)
    low = float(xs[lo - 1]) if lo >= 1 else -math.inf
    high = float(xs[hi - 1]) if hi <= n else math.inf
    return value, low, high


def quantile_ci_min_n(p: float, level: float = CONFIDENCE) -> int:
    """The smallest sample size for which :func:`quantile_ci` of the ``p`` quantile has two finite ends.

    Parameters
    ----------
    p : float
        The quantile, in (0, 1).
    level : float
        Confidence level.

    Returns
    -------
    int
        E.g. 72 for the 5 % and 95 % quantiles at 95 %: below it the order-statistic
        interval is one-sided.
    """
    n = 1
    while not (_order_ranks(n, p, level)[0] >= 1 and _order_ranks(n, p, level)[1] <= n):
        n += 1
    return n


def _order_ranks(n: int, p: float, level: float) -> tuple[int, int]:
    """The 1-based ranks (l, u) of the order statistics bounding the ``p`` quantile of n samples
    (l < 1 or u > n: that end is undefined)."""
    a = (1.0 - level) / 2.0
    return int(stats.binom.ppf(a, n, p)), int(stats.binom.ppf(1.0 - a, n, p)) + 1


def wilson(k: int, n: int, level: float = CONFIDENCE) -> tuple[float, float, float]:
    """A proportion ``k / n`` with its Wilson score interval: (rate, low, high).

    Parameters
    ----------
    k : int
        Number of successes.
    n : int
        Number of trials (0 gives NaN).
    level : float, optional
        Confidence level of the interval.

    Returns
    -------
    tuple[float, float, float]
        The rate and the interval's ends, in [0, 1].
    """
    if n == 0:
        return math.nan, math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + level / 2.0))
    phat = k / n
    den = 1.0 + z * z / n
    centre = (phat + z * z / (2 * n)) / den
    half = z * math.sqrt(phat * (1 - phat) / n + z * z / (4 * n * n)) / den
    return phat, max(0.0, centre - half), min(1.0, centre + half)


def _mean_ci(x: NDArray[np.float64], level: float = CONFIDENCE) -> tuple[float, float, float]:
    n = len(x)
    if n == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(x))
    if n < 2:
        return mean, -math.inf, math.inf
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * np.std(x, ddof=1) / math.sqrt(n))
    return mean, mean - half, mean + half


def _interval(v: tuple[float, float, float]) -> dict[str, Any]:
    return {"value": v[0], "ci": [v[1], v[2]]}


def _ci_cell(v: dict[str, Any], scale: float = 1e3, fmt: str = ".3f") -> Any:
    """A statistic and its interval, ``{"value", "ci"}``, as one table cell ``value [lo, hi]`` (default in mm);
    ``value [n too small]`` where the interval is undefined (too few scenarios)."""
    from ..tables import Cell  # noqa: PLC0415

    lo, hi = v["ci"]
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return Cell(f"{scale * v['value']:{fmt}} [n too small]", numeric=True)
    return Cell(f"{scale * v['value']:{fmt}} [{scale * lo:{fmt}}, {scale * hi:{fmt}}]", numeric=True)


def _spearman(x: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
        return math.nan
    return float(stats.spearmanr(x[ok], y[ok]).statistic)


@dataclass(frozen=True)
class SweepAnalysis:
    """The statistics of a sweep's results (see the module docstring).

    Build it with :func:`analyse`; :meth:`as_dict` is the ``--json`` summary, :meth:`table`
    its text form, :meth:`rows` the report's table rows, and the ``plot_*`` methods draw
    the figures (:mod:`delta_ctrl.sweep.plots`).
    """

    spec: SweepSpec
    """The sweep."""
    n: int
    """Scenarios asked for."""
    table: dict[str, NDArray[Any]] = field(repr=False)
    """One row per (scenario, case, controller) (:func:`~delta_ctrl.sweep.evaluate_chunk`)."""
    bounds: dict[int, dict[str, float]] = field(default_factory=dict)
    """Per case, the certificate's bound values used for the margins."""

    # ------------------------------------------------------------ access
    @cached_property
    def scenarios(self) -> NDArray[np.int64]:
        """The scenario indices present, sorted."""
        return np.unique(self.table["scenario"]) if self.table else np.zeros(0, dtype=np.int64)

    @property
    def scenarios_done(self) -> int:
        """Number of distinct scenarios with results."""
        return len(self.scenarios)

    @property
    def parameters(self) -> tuple[str, ...]:
        """The recorded parameters that vary across the scenarios present."""
        skip = {"scenario", "case", "controller", "diverged", "reason"}
        names = [c for c in self.spec.columns() if c not in skip and c in self.table]
        return tuple(c for c in names if not c.startswith("encoder_offset") and np.ptp(self.table[c]) > 0)

    def column(self, name: str, case: int, law: str) -> NDArray[Any]:
        """Column ``name`` of one case and controller, ordered by scenario.

        Parameters
        ----------
        name : str
            A column of the results table (e.g. ``"margin15"``, ``"saturation"``, ``"diverged"``, a parameter).
        case : int
            The paper's case, 1 or 2.
        law : str
            The controller, ``"npd"``, ``"pd-smc"`` or ``"npd-smc"``.

        Returns
        -------
        ndarray
            Shape (scenarios done,), in the column's unit (SI).
        """
        sel = (self.table["case"] == case) & (self.table["controller"] == law)
        order = np.argsort(self.table["scenario"][sel], kind="stable")
        return self.table[name][sel][order]

    def errors(self, name: str, case: int, law: str) -> NDArray[np.float64]:
        """``rmse`` or ``max_error`` of one case and controller, +inf where the run diverged.

        Parameters
        ----------
        name : str
            ``"rmse"`` or ``"max_error"``.
        case : int
            The paper's case, 1 or 2.
        law : str
            The controller, ``"npd"``, ``"pd-smc"`` or ``"npd-smc"``.

        Returns
        -------
        ndarray
            Shape (scenarios done,) [m].
        """
        v = self.column(name, case, law).astype(float)
        return np.where(self.column("diverged", case, law), np.inf, v)

    # ------------------------------------------------------------ statistics
    def controller_stats(self, case: int, law: str) -> dict[str, Any]:
        """Quantiles with intervals, failure and saturation rates of one controller on one case.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.
        law : str
            The controller, ``"npd"``, ``"pd-smc"`` or ``"npd-smc"``.

        Returns
        -------
        dict[str, Any]
            ``runs``, ``failed``, ``failure_rate`` and ``saturation_rate`` (each ``{"value", "ci"}``), ``saturated_samples_mean``, and per metric (``rmse``, ``max_error``) the quantiles ``q05``, ``q50``, ``q95`` [m] with intervals.
        """
        div = self.column("diverged", case, law)
        sat = self.column("saturation", case, law)
        n = len(div)
        out: dict[str, Any] = {"runs": n, "failed": int(div.sum()),
                               "failure_rate": _interval(wilson(int(div.sum()), n)),
                               "saturation_rate": _interval(wilson(int(np.sum(sat[~div] > 0)), n)),
                               "saturated_samples_mean": float(np.mean(sat[~div])) if (~div).any() else math.nan}
        for metric in ("rmse", "max_error"):
            e = self.errors(metric, case, law)
            out[metric] = {f"q{round(100 * p):02d}": _interval(quantile_ci(e, p)) for p in QUANTILES}
            out[metric]["mean_finite"] = float(np.mean(e[np.isfinite(e)])) if np.isfinite(e).any() else math.nan
        failed = self.column("reason", case, law)[div]
        out["failures"] = [{"scenario": int(s), "t": float(t), "reason": str(r)} for s, t, r in zip(
            self.column("scenario", case, law)[div], self.column("diverged_t", case, law)[div], failed)][:10]
        return out

    def paired(self, case: int, other: str, law: str = "npd-smc") -> dict[str, Any]:
        """RMSE(law) - RMSE(other) per scenario [m]: mean, median, quantiles, share law is better.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.
        other : str
            The controller compared with law.
        law : str, optional
            The controller whose RMSE comes first in the difference (default NPD-SMC).

        Returns
        -------
        dict[str, Any]
            ``mean`` and ``median`` [m] with intervals, ``q05``/``q95`` [m], ``relative_mean_percent``, ``better_share`` and the number of ``pairs`` (runs that did not diverge).
        """
        a, b = self.errors("rmse", case, law), self.errors("rmse", case, other)
        ok = np.isfinite(a) & np.isfinite(b)
        d = a[ok] - b[ok]
        rel = 100.0 * d / b[ok]
        better = int(np.sum(a < b))  # a finite run beats a diverged one
        return {
            "pairs": int(ok.sum()), "excluded": int((~ok).sum()),
            "mean": _interval(_mean_ci(d)),
            "median": _interval(quantile_ci(d, 0.5)),
            "q05": quantile_ci(d, 0.05)[0] if len(d) else math.nan,
            "q95": quantile_ci(d, 0.95)[0] if len(d) else math.nan,
            "relative_mean_percent": _interval(_mean_ci(rel)),
            "better_share": _interval(wilson(better, len(a))),
        }

    def ranking(self, case: int) -> dict[str, Any]:
        """The share of scenarios ranking the controllers as the paper's table of ``case`` does.

        ``holds_in_most`` is True when the Wilson interval of that share lies above 1/2,
        False when it lies below, None when it contains 1/2 (or a controller is missing).

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        dict[str, Any]
            ``paper`` (the order, best first), ``share`` with its interval, ``holds_in_most`` and ``npd_smc_best_share``.
        """
        laws = [law for law in self.spec.controllers]
        paper = sorted(laws, key=lambda law: PAPER_TABLES[case][law][3])
        E = np.stack([self.errors("rmse", case, law) for law in paper])  # best first
        ok = np.all(np.diff(E, axis=0) > 0, axis=0) if len(paper) > 1 else np.ones(E.shape[1], bool)
        share = wilson(int(ok.sum()), E.shape[1])
        verdict = None if not (share[1] > 0.5 or share[2] < 0.5) else bool(share[1] > 0.5)
        best = int(np.sum(np.argmin(E, axis=0) == paper.index("npd-smc"))) if "npd-smc" in paper else 0
        return {"paper": paper, "share": _interval(share), "holds_in_most": verdict,
                "npd_smc_best_share": _interval(wilson(best, E.shape[1]))}

    def sensitivity(self, case: int, law: str, of: str = "rmse") -> dict[str, float]:
        """Spearman's rank correlation of ``of`` (a metric column) with each varied parameter.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.
        law : str
            The controller, ``"npd"``, ``"pd-smc"`` or ``"npd-smc"``.
        of : str, optional
            ``"rmse"``, ``"max_error"`` or another column of the table.

        Returns
        -------
        dict[str, float]
            Parameter name to correlation in [-1, 1] (NaN for a constant column).
        """
        y = self.errors(of, case, law) if of in ("rmse", "max_error") else self.column(of, case, law)
        return {p: _spearman(self.column(p, case, law).astype(float), y) for p in self.parameters}

    def margin(self, case: int) -> dict[str, Any]:
        """The margin of (15) per scenario: its range, the share certified, its rank correlation with the RMSE.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        dict[str, Any]
            ``min``, ``max``, ``median`` of the margin [N m], ``certified_share`` with its interval, ``spearman_rmse`` per controller and the ``bounds`` used.
        """
        law0 = self.spec.controllers[0]
        m = self.column("margin15", case, law0)
        return {"min": float(np.min(m)), "max": float(np.max(m)), "median": float(np.median(m)),
                "certified_share": _interval(wilson(int(np.sum(m > 0)), len(m))),
                "spearman_rmse": {law: _spearman(m, self.errors("rmse", case, law)) for law in self.spec.controllers},
                "bounds": dict(self.bounds.get(case, {}))}

    # ------------------------------------------------------------ outputs
    def as_dict(self) -> dict[str, Any]:
        """The summary of ``delta-ctrl sweep --json`` (independent of the executor and timing).

        Returns
        -------
        dict[str, Any]
            The spec's identity, scenarios done, and per case the controller statistics, paired differences, ranking, sensitivity and margin.
        """
        others = [o for o in ("npd", "pd-smc") if o in self.spec.controllers and "npd-smc" in self.spec.controllers]
        return {
            "n": self.n, "scenarios_done": self.scenarios_done, "seed": self.spec.seed,
            "identity": self.spec.identity(), "source": self.spec.source,
            "lead_in": self.spec.lead_in, "switch": self.spec.switch, "time_law": self.spec.time_law,
            "plant": self.spec.plant.name, "varied": list(self.spec.varied),
            "cases": {
                str(case): {
                    "controllers": {law: self.controller_stats(case, law) for law in self.spec.controllers},
                    "paired": {f"npd-smc - {o}": self.paired(case, o) for o in others},
                    "ranking": self.ranking(case),
                    "sensitivity": {law: self.sensitivity(case, law) for law in self.spec.controllers},
                    "margin15": self.margin(case),
                }
                for case in self.spec.cases
            },
        }

    def quantile_table(self, case: int) -> Any:
        """Per controller: RMSE and max-error quantiles [mm] with their 95 % intervals, failure and
        saturation rates [%] (a :class:`~delta_ctrl.tables.Table`).

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        Any
            One row per controller.
        """
        from ..tables import Column, Table

        rows = []
        for law in self.spec.controllers:
            s = self.controller_stats(case, law)
            mm = [_ci_cell(v) for v in (s["rmse"]["q05"], s["rmse"]["q50"], s["rmse"]["q95"], s["max_error"]["q95"])]
            rows.append((LAW_TITLES[law], *mm, 100 * s["failure_rate"]["value"],
                         100 * s["saturation_rate"]["value"]))
        cols = (Column("controller"), Column("RMSE 5 %", "mm"), Column("RMSE 50 %", "mm"), Column("RMSE 95 %", "mm"),
                Column("max error 95 %", "mm"), Column("failed", "%", ".2f"), Column("saturated", "%", ".1f"))
        need = {q: quantile_ci_min_n(q) for q in QUANTILES}
        short = [q for q in QUANTILES if self.scenarios_done < need[q]]
        plural = len(short) > 1
        notes = (() if not short else (
            f"n too small: the distribution-free 95 % interval{'s' if plural else ''} of the "
            + " and ".join(f"{100 * q:g} %" for q in short) + f" quantile{'s need' if plural else ' needs'} at least "
            + " and ".join(sorted({str(need[q]) for q in short})) + f" scenarios (here {self.scenarios_done}; "
            "below that one end is undefined)",))
        return Table(cols, rows, title=f"Case {case}: RMSE (34) and max error over {self.scenarios_done} scenarios, "
                                       "quantile [95 % interval]", notes=notes)

    def paired_table(self, case: int) -> Any:
        """The paired differences RMSE(NPD-SMC) - RMSE(other) [mm] (a :class:`~delta_ctrl.tables.Table`).

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        Any
            One row per difference npd-smc - <other>.
        """
        from ..tables import Column, Table

        rows = [(key, _ci_cell(p["mean"], 1e3, "+.3f"), _ci_cell(p["median"], 1e3, "+.3f"),
                 _ci_cell(p["relative_mean_percent"], 1.0, "+.1f"), _ci_cell(p["better_share"], 100.0, ".1f"), p["pairs"])
                for key, p in self.as_paired(case).items()]
        cols = (Column("difference"), Column("mean", "mm"), Column("median", "mm"), Column("mean relative", "%"),
                Column("NPD+SMC better", "% of scenarios"), Column("pairs", "", "d"))
        return Table(cols, rows, title=f"Case {case}: paired difference per scenario [95 % interval] "
                                       "(< 0: NPD+SMC better)")

    def ranking_sentence(self, case: int) -> str:
        """Whether the paper's ranking holds in most scenarios of ``case``, with the share's interval.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        str
            One sentence, with the share [%] and its 95 % interval.
        """
        r = self.ranking(case)
        verdict = {True: "holds", False: "does not hold", None: "is not resolved"}[r["holds_in_most"]]
        sh = r["share"]
        return (f"The paper's ranking ({' < '.join(LAW_TITLES[x] for x in r['paper'])}) occurs in "
                f"{100 * sh['value']:.1f} % [{100 * sh['ci'][0]:.1f}, {100 * sh['ci'][1]:.1f}] of the scenarios: "
                f"it {verdict} in most scenarios.")

    def margin_sentence(self, case: int) -> str:
        """The margin of (15) over the scenarios and its rank correlation with each RMSE.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        str
            One sentence, margins [N m] and correlations.
        """
        mg = self.margin(case)
        return (f"Margin of (15): {mg['min']:+.3f} to {mg['max']:+.3f} N m (certified in "
                f"{100 * mg['certified_share']['value']:.0f} % of the scenarios); Spearman(margin, RMSE): "
                + ", ".join(f"{LAW_TITLES[k]} {v:+.2f}" for k, v in mg["spearman_rmse"].items()) + ".")

    def sensitivity_sentence(self, case: int, top: int = 4) -> str:
        """The parameters with the largest rank correlations with the RMSE.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.
        top : int, optional
            How many parameters to name.

        Returns
        -------
        str
            One sentence per controller, the parameters with their correlations.
        """
        sens = {law: self.sensitivity(case, law) for law in self.spec.controllers}
        names = sorted(self.parameters, key=lambda p: -max(abs(np.nan_to_num(sens[law][p])) for law in sens))[:top]
        return "Largest rank correlations with the RMSE: " + "; ".join(
            p + " (" + ", ".join(f"{LAW_TITLES[law]} {sens[law][p]:+.2f}" for law in sens) + ")" for p in names) + "."

    def table_text(self) -> str:
        """The summary as plain text (the CLI without ``--json``).

        Returns
        -------
        str
            The tables and sentences of each case, several lines.
        """
        lines = [f"sweep: {self.scenarios_done}/{self.n} scenarios, seed {self.spec.seed}, plant "
                 f"'{self.spec.plant.name}', hold {self.spec.lead_in:g} s, switch '{self.spec.switch}'; "
                 f"varied: {', '.join(self.spec.varied) or 'nothing'}"]
        for case in self.spec.cases:
            lines += ["", self.quantile_table(case).text(), "", self.paired_table(case).text(),
                      self.ranking_sentence(case), self.margin_sentence(case), self.sensitivity_sentence(case)]
        return "\n".join(lines)

    def as_paired(self, case: int) -> dict[str, dict[str, Any]]:
        """The paired differences of ``case``, keyed ``"npd-smc - <other>"``.

        Parameters
        ----------
        case : int
            The paper's case, 1 or 2.

        Returns
        -------
        dict[str, dict[str, Any]]
            :meth:`paired` against each other controller of the spec.
        """
        if "npd-smc" not in self.spec.controllers:
            return {}
        return {f"NPD+SMC - {LAW_TITLES[o]}": self.paired(case, o)
                for o in ("npd", "pd-smc") if o in self.spec.controllers}

    # ------------------------------------------------------------ figures
    def plot_distributions(self, **kwargs: Any) -> Any:
        """RMSE distribution per controller and case; see :func:`delta_ctrl.sweep.plots.plot_distributions`.

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plots import plot_distributions

        return plot_distributions(self, **kwargs)

    def plot_paired(self, **kwargs: Any) -> Any:
        """Paired differences; see :func:`delta_ctrl.sweep.plots.plot_paired`.

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plots import plot_paired

        return plot_paired(self, **kwargs)

    def plot_sensitivity(self, **kwargs: Any) -> Any:
        """Sensitivity bars; see :func:`delta_ctrl.sweep.plots.plot_sensitivity`.

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plots import plot_sensitivity

        return plot_sensitivity(self, **kwargs)

    def plot_margin(self, **kwargs: Any) -> Any:
        """RMSE against the margin of (15); see :func:`delta_ctrl.sweep.plots.plot_margin`.

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plots import plot_margin

        return plot_margin(self, **kwargs)


def analyse(spec: SweepSpec, n: int, table: dict[str, NDArray[Any]],
            bounds: dict[int, dict[str, float]] | None = None) -> SweepAnalysis:
    """The statistics of a results table (:meth:`SweepStore.load`).

    Parameters
    ----------
    spec : SweepSpec
        The sweep's scenario specification.
    n : int
        Scenarios asked for (the table may hold fewer, e.g. an unfinished sweep).
    table : dict of ndarray
        The results table: column name to values, one row per (scenario, case, controller).
    bounds : dict, optional
        The certificate's bounds per case, reported beside the margins.

    Returns
    -------
    SweepAnalysis
        The statistics of the first ``n`` scenarios.
    """
    return SweepAnalysis(spec=spec, n=int(n), table=table, bounds=dict(bounds or {}))


#: Scenarios of the report's section (``make report``; 8 with the quick settings).
REPORT_SCENARIOS = 24


def report_section(study: Any) -> list[Any]:
    """The report's robustness section: a small sweep of the default scenario file with the study's gains.

    Parameters
    ----------
    study : DesignStudy
        The report's study (its robot and gains are used; the plant's uncertainty is the
        default scenario file's, around the lab plant).

    Returns
    -------
    list of Block
        Heading, paragraphs, tables and figures of the section.
    """
    from ..tables import Figure, Heading, Paragraph
    from .runner import run_sweep
    from .scenarios import SWEEP_DEFAULT_FILE, load_scenarios

    n = 8 if study.settings.quick else REPORT_SCENARIOS
    spec = load_scenarios(SWEEP_DEFAULT_FILE).replace(gains=study.gains)
    run = run_sweep(spec, n, None, chunk=n, workers=1, robot=study.params)
    a = analyse(spec, n, run.table, run.bounds)
    out: list[Any] = [Paragraph(
        f"The comparison repeated over {n} scenarios of the default scenario file (configs/{SWEEP_DEFAULT_FILE.name}): "
        f"the lab plant with its payload, masses, rotor inertia and friction drawn over the mismatch model's ranges, "
        f"the velocity filter's cut-off, a 2 % error on each gain and a random encoder offset; every controller runs "
        f"on the same scenarios (paired), after a hold of {spec.lead_in:g} s. N is kept small for the report's time; "
        f"`delta-ctrl sweep --n 2000` gives the intervals the README quotes.")]
    for case in spec.cases:
        out += [Heading(f"Case {case}"), a.quantile_table(case), a.paired_table(case),
                Paragraph(a.ranking_sentence(case) + " " + a.margin_sentence(case)),
                Paragraph(a.sensitivity_sentence(case))]
    out += [Figure(a.plot_distributions, "Empirical distribution of the RMSE of each controller over the scenarios "
                                         "(dots: the 5, 50 and 95 % quantiles)."),
            Figure(a.plot_paired, "Paired differences RMSE(NPD+SMC) - RMSE(other) per scenario; the vertical line "
                                  "and band are the mean and its 95 % interval."),
            Figure(a.plot_margin, "RMSE of each scenario against its margin of the certificate's inequality (15)."),
            Figure(a.plot_sensitivity, "Spearman rank correlation of the RMSE with each varied parameter.")]
    return out
