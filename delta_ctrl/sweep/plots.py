"""Figures of a sweep (drawn from a :class:`~delta_ctrl.sweep.analysis.SweepAnalysis`).

- :func:`plot_distributions`: the empirical distribution (CDF) of the RMSE (34) per
  controller, one panel per case, quantiles 5/50/95 % marked;
- :func:`plot_paired`: histograms of the paired differences RMSE(NPD-SMC) - RMSE(other)
  per scenario, with the mean's confidence interval;
- :func:`plot_sensitivity`: Spearman's rank correlation of the RMSE with each varied
  parameter, bars per controller;
- :func:`plot_margin`: the RMSE against the scenario's margin of (15).

Each returns the matplotlib figure; nothing is shown or saved here.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.ticker import MaxNLocator

from ..controllers import LAW_TITLES

if TYPE_CHECKING:  # pragma: no cover
    from .analysis import SweepAnalysis

__all__ = ["plot_distributions", "plot_paired", "plot_sensitivity", "plot_margin"]


def _styled(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Draw with the package's figure style (:func:`delta_ctrl.plotting.style`)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from ..plotting import style

        with style():
            return fn(*args, **kwargs)

    return wrapper


def _figure(ncols: int, width: float = 3.6, height: float = 2.6, sharey: bool = False) -> tuple[Any, Any]:
    """One row of ``ncols`` axes, ``width`` inches each: two panels fill the report's column at
    their true font size."""
    from ..plotting import new_figure

    fig, axes = new_figure(1, ncols, width=width * ncols, row_height=height, sharex=False)
    if sharey:
        for ax in axes[0, 1:]:
            ax.sharey(axes[0, 0])
            ax.tick_params(labelleft=False)
    return fig, axes[0]


def _color(law: str) -> str:
    """The controller's colour in every figure of the package."""
    from ..plotting import CONTROLLER_COLORS

    return CONTROLLER_COLORS.get(law, "k")


def _legend_below(fig: Any, ax: Any, ncol: int = 3, markerscale: float = 1.0) -> None:
    """The legend of ``ax``'s curves below the axes, where it hides no data."""
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=ncol, frameon=False,
               markerscale=markerscale)


@_styled
def plot_distributions(a: "SweepAnalysis", metric: str = "rmse") -> Any:
    """Empirical CDF of ``metric`` [mm] per controller, one panel per case (diverged runs off the right edge).

    Parameters
    ----------
    a : SweepAnalysis
        The analysed sweep.
    metric : {"rmse", "max_error"}
        The error shown.

    Returns
    -------
    matplotlib.figure.Figure
        One panel per case.
    """
    fig, axes = _figure(len(a.spec.cases))
    for ax, case in zip(axes, a.spec.cases):
        for law in a.spec.controllers:
            e = np.sort(a.errors(metric, case, law)) * 1e3
            y = np.arange(1, len(e) + 1) / len(e)
            ax.step(e[np.isfinite(e)], y[np.isfinite(e)], where="post", color=_color(law), label=LAW_TITLES[law])
            q = [a.controller_stats(case, law)[metric][k]["value"] * 1e3 for k in ("q05", "q50", "q95")]
            ax.plot(q, [0.05, 0.5, 0.95], "o", color=_color(law), ms=4)
        ax.set_title(f"case {case}: {a.scenarios_done} scenarios")
        ax.set_xlabel(f"{'RMSE' if metric == 'rmse' else 'max error'} [mm]")
        ax.set_ylabel("share of scenarios")
    axes[0].plot([], [], "o", color="0.4", ms=4, label="5, 50, 95 % quantiles")
    _legend_below(fig, axes[0], ncol=4)
    return fig


