"""Figures of the workbench, in one matplotlib style.

Organisation: the style helpers first (:func:`style`, :func:`new_figure`,
:func:`limit_line`, :func:`save_figure`, :func:`figure_svg`), then one function per figure. Analysis modules
never import matplotlib; their result objects' ``.plot()`` delegates here.

Figures
-------
- :func:`plot_trajectories`: for each time law, the path speed, the acceleration
  (tangential and norm), the joint speeds and the torques against their limits.
- :func:`plot_tracking_errors`: x, y and z tracking errors of several controllers
  (the paper's Figs. 3-5 and 9-11).
- :func:`plot_torques`: the joint torques of several controllers (Figs. 6-8, 12-14).
- :func:`plot_simulation`: both of the above in one figure (``SimResult.plot``).
- :func:`plot_paths_3d`: desired and actual plate paths in 3D (Fig. 2).
- :func:`plot_gain_curves`: the nonlinear gains K_p(q~) of (13) and K_d(q~dot) of (14).
- :func:`plot_margins`: the margins of the theorem's conditions (15)-(17) against the
  joint speed bound V_m (the certificate's envelope), one curve per case.
- :func:`plot_loop`: Bode and Nyquist plots of the sampled-data joint loops.
- :func:`plot_poles`: closed-loop poles along a trajectory (z-plane, spectral radius, damping).
- :func:`plot_tuning_convergence`: the tuner's best feasible objective against evaluations.
- :func:`plot_tuning_front`: RMSE against the relative margin of (15) over the candidates
  the tuner evaluated (the trade-off between tracking and certification).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.pyplot as plt

from .fileio import atomic_write

__all__ = [
    "STYLE",
    "LAW_COLORS",
    "CONTROLLER_COLORS",
    "style",
    "new_figure",
    "limit_line",
    "save_figure",
    "figure_svg",
    "plot_trajectories",
    "plot_tracking_errors",
    "plot_torques",
    "plot_simulation",
    "plot_paths_3d",
    "plot_gain_curves",
    "plot_margins",
    "plot_loop",
    "plot_poles",
    "plot_tuning_convergence",
    "plot_tuning_front",
]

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
#: One colour per controller of the comparison.
CONTROLLER_COLORS: dict[str, str] = {"npd": "#ff7f0e", "pd-smc": "#9467bd", "npd-smc": "#1f77b4"}


@contextmanager
def style() -> Iterator[None]:
    """Context manager applying :data:`STYLE` (``with style(): ...``).

    Only the keys of :data:`STYLE` are restored on exit, not every rcParam as
    ``plt.rc_context`` does: the first figure of a Jupyter session loads the inline
    backend, which switches interactive mode on; restoring all rcParams would switch it
    off again, and no later figure of the notebook would be displayed.

    Yields
    ------
    None
        Inside the block, figures are drawn with :data:`STYLE`.
    """
    saved = {k: matplotlib.rcParams[k] for k in STYLE}
    matplotlib.rcParams.update(STYLE)
    try:
        yield
    finally:
        matplotlib.rcParams.update(saved)


def new_figure(rows: int, cols: int = 1, *, width: float = 7.0, row_height: float = 1.8,
               sharex: bool = True) -> tuple[Any, Any]:
    """A figure with a grid of axes, sized for the report (width in inches).

    Parameters
    ----------
    rows : int
        Rows of axes.
    cols : int, optional
        Columns of axes.
    width : float, optional
        Figure width [in] (the report's text width by default).
    row_height : float, optional
        Height of each row [in].
    sharex : bool, optional
        Axes share the x axis (a time axis, typically).

    Returns
    -------
    tuple[Any, Any]
        The matplotlib figure and its array of axes, shape (rows, cols).
    """
    with style():
        fig, axes = plt.subplots(rows, cols, figsize=(width, row_height * rows), sharex=sharex,
                                 squeeze=False, constrained_layout=True)
    return fig, axes


def limit_line(ax: Any, value: float, *, symmetric: bool = False, label: str | None = "limit") -> None:
    """A dashed grey horizontal line at a limit (and at its negative if ``symmetric``).

    Parameters
    ----------
    ax : Any
        The matplotlib axes.
    value : float
        The limit, in the axes' unit.
    symmetric : bool, optional
        Also draw the line at -value.
    label : str, optional
        Legend label of the line (None: not in the legend).
    """
    if not value < float("inf"):
        return
    ax.axhline(value, color="0.4", ls=(0, (4, 3)), lw=0.9, label=label)
    if symmetric:
        ax.axhline(-value, color="0.4", ls=(0, (4, 3)), lw=0.9)


def save_figure(fig: Any, path: str | Path) -> Path:
    """Save ``fig`` atomically (temporary file, then rename); return the path.

    The format follows the suffix of ``path`` (png, pdf, svg, ...).

    Parameters
    ----------
    fig : Any
        The matplotlib figure.
    path : str | Path
        The file; its extension (.png, .svg, .pdf) chooses the format.

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.
    """
    target = Path(path)
    fmt = target.suffix.lstrip(".") or "png"
    with style():
        return atomic_write(target, lambda fh: fig.savefig(fh, format=fmt), binary=True)


def figure_svg(fig: Any, *, close: bool = True) -> str:
    """The figure as an SVG element (text, no XML prolog), for inlining in HTML.

    Text stays text (``svg.fonttype = "none"``): the file is small, and the labels can be
    searched in the HTML and in a PDF rendered from it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to render.
    close : bool
        Close the figure afterwards (default), freeing its memory.

    Returns
    -------
    str
        ``<svg ...>...</svg>``.
    """
    import io  # noqa: PLC0415

    buf = io.StringIO()
    with style():
        saved = matplotlib.rcParams["svg.fonttype"]
        matplotlib.rcParams["svg.fonttype"] = "none"
        try:
            fig.savefig(buf, format="svg")
        finally:
            matplotlib.rcParams["svg.fonttype"] = saved
    if close:
        plt.close(fig)
    text = buf.getvalue()
    return _spacing_accents(text[text.index("<svg"):])


#: Combining accents and the spacing characters that draw the same mark on their own.
_SPACING_ACCENTS: dict[str, str] = {
    "\u0300": "\u02cb", "\u0301": "\u02ca", "\u0302": "\u02c6", "\u0303": "\u02dc", "\u0304": "\u02c9",
    "\u0306": "\u02d8", "\u0307": "\u02d9", "\u0308": "\u00a8", "\u030a": "\u02da", "\u030c": "\u02c7",
}


def _spacing_accents(svg: str) -> str:
    """Mathtext's accents (``$\\tilde q$``, ``$\\dot x$``) as spacing characters.

    With text kept as text, matplotlib writes each accent as a combining character in a
    ``<tspan>`` of its own, placed above its base letter; with nothing to combine with, a
    PDF renderer draws it on a dotted circle. The spacing form of the same mark, at the
    same place, draws only the mark.
    """
    import re  # noqa: PLC0415

    marks = "".join(_SPACING_ACCENTS)

    def shift(m: re.Match[str]) -> str:
        # a combining mark is drawn left of its origin (over the base letter); its spacing
        # form right of it: move the origin back by about half the mark's em
        x, rest, size, tail, ch = float(m.group(1)), m.group(2), float(m.group(3)), m.group(4), m.group(5)
        return f'<tspan x="{x - 0.45 * size:.6g}"{rest}font-size: {size:g}px{tail}>{_SPACING_ACCENTS[ch]}</tspan>'

    svg = re.sub(r'<tspan x="([-\d.]+)"([^>]*?)font-size: ([\d.]+)px([^>]*)>([' + marks + r'])</tspan>', shift, svg)
    return svg.translate(str.maketrans(_SPACING_ACCENTS))


def fit_ylim(ax: Any, data: Sequence[Any], limits: Sequence[tuple[float, str]] = (), *, pad: float = 0.12,
             symmetric: bool = False) -> None:
    """Fit the y-range to ``data``; draw each limit inside it, and name those outside it.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    data : sequence of array_like
        The plotted values.
    limits : sequence of (float, str)
        Limit values with their label (e.g. ``(25.0, "limit")``); drawn dashed (at +-value if
        ``symmetric``) when within 1.5 x the data's range, else written in the corner
        ("limit +-25 off scale") so that the finding is not squeezed into a band.
    pad : float
        Fraction of the data's range added above and below.
    symmetric : bool
        Limits apply at + and - value.
    """
    import numpy as np  # noqa: PLC0415

    vals = np.concatenate([np.ravel(np.asarray(d, dtype=float)) for d in data])
    vals = vals[np.isfinite(vals)]
    lo, hi = (float(vals.min()), float(vals.max())) if vals.size else (0.0, 1.0)
    span = max(hi - lo, 1e-12)
    lo, hi = lo - pad * span, hi + pad * span
    off = []
    for value, label in limits:
        if not np.isfinite(value):
            continue
        inside = [v for v in ((value, -value) if symmetric else (value,)) if lo - 0.5 * span <= v <= hi + 0.5 * span]
        if inside:
            for v in inside:
                ax.axhline(v, color="0.35", ls=(0, (4, 3)), lw=0.9)
                lo, hi = min(lo, v - pad * span), max(hi, v + pad * span)
            ax.annotate(f"{label} {value:g}", xy=(1.0, inside[0]), xycoords=("axes fraction", "data"),
                        xytext=(-2, 2), textcoords="offset points", ha="right", va="bottom", fontsize=7, color="0.3")
        else:
            off.append(f"{label} {'±' if symmetric else ''}{value:g} off scale")
    ax.set_ylim(lo, hi)
    if off:
        ax.text(0.005, 0.97, "; ".join(off), transform=ax.transAxes, ha="left", va="top", fontsize=7, color="0.3")


def _legend_below(fig: Any, handles: Sequence[Any], ncol: int = 3) -> None:
    fig.legend(handles=list(handles), loc="outside lower center", ncol=ncol, frameon=False)


def plot_trajectories(trajectories: Sequence[Any], *, title: str | None = None) -> Any:
    """Speed, acceleration, joint speeds and torques of each trajectory against the limits.

    Colour is the time law; in the acceleration panel the thick line is the norm
    ``|xddot|`` and the thin one the tangential acceleration; in the joint panels the line
    style is the joint (solid 1, dashed 2, dotted 3). The legends sit below the axes; each
    y-range is fitted to the data, with a limit drawn where it is near the data and named
    "off scale" where it is far; the largest acceleration of each law is marked by a dot
    and given in the legend [m/s^2].

    Parameters
    ----------
    trajectories : sequence of Trajectory
        One or more (e.g. the three time laws of one case), overlaid, coloured by law.
    title : str, optional
        Figure title; the case and acceleration-limit kind when omitted.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (nothing is shown or saved).
    """
    import numpy as np  # noqa: PLC0415
    from matplotlib.lines import Line2D  # noqa: PLC0415

    fig, axes = new_figure(4, 1, row_height=1.55)
    ax_v, ax_a, ax_qd, ax_tau = axes[:, 0]
    handles = []
    with style():
        for tr in trajectories:
            col = LAW_COLORS.get(tr.law, "k")
            speed = np.linalg.norm(tr.xdot, axis=1)
            acc = np.linalg.norm(tr.xddot, axis=1)
            ax_v.plot(tr.t, speed, color=col)
            ax_a.plot(tr.t, acc, color=col, lw=1.6)
            ax_a.plot(tr.t, tr.sdd, color=col, lw=0.7, alpha=0.7)
            k = int(np.argmax(acc))
            ax_a.plot([tr.t[k]], [acc[k]], "o", color=col, ms=3.5)
            for i in range(3):
                ax_qd.plot(tr.t, tr.qd[:, i], color=col, ls=JOINT_STYLES[i], lw=0.9)
                ax_tau.plot(tr.t, tr.tau_ff[:, i], color=col, ls=JOINT_STYLES[i], lw=0.9)
            handles.append(Line2D([], [], color=col, marker="o", ms=3.5,
                                  label=f"{tr.law}: {tr.duration * 1e3:.1f} ms, " + r"peak $|\ddot x|$ " + f"{acc[k]:.1f}"))
        ref = trajectories[0]
        L = ref.limits
        fit_ylim(ax_v, [np.linalg.norm(t.xdot, axis=1) for t in trajectories], [(L.v_max, "v_max")])
        fit_ylim(ax_a, [np.concatenate([np.linalg.norm(t.xddot, axis=1), t.sdd]) for t in trajectories],
                 [(L.a_max, "a_max")], symmetric=True)
        fit_ylim(ax_qd, [t.qd for t in trajectories], [(L.joint_speed, "limit")], symmetric=True)
        fit_ylim(ax_tau, [t.tau_ff for t in trajectories], [(L.torque, "limit")], symmetric=True)
        ax_v.set_ylabel(r"speed $|\dot x|$" + "\n[m/s]")
        ax_a.set_ylabel("acceleration\n[m/s$^2$]")
        ax_qd.set_ylabel("joint speed\n[rad/s]")
        ax_tau.set_ylabel("feed-forward\ntorque [N m]")
        ax_tau.set_xlabel("time [s]")
        handles += [Line2D([], [], color="0.2", lw=1.6, label=r"$|\ddot x|$ (thick)"),
                    Line2D([], [], color="0.2", lw=0.7, label="tangential (thin)"),
                    Line2D([], [], color="0.35", ls=(0, (4, 3)), lw=0.9, label="limit"),
                    *[Line2D([], [], color="0.2", ls=JOINT_STYLES[i], lw=0.9, label=f"joint {i + 1}") for i in range(3)]]
        _legend_below(fig, handles, ncol=3)
        fig.suptitle(title or f"{ref.case or ref.path_name}: time laws, acceleration limit '{ref.accel_limit}'")
    return fig


def _label(res: Any) -> str:
    return f"{res.controller.title} ({res.controller.switch})" if res.controller.law != "npd" else res.controller.title


def _series_style(results: Sequence[Any], labels: Sequence[str] | None) -> list[tuple[str, str]]:
    """(colour, label) of each run: the controller's colour and name, or, when ``labels`` are
    given (runs of one controller with different gains), one colour per label."""
    if labels is None:
        return [(CONTROLLER_COLORS.get(r.controller.law, "k"), _label(r)) for r in results]
    if len(labels) != len(results):
        raise ValueError(f"{len(labels)} labels for {len(results)} runs")
    return [(f"C{k}", label) for k, label in enumerate(labels)]


def _plot_series(results: Sequence[Any], axes: Any, values: Any, ylabel: str,
                 limit: tuple[float, str] | None = None, legend: bool = True,
                 labels: Sequence[str] | None = None) -> None:
    from matplotlib.lines import Line2D  # noqa: PLC0415

    styles = _series_style(results, labels)
    with style():
        data = [values(res) for res in results]
        for (color, _), res, d in zip(styles, results, data):
            for i, ax in enumerate(axes):
                ax.plot(res.t, d[:, i], color=color, lw=0.8)
        for i, ax in enumerate(axes):
            ax.set_ylabel(ylabel.format(i=i + 1, axis="xyz"[i]))
            fit_ylim(ax, [d[:, i] for d in data], [limit] if limit else (), symmetric=True)
        axes[-1].set_xlabel("time [s]")
        if not legend:
            return
        _legend_below(axes[0].figure, [Line2D([], [], color=color, label=label) for color, label in styles])


def plot_tracking_errors(results: Sequence[Any], *, title: str | None = None,
                         labels: Sequence[str] | None = None) -> Any:
    """The x, y and z tracking errors x_d - x [mm] of several runs (the paper's Figs. 3-5, 9-11).

    Parameters
    ----------
    results : sequence of SimResult
        Typically NPD, PD-SMC and NPD-SMC on one case, overlaid.
    title : str, optional
        Figure title (default "Tracking errors").
    labels : sequence of str, optional
        One legend label per run, each drawn in its own colour (e.g. one controller with the
        paper's and the tuned gains); default: the controller's name and colour.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels (x, y, z), one line per run.

    Raises
    ------
    ValueError
        If ``labels`` and ``results`` differ in length.
    """
    fig, axes = new_figure(3, 1)
    _plot_series(results, axes[:, 0], lambda r: 1e3 * r.errors, "{axis} error\n[mm]", labels=labels)
    with style():
        fig.suptitle(title or "Tracking errors")
    return fig


def plot_torques(results: Sequence[Any], *, title: str | None = None, limit: float | None = None) -> Any:
    """The torques of joints 1-3 [N m] of several runs (the paper's Figs. 6-8, 12-14).

    Parameters
    ----------
    results : Sequence[Any]
        Runs (:class:`~delta_ctrl.simulate.SimResult`), one line each per panel.
    title : str, optional
        Figure title (default "Joint torques").
    limit : float, optional
        Torque limit [N m], drawn as dashed lines at +- limit.

    Returns
    -------
    Any
        The matplotlib figure, one panel per joint.
    """
    fig, axes = new_figure(3, 1)
    _plot_series(results, axes[:, 0], lambda r: r.tau, "joint {i} torque\n[N m]",
                 limit=(limit, "limit") if limit is not None else None)
    with style():
        fig.suptitle(title or "Joint torques")
    return fig


def plot_simulation(results: Sequence[Any], *, title: str | None = None) -> Any:
    """Tracking errors (x, y, z) and joint torques of one or more runs in one figure.

    Parameters
    ----------
    results : Sequence[Any]
        Runs (:class:`~delta_ctrl.simulate.SimResult`).
    title : str, optional
        Figure title (default "Closed-loop run").

    Returns
    -------
    Any
        The matplotlib figure: three error panels [mm], three torque panels [N m].
    """
    fig, axes = new_figure(6, 1, row_height=1.5)
    _plot_series(results, axes[:3, 0], lambda r: 1e3 * r.errors, "{axis} error [mm]")
    _plot_series(results, axes[3:, 0], lambda r: r.tau, r"$\tau_{i}$ [N m]", legend=False)
    with style():
        fig.suptitle(title or "Closed-loop run")
    return fig


def plot_paths_3d(results: Sequence[Any], *, title: str | None = None) -> Any:
    """Desired and actual plate paths in 3D [mm] (the paper's Fig. 2).

    Parameters
    ----------
    results : Sequence[Any]
        Runs (:class:`~delta_ctrl.simulate.SimResult`); the first one's desired path is drawn too.
    title : str, optional
        Figure title (default "Plate path: desired and actual").

    Returns
    -------
    Any
        The matplotlib figure (one 3D axes).
    """
    with style():
        fig = plt.figure(figsize=(6.4, 3.9), constrained_layout=True)
        ax = fig.add_subplot(projection="3d")
        ref = results[0]
        ax.plot(*(1e3 * ref.x_des.T), color="k", lw=2.0, label="desired")
        for res in results:
            ax.plot(*(1e3 * res.x.T), color=CONTROLLER_COLORS.get(res.controller.law, "C0"), lw=0.9,
                    label=_label(res))
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_zlabel("z [mm]")
        ax.legend(loc="upper left")
        fig.suptitle(title or "Plate path: desired and actual")
    return fig


def plot_gain_curves(gains: Any, *, e_max: float = 2.0, ed_max: float = 4.0) -> Any:
    """The nonlinear gains K_p(q~) of eq. (13) and K_d(q~dot) of eq. (14) over the error.

    The curves are evaluated by the same CasADi expressions the controllers use.

    Parameters
    ----------
    gains : Any
        The :class:`~delta_ctrl.gains.Gains`.
    e_max : float, optional
        Largest position error shown [rad].
    ed_max : float, optional
        Largest rate error shown [rad/s].

    Returns
    -------
    Any
        The matplotlib figure: K_p [N m/rad] and K_d [N m s/rad] against the error.
    """
    import numpy as np  # noqa: PLC0415

    from .controllers import evaluate  # noqa: PLC0415

    fig, axes = new_figure(1, 2, width=7.0, row_height=2.6, sharex=False)
    e = np.linspace(-e_max, e_max, 801)
    ed = np.linspace(-ed_max, ed_max, 801)
    with style():
        for ax, x, what, name, lo, hi, base, thr in (
            (axes[0, 0], e, "kp", r"$K_p(\tilde q)$ [N m/rad]", gains.kp_min, gains.kp_max, gains.kp0, gains.delta1),
            (axes[0, 1], ed, "kd", r"$K_d(\dot{\tilde q})$ [N m s/rad]", gains.kd_min, gains.kd_max, gains.kd0, gains.delta2),
        ):
            ax.plot(x, evaluate(what, gains, x), color="C0", label="K_p of eq. (13), K_d of eq. (14)")
            ax.axhline(base, color="C2", lw=0.8, ls="--", label="fixed gain (PD-SMC)")
            limit_line(ax, lo, label="clip at K_min, K_max")
            limit_line(ax, hi, label=None)
            ax.axvspan(-thr, thr, color="0.9", label="|error| <= delta (threshold)")
            ax.set_ylabel(name)
        _legend_below(fig, axes[0, 0].get_legend_handles_labels()[0], ncol=2)
        axes[0, 0].set_xlabel(r"$\tilde q$ [rad]")
        axes[0, 1].set_xlabel(r"$\dot{\tilde q}$ [rad/s]")
        fig.suptitle("Nonlinear gains (13)-(14): they grow as the error shrinks when alpha < 1")
    return fig


def plot_margins(curves: Mapping[str, Any], *, title: str | None = None) -> Any:
    """The margins lhs - rhs of (15), (16), (17) against V_m, one curve per case.

    A condition holds where its margin is above zero; the marker on each curve is the
    V_m of that case's trajectory, so the envelope (the largest certified V_m) is where
    the lowest curve crosses zero.

    Parameters
    ----------
    curves : mapping of str to MarginCurve
        Label (e.g. ``"case 1"``) to :class:`~delta_ctrl.certificate.MarginCurve`.
    title : str, optional
        Figure title (default names the inequalities).

    Returns
    -------
    matplotlib.figure.Figure
        One panel per inequality, margins [N m] against V_m [rad/s].
    """
    import numpy as np  # noqa: PLC0415

    fig, axes = new_figure(3, 1, row_height=1.9)
    with style():
        for k, (label, curve) in enumerate(curves.items()):
            col = f"C{k}"
            for ax, ineq in zip(axes[:, 0], ("15", "16", "17")):
                m = curve.margins[ineq]
                ax.plot(curve.V_m, m, color=col, label=label)
                ax.plot([curve.V_m_nominal], [np.interp(curve.V_m_nominal, curve.V_m, m)], "o", color=col,
                        ms=4, label=f"{label}: trajectory's V_m = {curve.V_m_nominal:.3g} rad/s")
                ax.set_ylabel(f"margin ({ineq})\n[{curve.units.get(ineq, '')}]")
        for ax in axes[:, 0]:
            ax.axhline(0.0, color="0.2", lw=0.9)
            lo, hi = ax.get_ylim()
            if lo < 0.0:
                ax.axhspan(lo, 0.0, color="#d62728", alpha=0.06)
            ax.set_ylim(lo, hi)
        fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncol=2)
        axes[-1, 0].set_xlabel("joint speed bound V_m [rad/s]")
        fig.suptitle(title or "Certificate margins lhs - rhs of (15)-(17) against V_m (fails below 0)")
    return fig


def plot_loop(omega: Any, responses: Sequence[Any], dt: float, *, title: str | None = None) -> Any:
    """Bode (magnitude, phase) and Nyquist plots of the joint loops of a sampled-data loop.

    Parameters
    ----------
    omega : array_like
        Frequencies [rad/s], up to the Nyquist frequency pi / dt.
    responses : sequence of array_like of complex
        L_i(exp(j omega dt)) of each joint loop (:func:`delta_ctrl.linear.joint_responses`).
    dt : float
        The control period [s] (marks the Nyquist frequency).
    title : str, optional
        Figure title (default says where the loops are broken).

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude [dB], phase [deg] and Nyquist panels, one curve per joint.
    """
    import numpy as np  # noqa: PLC0415

    with style():
        fig = plt.figure(figsize=(7.0, 5.2), constrained_layout=True)
        grid = fig.add_gridspec(2, 2)
        ax_m, ax_p, ax_n = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[1, 0]), fig.add_subplot(grid[:, 1])
        w = np.asarray(omega, dtype=float)
        for i, L in enumerate(responses):
            L = np.asarray(L)
            ls = JOINT_STYLES[i % len(JOINT_STYLES)]
            ax_m.semilogx(w, 20 * np.log10(np.abs(L)), ls=ls, color=f"C{i}", label=f"joint {i + 1}")
            ax_p.semilogx(w, np.degrees(np.unwrap(np.angle(L))), ls=ls, color=f"C{i}")
            ax_n.plot(L.real, L.imag, ls=ls, color=f"C{i}", label=f"joint {i + 1}")
            ax_n.plot(L.real, -L.imag, ls=ls, color=f"C{i}", alpha=0.35)
        for ax in (ax_m, ax_p):
            ax.axvline(np.pi / dt, color="0.4", lw=0.8, ls=":")
        ax_m.axhline(0.0, color="0.3", lw=0.8)
        ax_p.axhline(-180.0, color="0.3", lw=0.8)
        ax_m.set_ylabel("|L| [dB]")
        ax_p.set_ylabel("phase [deg]")
        ax_p.set_xlabel("frequency [rad/s] (dotted: Nyquist)")
        ax_m.legend(loc="lower left")
        th = np.linspace(0, 2 * np.pi, 200)
        ax_n.plot(np.cos(th), np.sin(th), color="0.6", lw=0.7)
        ax_n.plot([-1], [0], "x", color="#d62728", ms=7)
        ax_n.set_xlim(-2.5, 1.5)
        ax_n.set_ylim(-2.5, 2.5)
        ax_n.set_aspect("equal")
        ax_n.set_xlabel("Re L")
        ax_n.set_ylabel("Im L")
        ax_n.set_title("Nyquist (x: -1)")
        fig.suptitle(title or "Joint loops, broken at one joint's torque with the others closed")
    return fig


def plot_poles(trajectory: Sequence[Any], points: Sequence[Any] = (), *, title: str | None = None) -> Any:
    """Closed-loop poles along a trajectory: the z-plane, and spectral radius and damping over time.

    Parameters
    ----------
    trajectory : sequence of PointResult
        Points along the motion (:attr:`delta_ctrl.linear.LinearAnalysis.trajectory`).
    points : sequence of PointResult, optional
        Named points, drawn in the z-plane as crosses.
    title : str, optional
        Figure title (default "Poles of the sampled-data loop along the trajectory").

    Returns
    -------
    matplotlib.figure.Figure
        The z-plane with the unit circle, and spectral radius and least damping against time.
    """
    import numpy as np  # noqa: PLC0415

    with style():
        fig = plt.figure(figsize=(7.0, 4.2), constrained_layout=True)
        grid = fig.add_gridspec(2, 2)
        ax_z, ax_r, ax_d = fig.add_subplot(grid[:, 0]), fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, 1])
        th = np.linspace(0, 2 * np.pi, 300)
        ax_z.plot(np.cos(th), np.sin(th), color="0.5", lw=0.8)
        t = np.array([p.t for p in trajectory], dtype=float)
        if len(trajectory):
            z = np.concatenate([p.poles for p in trajectory])
            tt = np.concatenate([[p.t] * len(p.poles) for p in trajectory])
            sc = ax_z.scatter(z.real, z.imag, c=tt, s=9, cmap="viridis", label="along the trajectory", zorder=2)
            fig.colorbar(sc, ax=ax_z, label="t [s]", shrink=0.7)
        for p in points:
            ax_z.plot(p.poles.real, p.poles.imag, "+", color="#d62728", ms=6, mew=0.8, zorder=1)
        allz = np.concatenate([p.poles for p in (*trajectory, *points)]) if (len(trajectory) or len(points)) else None
        if allz is not None:  # zoom on the poles (they crowd near z = 1 at 1 kHz), the unit circle's arc kept
            lo = min(float(allz.real.min()), 0.0) - 0.05
            half = max(0.15, float(np.abs(allz.imag).max()) + 0.05, 0.5 * (1.05 - lo))
            ax_z.set_xlim(lo, 1.05)
            ax_z.set_ylim(-half, half)
        ax_z.set_aspect("equal")
        ax_z.set_xlabel("Re z")
        ax_z.set_ylabel("Im z")
        ax_z.set_title("closed-loop poles (+: named points)")
        ax_r.plot(t, [p.spectral_radius for p in trajectory], color="C0")
        ax_r.axhline(1.0, color="0.3", lw=0.8)
        ax_r.set_ylabel("spectral radius")
        ax_d.plot(t, [p.min_damping for p in trajectory], color="C1")
        ax_d.set_ylabel("least damping")
        ax_d.set_xlabel("t [s]")
        fig.suptitle(title or "Poles of the sampled-data loop along the trajectory")
    return fig


def _tuning_axes(results: Any, row_height: float) -> tuple[Mapping[str, Any], Any, Any]:
    """Labelled tuning runs (one run gets the label "") and a figure with one axes."""
    runs = results if isinstance(results, Mapping) else {"": results}
    fig, axes = new_figure(1, 1, row_height=row_height)
    return runs, fig, axes[0, 0]


def plot_tuning_convergence(results: Any, *, title: str | None = None) -> Any:
    """Best feasible search objective (mean RMSE, mm) against candidate evaluations.

    Parameters
    ----------
    results : TuningResult or mapping of str to TuningResult
        One run, or several labelled runs on the same axes.
    title : str, optional
        Axes title (default "Tuning: convergence").

    Returns
    -------
    matplotlib.figure.Figure
        The best objective so far [mm] against the number of candidates evaluated.
    """
    runs, fig, ax = _tuning_axes(results, 2.1)
    with style():
        for k, (label, res) in enumerate(runs.items()):
            it, best = res.convergence()
            ax.plot(it, 1e3 * best, color=f"C{k}", label=label or None)
        ax.set_yscale("log")
        ax.set_xlabel("candidate evaluations")
        ax.set_ylabel("best feasible\nmean RMSE [mm]")
        if any(runs):
            ax.legend()
        ax.set_title(title or "Tuning: convergence")
    return fig


def plot_tuning_front(results: Any, *, title: str | None = None) -> Any:
    """RMSE (mm, log) against the relative margin of (15) of every non-diverged candidate.

    Feasible candidates (torque within tau_max and, for a certified run, (15)-(17) met) are
    filled, infeasible ones hollow; the lower-right corner is the best certified tracking.

    Parameters
    ----------
    results : TuningResult or mapping of str to TuningResult
        One tuning, or several by label (one colour each).
    title : str, optional
        Axes title (default "Tuning: tracking against the margin of (15)").

    Returns
    -------
    matplotlib.figure.Figure
        One point per candidate: margin of (15) [%] against RMSE [mm, log].
    """
    runs, fig, ax = _tuning_axes(results, 2.5)
    with style():
        for k, (label, res) in enumerate(runs.items()):
            f = res.front()
            if not len(f["rmse"]):
                continue
            ok = f["feasible"]
            ax.scatter(100 * f["margin15"][ok], 1e3 * f["rmse"][ok], s=6, color=f"C{k}",
                       label=f"{label + ': ' if label else ''}feasible")
            ax.scatter(100 * f["margin15"][~ok], 1e3 * f["rmse"][~ok], s=6, facecolors="none",
                       edgecolors=f"C{k}", lw=0.5, alpha=0.6, label=f"{label + ': ' if label else ''}infeasible")
            if res.best is not None and res.best.margins is not None:
                ax.plot([100 * res.best.margins["15"]], [1e3 * res.best.summary["rmse"]], "*", ms=11,
                        color=f"C{k}", mec="k", label=f"{label + ': ' if label else ''}returned (verified)")
        ax.axvline(0.0, color="0.2", lw=0.9)
        lo, hi = ax.get_xlim()
        ax.axvspan(lo, 0.0, color="#d62728", alpha=0.06)
        ax.set_xlim(lo, hi)
        ax.set_yscale("log")
        ax.set_xlabel("relative margin of (15), (H - rhs) / rhs [%] (fails left of 0)")
        ax.set_ylabel("mean RMSE [mm]")
        fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, frameon=False, markerscale=2)
        ax.set_title(title or "Tuning: tracking against the margin of (15)")
    return fig
