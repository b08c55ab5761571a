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

from typing import TYPE_CHECKING, Any

import numpy as np

from ..controllers import LAW_TITLES

if TYPE_CHECKING:  # pragma: no cover
    from .analysis import SweepAnalysis

__all__ = ["plot_distributions", "plot_paired", "plot_sensitivity", "plot_margin"]


def _figure(ncols: int, width: float = 4.6, height: float = 3.4) -> tuple[Any, Any]:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, ncols, figsize=(width * ncols, height), squeeze=False, constrained_layout=True)
    return fig, axes[0]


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
            line, = ax.step(e[np.isfinite(e)], y[np.isfinite(e)], where="post", label=LAW_TITLES[law])
            q = [a.controller_stats(case, law)[metric][k]["value"] * 1e3 for k in ("q05", "q50", "q95")]
            ax.plot(q, [0.05, 0.5, 0.95], "o", color=line.get_color(), ms=4)
        ax.set_title(f"case {case}: {a.scenarios_done} scenarios")
        ax.set_xlabel(f"{'RMSE' if metric == 'rmse' else 'max error'} [mm]")
        ax.set_ylabel("share of scenarios")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    return fig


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
            h = ax.hist(d, bins=40, alpha=0.5, label=f"NPD+SMC - {LAW_TITLES[o]}")
            p = a.paired(case, o)["mean"]
            color = h[2][0].get_facecolor() if len(h[2]) else None
            ax.axvline(1e3 * p["value"], color=color, lw=1.5)
            ax.axvspan(1e3 * p["ci"][0], 1e3 * p["ci"][1], color=color, alpha=0.25)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(f"case {case}: paired difference per scenario")
        ax.set_xlabel("RMSE difference [mm] (< 0: NPD+SMC better)")
        ax.set_ylabel("scenarios")
        ax.legend(fontsize=8)
    return fig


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
    fig, axes = _figure(len(a.spec.cases), width=5.2, height=0.9 + 0.28 * max(1, len(params)))
    width = 0.8 / len(a.spec.controllers)
    for ax, case in zip(axes, a.spec.cases):
        ypos = np.arange(len(params))
        for j, law in enumerate(a.spec.controllers):
            s = a.sensitivity(case, law)
            ax.barh(ypos + j * width, [s[p] for p in params], height=width, label=LAW_TITLES[law])
        ax.set_yticks(ypos + width * (len(a.spec.controllers) - 1) / 2, params, fontsize=7)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlim(-1, 1)
        ax.set_xlabel("Spearman rank correlation with the RMSE")
        ax.set_title(f"case {case}")
        ax.legend(fontsize=7)
    return fig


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
        for law in a.spec.controllers:
            m = a.column("margin15", case, law)
            e = a.errors("rmse", case, law) * 1e3
            ok = np.isfinite(e)
            ax.plot(m[ok], e[ok], ".", ms=3, alpha=0.6, label=LAW_TITLES[law])
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_xlabel("margin of (15): H - right side [N m]")
        ax.set_ylabel("RMSE [mm]")
        ax.set_title(f"case {case}")
        ax.legend(fontsize=8)
    return fig
