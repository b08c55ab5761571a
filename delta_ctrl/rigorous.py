"""Certified enclosures of the theorem's constants: interval branch-and-bound over the CasADi graph.

The sampled bounds of :mod:`delta_ctrl.bounds` are estimates from below of a maximum (from
above of the minimum beta_1): a point between the samples may exceed them. Here each bound
of properties P1-P2 (eq. (4), (5)) and of the theorem (mu, l_d of (8)) is enclosed by a
branch-and-bound whose box bounds come from :mod:`delta_ctrl.interval` (outward-rounded
interval arithmetic over the model's own SX Functions, mean-value form with CasADi's exact
Jacobians):

- the workspace is covered exactly by boxes of its own coordinates: polar
  ``(r, theta, z)`` for the cylinder (``x = r cos theta``, ``y = r sin theta``), the box
  itself for box regions, joint angles for a joint box;
- ``beta_1 = min lambda_min(M)``, ``beta_2 = max lambda_max(M)``: on a box, M lies in the
  symmetric interval matrix ``[M_c - D, M_c + D]`` (entrywise enclosure); by Weyl's
  inequality (the Rohn-type bound for symmetric interval matrices)
  ``lambda_k(M) in [lambda_k(M_c) - rho(D), lambda_k(M_c) + rho(D)]`` with ``rho(D) <=
  ||D||_inf`` (D >= 0, Gershgorin), plus the error of LAPACK's symmetric eigensolver,
  bounded by ``64 n eps ||M_c||_F``;
- ``K_c = max ||C(q, v)||_2`` over the workspace and unit v. C is linear in qd:
  ``C(q, v) = sum_m v_m C_m(q)``, and each ``C_m`` is enclosed over a box of the workspace
  coordinates u as one expression through the inverse kinematics by the second-order
  form of :class:`~delta_ctrl.affine.MeanValueAffine` (the plain interval C, even through
  the velocity relation, had no finite bound: the q and x dependences cancel, which boxes
  of (q, x) forget). v runs over three faces of the cube (``||C(q, -v)|| = ||C(q, v)||``);
  a rectangle of a face, projected from the origin onto the plane ``k . n = 1`` (n its
  centre direction), is a quadrilateral whose cone holds every direction of the rectangle
  scaled by ``v . n <= 1``, and ``||C(q, k)||`` is convex in k, so the maximum over the
  rectangle is at most the largest over the four projected corners; likewise the linear
  part in the noise symbols is maximal at a vertex of their cube. The stated norm bound:
  ``||A + E||_2 <= ||A||_2 + ||E||_2`` for the error matrix, ``||A||_2`` from the
  eigenvalues of the computed ``A^T A`` with the rounding of the product and the
  eigensolver's error (``64 n eps ||S||_F``) added;
- ``mu = K_c V_m`` exactly (``||C(q, qd)|| = ||qd|| ||C(q, qd/||qd||)||``), so its
  enclosure is the enclosure of K_c times V_m;
- ``K_G = max ||G||``: the largest norm over the interval vector, ``sqrt(sum_i max(lo_i^2,
  hi_i^2))``;
- ``l_d = max ||d||`` of eq. (8), d of eq. (3) (:meth:`RigorousEngine.disturbance_bound`): in
  Codourey's model (M, C, G linear in the lumped masses, ``M = m_nt S + I_b 1``, checked on
  the SX graphs) ``d = Phi tau + (1 - Phi) w_f + kappa M_t^-1 (G_1 + C_1 qd) + (dm_g - m_g,t Phi) G_3``
  with ``Phi = Delta M M_t^-1`` a function of S and ``kappa = m_t I_0 - m_0 I_t``, so that the
  gravity and Coriolis mismatches nearly cancel; the terms are bounded from the certified
  beta1, beta2, K_c and the norms of the unit-mass gravity vectors, the torque term (most of
  l_d) by a branch-and-bound over the workspace at the dominant corner of the masses, and
  their sum is maximised over the box of link masses by an interval branch-and-bound;
- alpha of (9) is not a workspace bound: it is the trajectory's, and between the samples
  it is bounded from the time law's derivative limits (:func:`alpha_between_samples`).

Branch-and-bound (:func:`branch_and_bound`): the boxes whose upper bound keeps the gap
open are split in two along the variable with the largest contribution ``|J_ij| w_j`` to
the mean-value enclosure (the widest contribution); box centres are evaluated exactly and
raise the best point value; a box whose upper bound is at most ``best (1 + tol)`` is
retired (this also prunes every box below the best sampled value). It stops when every box
is retired (the certified value is then within ``tol`` of a value attained at a point) or
at a box budget, and reports the gap reached either way. The certified value is the
largest upper bound of all boxes: an enclosure of the maximum, not an estimate.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .bounds import Bound, Bounds, BoundsEngine
from .errors import ConfigError, WorkspaceError
from .affine import AffineResult, MeanValueAffine
from .interval import IntervalFunction, MeanValueForm
from .model import DeltaModel
from .tables import Column, Table
from .workspace import CylinderRegion, JointBoxRegion, Workspace

__all__ = [
    "DEFAULT_TOLERANCE",
    "DEFAULT_MAX_BOXES",
    "MAX_BOXES_LIMIT",
    "RigorousBound",
    "RigorousBounds",
    "RigorousEngine",
    "branch_and_bound",
    "BranchResult",
    "eig_enclosure",
    "spectral_norm_upper",
    "alpha_between_samples",
    "rigorous_bounds",
]

Arr = NDArray[np.float64]

#: Default relative gap between the certified enclosure and the best point value.
DEFAULT_TOLERANCE = 0.02
#: Default box budget of one bound.
DEFAULT_MAX_BOXES = 400_000
#: Largest box budget of one bound (``--max-boxes``): the open boxes are held in memory,
#: about 300 bytes each for the 12 coordinates of l_d, and a budget of 1e7 is minutes of work.
MAX_BOXES_LIMIT = 10_000_000
_EPS = float(np.finfo(float).eps)
_BATCH = 4096
#: Relative slack on a certified value taken over one symmetry sector (see RigorousEngine).
_SYMMETRY_SLACK = 1e-12


# ---------------------------------------------------------------------------- matrix bounds
def _sym_center_radius(lo: Arr, hi: Arr) -> tuple[Arr, Arr]:
    """Centre and radius (rounded up) of a stack of interval matrices (N, n, n)."""
    c = 0.5 * (lo + hi)
    r = np.nextafter(np.maximum(hi - c, c - lo), np.inf)
    return c, r


def eig_enclosure(lo: Arr, hi: Arr) -> tuple[Arr, Arr]:
    """Enclosures of the smallest and largest eigenvalue of symmetric interval matrices.

    Parameters
    ----------
    lo, hi : ndarray, shape (N, n, n)
        Entrywise ends of symmetric interval matrices (the (i, j) and (j, i) enclosures are
        intersected: both contain the same entry of a symmetric matrix).

    Returns
    -------
    lam_min_lo, lam_max_hi : ndarray, shape (N,)
        Lower end of lambda_min and upper end of lambda_max over every symmetric matrix of
        the interval matrix: Weyl's inequality with ``rho(D) <= ||D||_inf`` plus
        ``64 n eps ||M_c||_F`` for the eigensolver.
    """
    lo_s = np.maximum(lo, np.swapaxes(lo, 1, 2))
    hi_s = np.minimum(hi, np.swapaxes(hi, 1, 2))
    c, r = _sym_center_radius(lo_s, hi_s)
    n = c.shape[-1]
    ev = np.linalg.eigvalsh(c)
    rho = r.sum(axis=2).max(axis=1)
    err = 64.0 * n * _EPS * np.sqrt((c * c).sum(axis=(1, 2)))
    slack = np.nextafter(rho + err, np.inf) * (1.0 + 4 * _EPS)
    return np.nextafter(ev[:, 0] - slack, -np.inf), np.nextafter(ev[:, -1] + slack, np.inf)


def spectral_norm_upper(lo: Arr, hi: Arr) -> Arr:
    """Upper bound of ``||A||_2`` over interval matrices ``[lo, hi]`` (N, m, n).

    ``||A||_2 <= ||A_c||_2 + ||D||_2`` (triangle inequality, ``|A - A_c| <= D``) and
    ``||D||_2 <= sqrt(||D||_1 ||D||_inf)``; the SVD of A_c is taken with an error bound
    ``64 n eps ||A_c||_F``.

    Parameters
    ----------
    lo : Arr
        Lower ends of the entries, (N, m, n).
    hi : Arr
        Upper ends, the shape of ``lo``.

    Returns
    -------
    Arr
        Shape (N,): an upper bound of the 2-norm of every matrix in each box.
    """
    c, r = _sym_center_radius(lo, hi)
    n = max(c.shape[1:])
    s = np.linalg.svd(c, compute_uv=False)[:, 0]
    d = np.sqrt(r.sum(axis=1).max(axis=1) * r.sum(axis=2).max(axis=1))
    err = 64.0 * n * _EPS * np.sqrt((c * c).sum(axis=(1, 2)))
    return np.nextafter((s + np.nextafter(d, np.inf) + err) * (1.0 + 4 * _EPS), np.inf)


def _vector_norm_upper(lo: Arr, hi: Arr) -> Arr:
    """``max ||v||`` over interval vectors (N, n): the farthest corner, rounded up."""
    m = np.maximum(lo * lo, hi * hi)
    return np.nextafter(np.sqrt(np.nextafter(m.sum(axis=1) * (1.0 + 4 * _EPS), np.inf)), np.inf)


#: The eight vertices of the cube of three noise symbols (the linear part of a norm or an extreme eigenvalue
#: is convex (concave) in them: its extremes lie there).
_NOISE_VERTICES = np.array([[sa, sb, sc] for sa in (-1.0, 1.0) for sb in (-1.0, 1.0) for sc in (-1.0, 1.0)])


def _matrix_form(res: AffineResult, ok: NDArray[np.bool_]) -> tuple[Arr, Arr, Arr, Arr]:
    """A 3 x 3 matrix (column-major outputs) in affine form over three noise symbols, at the boxes ``ok``.

    Returns its centre (N, 3, 3), its coefficients (N, 3, 3, 3) as (row, column, symbol), its
    entrywise error (N, 3, 3) and its linear part at the eight vertices of the noise cube (N, 8, 3, 3).
    """
    m = int(ok.sum())
    c0 = res.c[ok].reshape(m, 3, 3).swapaxes(1, 2)
    L = res.C[ok].reshape(m, 3, 3, 3).swapaxes(1, 2)
    E = res.e[ok].reshape(m, 3, 3).swapaxes(1, 2)
    return c0, L, E, c0[:, None] + np.einsum("nijk,ek->neij", L, _NOISE_VERTICES)


# ---------------------------------------------------------------------------- branch and bound
@dataclass(frozen=True)
class BranchResult:
    """What :func:`branch_and_bound` found (for a maximum; a minimum is run negated)."""

    best: float
    """Best value attained at a point (the larger of the sampled and the box centres)."""
    best_point: Arr
    """Where (box coordinates); NaN when the best is the sampled value."""
    certified: float
    """The certified upper bound of the maximum (an enclosure)."""
    boxes: int
    """Boxes evaluated."""
    seconds: float
    converged: bool
    """Whether the gap reached the tolerance (else the box budget stopped it)."""
    tolerance: float

    @property
    def gap(self) -> float:
        """``(certified - best) / |best|``."""
        return (self.certified - self.best) / abs(self.best) if self.best != 0 else math.inf


BoxBound = Callable[[Arr, Arr], tuple[Arr, NDArray[np.bool_], Arr]]


def branch_and_bound(upper: BoxBound, point: Callable[[Arr], Arr], lo: ArrayLike, hi: ArrayLike, *,
                     best: float = -math.inf, best_point: ArrayLike | None = None,
                     tol: float = DEFAULT_TOLERANCE, max_boxes: int = DEFAULT_MAX_BOXES,
                     min_width: float = 1e-9, batch: int = _BATCH,
                     keep: Callable[[Arr, Arr], NDArray[np.bool_]] | None = None,
                     progress: Callable[[str], None] | None = None) -> BranchResult:
    """Certified maximum of a function over a union of boxes.

    Parameters
    ----------
    upper : callable
        ``upper(lo, hi) -> (ub, valid, contrib)`` for N boxes (N, d): an upper bound of the
        function on each box, whether it could be computed (an invalid box is split), and
        per variable the contribution of its width to the enclosure (the split variable
        is its argmax).
    point : callable
        ``point(P) -> values`` at N points (N, d), in ordinary floating point.
    lo, hi : array_like, shape (d,) or (K, d)
        The root box(es).
    best : float
        A value attained at some point (e.g. the best sample), for pruning.
    best_point : array_like, optional
        Where ``best`` is attained (reported).
    tol : float
        Relative gap to reach: stop when no box has an upper bound above
        ``best + tol |best|``.
    max_boxes : int
        Budget of boxes evaluated, at most :data:`MAX_BOXES_LIMIT`; never exceeded (the last
        round splits only as many boxes as the budget has left).
    min_width : float
        An invalid box narrower than this in every direction raises (the domain touches a
        singularity or an unreachable point).
    batch : int
        Boxes split per round.
    keep : callable, optional
        ``keep(lo, hi)``: False for boxes entirely outside the domain (dropped).
    progress : callable, optional
        Called with a status line after each round.

    Returns
    -------
    BranchResult
        The best point value, its point, the certified maximum, boxes, time and convergence.

    Raises
    ------
    WorkspaceError
        If a box narrower than ``min_width`` still has no enclosure.
    ConfigError
        On bad tolerance or budget.
    """
    if not (0 < tol < 1):
        raise ConfigError(f"the tolerance must be in (0, 1), got {tol!r}")
    if not 1 <= max_boxes <= MAX_BOXES_LIMIT:
        raise ConfigError(f"the box budget must be in [1, {MAX_BOXES_LIMIT:.0e}] (the limit of boxes per bound), "
                          f"got {max_boxes!r}")
    t0 = time.perf_counter()
    L = np.atleast_2d(np.asarray(lo, dtype=float))
    H = np.atleast_2d(np.asarray(hi, dtype=float))
    bp = np.full(L.shape[1], np.nan) if best_point is None else np.asarray(best_point, dtype=float)
    ub, valid, contrib = upper(L, H)
    vals = point(0.5 * (L + H))
    boxes = len(L)
    if np.any(np.isfinite(vals)):
        i = int(np.nanargmax(vals))
        if vals[i] > best:
            best, bp = float(vals[i]), 0.5 * (L[i] + H[i])
    ub = np.where(valid, ub, np.inf)
    retired = -math.inf
    while True:
        thr = best + tol * abs(best)
        done = ub <= thr
        if done.any():
            retired = max(retired, float(ub[done].max()))
            L, H, ub, contrib = L[~done], H[~done], ub[~done], contrib[~done]
        left = (max_boxes - boxes) // 2  # each split adds two boxes
        if len(L) == 0 or left < 1:
            break
        order = np.argsort(-ub)[:min(batch, left)]
        rest = np.ones(len(L), dtype=bool)
        rest[order] = False
        Ls, Hs, Cs = L[order], H[order], contrib[order]
        if np.any(~np.isfinite(ub[order])):
            tiny = np.all(Hs - Ls < min_width, axis=1) & ~np.isfinite(ub[order])
            if tiny.any():
                i = int(np.argmax(tiny))
                raise WorkspaceError(f"no interval enclosure on a box narrower than {min_width:g} "
                                     f"({Ls[i]} .. {Hs[i]}): the domain touches an unreachable or singular point")
        j = np.argmax(np.where(np.isfinite(Cs), Cs, np.inf), axis=1)
        idx = np.arange(len(Ls))
        mid = 0.5 * (Ls[idx, j] + Hs[idx, j])
        L1, H1 = Ls.copy(), Hs.copy()
        H1[idx, j] = mid
        L2, H2 = Ls.copy(), Hs.copy()
        L2[idx, j] = mid
        Lc, Hc = np.vstack([L1, L2]), np.vstack([H1, H2])
        if keep is not None:
            k = keep(Lc, Hc)
            Lc, Hc = Lc[k], Hc[k]
        u_c, v_c, c_c = upper(Lc, Hc)
        u_c = np.where(v_c, u_c, np.inf)
        boxes += len(Lc)
        vals = point(0.5 * (Lc + Hc))
        if len(vals) and np.any(np.isfinite(vals)):
            i = int(np.nanargmax(vals))
            if vals[i] > best:
                best, bp = float(vals[i]), 0.5 * (Lc[i] + Hc[i])
        L = np.vstack([L[rest], Lc])
        H = np.vstack([H[rest], Hc])
        ub = np.concatenate([ub[rest], u_c])
        contrib = np.vstack([contrib[rest], c_c])
        if progress is not None:
            cert = max(retired, float(ub.max()) if len(ub) else -math.inf)
            progress(f"{boxes} boxes, {len(L)} open, gap {100 * (cert - best) / abs(best):.2f} %")
    certified = max(retired, float(ub.max()) if len(ub) else -math.inf)
    return BranchResult(best, bp, certified, boxes, time.perf_counter() - t0, len(L) == 0, tol)


# ---------------------------------------------------------------------------- the bounds
@dataclass(frozen=True)
class RigorousBound:
    """One bound: its best point value and its certified enclosure side.

    Attributes
    ----------
    name : str
        A name of :data:`delta_ctrl.bounds.BOUND_NAMES`.
    sense : str
        ``"max"`` (the certified value is an upper bound) or ``"min"`` (beta1: a lower bound).
    best : float
        Best value attained at a point (sampled, refined or a box centre).
    certified : float
        The certified side of the enclosure of the extremum.
    boxes : int
        Boxes explored.
    seconds : float
    converged : bool
        Whether ``gap <= tolerance`` was reached within the budget.
    tolerance : float
    method : str
        How it was enclosed, in one line.
    """

    name: str
    sense: str
    best: float
    certified: float
    boxes: int
    seconds: float
    converged: bool
    tolerance: float
    method: str = ""

    @property
    def gap(self) -> float:
        """``|certified - best| / |best|``: how far the enclosure is from a value attained."""
        return abs(self.certified - self.best) / abs(self.best) if self.best != 0 else math.inf

    def as_dict(self) -> dict[str, Any]:
        """``{"best", "certified", "gap", "boxes", "seconds", ...}`` for JSON.

        Returns
        -------
        dict[str, Any]
            The fields of the enclosure, the best point as a list.
        """
        return {"best": self.best, "certified": self.certified, "gap": self.gap, "boxes": self.boxes,
                "seconds": self.seconds, "converged": self.converged, "tolerance": self.tolerance,
                "sense": self.sense, "method": self.method}


@dataclass(frozen=True)
class RigorousBounds:
    """The certified bounds of one case, by name."""

    bounds: dict[str, RigorousBound]
    tolerance: float
    seconds: float = 0.0
    notes: tuple[str, ...] = ()
    """What was not enclosed, and why."""

    def certified_values(self) -> dict[str, float]:
        """``{name: certified side}``.

        Returns
        -------
        dict[str, float]
            Bound name to its certified side (an upper bound of a maximum, a lower bound of beta1).
        """
        return {k: b.certified for k, b in self.bounds.items()}

    def get(self, name: str) -> RigorousBound | None:
        """The bound ``name`` (None if not computed).

        Parameters
        ----------
        name : str
            A name of :data:`~delta_ctrl.bounds.BOUND_NAMES`.

        Returns
        -------
        RigorousBound | None
            The enclosure.
        """
        return self.bounds.get(name)

    @property
    def all_converged(self) -> bool:
        """Whether every gap reached the tolerance."""
        return all(b.converged for b in self.bounds.values())

    def rows(self) -> list[list[Any]]:
        """Table rows: name, best, certified, gap [%], boxes, seconds, converged.

        Returns
        -------
        list[list[Any]]
            One row per computed bound.
        """
        return [[k, b.best, b.certified, f"{100 * b.gap:.2f} %", b.boxes, f"{b.seconds:.2f}",
                 b.converged] for k, b in self.bounds.items()]

    def table(self, sampled: Mapping[str, float] | None = None) -> Table:
        """Sampled and certified values side by side, with gap, boxes and time (one row per bound).

        Parameters
        ----------
        sampled : Mapping[str, float], optional
            The sampled values (:meth:`Bounds.values`), for the side-by-side column.

        Returns
        -------
        Table
            One row per bound.
        """
        sampled = sampled or {}
        rows = []
        for name, b in self.bounds.items():
            rows.append((name, sampled.get(name, b.best), b.best, b.certified,
                         "lower" if b.sense == "min" else "upper", 100 * b.gap, b.boxes, b.seconds,
                         b.converged))
        cols = (Column("bound"), Column("sampled", fmt=".6g"), Column("best point", fmt=".6g"),
                Column("certified", fmt=".6g"), Column("side"), Column("gap", "%", ".3g"), Column("boxes", fmt="d"),
                Column("time", "s", ".3g"), Column(f"gap <= {100 * self.tolerance:g} %"))
        notes = tuple(self.notes) + tuple(f"{k}: {b.method}" for k, b in self.bounds.items())
        return Table(cols, tuple(rows), title="Certified bounds (interval branch-and-bound) next to the sampled ones",
                     notes=notes)

    def text(self, sampled: Mapping[str, float] | None = None) -> str:
        """:meth:`table` as plain text.

        Parameters
        ----------
        sampled : Mapping[str, float], optional
            The sampled values, for the side-by-side column.

        Returns
        -------
        str
            Several lines.
        """
        return self.table(sampled).text()

    def as_dict(self) -> dict[str, Any]:
        """``{name: {...}}`` plus tolerance and time.

        Returns
        -------
        dict[str, Any]
            Bound name to :meth:`RigorousBound.as_dict`, plus ``tolerance`` and ``seconds``.
        """
        return {"tolerance": self.tolerance, "seconds": self.seconds, "notes": list(self.notes),
                "bounds": {k: b.as_dict() for k, b in self.bounds.items()}}


def _progress(enabled: bool, name: str) -> Callable[[str], None] | None:
    if not enabled:
        return None

    def show(msg: str) -> None:
        sys.stderr.write("\r" + f"rigorous {name}: {msg}".ljust(70))
        sys.stderr.flush()

    return show


class RigorousEngine:
    """Interval branch-and-bound of the bounds for one model, workspace and mismatch.

    Builds the interval Functions once (the composite of the workspace coordinates, the
    inverse kinematics and M, C, G or d) and reuses them across bounds and V_m.

    Parameters
    ----------
    engine : BoundsEngine
        The sampled engine (its model, workspace, mismatch and the expression of d).
    symmetry : bool
        On the cylinder about the base axis, cover only the sector ``0 <= theta <= pi/3``
        (default): rotating x by 120 deg permutes the arms (``M -> P M P^T``, ``G -> P G``,
        ``C(q, v) -> P C P^T`` with ``v -> P v``) and the mirror ``y -> -y`` swaps arms 2 and 3,
        so every bound is the same on each of the six sectors. The model's constants
        (cos 120 deg, ...) are rounded, which breaks the symmetry at the 1e-16 level
        (measured); the certified value is raised by a relative 1e-12 to cover it.
    """

    def __init__(self, engine: BoundsEngine, *, symmetry: bool = True) -> None:
        self.engine = engine
        self.symmetry = bool(symmetry) and isinstance(engine.workspace.region, CylinderRegion)
        self.model: DeltaModel = engine.model
        self.workspace: Workspace = engine.workspace
        self._cache: dict[str, Any] = {}

    # ------------------------------------------------------------ the coordinates
    def domain(self) -> tuple[Arr, Arr, ca.SX, ca.SX]:
        """Root box (lo, hi) of the workspace coordinates u, the symbol u and q(u).

        Returns
        -------
        tuple[Arr, Arr, casadi.SX, casadi.SX]
            The root box's lower and upper corners, the coordinates' symbol (3,) and the joint angles [rad] as its expression.
        """
        reg = self.workspace.region
        u = ca.SX.sym("u", 3)
        if isinstance(reg, CylinderRegion):
            lo = np.array([0.0, 0.0, reg.z_min])
            hi = np.array([reg.radius, math.pi / 3 if self.symmetry else 2.0 * math.pi, reg.z_max])
            p = ca.vertcat(u[0] * ca.cos(u[1]), u[0] * ca.sin(u[1]), u[2])
        else:
            lo, hi = np.array(reg.lower, dtype=float), np.array(reg.upper, dtype=float)
            p = u
        q = self.workspace.q_expr(self.model, p) if not isinstance(reg, JointBoxRegion) else p
        return lo, hi, u, q

    def points(self, U: Arr) -> Arr:
        """Workspace points (x or q) of coordinates U (N, >= 3).

        Parameters
        ----------
        U : Arr
            Coordinates of the domain, (N, >= 3).

        Returns
        -------
        Arr
            Shape (N, 3): plate positions [m] or joint angles [rad].
        """
        reg = self.workspace.region
        if isinstance(reg, CylinderRegion):
            return np.column_stack([U[:, 0] * np.cos(U[:, 1]), U[:, 0] * np.sin(U[:, 1]), U[:, 2]])
        return U[:, :3].copy()

    def _q_of(self, U: Arr) -> Arr:
        P = self.points(U)
        if self.workspace.space == "cartesian":
            return self.model.batch("ik", P, check=False)
        return P

    def _mv(self, key: str, build: Callable[[], ca.Function]) -> MeanValueForm:
        if key not in self._cache:
            self._cache[key] = MeanValueForm(build())
        return self._cache[key]

    def _q_stage(self) -> MeanValueForm:
        """(q(u), p(u)): the joint angles and the workspace point of the coordinates (first stage)."""
        def build() -> ca.Function:
            _, _, u, q = self.domain()
            reg = self.workspace.region
            p = (ca.vertcat(u[0] * ca.cos(u[1]), u[0] * ca.sin(u[1]), u[2])
                 if isinstance(reg, CylinderRegion) else u)
            return ca.Function("qx_u", [u], [ca.vertcat(q, p)])
        return self._mv("q", build)

    def _two_stage(self, key: str, fn: Callable[[ca.SX, ca.SX, ca.SX], ca.SX], n_extra: int
                   ) -> Callable[[Arr, Arr], tuple[Arr, Arr, NDArray[np.bool_], Arr]]:
        """Enclosure of ``fn(q, x, e)`` over boxes of (u, e): the boxes of q(u) and x(u)
        enclosed first (mean-value form of the inverse kinematics), then fn over the box of
        (q, x, e) (mean-value form in all of them).

        Composing boxes, rather than the expression q(u), keeps the wide intervals of the
        inverse kinematics' expression out of M, C, G (the dependency problem); the
        enclosure is valid since (q(U), x(U)) lies in the product of the two boxes.
        """
        def build() -> ca.Function:
            z = ca.SX.sym("z", 6 + n_extra)
            return ca.Function(key, [z], [ca.cse(fn(z[:3], z[3:6], z[6:]))])
        qmv = self._q_stage()
        fmv = self._mv(key, build)

        def enclose(lo: Arr, hi: Arr) -> tuple[Arr, Arr, NDArray[np.bool_], Arr]:
            q_lo, q_hi, q_ok, q_mag = qmv(lo[:, :3], hi[:, :3])
            q_ok &= np.all(np.isfinite(q_lo), axis=1) & np.all(np.isfinite(q_hi), axis=1)
            z_lo = np.hstack([np.where(q_ok[:, None], q_lo, 0.0), lo[:, 3:]])
            z_hi = np.hstack([np.where(q_ok[:, None], q_hi, 0.0), hi[:, 3:]])
            f_lo, f_hi, f_ok, f_mag = fmv(z_lo, z_hi)
            ok = q_ok & f_ok & np.all(np.isfinite(f_lo), axis=1) & np.all(np.isfinite(f_hi), axis=1)
            width = hi - lo
            # contribution of u_j: through (q, x) (chain of the two Jacobian magnitudes); of e_j: direct
            with np.errstate(invalid="ignore"):
                chain = np.einsum("nik,nkj->nij", f_mag[:, :, :6], q_mag)
            mag = np.concatenate([chain, f_mag[:, :, 6:]], axis=2)
            contrib = MeanValueForm.contributions(mag, width)
            contrib = np.where(ok[:, None], contrib, width * 1e300)
            return f_lo, f_hi, ok, contrib

        return enclose

    def _expr(self, name: str) -> Callable[[ca.SX, ca.SX, ca.SX], ca.SX]:
        """M, G or C (at a unit direction of spherical angles e) of (q, x): through the velocity relation at x in a Cartesian workspace."""
        f = self.model.functions
        cart = self.workspace.space == "cartesian"
        if name == "C":
            sph = self._sphere
            return ((lambda q, x, a: f.coriolis_matrix_xq(q, x, sph(a))) if cart
                    else (lambda q, x, a: f.coriolis_matrix(q, sph(a))))
        if name == "M":
            return (lambda q, x, e: f.mass_matrix_xq(q, x)) if cart else (lambda q, x, e: f.mass_matrix(q))
        return (lambda q, x, e: f.gravity_xq(q, x)) if cart else (lambda q, x, e: f.gravity(q))

    # ------------------------------------------------------------ beta1, beta2
    def _composite(self, key: str, build: Callable[[ca.SX, ca.SX], ca.SX]) -> MeanValueAffine:
        """:class:`~delta_ctrl.affine.MeanValueAffine` of ``build(q(u), p(u))``: the composite through the
        inverse kinematics as one expression of the workspace coordinates u (cached)."""
        if key not in self._cache:
            _, _, u, q = self.domain()
            reg = self.workspace.region
            x = (ca.vertcat(u[0] * ca.cos(u[1]), u[0] * ca.sin(u[1]), u[2])
                 if isinstance(reg, CylinderRegion) else u)
            self._cache[key] = MeanValueAffine(ca.Function(key, [u], [ca.cse(build(q, x))]))
        return self._cache[key]

    def _eig_upper(self, which: str) -> BoxBound:
        """-lambda_min (``which = "min"``) or lambda_max of M over boxes of u, from above.

        M(q(u)) in the second-order form ``M_0 + sum_j L_j eps_j + R``, |R| <= E entrywise
        (symmetrised: M is symmetric). lambda_min is concave and lambda_max convex in a
        matrix, so over the cube of eps their extremes of the linear part lie at its eight
        vertices; Weyl's inequality adds ``||E||_2 <= min(||E||_F, sqrt(||E||_1 ||E||_inf))``
        and the eigensolver's error ``64 n eps ||M_v||_F``.
        """
        f = self.model.functions
        cart = self.workspace.space == "cartesian"
        mva = self._composite("M_u", lambda q, x: ca.vec(f.mass_matrix_xq(q, x) if cart else f.mass_matrix(q)))

        def upper(lo: Arr, hi: Arr) -> tuple[Arr, NDArray[np.bool_], Arr]:
            n = len(lo)
            res = mva(lo, hi)
            ok = res.valid.copy()
            ub = np.full(n, np.inf)
            contrib = np.where(ok[:, None], 0.0, (hi - lo) * 1e300)
            if not ok.any():
                return ub, ok, contrib
            _, L, E, Mv = _matrix_form(res, ok)  # Mv: the linear part at the noise vertices (N, 8, 3, 3)
            Mv = 0.5 * (Mv + np.swapaxes(Mv, 2, 3))
            E = 0.5 * (E + np.swapaxes(E, 1, 2))
            ev = np.linalg.eigvalsh(Mv)  # (N, 8, 3)
            err = 64.0 * 3 * _EPS * np.sqrt((Mv * Mv).sum(axis=(2, 3)))
            e2 = np.minimum(np.sqrt((E * E).sum(axis=(1, 2))), np.sqrt(E.sum(axis=1).max(axis=1) * E.sum(axis=2).max(axis=1)))
            slack = (np.nextafter(e2, np.inf)[:, None] + err) * (1.0 + 8 * _EPS)
            if which == "min":
                ub[ok] = np.nextafter((-(ev[:, :, 0] - slack)).max(axis=1), np.inf)
            else:
                ub[ok] = np.nextafter((ev[:, :, -1] + slack).max(axis=1), np.inf)
            contrib[ok] = res.e_parts[ok].sum(axis=1) + 1e-3 * np.abs(L).sum(axis=(1, 2))
            return ub, ok, contrib

        return upper

    def _eig_point(self, which: str) -> Callable[[Arr], Arr]:
        def point(U: Arr) -> Arr:
            ev = np.linalg.eigvalsh(self.model.batch("mass_matrix", self._q_of(U), check=False))
            return -ev[:, 0] if which == "min" else ev[:, -1]
        return point

    # ------------------------------------------------------------ K_G (and the gravity bases of l_d)
    def _theta_expr(self, name: str, theta: ca.DM) -> Callable[[ca.SX, ca.SX, ca.SX], ca.SX]:
        """M or G of (q, x) of a robot with the lumped masses ``theta`` (the model's ``*_theta`` Functions)."""
        f = self.model.functions
        if self.workspace.space == "cartesian":
            fn = f.mass_matrix_xq_theta if name == "M" else f.gravity_xq_theta
            return lambda q, x, e: fn(q, x, theta)
        fq = f.mass_matrix_theta if name == "M" else f.gravity_theta
        return lambda q, x, e: fq(q, theta)

    def _gravity_upper(self, theta: Sequence[float] | None = None) -> BoxBound:
        """``||G(q(u))||`` from above over boxes of u; with ``theta``, G of the lumped masses theta."""
        if theta is None:
            enc = self._two_stage("G_qx", self._expr("G"), 0)
        else:
            key = "G_qx_theta_" + "_".join(f"{float(t):.17g}" for t in theta).replace(".", "p").replace("-", "m")
            enc = self._two_stage(key, self._theta_expr("G", ca.DM([float(t) for t in theta])), 0)

        def upper(lo: Arr, hi: Arr) -> tuple[Arr, NDArray[np.bool_], Arr]:
            g_lo, g_hi, ok, contrib = enc(lo, hi)
            ub = np.full(len(lo), np.inf)
            if ok.any():
                ub[ok] = _vector_norm_upper(g_lo[ok], g_hi[ok])
            return ub, ok, contrib

        return upper

    def _gravity_point(self, U: Arr, theta: Sequence[float] | None = None) -> Arr:
        Q = self._q_of(U)
        if theta is None:
            return np.linalg.norm(self.model.batch("gravity", Q, check=False), axis=1)
        th = np.tile(np.asarray(theta, dtype=float), (len(Q), 1))
        return np.linalg.norm(self.model.batch("gravity_theta", Q, th, check=False), axis=1)

    # ------------------------------------------------------------ K_c (and mu)
    def _coriolis_basis(self) -> Callable[[Arr, Arr], AffineResult]:
        """Enclosures of ``C_m = C(q(u), e_m)``, m = 1..3 (27 outputs, column-major per m) over boxes of u.

        The composite through the inverse kinematics as one expression of the workspace
        coordinates u, enclosed by :class:`~delta_ctrl.affine.MeanValueAffine` (second-order
        form: the Jacobian in affine arithmetic, so that the joint dependence of q and x on
        u is kept). The result of each u box is cached: the branch-and-bound splits the
        direction of v many times under one u box.
        """
        if "C3_u" in self._cache:
            return self._cache["C3_u"]
        f = self.model.functions
        cart = self.workspace.space == "cartesian"
        E = np.eye(3)
        _, _, u, q = self.domain()
        reg = self.workspace.region
        x = (ca.vertcat(u[0] * ca.cos(u[1]), u[0] * ca.sin(u[1]), u[2])
             if isinstance(reg, CylinderRegion) else u)
        expr = ca.vertcat(*[ca.vec(f.coriolis_matrix_xq(q, x, ca.DM(E[:, m])) if cart
                                   else f.coriolis_matrix(q, ca.DM(E[:, m]))) for m in range(3)])
        mva = MeanValueAffine(ca.Function("C3_u", [u], [ca.cse(expr)]))
        memo: dict[bytes, tuple[Arr, Arr, Arr, bool]] = {}

        def enclose(lo: Arr, hi: Arr) -> AffineResult:
            rows = np.ascontiguousarray(np.hstack([lo, hi]))
            keys = [r.tobytes() for r in rows]
            todo = [i for i, k in enumerate(keys) if k not in memo]
            if todo:
                uniq = list(dict.fromkeys(keys[i] for i in todo))
                first = {k: i for i, k in reversed(list(enumerate(keys)))}
                idx = np.array([first[k] for k in uniq])
                res = mva(lo[idx], hi[idx])
                if len(memo) > 400_000:
                    memo.clear()
                for j, k in enumerate(uniq):
                    memo[k] = (res.c[j], res.C[j], res.e[j], bool(res.valid[j]), res.e_parts[j])
            got = [memo[k] for k in keys]
            return AffineResult(*(np.array([g[i] for g in got]) for i in range(5)))

        self._cache["C3_u"] = enclose
        return enclose

    @staticmethod
    def _face_points(lo: Arr, hi: Arr) -> tuple[Arr, Arr]:
        """The four corners (N, 4, 3) and the centre (N, 3) of the rectangles of face coordinates.

        Columns 3, 4 of a box are the coordinates (a, b) on the face ``p_f = 1`` of the cube
        [-1, 1]^3, column 5 the face f (0, 1, 2; degenerate, never split); the point is
        ``p = e_f + a e_{f+1} + b e_{f+2}`` (indices mod 3).
        """
        f = np.rint(lo[:, 5]).astype(int)
        n = len(lo)
        ab = np.stack([np.stack([lo[:, 3], lo[:, 4]], 1), np.stack([lo[:, 3], hi[:, 4]], 1),
                       np.stack([hi[:, 3], lo[:, 4]], 1), np.stack([hi[:, 3], hi[:, 4]], 1)], 1)  # (N, 4, 2)
        abc = 0.5 * (lo[:, 3:5] + hi[:, 3:5])
        idx = np.arange(n)
        corners = np.zeros((n, 4, 3))
        centre = np.zeros((n, 3))
        corners[idx, :, f] = 1.0
        corners[idx, :, (f + 1) % 3] = ab[:, :, 0]
        corners[idx, :, (f + 2) % 3] = ab[:, :, 1]
        centre[idx, f] = 1.0
        centre[idx, (f + 1) % 3] = abc[:, 0]
        centre[idx, (f + 2) % 3] = abc[:, 1]
        return corners, centre

    def _coriolis_upper(self) -> BoxBound:
        """Upper bound of ``||C(q, v)||_2`` over boxes of (u, a, b, face), v = p / |p| (see :meth:`compute`)."""
        aff = self._coriolis_basis()
        vert = _NOISE_VERTICES

        def upper(lo: Arr, hi: Arr) -> tuple[Arr, NDArray[np.bool_], Arr]:
            n = len(lo)
            res = aff(lo[:, :3], hi[:, :3])
            ok = res.valid.copy()
            ub = np.full(n, np.inf)
            width = hi - lo
            contrib = np.zeros((n, 6))
            contrib[:, :3] = width[:, :3] * 1e300  # no enclosure of C_m: split the workspace box
            if not ok.any():
                return ub, ok, contrib
            m = int(ok.sum())
            # C_m = c_m + sum_j L_mj eps_j + [-e_m, e_m] entrywise; (N, m, row, col) and (N, m, row, col, j)
            c0 = res.c[ok].reshape(m, 3, 3, 3).swapaxes(2, 3)
            L = res.C[ok].reshape(m, 3, 3, 3, 3).swapaxes(2, 3)
            e = res.e[ok].reshape(m, 3, 3, 3).swapaxes(2, 3)
            corners, centre = self._face_points(lo[ok], hi[ok])
            nc = centre / np.linalg.norm(centre, axis=1, keepdims=True) * (1.0 - 8 * _EPS)  # |n| < 1
            s = np.einsum("njk,nk->nj", corners, nc)  # p_j . n  (>= 3/4 exactly; see compute)
            s_err = 4 * _EPS * np.einsum("njk,nk->nj", np.abs(corners), np.abs(nc)) + 5e-324
            s_lo, s_hi = np.nextafter(s - s_err, -np.inf), np.nextafter(s + s_err, np.inf)
            # k_j = p_j / (p_j . n): the central projection of the corners onto the plane k . n = 1
            k1, k2 = corners / s_hi[:, :, None], corners / s_lo[:, :, None]
            k_lo = np.nextafter(np.minimum(k1, k2), -np.inf)
            k_hi = np.nextafter(np.maximum(k1, k2), np.inf)
            kc = 0.5 * (k_lo + k_hi)
            kr = np.nextafter(np.maximum(k_hi - kc, kc - k_lo), np.inf)
            mag = np.abs(c0) + np.abs(L).sum(axis=4)  # bound of |C_m| over the box (N, m, 3, 3)
            # C(k_j) at vertex v of the noise cube: sum_m k_jm (c0_m + L_m v), within E_j of the
            # true matrix; A (N, 8 [v], 4 [j], 3, 3)
            A0 = kc @ c0.reshape(m, 3, 9)  # (N, 4, 9)
            AL = (kc @ L.reshape(m, 3, 27)).reshape(m, 4, 9, 3) @ vert.T  # (N, 4, 9, 8)
            A = (A0[..., None] + AL).transpose(0, 3, 1, 2).reshape(m, 8, 4, 3, 3)
            E = (np.einsum("njm,nmab->njab", np.abs(kc), e) + np.einsum("njm,nmab->njab", kr, mag + e)
                 + 16 * _EPS * np.einsum("njm,nmab->njab", np.abs(kc), mag))
            E = np.nextafter(E * (1.0 + 16 * _EPS), np.inf)
            S = np.swapaxes(A, 3, 4) @ A
            lam = np.linalg.eigvalsh(S.reshape(-1, 3, 3))[:, -1].reshape(m, 8, 4)
            normF2 = (A * A).sum(axis=(3, 4))
            # ||A||_2 from the eigenvalues of the computed A^T A: its rounding (3.01 eps ||A||_F^2)
            # and the eigensolver's error (64 n eps ||S||_F <= 192 eps ||A||_F^2)
            sv = np.sqrt(np.nextafter(np.maximum(lam, 0.0) + 200 * _EPS * normF2, np.inf)) * (1.0 + 4 * _EPS)
            e2 = np.minimum(np.sqrt((E * E).sum(axis=(2, 3))),
                            np.sqrt(E.sum(axis=2).max(axis=2) * E.sum(axis=3).max(axis=2)))  # (N, 4)
            bound = (sv + np.nextafter(e2, np.inf)[:, None, :] * (1.0 + 4 * _EPS)) * (1.0 + 4 * _EPS)
            ub[ok] = np.nextafter(bound.max(axis=(1, 2)), np.inf)
            # split: the error part (second order in the box) goes to the u_j of largest linear
            # variation; the direction rectangle's excess (|k_j| - 1) to the wider of a, b
            parts = res.e_parts[ok].sum(axis=1)  # (N, 3): the error term's share of each u_j
            err_part = e2.max(axis=1)
            cu = err_part[:, None] * parts / np.maximum(parts.sum(axis=1, keepdims=True), 1e-300)
            kn = np.sqrt((kc * kc).sum(axis=2)).max(axis=1)
            excess = ub[ok] * (kn - 1.0)
            wab = width[ok, 3:5]
            cab = excess[:, None] * wab**2 / np.maximum((wab**2).sum(axis=1, keepdims=True), 1e-300)
            cc = np.zeros((m, 6))
            cc[:, :3] = np.where(np.isfinite(cu), cu, width[ok, :3] * 1e300)
            cc[:, 3:5] = cab
            contrib[ok] = cc
            return ub, ok, contrib

        return upper

    def _coriolis_point(self, U: Arr) -> Arr:
        _, centre = self._face_points(U, U)
        v = centre / np.linalg.norm(centre, axis=1, keepdims=True)
        C = self.model.batch("coriolis_matrix", self._q_of(U[:, :3]), v, check=False)
        return np.linalg.svd(C, compute_uv=False)[:, 0]

    # ------------------------------------------------------------ l_d
    def _check_mass_structure(self) -> None:
        """Check, symbolically, the structure of Codourey's model that the certified l_d uses.

        With theta = (m_nt, I_b, m_g) (:data:`~delta_ctrl.params.INERTIAL_PARAMETERS`): M, C and G
        (the ``*_theta`` Functions the disturbance of the bounds engine is built of, and the
        velocity-relation forms the enclosures use) are linear in theta (their Jacobian in
        theta does not depend on theta, and they vanish at theta = 0), ``M(e_2) = 1``,
        ``M(e_3) = 0``, ``G(e_2) = 0`` and ``C(e_2) = C(e_3) = 0``: so ``M = m_nt S + I_b 1``,
        ``C = m_nt C_1``, ``G = m_nt G_1 + m_g G_3``. Proved on the SX graphs (CasADi folds the
        products with the constant 0), not sampled.

        Raises
        ------
        ConfigError
            If the model's Functions do not have that structure.
        """
        if self._cache.get("mass_structure"):
            return
        f = self.model.functions
        q, x, qd, th = (ca.SX.sym(n, 3) for n in ("q", "x", "qd", "th"))
        args = ca.vertcat(q, x, qd)
        checks = {"M": (f.mass_matrix_theta(q, th), {1: "eye", 2: "zero"}),
                  "M_xq": (f.mass_matrix_xq_theta(q, x, th), {1: "eye", 2: "zero"}),
                  "G": (f.gravity_theta(q, th), {1: "zero"}),
                  "G_xq": (f.gravity_xq_theta(q, x, th), {1: "zero"}),
                  "C": (f.coriolis_matrix_theta(q, qd, th), {1: "zero", 2: "zero"})}
        for name, (e, fixed) in checks.items():
            linear = (not ca.depends_on(ca.jacobian(ca.vec(e), th), th)
                      and ca.substitute(ca.vec(e), th, ca.DM.zeros(3)).is_zero())
            ok = linear
            for k, want in fixed.items():
                ek = ca.DM.zeros(3)
                ek[k] = 1.0
                s = ca.substitute(e, th, ek)
                if ca.depends_on(s, args):
                    ok = False
                    continue
                v = np.array(ca.evalf(s))
                ok &= bool(np.array_equal(v, np.eye(3)) if want == "eye" else not v.any())
            if not ok:
                raise ConfigError(f"no certified l_d: the model's {name} is not of the form of Codourey's model "
                                  "(linear in the lumped masses, M = m_nt S + I_b 1, C = m_nt C_1, "
                                  "G = m_nt G_1 + m_g G_3)")
        self._cache["mass_structure"] = True

    def _torque_functions(self, dlum: Arr) -> tuple[MeanValueAffine, ca.Function]:
        """Phi(u) = Delta M M_t^-1 for the lumped masses ``theta_0 + dlum`` (second-order form and point Function).

        ``M_t = M(theta_0) + M(dlum)`` and ``Delta M = M(dlum)`` (M is linear in theta), so the
        enclosure is that of the stated lumped masses in real arithmetic (no rounded sum).
        """
        key = "Phi_u_" + "_".join(f"{float(t):.17g}" for t in dlum).replace(".", "p").replace("-", "m").replace("+", "")
        if key not in self._cache:
            _, _, u, q = self.domain()
            x = self.points_expr(u)
            dM = self._theta_expr("M", ca.DM(dlum))(q, x, None)
            Mt = self._theta_expr("M", ca.DM(self.model.params.inertial_vector()))(q, x, None) + dM
            fn = ca.Function(key, [u], [ca.cse(ca.vec(ca.solve(Mt, dM.T).T))])
            self._cache[key] = (MeanValueAffine(fn), fn)
        return self._cache[key]

    def _torque_upper(self, dlum: Arr) -> BoxBound:
        """``max_v ||Phi(q(u)) tau_v||`` over the torque vertices, from above, over boxes of u.

        Phi in the second-order form ``Phi_0 + sum_j L_j eps_j + R``, ``|R| <= E`` entrywise:
        ``||Phi tau|| <= ||(Phi_0 + sum_j L_j eps_j) tau|| + ||E |tau| ||``; the first term is
        convex in eps, so its maximum over the cube is at one of its eight vertices. The
        floating-point evaluation of the vertex products is covered by ``8 eps`` of their
        magnitudes. Only four vertices of the torque box are needed (``||Phi (-tau)|| = ||Phi tau||``).
        """
        mva, _ = self._torque_functions(dlum)
        tl = self.model.params.torque_limit
        tv = tl * np.array([[1.0, 1.0, 1.0], [1.0, 1.0, -1.0], [1.0, -1.0, 1.0], [-1.0, 1.0, 1.0]])

        def upper(lo: Arr, hi: Arr) -> tuple[Arr, NDArray[np.bool_], Arr]:
            res = mva(lo, hi)
            ok = res.valid & np.all(np.isfinite(res.e), axis=1) & np.all(np.isfinite(res.C), axis=(1, 2))
            ub, contrib = np.full(len(lo), np.inf), (hi - lo) * 1e300
            if not ok.any():
                return ub, ok, contrib
            P0, L, E, Pv = _matrix_form(res, ok)
            y = np.einsum("neij,vj->nevi", Pv, tv)  # (N, 8, 4, 3)
            mag = np.abs(P0) + np.abs(L).sum(axis=3)
            err = np.einsum("nij,vj->nvi", E + 8 * _EPS * mag, np.abs(tv))
            err = np.nextafter(np.sqrt((err * err).sum(axis=2)) * (1.0 + 4 * _EPS), np.inf)  # (N, 4)
            val = np.sqrt((y * y).sum(axis=3)) * (1.0 + 4 * _EPS) + err[:, None, :]
            ub[ok] = np.nextafter(val.max(axis=(1, 2)), np.inf)
            contrib[ok] = res.e_parts[ok].sum(axis=1) + 1e-3 * np.abs(L).sum(axis=(1, 2))
            return ub, ok, contrib

        return upper

    def _torque_point(self, dlum: Arr) -> Callable[[Arr], Arr]:
        _, fn = self._torque_functions(dlum)
        tl = self.model.params.torque_limit
        tv = tl * np.array([[1.0, 1.0, 1.0], [1.0, 1.0, -1.0], [1.0, -1.0, 1.0], [-1.0, 1.0, 1.0]])

        def point(U: Arr) -> Arr:
            P = np.array(fn.map(len(U))(U[:, :3].T)).T.reshape(len(U), 3, 3).swapaxes(1, 2)
            return np.linalg.norm(np.einsum("nij,vj->nvi", P, tv), axis=2).max(axis=1)

        return point

    def points_expr(self, u: ca.SX) -> ca.SX:
        """The workspace point (x or q) of the coordinates u as an expression (see :meth:`points`).

        Parameters
        ----------
        u : casadi.SX
            The coordinates (3,).

        Returns
        -------
        casadi.SX
            x [m] in a Cartesian workspace (polar coordinates on the cylinder), else u itself.
        """
        if isinstance(self.workspace.region, CylinderRegion):
            return ca.vertcat(u[0] * ca.cos(u[1]), u[0] * ca.sin(u[1]), u[2])
        return u

    @staticmethod
    def _phi_expr(lam: ca.SX | float, mt: ca.SX, It: ca.SX, m0: float, I0: float) -> ca.SX:
        """phi(lam) = 1 - (I_0 + m_0 lam) / (I_t + m_t lam): the eigenvalue of Delta M M_t^-1 at the eigenvalue lam
        of S (the masses appear once: no dependency in interval arithmetic over them)."""
        return 1.0 - (I0 + m0 * lam) / (It + mt * lam)

    def _dominant_corner(self, lam_lo: float, lam_hi: float, d_lo: Arr, d_hi: Arr) -> str | None:
        """``"lo"`` if ``|phi(lam, lo)| >= |phi(lam, hi)|`` on [lam_lo, lam_hi] (interval arithmetic on 256
        sub-intervals), ``"hi"`` if the reverse holds, else None; the corners are the lumped masses
        ``theta_0 + d_lo`` and ``theta_0 + d_hi``."""
        m0, I0, _ = self.model.params.inertial_vector()
        lam = ca.SX.sym("lam")
        dlo, dhi = ca.SX.sym("dlo", 2), ca.SX.sym("dhi", 2)

        def phi(d: ca.SX) -> ca.SX:  # phi = dm / m_t - (kappa / m_t) / (I_t + m_t lam): lam once (no dependency)
            mt, It = m0 + d[0], I0 + d[1]
            return d[0] / mt - ((mt * I0 - m0 * It) / mt) / (It + mt * lam)

        diff = ca.fabs(phi(dlo)) - ca.fabs(phi(dhi))
        fn = IntervalFunction(ca.Function("phi_dominance", [lam, dlo, dhi], [diff]))
        edges = np.linspace(lam_lo, lam_hi, 257)
        edges[0], edges[-1] = lam_lo, lam_hi
        k = len(edges) - 1
        a, b = np.tile(d_lo[:2], (k, 1)), np.tile(d_hi[:2], (k, 1))
        res = fn([edges[:-1, None], a, b], [edges[1:, None], a, b], strict=False)
        if not res.valid.all():
            return None
        if np.all(res.lo[0] >= 0):
            return "lo"
        if np.all(res.hi[0] <= 0):
            return "hi"
        return None

    def _norm_max(self, name: str, upper: BoxBound, point: Callable[[Arr], Arr], tol: float, max_boxes: int,
                  show_progress: bool) -> BranchResult:
        """A branch-and-bound of a norm over the workspace coordinates (with the symmetry slack)."""
        lo, hi, _, _ = self.domain()
        prog = _progress(show_progress, name)
        res = branch_and_bound(upper, point, lo, hi, tol=tol, max_boxes=max_boxes, progress=prog)
        if prog is not None:
            sys.stderr.write("\r" + " " * 70 + "\r")
        if self.symmetry:
            res = dataclasses.replace(res, certified=res.certified + _SYMMETRY_SLACK * abs(res.certified))
        return res

    def disturbance_bound(self, beta1: float, beta2: float, K_c: float, V_m: float, *, sampled: Bound | None = None,
                          tol: float = DEFAULT_TOLERANCE, max_boxes: int = DEFAULT_MAX_BOXES,
                          show_progress: bool = False) -> RigorousBound:
        """Certified upper bound of l_d = max ||d|| (eq. (3), (8)), from certified beta1 (lower), beta2 and K_c (upper).

        **The identity.** The true robot ``M_t qdd + C_t qd + G_t + w_f = tau`` (``w_f = b qd + c + w``)
        and the nominal one ``M_0 qdd + C_0 qd + G_0 + d = tau`` give ``d = tau - M_0 qdd - C_0 qd - G_0``
        at ``qdd = M_t^-1 (tau - C_t qd - G_t - w_f)``. In Codourey's model (checked on the
        SX graphs, :meth:`_check_mass_structure`) ``M = m_nt S + I_b 1``, ``C = m_nt C_1``,
        ``G = m_nt G_1 + m_g G_3``. With ``Phi = Delta M M_t^-1 = phi(S)``, ``phi(lam) = 1 - (I_0 +
        m_0 lam) / (I_t + m_t lam)`` (Delta M and M_t are functions of the one matrix S, so they
        commute) and ``kappa = m_t I_0 - m_0 I_t``::

            d = Phi tau + (1 - Phi) w_f + kappa M_t^-1 (G_1 + C_1 qd) + (Delta m_g - m_g,t Phi) G_3,

        since ``Delta m - m_t phi(S) = kappa M_t^-1``: the gravity and Coriolis mismatches largely
        cancel (kappa vanishes when the masses are all off by the same factor), which the
        term-by-term bound of the previous version lost.

        **The bound.** The eigenvalues of S lie in ``[lam_lo, lam_hi] = [(beta1 - I_0) / m_0,
        (beta2 - I_0) / m_0]`` (rounded outwards) on the whole workspace, ``phi`` is monotone in
        lam (a Moebius map, derivative ``kappa / (I_t + m_t lam)^2``) and increasing in I_t and m_t.
        By the triangle inequality::

            ||d|| <= ||Phi tau|| + ||1 - Phi|| W_f + |kappa| / (I_t + m_t lam_lo) (K_1 + K_c V_m^2 / m_0)
                     + K_3 max_lam |Delta m_g - m_g,t phi(lam)|

        with ``W_f = b V_m + sqrt(3) f_c + W`` (``||c|| <= sqrt(3) f_c``, ``||w|| <= W``),
        ``||1 - Phi|| = max_lam |1 - phi(lam)|`` (at the ends of the range), ``||C_1 qd|| <=
        K_c V_m^2 / m_0`` (``C_0 = m_0 C_1``), ``||M_t^-1|| <= 1 / (I_t + m_t lam_lo)`` and
        ``K_1 >= max ||G_1||``, ``K_3 >= max ||G_3||`` over the workspace, each certified by its own
        branch-and-bound (the interval G of the unit lumped masses, as K_G). The torque term:
        ``||Phi tau|| <= T sqrt(3) max_lam |phi(lam)|`` always, and, sharper, ``<= A`` with
        ``A = max over the workspace and the torque vertices of ||phi_c(S) tau_v||``, where
        ``phi_c`` is phi at the corner c (lowest or highest I_t and m_t of the mass box) whose
        ``|phi_c(lam)|`` dominates the other corner's on the whole eigenvalue range (checked
        in interval arithmetic): phi at any masses lies between the two corners' for each
        eigenvalue, so ``||phi(S) tau||^2 = sum_i phi(lam_i)^2 (e_i . tau)^2 <= ||phi_c(S) tau||^2``;
        the maximum over the torque box is at a vertex (convexity). A is enclosed by a
        branch-and-bound over the workspace (second-order form of phi_c(S(q(u))), tolerance
        tol / 10). The right side, a function of the lumped masses alone, is then maximised
        over the box of the true link masses (the lumped masses are linear in them) by an
        interval branch-and-bound (tolerance tol / 20), raised by a relative 1e-12 for the
        rounded constants of the model.

        The best point value is the larger of the sampled one and ``||d||`` (the engine's own
        d) at the maximiser of A, with the dominant corner's link masses, the torque vertex
        found, the Coulomb vertex, w_ext and qd (``+-V_m``) along the direction of ``Phi tau``.

        Parameters
        ----------
        beta1, beta2, K_c : float
            Certified lower bound of beta1, upper bounds of beta2 and K_c.
        V_m : float
            The joint speed bound [rad/s].
        sampled : Bound, optional
            The sampled l_d (the initial best point value).
        tol : float
            The gap to reach (default 2 %).
        max_boxes : int
            Box budget of each of the branch-and-bounds.
        show_progress : bool
            Progress on stderr.

        Returns
        -------
        RigorousBound
            The best point value, the certified bound, boxes and time of all the searches, and
            the terms in its method line.

        Raises
        ------
        ConfigError
            For a mismatch with an acceleration bound (not the torque-limited form), a model
            without Codourey's structure, or bounds of beta1, beta2 that give no range of the
            eigenvalues of S.
        """
        from .params import lumped_masses  # noqa: PLC0415

        t0 = time.perf_counter()
        eng = self.engine
        if not eng.torque_mode:
            raise ConfigError("the certified l_d covers the torque-limited mismatch (no acceleration_bound) only")
        self._check_mass_structure()
        mm, par = eng.mismatch, self.model.params
        m0, I0, g0 = par.inertial_vector()
        lam_lo = max(float(np.nextafter(np.nextafter(beta1 - I0, -np.inf) / m0, -np.inf)), 0.0)
        lam_hi = float(np.nextafter(np.nextafter(beta2 - I0, np.inf) / m0, np.inf))
        if not (math.isfinite(lam_hi) and lam_hi >= lam_lo):
            raise ConfigError(f"no certified l_d: beta2 = {beta2!r} gives no range of the eigenvalues of S")
        # the link masses (the mismatch's box; fixed ones held) and their lumped masses, rigorously
        t_lo, t_hi = (np.asarray(a, dtype=float) for a in eng._box)
        act = np.flatnonzero(t_hi > t_lo)
        fixed = len(act) == 0
        if fixed:  # no link mass varies: one degenerate coordinate
            act = np.array([0])
        th = ca.SX.sym("theta", len(act))
        full = [ca.DM(t_lo[i]) for i in range(len(t_lo))]
        for k, i in enumerate(act):
            full[i] = th[k]
        raw = dict(zip(mm.parameter_names, full))
        mt, It, mgt = lumped_masses(raw["plate_mass"], raw["payload_mass"], raw["upper_arm_mass"], raw["forearm_mass"],
                                    raw["elbow_mass"], raw["motor_inertia"], upper_arm_length=par.upper_arm_length,
                                    gear_ratio=par.gear_ratio, share=par.forearm_elbow_share)
        lum = IntervalFunction(ca.Function("lumped", [th], [ca.vertcat(mt, It, mgt)]))([t_lo[act][None]],
                                                                                        [t_hi[act][None]])
        l_lo, l_hi = lum.lo[0][0], lum.hi[0][0]
        l0 = np.array([m0, I0, g0])
        tl = par.torque_limit
        r3 = float(np.nextafter(math.sqrt(3.0), np.inf))
        up = lambda v: float(np.nextafter(v * (1.0 + 4 * _EPS), np.inf))  # noqa: E731 - a few rounded operations
        boxes = 0
        notes = []
        # 1. the torque term over the workspace, at the dominant corner of (I_t, m_t)
        best = sampled.value if sampled is not None else 0.0
        A = math.inf
        d_lo, d_hi = np.nextafter(l_lo - l0, -np.inf), np.nextafter(l_hi - l0, np.inf)
        corner = self._dominant_corner(lam_lo, lam_hi, d_lo, d_hi)
        if np.all(np.abs(np.concatenate([d_lo[:2], d_hi[:2]])) <= 1e-12 * np.tile(l0[:2], 2)):
            # m_nt and I_b known to 1e-12: the torque term's closed form below is under 1e-11 N m
            notes.append("torque term T sqrt(3) max |phi| (the travelling mass and the arm inertia are known)")
        elif corner is not None:
            dlum = (d_lo if corner == "lo" else d_hi).copy()
            dlum[2] = 0.0  # M does not depend on m_g
            res = self._norm_max("l_d (torque term)", self._torque_upper(dlum), self._torque_point(dlum), tol / 10,
                                 max_boxes, show_progress)
            A, boxes = res.certified, boxes + res.boxes
            notes.append(f"torque term max ||phi_{corner}(S) tau_v|| <= {A:.5g} ({res.boxes} boxes)")
            if np.all(np.isfinite(res.best_point)):
                best = max(best, self._disturbance_point(res.best_point, t_lo if corner == "lo" else t_hi, dlum, V_m))
        else:
            notes.append("torque term T sqrt(3) max |phi| (no corner of the masses dominates)")
        # 2. the gravity bases G_1 (travelling mass) and G_3 (arms) over the workspace
        K = []
        for k in (0, 2):
            e = [0.0, 0.0, 0.0]
            e[k] = 1.0
            res = self._norm_max(f"l_d (||G({e})||)", self._gravity_upper(e),
                                 lambda U, e=e: self._gravity_point(U, e), tol, max_boxes, show_progress)
            K.append(res.certified)
            boxes += res.boxes
        if not all(math.isfinite(k) for k in K):
            return RigorousBound("l_d", "max", best, math.inf, boxes, time.perf_counter() - t0, False, tol,
                                 "no finite enclosure of ||G_1|| or ||G_3|| within the box budget")
        K1 = up(up(K[0]) + up(up(K_c * V_m) * V_m / m0))
        K3 = K[1]
        W_f = up(up(mm.viscous_friction * V_m) + up(r3 * mm.coulomb_friction) + float(mm.disturbance_bound))
        # 3. the right side as a function of the link masses, maximised over their box
        phis = [self._phi_expr(lam, mt, It, m0, I0) for lam in (lam_lo, lam_hi)]
        kappa = mt * I0 - m0 * It
        terms = {
            "torque": ca.fmin(A, up(tl * r3) * ca.fmax(ca.fabs(phis[0]), ca.fabs(phis[1]))),
            "friction, w_ext": W_f * ca.fmax(ca.fabs(1.0 - phis[0]), ca.fabs(1.0 - phis[1])),
            "gravity, Coriolis (kappa)": K1 * ca.fabs(kappa) / (It + mt * lam_lo),
            "arms' gravity": K3 * ca.fmax(ca.fabs((mgt - g0) - mgt * phis[0]), ca.fabs((mgt - g0) - mgt * phis[1])),
        }
        env = ca.Function("l_d_envelope", [th], [ca.cse(ca.vertcat(sum(terms.values()), *terms.values()))])
        env_iv = IntervalFunction(env)
        width = t_hi[act] - t_lo[act]

        def upper(lo: Arr, hi: Arr) -> tuple[Arr, NDArray[np.bool_], Arr]:
            r = env_iv([lo], [hi], strict=False)
            mid = 0.5 * (lo + hi)
            n, d = lo.shape
            probe = np.repeat(mid[:, None, :], 2 * d, axis=1)
            for j in range(d):
                probe[:, 2 * j, j], probe[:, 2 * j + 1, j] = lo[:, j], hi[:, j]
            v = np.array(env.map(n * 2 * d)(probe.reshape(-1, d).T))[0].reshape(n, d, 2)
            contrib = np.abs(v[:, :, 1] - v[:, :, 0]) + 1e-9 * (hi - lo) / np.where(width > 0, width, 1.0)
            return r.hi[0][:, 0], r.valid, contrib

        def point(P: Arr) -> Arr:
            return np.array(env.map(len(P))(P.T))[0]

        verts = np.array([[t_hi[act][j] if (i >> j) & 1 else t_lo[act][j] for j in range(len(act))]
                          for i in range(2 ** len(act))]) if len(act) <= 10 else t_lo[act][None]
        vv = point(verts)
        if not fixed:
            prog = _progress(show_progress, "l_d (masses)")
            res = branch_and_bound(upper, point, t_lo[act], t_hi[act], best=float(vv.max()),
                                   best_point=verts[int(vv.argmax())], tol=tol / 20, max_boxes=max_boxes,
                                   progress=prog)
            if prog is not None:
                sys.stderr.write("\r" + " " * 70 + "\r")
            boxes, top, worst = boxes + res.boxes, res.certified, res.best_point
        else:  # the link masses are known: the enclosure at that point
            top, worst = float(upper(t_lo[act][None], t_hi[act][None])[0][0]), verts[0]
        cert = float(np.nextafter(top * (1.0 + 1e-12), np.inf))
        at = np.array(env(worst)).ravel()
        method = ("d = Phi tau + (1 - Phi) w_f + kappa M_t^-1 (G_1 + C_1 qd) + (dm_g - m_g,t Phi) G_3 "
                  "(Phi = Delta M M_t^-1 = phi(S)); triangle inequality between the four terms, each bounded from the "
                  "certified beta1, beta2, K_c, ||G_1||, ||G_3|| and, for the torque term, a branch-and-bound over the "
                  "workspace; maximised over the link masses by interval branch-and-bound: "
                  + ", ".join(f"{k} {v:.4g}" for k, v in zip(terms, at[1:])) + " N m at the worst masses; "
                  + "; ".join(notes))
        return RigorousBound("l_d", "max", best, cert, boxes, time.perf_counter() - t0, cert - best <= tol * best,
                             tol, method)

    def _disturbance_point(self, u: Arr, theta: Arr, dlum: Arr, V_m: float) -> float:
        """``||d||`` (the engine's own d) at the workspace point u, link masses theta and the torque vertex of
        the largest ``||Phi tau_v||``, with the Coulomb vertex, w_ext and ``qd = +-V_m`` along ``Phi tau``
        (a point value)."""
        eng = self.engine
        mm = eng.mismatch
        _, fn = self._torque_functions(dlum)
        U = np.asarray(u, dtype=float)[None, :3]
        P = np.array(fn(U[0])).reshape(3, 3).T
        tl = self.model.params.torque_limit
        tv = tl * np.array([[s1, s2, s3] for s1 in (-1.0, 1.0) for s2 in (-1.0, 1.0) for s3 in (-1.0, 1.0)])
        y = tv @ P.T
        k = int(np.argmax(np.linalg.norm(y, axis=1)))
        cands = []
        for tau in (tv[k], -tv[k]):
            yh = P @ tau
            yh = yh / np.linalg.norm(yh)
            for s in (1.0, -1.0):
                cands.append((tau, s * V_m * yh, mm.coulomb_friction * np.sign(yh), mm.disturbance_bound * yh))
        n = len(cands)
        Q = np.repeat(self._q_of(U), n, axis=0)
        tau, qd, cc, w = (np.array([c[k] for c in cands]) for k in range(4))
        d = eng._disturbance(Q, qd, np.tile(theta, (n, 1)), tau, cc, w)
        return float(np.linalg.norm(d, axis=1).max())

    # ------------------------------------------------------------ running one bound
    def compute(self, name: str, *, sampled: Bound | None = None, V_m: float | None = None,
                tol: float = DEFAULT_TOLERANCE, max_boxes: int = DEFAULT_MAX_BOXES,
                show_progress: bool = False, K_c: RigorousBound | None = None) -> RigorousBound:
        """Enclose bound ``name`` (beta1, beta2, K_c, K_G, mu, l_d) by branch-and-bound.

        Parameters
        ----------
        name : str
            beta1, beta2, K_c, K_G, mu or l_d.
        sampled : Bound, optional
            The sampled (and refined) value: the initial best, for pruning.
        V_m : float, optional
            The joint speed bound [rad/s] (mu and l_d).
        tol : float
            Relative gap to reach (default 2 %).
        max_boxes : int
            Box budget.
        show_progress : bool
            Progress on stderr.
        K_c : RigorousBound, optional
            For mu: the enclosure of K_c already computed (mu = K_c V_m).

        Returns
        -------
        RigorousBound
            The best value found, the certified side, the gap, the boxes used and the time.
        """
        prog = _progress(show_progress, name)
        lo, hi, _, _ = self.domain()
        if name in ("mu", "l_d") and V_m is None:
            raise ConfigError(f"{name} needs the joint speed bound V_m")
        if name == "mu":
            kc = K_c if K_c is not None else self.compute("K_c", tol=tol, max_boxes=max_boxes,
                                                          show_progress=show_progress)
            best = kc.best * V_m
            if sampled is not None:
                best = max(best, sampled.value)
            cert = float(np.nextafter(kc.certified * V_m, np.inf))
            return RigorousBound("mu", "max", best, cert, kc.boxes, kc.seconds, (cert - best) <= tol * best,
                                 tol, "K_c enclosure times V_m (C is linear in qd)")
        if name == "l_d":
            raise ConfigError("l_d is enclosed from beta1, beta2 and K_c: use rigorous_bounds (or disturbance_bound)")
        sense = "min" if name == "beta1" else "max"
        sign = -1.0 if sense == "min" else 1.0
        init = sign * sampled.value if sampled is not None else -math.inf
        if name in ("beta1", "beta2"):
            upper, point = self._eig_upper(sense), self._eig_point(sense)
            method = ("M(q(u)) in the second-order mean-value form (Jacobian in affine arithmetic); extreme "
                      "eigenvalues of the linear part at the noise vertices (concave/convex), Weyl for the rest")
        elif name == "K_G":
            upper, point = self._gravity_upper(), self._gravity_point
            method = "interval G (mean-value form), farthest corner of the interval vector"
        elif name == "K_c":
            upper, point = self._coriolis_upper(), self._coriolis_point
            lo = np.array([np.concatenate([lo, [-1.0, -1.0, f]]) for f in range(3)])
            hi = np.array([np.concatenate([hi, [1.0, 1.0, f]]) for f in range(3)])
            method = ("C = sum_m v_m C_m, C_m(q(u)) enclosed by the second-order mean-value form (Jacobian in "
                      "affine arithmetic) over the workspace coordinates; v on three faces of the cube "
                      "(||C(-v)|| = ||C(v)||), each face rectangle projected onto its centre's tangent plane, "
                      "||C(v)|| <= max over its corners and the noise vertices (convexity); "
                      "||A + E||_2 <= ||A||_2 + ||E||_2")
        else:
            raise ConfigError(f"no rigorous bound for {name!r}")
        res = branch_and_bound(upper, point, lo, hi, best=init, tol=tol, max_boxes=max_boxes, progress=prog,
                               batch=4 * _BATCH if name == "K_c" else _BATCH)
        if prog is not None:
            sys.stderr.write("\r" + " " * 70 + "\r")
        cert = res.certified
        if self.symmetry:
            cert += _SYMMETRY_SLACK * abs(cert)
            method += "; sector 0 <= theta <= pi/3 by the robot's symmetry"
        return RigorousBound(name, sense, sign * res.best, sign * cert, res.boxes, res.seconds,
                             res.converged, tol, method)


def alpha_between_samples(qd: ArrayLike, qdd: ArrayLike, lam: float, h: float) -> tuple[float, float, float]:
    """alpha of (9) over a finely sampled trajectory, with the variation between its samples.

    ``a(t) = qdd_d + lambda qd_d`` is smooth between the switching instants of the time law
    (the paper's parabolic law: constant path acceleration per phase, so ``d/dt a``
    depends only on the path geometry and the path speed and acceleration, both bounded by
    the law's v_max, a_max). Over a step of length h, ``||a||`` exceeds the larger of its
    two end samples by at most ``L h``, also across one jump (each side is Lipschitz),
    where L bounds ``||d/dt a||`` within the phases. L is taken as twice the largest
    difference quotient ``||a_{k+1} - a_k|| / h`` over the steps without a jump (a jump:
    a quotient above 20 times the median); this is an estimate from the fine samples, not
    an interval enclosure.

    Parameters
    ----------
    qd, qdd : array_like, shape (N, 3)
        Desired joint speeds and accelerations at step h.
    lam : float
        lambda [1/s].
    h : float
        Sampling step [s].

    Returns
    -------
    best, certified, L : float
        Largest sampled ``||a||``, that plus ``L h``, and L [rad/s^3].
    """
    a = np.asarray(qdd, dtype=float) + lam * np.asarray(qd, dtype=float)
    f = np.linalg.norm(a, axis=1)
    q = np.linalg.norm(np.diff(a, axis=0), axis=1) / h
    smooth = q <= 20.0 * max(float(np.median(q)), 1e-300)
    L = 2.0 * float(q[smooth].max()) if smooth.any() else float(q.max())
    best = float(f.max())
    return best, float(np.nextafter(best + L * h, np.inf)), L


def rigorous_bounds(bounds: Bounds, engine: BoundsEngine, *, names: Sequence[str] | None = None,
                    tol: float = DEFAULT_TOLERANCE, max_boxes: int | None = None,
                    alpha_fine: tuple[ArrayLike, ArrayLike, float] | None = None,
                    show_progress: bool | None = None) -> RigorousBounds:
    """Certified enclosures of the sampled ``bounds`` (same model, workspace, mismatch, V_m).

    Parameters
    ----------
    bounds : Bounds
        The sampled bounds (initial best values; V_m and lambda).
    engine : BoundsEngine
        The engine that computed them.
    names : sequence of str, optional
        Which bounds (default: every one that ``bounds`` has, V_m excepted: it is given or
        derived, not a maximum over a set).
    tol : float
        Gap of each branch-and-bound.
    max_boxes : int, optional
        Budget of each branch-and-bound (default :data:`DEFAULT_MAX_BOXES`).
    alpha_fine : (qd, qdd, h), optional
        The trajectory resampled at step h, for alpha between samples.
    show_progress : bool, optional
        Progress on stderr (default: when it is a terminal).

    Returns
    -------
    RigorousBounds
        One enclosure per bound computed.
    """
    t0 = time.perf_counter()
    show = sys.stderr.isatty() if show_progress is None else show_progress
    rig = RigorousEngine(engine)
    order = [n for n in ("beta1", "beta2", "K_c", "K_G", "mu") if bounds.get(n) is not None]
    want_ld = bounds.l_d is not None and bounds.V_m is not None and (names is None or "l_d" in names)
    if names is not None:
        order = [n for n in order if n in names]
    notes = []
    out: dict[str, RigorousBound] = {}
    V_m = bounds.V_m.value if bounds.V_m is not None else None
    if "mu" in order and "K_c" not in order:
        order.insert(order.index("mu"), "K_c")  # mu is K_c's enclosure times V_m
    if want_ld:  # l_d is bounded from the enclosures of beta1, beta2 and K_c
        order = [n for n in ("beta1", "beta2", "K_c") if n not in order] + order
    for n in order:
        budget = max_boxes if max_boxes is not None else DEFAULT_MAX_BOXES
        out[n] = rig.compute(n, sampled=bounds.get(n), V_m=V_m, tol=tol, max_boxes=budget,
                             show_progress=show, K_c=out.get("K_c"))
    if want_ld:
        b1, b2, kc = out["beta1"], out["beta2"], out["K_c"]
        if all(math.isfinite(b.certified) for b in (b1, b2, kc)):
            out["l_d"] = rig.disturbance_bound(b1.certified, b2.certified, kc.certified, V_m, sampled=bounds.l_d,
                                               tol=tol, max_boxes=max_boxes if max_boxes is not None
                                               else DEFAULT_MAX_BOXES, show_progress=show)
        else:
            notes.append("l_d: no certified bound (beta1, beta2 or K_c has no finite enclosure)")
    if names is not None:
        out = {k: v for k, v in out.items() if k in names}
    if bounds.alpha is not None and alpha_fine is not None and (names is None or "alpha" in names):
        t1 = time.perf_counter()
        qd, qdd, h = alpha_fine
        best, cert, L = alpha_between_samples(qd, qdd, bounds.lam, h)
        best = max(best, bounds.alpha.value)
        cert = max(cert, best)
        out["alpha"] = RigorousBound("alpha", "max", best, cert, 0, time.perf_counter() - t1,
                                     cert - best <= tol * best, tol,
                                     f"trajectory resampled at {h:g} s; + L h between samples, "
                                     f"L = {L:.4g} rad/s^3 (estimated from the samples)")
    return RigorousBounds(out, tol, time.perf_counter() - t0, tuple(notes))


# ---------------------------------------------------------------------------- the verdict
#: What the theorem's conditions (15)-(17) need, and which side of each enclosure they use.
_NEEDED = ("beta2", "K_c", "K_G", "mu", "V_m", "alpha", "l_d")


@dataclass(frozen=True)
class RigorousVerdict:
    """The verdict on gains with the certified side of every bound.

    (15)-(17) are evaluated with the certified upper bounds of beta2, K_c, K_G, mu, alpha
    and l_d (V_m is given or derived, not a maximum: it is used as it is); beta1 must have
    a certified lower bound > 0 (V of (18) positive definite). A bound without an
    enclosure (not computed, or no finite box bound within the budget) means no verdict
    of "certified": the certificate is not a guarantee then, and says which bound is missing.
    """

    inequalities: tuple[Any, ...]
    """(15), (16), (17) with the certified values."""
    values: dict[str, float]
    """The values used."""
    missing: tuple[str, ...]
    """Bounds without a certified enclosure."""
    beta1_lower: float | None = None

    @property
    def certified(self) -> bool:
        """True when every needed bound is enclosed, beta1 > 0 and (15)-(17) hold with them."""
        return (not self.missing and all(i.holds for i in self.inequalities)
                and self.beta1_lower is not None and self.beta1_lower > 0)

    def verdict(self) -> str:
        """One plain sentence, saying that the certified side was used."""
        failing = [f"({i.id}) fails by {-i.margin:.4g} {i.unit} ({100 * i.relative_margin:.1f} %)"
                   for i in self.inequalities if not i.holds]
        if self.missing:
            return ("NOT CERTIFIED (rigorous): no certified enclosure of " + ", ".join(self.missing)
                    + " (their sampled values are estimates, not a guarantee)"
                    + ("; with the certified values where there are some, " + "; ".join(failing) if failing
                       else "; the inequalities hold with the values available") + ".")
        if self.beta1_lower is None or not self.beta1_lower > 0:
            return "NOT CERTIFIED (rigorous): the certified lower bound of beta1 is not > 0."
        if self.certified:
            worst = min(self.inequalities, key=lambda i: i.relative_margin)
            return (f"CERTIFIED (rigorous): (15), (16) and (17) hold with the certified bounds; the "
                    f"smallest relative margin is {100 * worst.relative_margin:.1f} % in ({worst.id}).")
        return "NOT CERTIFIED (rigorous, certified bounds used): " + "; ".join(failing) + "."

    def as_dict(self) -> dict[str, Any]:
        """For JSON."""
        return {"certified": self.certified, "verdict": self.verdict(), "used": "certified",
                "values": dict(self.values), "missing": list(self.missing),
                "beta1_lower": self.beta1_lower,
                "inequalities": [i.as_dict() for i in self.inequalities]}


def rigorous_verdict(gains: Any, sampled: Mapping[str, float], rig: RigorousBounds) -> RigorousVerdict:
    """(15)-(17) for ``gains`` with the certified side of ``rig`` (see :class:`RigorousVerdict`).

    Parameters
    ----------
    gains : Gains
        The gains of the laws (10)-(14).
    sampled : mapping
        The sampled bound values (V_m is taken from here; other bounds only where the
        rigorous one is missing, for display, and the verdict then is not "certified").
    rig : RigorousBounds
    """
    from .certificate import inequalities  # noqa: PLC0415 - certificate imports bounds, as we do

    values: dict[str, float] = {}
    missing = []
    for name in _NEEDED:
        if name == "V_m":
            values[name] = float(sampled[name])
            continue
        b = rig.get(name)
        if b is None or not math.isfinite(b.certified):
            missing.append(name)
            values[name] = float(sampled[name])
        else:
            values[name] = float(b.certified)
    b1 = rig.get("beta1")
    beta1 = b1.certified if b1 is not None and math.isfinite(b1.certified) else None
    if beta1 is None:
        missing.append("beta1")
    return RigorousVerdict(inequalities(gains, values), values, tuple(missing), beta1)


#: Box budget of the report's certified bounds (the cheap ones; see :func:`report_section`).
REPORT_MAX_BOXES = 60_000


def report_section(study: Any) -> list[Any]:
    """The report's section: certified bounds next to the sampled ones, and the verdict on the certified side.

    The cheap setting keeps ``make report`` short: beta1, beta2 and K_G (about 2 s together,
    one computation for both cases, as they depend on the workspace only) and alpha per case
    (resampled trajectory); K_c, mu and l_d (the branch-and-bounds of K_c and l_d take about
    20 s and 8 s on two idle cores; mu follows from K_c) are left to ``delta-ctrl certify --rigorous``. The verdict
    uses the certified side, so it cannot be "certified" while a bound lacks an enclosure:
    it says which.
    """
    from .tables import Heading, Paragraph  # noqa: PLC0415
    from .trajectory import case_trajectory  # noqa: PLC0415

    out: list[Any] = [Paragraph(
        "The sampled bounds estimate a maximum from below (beta1's minimum from above). Here the bounds are "
        "enclosed by branch-and-bound over the model's CasADi graph (outward-rounded interval and affine "
        "arithmetic, second-order mean-value forms, gap 2 %), and the verdict uses the certified side. The report "
        "computes the quick ones (beta1, beta2, K_G, alpha); 'delta-ctrl certify --rigorous' computes every one, "
        "K_c, mu and l_d included (the branch-and-bounds of K_c and l_d take about half a minute).")]
    shared: RigorousBounds | None = None
    for c, cs in study.cases.items():
        b = cs.certificate.bounds
        if shared is None:
            shared = rigorous_bounds(b, study.engine, names=("beta1", "beta2", "K_G"), max_boxes=REPORT_MAX_BOXES,
                                     show_progress=False)
        fine = case_trajectory(c, model=study.model, dt=cs.trajectories["paper"].dt / 20
                               if "paper" in cs.trajectories else 5e-5)
        alpha = rigorous_bounds(b, study.engine, names=("alpha",), alpha_fine=(fine.qd, fine.qdd, fine.dt),
                                show_progress=False)
        rig = RigorousBounds({**shared.bounds, **alpha.bounds}, shared.tolerance, shared.seconds + alpha.seconds,
                             ("K_c, mu, l_d: computed by 'delta-ctrl certify --rigorous' only (not in the report)",
                              *shared.notes))
        verdict = rigorous_verdict(cs.certificate.gains, b.values(), rig)
        out += [Heading(f"Case {c}"), rig.table(b.values()),
                Paragraph(f"Sampled verdict: {cs.certificate.verdict()}", "ok" if cs.certificate.certified else "fail"),
                Paragraph(f"Verdict on the certified side (the one a guarantee needs): {verdict.verdict()}",
                          "ok" if verdict.certified else "fail")]
    return out
