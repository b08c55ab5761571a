"""The Lyapunov function (18) of the paper's proof, watched along a simulated run.

Along a run (errors of the paper, ``e = q~ = q_d - q``, ``s = q~dot + lambda q~``):

- ``V = 1/2 s^T M_n(q) s + int_0^e sigma^T K_p(sigma) dsigma``, eq. (18). K_p is diagonal
  with K_pi depending on sigma_i alone (eq. (11)), so the integral is path independent and
  equals ``sum_i P(e_i)`` with ``P(e) = int_0^|e| sigma K(sigma) dsigma``, in closed form for
  the piecewise gain (13) (:func:`kp_integral`): ``K(sigma) = clip(K_p0 max(sigma,
  delta1)^(alpha1 - 1), K_pmin, K_pmax)`` is constant or ``K_p0 sigma^(alpha1 - 1)`` between
  the breakpoints ``delta1`` and the points where the power reaches K_pmin or K_pmax, so each
  piece integrates to ``k (b^2 - a^2)/2`` or ``K_p0 (b^(alpha1+1) - a^(alpha1+1))/(alpha1+1)``.
  For PD-SMC (fixed gains) ``P(e) = K_p0 e^2 / 2``.
- ``Vdot`` by differences of V along the samples, and exactly from (19)-(21):
  ``Vdot = s^T [M_n (qdd_d - qdd + lambda q~dot)] + s^T C_n s + q~^T K_p(q~) q~dot`` with
  ``qdd`` the nominal plant's acceleration under the applied torque (P3, ``1/2 s^T Mdot s =
  s^T C s``, is used as the proof does; it holds exactly for this model's C).
- the proof's bound (25), term by term: ``Vdot <= Q + ||s|| (alpha beta2 + K_c V_m^2 +
  lambda beta2 V_m + K_G + l_d - H)`` with the quadratic part
  ``Q = s^T (-K_p q~ - K_d q~dot + C_n s) + q~^T K_p q~dot``; each term of the robust part is
  the bound of an actual quantity of (24) (``||M_n (qdd_d + lambda qd_d)|| <= alpha beta2``,
  ``||C_n qd|| <= K_c V_m^2``, ``||lambda M_n qd|| <= lambda beta2 V_m``, ``||G_n + d|| <=
  K_G + l_d``, ``s^T H sgn(s) >= H ||s||``), and (30) bounds Q. The monitor reports, per term,
  the largest ratio of the actual quantity to its bound: near 1 tight, far below loose,
  above 1 broken (then the proof's inequality does not hold on the run: sampled switching,
  friction, saturation, or a bound that is not one).

The control law's torque in the proof is the continuous-time law; the sampled loop holds
``tau_k`` over a period. The exact Vdot uses the applied (held) torque; the monitor also
reports where ``Vdot > bound (25)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ConfigError
from .gains import Gains
from .model import DeltaModel

__all__ = ["kp_integral", "LyapunovMonitor", "lyapunov_monitor", "TERMS"]

Arr = NDArray[np.float64]

#: The terms of (24)-(25): name -> (actual quantity, its bound), in the order of the table.
TERMS: tuple[str, ...] = ("alpha*beta2", "K_c*V_m^2", "lambda*beta2*V_m", "K_G+l_d", "H", "quadratic (30)")


def _kp(e: Arr, g: Gains, fixed: bool) -> Arr:
    if fixed:
        return np.full_like(e, g.kp0)
    raw = g.kp0 * np.power(np.maximum(np.abs(e), g.delta1), g.alpha1 - 1.0)
    return np.clip(raw, g.kp_min, g.kp_max)


def _kd(ed: Arr, g: Gains, fixed: bool) -> Arr:
    if fixed:
        return np.full_like(ed, g.kd0)
    raw = g.kd0 * np.power(np.maximum(np.abs(ed), g.delta2), g.alpha2 - 1.0)
    return np.clip(raw, g.kd_min, g.kd_max)


def kp_integral(e: ArrayLike, gains: Gains, *, fixed: bool = False) -> Arr:
    """``P(e) = int_0^e sigma K_p(sigma) dsigma`` elementwise, in closed form for the gain (13).

    Parameters
    ----------
    e : array_like
        Position errors [rad].
    gains : Gains
        The gains of (13) (K_p0, alpha1, delta1, K_pmin, K_pmax).
    fixed : bool
        PD-SMC's fixed gain K_p0 (then ``K_p0 e^2 / 2``).

    Returns
    -------
    ndarray
        [N m rad] (J), same shape as ``e``.
    """
    a = np.abs(np.asarray(e, dtype=float))
    g = gains
    if fixed:
        return 0.5 * g.kp0 * a * a
    # breakpoints where the power K_p0 s^(alpha1-1) meets K_pmin or K_pmax, beyond delta1
    pts = [g.delta1]
    if g.alpha1 != 1.0:
        for level in (g.kp_min, g.kp_max):
            # in logarithms: near alpha1 = 1 the corner lies beyond any float (no corner then)
            expo = math.log(level / g.kp0) / (g.alpha1 - 1.0)
            b = math.exp(expo) if expo < 700.0 else math.inf
            if math.isfinite(b) and b > g.delta1:
                pts.append(b)
    edges = [0.0] + sorted(pts) + [math.inf]
    out = np.zeros_like(a)
    for lo, hi in zip(edges[:-1], edges[1:]):
        top = np.minimum(a, hi)
        on = a > lo
        if not on.any():
            continue
        mid = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * lo + 1.0
        raw = g.kp0 * max(mid, g.delta1) ** (g.alpha1 - 1.0)
        if mid <= g.delta1 or raw <= g.kp_min or raw >= g.kp_max or g.alpha1 == 1.0:
            k = float(np.clip(g.kp0 * max(mid, g.delta1) ** (g.alpha1 - 1.0), g.kp_min, g.kp_max))
            piece = 0.5 * k * (top * top - lo * lo)
        else:
            p = g.alpha1 + 1.0
            piece = g.kp0 * (np.power(top, p) - lo**p) / p
        out += np.where(on, piece, 0.0)
    return out


@dataclass(frozen=True)
class LyapunovMonitor:
    """V of (18), its rate and the proof's bound (25), along one run (arrays over the samples)."""

    t: Arr
    """(N,) [s]."""
    V: Arr
    """(N,) V of (18) [J]."""
    V_dot_diff: Arr
    """(N,) dV/dt by central differences of V (one-sided at the ends) [W]."""
    V_dot_exact: Arr
    """(N,) dV/dt from (19)-(21) with the applied torque and the nominal plant [W]."""
    bound_25: Arr
    """(N,) the right side of (25) [W] (nan when the bounds are not given)."""
    actual: dict[str, Arr]
    """(N,) per term of :data:`TERMS`: the actual quantity of (24) (times ||s|| where the bound is)."""
    bounds: dict[str, Arr]
    """(N,) per term: its bound in (25) / (30)."""
    V_dot_step: Arr = field(default_factory=lambda: np.zeros(0))
    """(N-1,) the exact rate averaged over each period: (19)-(21) at t_k+ and at t_k+1- with the
    torque tau_k held over the period (compare with :meth:`forward_differences`)."""
    label: str = ""
    info: dict[str, Any] = field(default_factory=dict)

    def forward_differences(self) -> Arr:
        """Forward differences of V.

        Returns
        -------
        ndarray, shape (N-1,)
            ``(V_k+1 - V_k) / (t_k+1 - t_k)`` [W].
        """
        return np.diff(self.V) / np.diff(self.t)

    def ratios(self) -> dict[str, float]:
        """Per term, the largest ``actual / bound`` over the run (1 tight, << 1 loose, > 1 broken).

        For the quadratic part, whose both sides are signed, ``max 1 + (Q - bound (30)) / |bound (30)|``
        over the samples where the bound is not negligible (above 1e-3 of its largest magnitude).

        Returns
        -------
        dict of str to float
            Per term of :data:`TERMS` present in the run.
        """
        out = {}
        for name in TERMS:
            a, b = self.actual.get(name), self.bounds.get(name)
            if a is None or b is None:
                continue
            if name == "quadratic (30)":  # both sides are signed: max 1 + (Q - bound) / |bound|
                big = np.isfinite(b) & (np.abs(b) > 1e-3 * float(np.nanmax(np.abs(b)) or 1.0))
                out[name] = float(np.max(1.0 + (a[big] - b[big]) / np.abs(b[big]))) if big.any() else math.nan
                continue
            ok = np.isfinite(a) & np.isfinite(b) & (np.abs(b) > 1e-12 * max(1e-300, float(np.nanmax(np.abs(b)))))
            out[name] = float(np.max(a[ok] / b[ok])) if ok.any() else math.nan
        return out

    def broken_fraction(self, rate: str = "diff") -> float:
        """The fraction of samples where the rate exceeds the bound (25).

        Parameters
        ----------
        rate : {"diff", "exact"}
            ``"diff"``: the run's own rate (differences of V: the true plant, whatever it is);
            ``"exact"``: (19)-(21) with the nominal plant under the applied torque (d = 0).

        Returns
        -------
        float
            In [0, 1]; NaN without the bounds.
        """
        ok = np.isfinite(self.bound_25)
        v = self.V_dot_diff if rate == "diff" else self.V_dot_exact
        return float(np.mean(v[ok] > self.bound_25[ok])) if ok.any() else math.nan

    def rows(self) -> list[tuple[str, float, str]]:
        """The table's rows.

        Returns
        -------
        list of (str, float, str)
            ``(term, max actual/bound, reading)``: reading "broken" above 1, "tight" above 0.5,
            else "loose".
        """
        out = []
        for name, r in self.ratios().items():
            reading = "n/a" if not math.isfinite(r) else ("broken" if r > 1.0 + 1e-9 else
                                                          ("tight" if r > 0.5 else "loose"))
            out.append((name, r, reading))
        return out

    def table(self) -> Any:
        """The rows as a table.

        Returns
        -------
        Table
            :class:`~delta_ctrl.tables.Table` with the broken fractions and V's range as notes.
        """
        from .tables import Column, Table  # noqa: PLC0415

        notes = (f"dV/dt of the run (differences) > bound (25) at {100 * self.broken_fraction():.1f} % of the samples; "
                 f"(19)-(21) with the nominal plant (d = 0): {100 * self.broken_fraction('exact'):.1f} %",
                 f"max V = {float(np.max(self.V)):.4g} J, V at the end = {float(self.V[-1]):.4g} J")
        return Table((Column("term of (24)-(25)"), Column("max actual / bound", fmt=".3g"), Column("reading")),
                     tuple(self.rows()), title=f"Lyapunov function (18) along the run {self.label}".rstrip(),
                     notes=notes)

    def plot(self, ax: Any = None) -> Any:
        """V and Vdot (differences, exact) against the bound (25).

        Parameters
        ----------
        ax : sequence of two matplotlib Axes, optional
            Where to draw (default: a new figure).

        Returns
        -------
        matplotlib.figure.Figure
            The figure holding the two panels.
        """
        from .plotting import new_figure, style  # noqa: PLC0415

        if ax is None:
            fig, grid = new_figure(2, 1, width=7.0, row_height=2.2)
            axes = grid[:, 0]
        else:
            axes = ax
            fig = axes[0].figure
        with style():
            axes[0].plot(self.t, self.V, lw=1, color="C0")
            axes[0].set_ylabel("V (18) [J]")
            axes[1].plot(self.t, self.V_dot_diff, lw=1, color="C0", label="dV/dt, differences of V along the run")
            axes[1].plot(self.t, self.V_dot_exact, lw=1, ls="--", color="C1", label="dV/dt, exact (19)-(21)")
            if np.isfinite(self.bound_25).any():
                axes[1].plot(self.t, self.bound_25, lw=1.4, color="C2", label="the proof's bound (25)")
            axes[1].set_ylabel("dV/dt [W]")
            axes[1].set_xlabel("t [s]")
            if ax is None:
                fig.legend(*axes[1].get_legend_handles_labels(), loc="outside lower center", ncol=3, frameon=False)
            else:
                axes[1].legend(fontsize=8)
            axes[0].set_title(f"Lyapunov function along the run {self.label}".rstrip())
        return fig


