"""Figures of the workbench, in one matplotlib style.

Organisation: the style helpers first (:func:`style`, :func:`new_figure`,
:func:`limit_line`, :func:`save_figure`), then one function per figure. Analysis modules
never import matplotlib; their result objects' ``.plot()`` delegates here.

Figures
-------
- :func:`plot_trajectories`: for each time law, the path speed, the acceleration
  (tangential and norm), the joint speeds and the torques against their limits.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

if not os.environ.get("DISPLAY") and not os.environ.get("MPLBACKEND"):
    matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .fileio import atomic_write  # noqa: E402

__all__ = ["STYLE", "LAW_COLORS", "style", "new_figure", "limit_line", "save_figure", "plot_trajectories"]

#: The rcParams every figure of the package uses.
STYLE: dict[str, Any] = {
    "figure.dpi": 110,
    "savefig.dpi": 150,
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.linewidth": 1.4,
    "axes.spines.top": False,
    "axes.spines.right": False,
}

#: One colour per time law, and per joint.
LAW_COLORS: dict[str, str] = {"paper": "#1f77b4", "optimal": "#d62728", "optimal-jerk": "#2ca02c"}
JOINT_STYLES: tuple[str, str, str] = ("-", "--", ":")


def style() -> Any:
    """Context manager applying :data:`STYLE` (``with style(): ...``)."""
    return plt.rc_context(STYLE)


def new_figure(rows: int, cols: int = 1, *, width: float = 7.0, row_height: float = 1.8,
               sharex: bool = True) -> tuple[Any, Any]:
    """A figure with a grid of axes, sized for the report (width in inches)."""
    with style():
        fig, axes = plt.subplots(rows, cols, figsize=(width, row_height * rows), sharex=sharex,
                                 squeeze=False, constrained_layout=True)
    return fig, axes


def limit_line(ax: Any, value: float, *, symmetric: bool = False, label: str | None = "limit") -> None:
    """A dashed grey horizontal line at a limit (and at its negative if ``symmetric``)."""
    if not value < float("inf"):
        return
    ax.axhline(value, color="0.4", ls=(0, (4, 3)), lw=0.9, label=label)
    if symmetric:
        ax.axhline(-value, color="0.4", ls=(0, (4, 3)), lw=0.9)


def save_figure(fig: Any, path: str | Path) -> Path:
    """Save ``fig`` atomically (temporary file, then rename); return the path.

    The format follows the suffix of ``path`` (png, pdf, svg, ...).
    """
    target = Path(path)
    fmt = target.suffix.lstrip(".") or "png"
    with style():
        return atomic_write(target, lambda fh: fig.savefig(fh, format=fmt), binary=True)


def plot_trajectories(trajectories: Sequence[Any], *, title: str | None = None) -> Any:
    """Speed, acceleration, joint speed and torque of each trajectory against the limits.

    Parameters
    ----------
    trajectories : sequence of Trajectory
        One or more (e.g. the three time laws of one case), overlaid, coloured by law.
    title : str, optional
        Figure title; the case and acceleration-limit kind when omitted.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import numpy as np  # noqa: PLC0415

    fig, axes = new_figure(4, 1)
    ax_v, ax_a, ax_qd, ax_tau = axes[:, 0]
    with style():
        for tr in trajectories:
            col = LAW_COLORS.get(tr.law, "k")
            lab = f"{tr.law} ({tr.duration * 1e3:.1f} ms)"
            ax_v.plot(tr.t, np.linalg.norm(tr.xd, axis=1), color=col, label=lab)
            ax_a.plot(tr.t, np.linalg.norm(tr.xdd, axis=1), color=col, label=f"{tr.law}: norm")
            ax_a.plot(tr.t, tr.sdd, color=col, lw=0.8, alpha=0.6, label=f"{tr.law}: tangential")
            for i in range(3):
                ax_qd.plot(tr.t, tr.qd[:, i], color=col, ls=JOINT_STYLES[i], lw=1.0,
                           label=f"{tr.law}: joint {i + 1}" if len(trajectories) == 1 else None)
                ax_tau.plot(tr.t, tr.tau[:, i], color=col, ls=JOINT_STYLES[i], lw=1.0,
                            label=f"joint {i + 1}" if tr is trajectories[0] else None)
        ref = trajectories[0]
        L = ref.limits
        if max(np.max(np.linalg.norm(t.xd, axis=1)) for t in trajectories) > 0.5 * L.v_max:
            limit_line(ax_v, L.v_max)
        limit_line(ax_a, L.a_max, symmetric=True, label=f"a_max ({ref.accel_limit})")
        limit_line(ax_qd, L.joint_speed, symmetric=True)
        limit_line(ax_tau, L.torque, symmetric=True)
        ax_v.set_ylabel("speed |ẋ| [m/s]")
        ax_a.set_ylabel("accel. [m/s²]")
        ax_qd.set_ylabel("joint speed [rad/s]")
        ax_tau.set_ylabel("torque [N m]")
        ax_tau.set_xlabel("time [s]")
        for ax in axes[:, 0]:
            ax.legend(loc="upper right", ncol=3)
        fig.suptitle(title or f"{ref.case or ref.path_name}: time laws, acceleration limit '{ref.accel_limit}' "
                     f"(v_max {L.v_max:g} m/s not shown unless approached)")
    return fig
