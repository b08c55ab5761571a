"""Geometric paths of the plate: straight lines, semi-ellipses and their chains (paper, section 4).

The paper's experiments drive the plate along "a combination of semi-elliptic [arcs] and
straight lines" from (0, 0, -0.37) m to (0, 0, -0.43) m; its Fig. 2 is missing, and
docs/conventions.md, 'Reading of the paper' fixes the interpretation that :func:`paper_path` builds.

Every segment is parameterised by its **arc length** s in [0, L] and evaluates the
position p(s) and the derivatives p'(s) (the unit tangent) and p''(s) (the curvature
vector, orthogonal to p'). A :class:`CompositePath` chains segments end to end and is evaluated
with the global arc length; it knows where its tangent is discontinuous (a *cusp*: the
plate must stop there) and where only its curvature jumps (it need not).

The semi-ellipse ``p(theta) = c - a cos(theta) e1 + b sin(theta) e2``, theta in [0, pi],
has arc length ``S(theta) = b E(theta | 1 - a^2/b^2)`` (incomplete elliptic integral of
the second kind, :func:`scipy.special.ellipeinc`, accurate to rounding); the inverse
theta(s) is found by a safeguarded Newton iteration to a relative error below 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ellipeinc

from .config import check_positive, check_range, error_prefix, from_mapping, read_toml
from .errors import ConfigError, WorkspaceError

__all__ = [
    "Segment",
    "Line",
    "SemiEllipse",
    "CompositePath",
    "paper_path",
    "load_path",
    "MIN_SEGMENT_LENGTH",
    "CUSP_ANGLE",
]

#: Shortest segment accepted [m]; shorter ones are degenerate.
MIN_SEGMENT_LENGTH: float = 1e-6

#: Angle between consecutive tangents [rad] above which a junction is a cusp (a stop).
CUSP_ANGLE: float = 1e-6

#: Largest gap between the end of one segment and the start of the next [m].
JOIN_TOLERANCE: float = 1e-9

Vec3 = tuple[float, float, float]


#: Largest coordinate of a path point, and largest semi-ellipse height [m]: no Delta robot
#: reaches farther than 10 m from its base.
MAX_EXTENT: float = 10.0


def _point(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"'{name}' must be 3 finite numbers [m], got {value!r}") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"'{name}' must be 3 finite numbers [m], got {value!r}")
    if np.max(np.abs(arr)) > MAX_EXTENT:
        raise ConfigError(f"'{name}' must have coordinates in [-{MAX_EXTENT:g}, {MAX_EXTENT:g}] m, got {value!r}")
    return arr


def _fmt(p: ArrayLike) -> str:
    return "(" + ", ".join(f"{v:.6g}" for v in np.asarray(p, dtype=float).ravel()) + ")"


class Segment:
    """A smooth piece of path, parameterised by its arc length s in [0, length].

    Subclasses implement :meth:`evaluate`; ``p0``, ``p1`` and ``length`` are attributes.
    """

    p0: NDArray[np.float64]
    p1: NDArray[np.float64]
    length: float
    kind: str = "segment"

    def evaluate(self, s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Position and its first two arc-length derivatives.

        Parameters
        ----------
        s : array_like, shape (n,)
            Arc lengths in [0, length] [m] (clipped to it).

        Returns
        -------
        p, ps, pss : ndarray, shape (n, 3)
            p(s) [m], the unit tangent p'(s) [-] and the curvature vector p''(s) [1/m].
        """
        raise NotImplementedError

    def tangent(self, end: bool) -> NDArray[np.float64]:
        """Unit tangent at the start (``end=False``) or the end (``end=True``).

        Parameters
        ----------
        end : bool
            Which end.

        Returns
        -------
        ndarray
            Shape (3,), unit length.
        """
        _, ps, _ = self.evaluate(np.array([self.length if end else 0.0]))
        return ps[0]

    def describe(self) -> str:
        """One line: kind, end points and length.

        Returns
        -------
        str
            E.g. ``"line (0, 0, -0.4) -> (0.1, 0, -0.4) m, length 0.1 m"`` (a semi-ellipse adds its height).
        """
        return f"{self.kind} {_fmt(self.p0)} -> {_fmt(self.p1)} m, length {self.length:.6g} m"