def lyapunov_monitor(
    model: DeltaModel,
    gains: Gains,
    t: ArrayLike,
    q: ArrayLike,
    qd: ArrayLike,
    tau: ArrayLike,
    q_des: ArrayLike,
    qd_des: ArrayLike,
    qdd_des: ArrayLike,
    *,
    law: str = "npd-smc",
    bound_values: Mapping[str, float] | None = None,
    label: str = "",
) -> LyapunovMonitor:
    """V of (18), its rate by differences and exactly, and the bound (25) along a run.

    Parameters
    ----------
    model : DeltaModel
        The nominal model (M_n, C_n, G_n).
    gains : Gains
        The run's gains (K_p, K_d laws (13)-(14), lambda and H of (10)).
    t : array_like, shape (N,)
        Sample times [s].
    q, qd, tau : array_like, shape (N, 3)
        The run's joint angles, rates and applied torques (held over each period).
    q_des, qd_des, qdd_des : array_like, shape (N, 3)
        The reference at the same times.
    law : {"npd", "pd-smc", "npd-smc"}
        The law of the run (PD-SMC's gains are fixed; NPD has no H term).
    bound_values : mapping, optional
        beta2, K_c, K_G, V_m, alpha, l_d, mu (e.g. :meth:`Bounds.values`) for (25); without
        them only V and Vdot are computed.
    label : str
        Name of the run, shown in the figure and the tables.

    Returns
    -------
    LyapunovMonitor
        V, its rates and the terms of (24)-(25) at each sample.

    Raises
    ------
    ConfigError
        On arrays of mismatched shapes.
    """
    T = np.asarray(t, dtype=float)
    arrs = [np.asarray(a, dtype=float) for a in (q, qd, tau, q_des, qd_des, qdd_des)]
    n = len(T)
    for a in arrs:
        if a.shape != (n, 3):
            raise ConfigError(f"every series must have shape ({n}, 3), got {a.shape}")
    Q, QD, TAU, QDES, QDDES, QDDDES = arrs
    g = gains
    fixed = law == "pd-smc"
    lam = g.lam
    e = QDES - Q
    ed = QDDES - QD
    s = ed + lam * e
    M = model.batch("mass_matrix", Q, check=False)
    C = model.batch("coriolis_matrix", Q, QD, check=False)
    G = model.batch("gravity", Q, check=False)
    V = 0.5 * np.einsum("ni,nij,nj->n", s, M, s) + kp_integral(e, g, fixed=fixed).sum(axis=1)
    V_dot_diff = np.gradient(V, T)

    def rate(tau_: Arr, sel: slice) -> Arr:
        """(19)-(21) at the samples ``sel`` with the torques ``tau_`` (the nominal plant's qdd)."""
        M_, C_, G_, s_, e_, ed_ = M[sel], C[sel], G[sel], s[sel], e[sel], ed[sel]
        qdd = np.linalg.solve(M_, (tau_ - np.einsum("nij,nj->ni", C_, QD[sel]) - G_)[:, :, None])[:, :, 0]
        return (np.einsum("ni,nij,nj->n", s_, M_, QDDDES[sel] - qdd + lam * ed_)
                + np.einsum("ni,nij,nj->n", s_, C_, s_) + np.sum(e_ * _kp(e_, g, fixed) * ed_, axis=1))

    V_dot_exact = rate(TAU, slice(None))
    V_dot_step = 0.5 * (V_dot_exact[:-1] + rate(TAU[:-1], slice(1, None)))
    Kp = _kp(e, g, fixed)
    ns = np.linalg.norm(s, axis=1)
    actual: dict[str, Arr] = {
        "alpha*beta2": ns * np.linalg.norm(np.einsum("nij,nj->ni", M, QDDDES + lam * QDDES), axis=1),
        "K_c*V_m^2": ns * np.linalg.norm(np.einsum("nij,nj->ni", C, QD), axis=1),
        "lambda*beta2*V_m": ns * np.linalg.norm(lam * np.einsum("nij,nj->ni", M, QD), axis=1),
        "K_G+l_d": ns * np.linalg.norm(G, axis=1),
    }
    Kd = _kd(ed, g, fixed)
    quad = np.einsum("ni,ni->n", s, -Kp * e - Kd * ed + np.einsum("nij,nj->ni", C, s)) + np.sum(e * Kp * ed, axis=1)
    bounds: dict[str, Arr] = {}
    bound_25 = np.full(n, np.nan)
    if bound_values is not None:
        b = bound_values
        bounds = {
            "alpha*beta2": ns * b["alpha"] * b["beta2"],
            "K_c*V_m^2": ns * b["K_c"] * b["V_m"] ** 2,
            "lambda*beta2*V_m": ns * lam * b["beta2"] * b["V_m"],
            "K_G+l_d": ns * (b["K_G"] + b["l_d"]),
        }
        h = 0.0 if law == "npd" else g.h
        if h > 0:  # s^T H sgn(s) = H ||s||_1 >= H ||s||: the proof's -H ||s|| is an upper bound of -s^T H sgn(s)
            actual["H"] = h * ns
            bounds["H"] = h * np.abs(s).sum(axis=1)
        mu = b["mu"]
        kpmin = g.kp0 if fixed else g.kp_min
        kdmin, kdmax = (g.kd0, g.kd0) if fixed else (g.kd_min, g.kd_max)
        q30 = ((-lam * kpmin + 0.5 * lam * kdmax + lam * mu + lam**2 * mu) * np.sum(e * e, axis=1)
               + (-kdmin + 0.5 * lam * kdmax + lam * mu + mu) * np.sum(ed * ed, axis=1))
        # the quadratic part against its bound (30): reported as (Q - q30) relative to |q30|
        actual["quadratic (30)"] = quad
        bounds["quadratic (30)"] = q30
        robust = ns * (b["alpha"] * b["beta2"] + b["K_c"] * b["V_m"] ** 2 + lam * b["beta2"] * b["V_m"]
                       + b["K_G"] + b["l_d"] - h)
        bound_25 = quad + robust
    return LyapunovMonitor(T, V, V_dot_diff, V_dot_exact, bound_25, actual, bounds, V_dot_step, label,
                           {"law": law, "dt": float(T[1] - T[0]) if n > 1 else math.nan})