@_styled
def plot_paired(a: "SweepAnalysis") -> Any:
    """Histograms of RMSE(NPD-SMC) - RMSE(other) [mm] per scenario, mean and its 95 % interval marked.

    Parameters
    ----------
    a : SweepAnalysis
        The analysed sweep.

    Returns
    -------
    Any
        The matplotlib figure, one panel per case.
    """
    others = [o for o in ("npd", "pd-smc") if o in a.spec.controllers]
    fig, axes = _figure(len(a.spec.cases))
    for ax, case in zip(axes, a.spec.cases):
        for o in others:
            x, y = a.errors("rmse", case, "npd-smc"), a.errors("rmse", case, o)
            ok = np.isfinite(x) & np.isfinite(y)
            d = (x[ok] - y[ok]) * 1e3
            color = _color(o)
            ax.hist(d, bins=min(40, max(8, len(d) // 2)), alpha=0.5, color=color,
                    label=f"NPD+SMC - {LAW_TITLES[o]}")
            p = a.paired(case, o)["mean"]
            ax.axvline(1e3 * p["value"], color=color, lw=1.5)
            if np.isfinite(p["ci"][0]) and np.isfinite(p["ci"][1]):
                ax.axvspan(1e3 * p["ci"][0], 1e3 * p["ci"][1], color=color, alpha=0.25)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(f"case {case}: paired difference per scenario")
        ax.set_xlabel("RMSE difference [mm] (< 0: NPD+SMC better)")
        ax.set_ylabel("scenarios")
    _legend_below(fig, axes[0], ncol=2)
    return fig


@_styled
def plot_sensitivity(a: "SweepAnalysis") -> Any:
    """Spearman's rank correlation of the RMSE with each varied parameter, per controller and case.

    Parameters
    ----------
    a : SweepAnalysis
        The analysed sweep.

    Returns
    -------
    Any
        The matplotlib figure, one panel per case, bars per parameter.
    """
    params = a.parameters
    fig, axes = _figure(len(a.spec.cases), width=3.6 if len(a.spec.cases) > 1 else 5.0,
                        height=1.0 + 0.2 * max(1, len(params)), sharey=True)
    width = 0.8 / len(a.spec.controllers)
    ypos = np.arange(len(params))
    for ax, case in zip(axes, a.spec.cases):
        for j, law in enumerate(a.spec.controllers):
            s = a.sensitivity(case, law)
            ax.barh(ypos + j * width, [s[p] for p in params], height=width, color=_color(law), label=LAW_TITLES[law])
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlim(-1, 1)
        ax.set_xlabel("Spearman correlation with the RMSE")
        ax.set_title(f"case {case}")
    axes[0].set_yticks(ypos + width * (len(a.spec.controllers) - 1) / 2, params, fontsize=7)
    axes[0].set_ylim(-0.5, len(params) - 0.2)
    _legend_below(fig, axes[0])
    return fig


@_styled
def plot_margin(a: "SweepAnalysis") -> Any:
    """The RMSE [mm] of each controller against the scenario's margin of (15) [N m].

    Parameters
    ----------
    a : SweepAnalysis
        The analysed sweep.

    Returns
    -------
    Any
        The matplotlib figure, one panel per case, a point per scenario.
    """
    fig, axes = _figure(len(a.spec.cases))
    for ax, case in zip(axes, a.spec.cases):
        ms = []
        for law in a.spec.controllers:
            m = a.column("margin15", case, law)
            e = a.errors("rmse", case, law) * 1e3
            ok = np.isfinite(e)
            ax.plot(m[ok], e[ok], ".", ms=4, alpha=0.7, color=_color(law), label=LAW_TITLES[law])
            ms.append(m[ok])
        note = _zero_or_note(ax, np.concatenate(ms) if ms else np.zeros(0))
        ax.xaxis.set_major_locator(MaxNLocator(5))
        ax.set_xlabel("margin of (15): H - right side [N m]" + note)
        ax.set_ylabel("RMSE [mm]")
        ax.set_title(f"case {case}")
    _legend_below(fig, axes[0], markerscale=2.5)
    return fig


def _zero_or_note(ax: Any, margins: Any) -> str:
    """Draw the line margin = 0 ((15) holds right of it) when it is near the data and return "";
    otherwise keep the x-range on the data and return a note for the axis label saying so."""
    m = np.asarray(margins, dtype=float)
    m = m[np.isfinite(m)]
    if not m.size:
        return ""
    lo, hi = float(m.min()), float(m.max())
    span = max(hi - lo, 1e-9)
    if lo - 0.5 * span <= 0.0 <= hi + 0.5 * span:
        ax.axvline(0.0, color="k", lw=0.8)
        return ""
    ax.set_xlim(lo - 0.1 * span, hi + 0.1 * span)
    return ("\n0, where (15) holds, is off scale to the right" if hi < 0 else
            "\n0 is off scale to the left: (15) holds in every scenario")