class Line(Segment):
    """Straight segment from ``p0`` to ``p1``.

    Parameters
    ----------
    p0, p1 : array_like, shape (3,)
        End points [m]; they must be at least :data:`MIN_SEGMENT_LENGTH` apart.

    Raises
    ------
    ConfigError
        On non-finite points or a zero-length (degenerate) segment.
    """

    kind = "line"

    def __init__(self, p0: ArrayLike, p1: ArrayLike) -> None:
        self.p0 = _point(p0, "start")
        self.p1 = _point(p1, "end")
        d = self.p1 - self.p0
        self.length = float(np.linalg.norm(d))
        if not self.length >= MIN_SEGMENT_LENGTH:
            raise ConfigError(
                f"degenerate line {_fmt(self.p0)} -> {_fmt(self.p1)} m: length {self.length:.3g} m "
                f"< {MIN_SEGMENT_LENGTH:g} m"
            )
        self._e = d / self.length

    def evaluate(self, s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        sa = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        p = self.p0 + sa[:, None] * self._e
        ps = np.broadcast_to(self._e, p.shape).copy()
        return p, ps, np.zeros_like(p)


class SemiEllipse(Segment):
    """Half an ellipse from ``p0`` to ``p1`` (the chord is its major or minor diameter).

    ``p(theta) = c - a cos(theta) e1 + b sin(theta) e2`` for theta in [0, pi], with the
    centre ``c = (p0 + p1)/2``, ``a = |p1 - p0|/2`` along the chord direction e1, and
    ``b = height`` along e2, the part of ``up`` orthogonal to the chord.

    Parameters
    ----------
    p0, p1 : array_like, shape (3,)
        End points [m].
    height : float
        How far the arc rises from the chord [m], > 0.
    up : array_like, shape (3,), optional
        Direction of the rise; default +z, i.e. the vertical plane through p0 and p1.
        Another direction puts the ellipse in another plane through the chord.

    Raises
    ------
    ConfigError
        On a zero-length chord, ``height <= 0``, or ``up`` parallel to the chord.
    """

    kind = "semi-ellipse"

    def __init__(self, p0: ArrayLike, p1: ArrayLike, height: float, up: ArrayLike = (0.0, 0.0, 1.0)) -> None:
        self.p0 = _point(p0, "start")
        self.p1 = _point(p1, "end")
        check_range("height", height, 0.0, MAX_EXTENT, unit="m", lo_open=True)
        up_v = _point(up, "up")
        chord = self.p1 - self.p0
        c_len = float(np.linalg.norm(chord))
        if not c_len >= MIN_SEGMENT_LENGTH:
            raise ConfigError(
                f"degenerate semi-ellipse {_fmt(self.p0)} -> {_fmt(self.p1)} m: chord {c_len:.3g} m "
                f"< {MIN_SEGMENT_LENGTH:g} m"
            )
        e1 = chord / c_len
        w = up_v - float(up_v @ e1) * e1
        if not np.linalg.norm(w) > 1e-9 * max(1.0, float(np.linalg.norm(up_v))):
            raise ConfigError(f"'up' = {_fmt(up_v)} is parallel to the chord of the semi-ellipse")
        self.e1, self.e2 = e1, w / np.linalg.norm(w)
        self.centre = 0.5 * (self.p0 + self.p1)
        self.a, self.b = 0.5 * c_len, float(height)
        self.height = float(height)
        self.up = self.e2.copy()
        self._m = 1.0 - (self.a / self.b) ** 2
        self.length = float(self.arc_length(math.pi))

    def arc_length(self, theta: ArrayLike) -> NDArray[np.float64]:
        """S(theta) = integral of |p'(theta)| from 0: ``b E(theta | 1 - a^2/b^2)`` [m].

        Parameters
        ----------
        theta : array_like
            Angles [rad] in [0, pi].

        Returns
        -------
        ndarray
            Arc lengths [m], the shape of ``theta``.
        """
        return self.b * ellipeinc(np.asarray(theta, dtype=float), self._m)

    def _speed(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.hypot(self.a * np.sin(theta), self.b * np.cos(theta))

    def theta_of(self, s: ArrayLike) -> NDArray[np.float64]:
        """The inverse of :meth:`arc_length`: theta(s), relative error below 1e-12.

        Newton's method on the monotone S(theta) - s, kept inside a shrinking bracket
        (a bisection step whenever Newton would leave it), from the tabulated guess of
        :meth:`_theta_guess` (one step suffices there).

        Parameters
        ----------
        s : array_like
            Arc lengths [m] in [0, length].

        Returns
        -------
        ndarray
            Angles [rad], the shape of ``s``.
        """
        sa = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        lo = np.zeros_like(sa)
        hi = np.full_like(sa, math.pi)
        th = self._theta_guess(sa)
        tol = 1e-14 * self.length
        for _ in range(60):
            f = self.arc_length(th) - sa
            if np.all(np.abs(f) <= tol):
                break
            lo = np.where(f < 0, th, lo)
            hi = np.where(f > 0, th, hi)
            step = th - f / self._speed(th)
            th = np.where((step >= lo) & (step <= hi), step, 0.5 * (lo + hi))  # (a point already exact stays)
        else:  # pragma: no cover - the bracketed iteration converges for any a, b > 0
            raise ConfigError("arc-length inversion of the semi-ellipse did not converge")
        return th

    #: Intervals of the table behind :meth:`_theta_guess`.
    GUESS_INTERVALS = 256

    def _theta_guess(self, sa: NDArray[np.float64]) -> NDArray[np.float64]:
        """theta(s) from cubic Hermite interpolation of a table of (S(theta_k), theta_k), built once.

        With dtheta/dS = 1/|p'(theta)| at the nodes its error is ~1e-10 rad, so Newton's method
        in :meth:`theta_of` ends after one step (two evaluations of S instead of about six from
        the guess pi s / length).
        """
        table = self.__dict__.get("_guess_table")
        if table is None:
            th_k = np.linspace(0.0, math.pi, self.GUESS_INTERVALS + 1)
            s_k = self.arc_length(th_k)
            s_k[-1] = self.length
            table = self.__dict__["_guess_table"] = (s_k, th_k, 1.0 / self._speed(th_k))
        s_k, th_k, dth = table
        k = np.clip(np.searchsorted(s_k, sa, side="right") - 1, 0, s_k.size - 2)
        h = s_k[k + 1] - s_k[k]
        t = (sa - s_k[k]) / h
        t2 = t * t
        t3 = t2 * t
        return ((2 * t3 - 3 * t2 + 1) * th_k[k] + (t3 - 2 * t2 + t) * h * dth[k]
                + (-2 * t3 + 3 * t2) * th_k[k + 1] + (t3 - t2) * h * dth[k + 1])

    def evaluate(self, s: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        th = self.theta_of(s)
        c, sn = np.cos(th)[:, None], np.sin(th)[:, None]
        a, b, e1, e2 = self.a, self.b, self.e1, self.e2
        p = self.centre - a * c * e1 + b * sn * e2
        pt = a * sn * e1 + b * c * e2  # dp/dtheta
        ptt = a * c * e1 - b * sn * e2
        sig2 = np.sum(pt * pt, axis=1, keepdims=True)
        ps = pt / np.sqrt(sig2)
        pss = (ptt - np.sum(pt * ptt, axis=1, keepdims=True) / sig2 * pt) / sig2
        return p, ps, pss

    def describe(self) -> str:
        return super().describe() + f", height {self.height:.6g} m"


class CompositePath:
    """Segments chained end to end, evaluated with the global arc length.

    Parameters
    ----------
    segments : sequence of Segment
        At least one; each must start where the previous one ends (within 1e-9 m).
    name : str, optional
        A label for reports.

    Attributes
    ----------
    breaks : ndarray, shape (n_segments + 1,)
        Arc length at the start of each segment, and the total length last [m].
    cusps : tuple of int
        Indices into ``breaks`` of the interior junctions where the tangent turns by more
        than :data:`CUSP_ANGLE` (the plate must be at rest there).
    stops : ndarray
        Arc lengths where the plate is at rest: start, cusps, end [m].
    """

    def __init__(self, segments: list[Segment] | tuple[Segment, ...], name: str = "path") -> None:
        segs = tuple(segments)
        if not segs:
            raise ConfigError("a path needs at least one segment")
        for k in range(1, len(segs)):
            gap = float(np.linalg.norm(segs[k].p0 - segs[k - 1].p1))
            if gap > JOIN_TOLERANCE:
                raise ConfigError(
                    f"segment {k + 1} starts at {_fmt(segs[k].p0)} m but segment {k} ends at "
                    f"{_fmt(segs[k - 1].p1)} m (gap {gap:.3g} m > {JOIN_TOLERANCE:g} m)"
                )
        self.segments = segs
        self.name = name
        self.breaks = np.concatenate([[0.0], np.cumsum([s.length for s in segs])])
        cusps = []
        self.turn_angles = []
        for k in range(1, len(segs)):
            t0, t1 = segs[k - 1].tangent(True), segs[k].tangent(False)
            ang = float(np.arccos(np.clip(t0 @ t1, -1.0, 1.0)))
            self.turn_angles.append(ang)
            if ang > CUSP_ANGLE:
                cusps.append(k)
        self.cusps = tuple(cusps)
        self.stops = np.array([0.0, *self.breaks[list(self.cusps)], self.length])

    @property
    def length(self) -> float:
        """Total arc length [m]."""
        return float(self.breaks[-1])

    @property
    def start(self) -> NDArray[np.float64]:
        """First point [m]."""
        return self.segments[0].p0.copy()

    @property
    def end(self) -> NDArray[np.float64]:
        """Last point [m]."""
        return self.segments[-1].p1.copy()

    def segment_index(self, s: ArrayLike, side: str = "right") -> NDArray[np.int64]:
        """Index of the segment holding each arc length; at a junction, ``side`` picks it.

        Parameters
        ----------
        s : array_like
            Global arc lengths [m].
        side : str, optional
            ``"right"``: the segment that starts at a junction; ``"left"``: the one that ends there.

        Returns
        -------
        ndarray
            Segment indices, the shape of ``s``.
        """
        sa = np.atleast_1d(np.asarray(s, dtype=float))
        idx = np.searchsorted(self.breaks, sa, side="right" if side == "right" else "left") - 1
        return np.clip(idx, 0, len(self.segments) - 1)

    def evaluate(
        self, s: ArrayLike, side: str = "right"
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """p(s), p'(s), p''(s) at global arc lengths ``s`` (clipped to [0, length]).

        Parameters
        ----------
        s : array_like, shape (n,)
            Arc lengths [m].
        side : {"right", "left"}
            At a junction, take the derivatives of the segment after it (``"right"``) or
            before it (``"left"``); p'' jumps there.

        Returns
        -------
        p, ps, pss : ndarray, shape (n, 3)
            Position [m], unit tangent dp/ds and curvature vector d^2p/ds^2 [1/m].
        """
        if side not in ("right", "left"):
            raise ConfigError(f"side must be 'right' or 'left', got {side!r}")
        sa = np.clip(np.atleast_1d(np.asarray(s, dtype=float)), 0.0, self.length)
        idx = self.segment_index(sa, side)
        p = np.empty((sa.size, 3))
        ps = np.empty_like(p)
        pss = np.empty_like(p)
        for k, seg in enumerate(self.segments):
            m = idx == k
            if m.any():
                p[m], ps[m], pss[m] = seg.evaluate(sa[m] - self.breaks[k])
        return p, ps, pss

    def grid(self, n: int) -> NDArray[np.float64]:
        """``n`` arc lengths from 0 to the end, uniform within each segment, every junction included.

        The ``n - 1`` intervals are shared among the segments in proportion to their
        lengths (at least one each).

        Parameters
        ----------
        n : int
            Number of grid points (at least one per junction).

        Returns
        -------
        ndarray
            Increasing arc lengths [m], from 0 to :attr:`length`.
        """
        nseg = len(self.segments)
        if n < nseg + 1:
            raise ConfigError(f"a grid of this path needs at least {nseg + 1} points, got {n}")
        lengths = np.diff(self.breaks)
        share = (n - 1 - nseg) * lengths / self.length
        extra = np.floor(share).astype(int)
        rest = (n - 1 - nseg) - int(extra.sum())
        extra[np.argsort(-(share - extra))[:rest]] += 1
        pieces = [np.linspace(self.breaks[k], self.breaks[k + 1], extra[k] + 2)[:-1] for k in range(nseg)]
        return np.concatenate([*pieces, [self.length]])

    def check_workspace(self, model: Any, n: int = 2001) -> None:
        """Raise :class:`WorkspaceError` at the first sampled point the robot cannot reach.

        Parameters
        ----------
        model : DeltaModel
            The robot.
        n : int, optional
            Number of samples along the path (plus every junction).
        """
        s = np.union1d(np.linspace(0.0, self.length, n), self.breaks)
        p, _, _ = self.evaluate(s)
        try:
            model.check_x_batch(p)
        except WorkspaceError as exc:
            i = exc.index if exc.index is not None else 0
            k = int(self.segment_index(s[i])[0])
            where = f"s = {s[i]:.6g} m (segment {k + 1}, {self.segments[k].kind})"
            raise WorkspaceError(f"{self.name} leaves the workspace at {where}: {exc.reason}",
                                 reason=exc.reason) from None

    def describe(self) -> str:
        """A few lines: the segments, the length and the stops.

        Returns
        -------
        str
            The name, segment count and length, one line per segment, then the stops [m].
        """
        lines = [f"{self.name}: {len(self.segments)} segments, length {self.length:.6g} m"]
        lines += [f"  {k + 1}. {s.describe()}" for k, s in enumerate(self.segments)]
        lines.append("  stops at s = " + ", ".join(f"{v:.6g}" for v in self.stops) + " m")
        return "\n".join(lines)


def paper_path() -> CompositePath:
    """The paper's path as read in docs/conventions.md, 'Reading of the paper'.

    Semi-ellipse (0, 0, -0.37) -> (0.08, 0.08, -0.37) m rising 0.03 m; straight line down
    to (0.08, 0.08, -0.43) m; semi-ellipse back to (0, 0, -0.43) m rising 0.03 m. The
    first arc ends heading straight down, along the line (only the curvature jumps there);
    the line ends heading down and the second arc starts heading up (a cusp: a stop).

    Returns
    -------
    CompositePath
        Semi-ellipse, line, semi-ellipse, with stops at the junctions.
    """
    a, b, c, d = (0.0, 0.0, -0.37), (0.08, 0.08, -0.37), (0.08, 0.08, -0.43), (0.0, 0.0, -0.43)
    return CompositePath([SemiEllipse(a, b, 0.03), Line(b, c), SemiEllipse(c, d, 0.03)], name="paper path")


@dataclass(frozen=True)
class _LineSpec:
    kind: str
    start: Vec3
    end: Vec3


@dataclass(frozen=True)
class _EllipseSpec:
    kind: str
    start: Vec3
    end: Vec3
    height: float
    up: Vec3 = (0.0, 0.0, 1.0)


def load_path(path: str | Path) -> CompositePath:
    """Read a path from TOML: an array of ``[[segment]]`` tables, in order.

    Each table has ``kind = "line"`` with ``start`` and ``end`` (3 numbers each, m), or
    ``kind = "semi-ellipse"`` with ``start``, ``end``, ``height`` (m) and optionally
    ``up`` (the direction of the rise, default [0, 0, 1]). An optional top-level
    ``name`` labels the path.

    Parameters
    ----------
    path : str | Path
        The path file (TOML).

    Returns
    -------
    CompositePath
        The validated path (segments joined end to start).

    Raises
    ------
    ConfigError
        Naming the file, the segment and the key on anything malformed, degenerate or
        discontinuous.
    """
    doc = read_toml(path)
    src = str(path)
    unknown = sorted(set(doc) - {"segment", "name"})
    if unknown:
        raise ConfigError(f"{src}: unknown key '{unknown[0]}' (expected [[segment]] tables and 'name')")
    tables = doc.get("segment")
    if not isinstance(tables, list) or not tables:
        raise ConfigError(f"{src}: no [[segment]] tables")
    segs: list[Segment] = []
    for k, tab in enumerate(tables):
        where = f"{src} [[segment]] {k + 1}"
        if not isinstance(tab, dict):
            raise ConfigError(f"{where}: expected a table")
        kind = tab.get("kind")
        with error_prefix(where):
            if kind == "line":
                sp = from_mapping(_LineSpec, tab, where)
                segs.append(Line(sp.start, sp.end))
            elif kind == "semi-ellipse":
                se = from_mapping(_EllipseSpec, tab, where)
                segs.append(SemiEllipse(se.start, se.end, se.height, se.up))
            else:
                raise ConfigError(f"'kind' must be \"line\" or \"semi-ellipse\", got {kind!r}")
    name = doc.get("name", Path(path).stem)
    if not isinstance(name, str):
        raise ConfigError(f"{src}: 'name' must be a string, got {name!r}")
    with error_prefix(src):
        return CompositePath(segs, name=name)