def reference_at(t_ref: ArrayLike, values: ArrayLike, t: ArrayLike) -> Arr:
    """Reference samples (N_ref, 3) at the times ``t`` of a run on the same grid: before the
    reference starts the value of a hold (zero rates), after it ends its last sample.

    Parameters
    ----------
    t_ref : array_like, shape (N_ref,)
        The reference's uniform times [s].
    values : array_like, shape (N_ref, 3)
        Its rates or accelerations.
    t : array_like, shape (N,)
        The run's times [s] (the same step; a lead-in gives negative times).
    """
    tr = np.asarray(t_ref, dtype=float)
    v = np.asarray(values, dtype=float)
    tt = np.asarray(t, dtype=float)
    dt = float(tr[1] - tr[0])
    k = np.rint((tt - tr[0]) / dt).astype(int)
    out = v[np.clip(k, 0, len(tr) - 1)].copy()
    out[k < 0] = 0.0
    return out


def report_section(study: Any) -> list[Any]:
    """The report's section: V of (18), its rate and the bound (25) along each case's NPD-SMC run.

    Uses the first encoder realisation of NPD-SMC from the study's comparison (the plant of
    the comparison, with its friction, sensors and saturation) and the case's sampled bounds;
    about 0.1 s per case besides the figure.
    """
    from .tables import Figure, Heading, Paragraph  # noqa: PLC0415

    out: list[Any] = [Paragraph(
        "The proof of the theorem (section 3.2) rests on V of (18) and the chain of inequalities (24)-(25). "
        "Along each case's NPD-SMC run (the comparison's plant) V is evaluated with the integral of (18) in closed "
        "form, its rate by differences and exactly by (19)-(21), and each term of (24) against the bound (25) "
        "puts on it (with the case's sampled bounds): a ratio near 1 is tight, far below 1 loose, above 1 broken. "
        "H: the proof bounds s^T H sgn(s) = H ||s||_1 from below by H ||s||.")]
    for c, cs in study.cases.items():
        law = "npd-smc"
        runs = cs.comparison.runs.get(law)
        if not runs:
            continue
        res = runs[0]
        traj = cs.trajectories[cs.comparison.time_law]
        qd = reference_at(traj.t, traj.qd, res.t)
        qdd = reference_at(traj.t, traj.qdd, res.t)
        mon = res.lyapunov(study.model, qd, qdd, bound_values=cs.certificate.bounds.values())
        out.append(Heading(f"Case {c}"))
        out.append(mon.table())
        out.append(Figure(lambda mon=mon: mon.plot(),
                          f"Case {c}: V of (18) along the NPD-SMC run, and its rate by differences, by (19)-(21) "
                          "and the proof's bound (25)."))
    return out
