"""The reachability recursion of TOPP-RA (Pham and Pham, 2018) on linear limits, compiled.

Used by :func:`delta_ctrl.timelaws.time_optimal`. On every interval i of a grid the limits
are lines in (u, x) = (sdd, sd^2): upper lines ``u <= r0 + r1 x`` and lower lines
``u >= l0 + l1 x`` (inactive entries are ``+inf``/``-inf`` with slope 0), plus bounds
``lo0 <= x <= hi0``. With ``x_{i+1} = x_i + k_i u_i`` (``k_i = 2 (s_{i+1} - s_i)``):

- :func:`split_rows`: the rows ``a u + b x <= c`` of :func:`delta_ctrl.timelaws.path_constraints`
  as those lines and bounds on x, the columns that are never a line dropped.
- :func:`controllable_sets` (backward pass): ``K_i = [lo_i, hi_i]``, the projection on x
  of the polygon of limits at i intersected with ``lo_{i+1} <= x + k u <= hi_{i+1}``, exact
  (no LP solver). The static part, where every lower line lies below every upper line, is
  found by Newton's method on the concave gap between the envelopes (:func:`newton_bounds`:
  it ends on the crossing of the active pair of lines, after one to three passes over the
  lines), with the crossings of every pair (:func:`pair_bounds`, mu x ml divisions) where it
  cannot conclude; then the crossings with the two dynamic lines.
- :func:`forward_pass`: from rest, the largest admissible u that stays controllable.

All of it runs in a small hand-written C kernel compiled once per machine
(:func:`delta_ctrl.numeric.compile_c`, cached on disk) with IEEE arithmetic as written,
operation for operation the same as the numpy reference (``kernel=False``), which is used
when there is no C compiler or ``DELTA_CTRL_JIT=0``.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .numeric import compile_c, jit_enabled

__all__ = ["rows_to_lines", "compact_lines", "split_rows", "controllable_sets", "forward_pass", "pair_bounds",
           "newton_bounds", "kernel_available", "NEWTON_STEPS"]

#: Steps of the static bounds' Newton iteration before it hands a row to :func:`pair_bounds`.
NEWTON_STEPS: int = 32

_SOURCE = f"#define NEWTON_STEPS {NEWTON_STEPS}\n" + r"""
#include <math.h>
#include <stddef.h>

/* The rows a u + b x <= c of n intervals (n x m, C-ordered) as lines, in two passes (as the
   numpy reference rows_to_lines and compact_lines, operation for operation). Pass 1: which
   entries have u (|a| > 1e-12 of the row's magnitude), the bounds on x of the rows without u,
   the rows violated whatever the motion, and which columns are ever a finite upper (lower) line. */
void topp_classify(int n, int m, const double *A, const double *B, const double *C, double us, double xs,
                   unsigned char *col_up, unsigned char *col_low, double *xb_hi, double *xb_lo,
                   unsigned char *bad)
{
    for (int j = 0; j < m; ++j) col_up[j] = col_low[j] = 0;
    for (int i = 0; i < n; ++i) {
        const double *a = A + (size_t)i * m, *b = B + (size_t)i * m, *c = C + (size_t)i * m;
        double h = INFINITY, l = -INFINITY;
        unsigned char bd = 0;
        for (int j = 0; j < m; ++j) {
            double mag = fabs(a[j]) * us + fabs(b[j]) * xs + fabs(c[j]);
            int pos = a[j] > 1e-12 * mag, neg = a[j] < -1e-12 * mag;
            if (pos) { if (isfinite(c[j] / a[j])) col_up[j] = 1; }
            else if (neg) { if (isfinite(c[j] / a[j])) col_low[j] = 1; }
            else if (b[j] > 0) { double q = c[j] / b[j]; if (q < h) h = q; }
            else if (b[j] < 0) { double q = c[j] / b[j]; if (q > l) l = q; }
            else if (b[j] == 0 && c[j] < 0) bd = 1;
        }
        xb_hi[i] = h; xb_lo[i] = l; bad[i] = bd;
    }
}

/* Pass 2: the upper lines u <= r0 + r1 x of the kept columns up[0..mu) and the lower lines
   u >= l0 + l1 x of low[0..ml) (an entry that is not such a line: +-inf, slope 0). */
void topp_split(int n, int m, const double *A, const double *B, const double *C, double us, double xs,
                int mu, const int *up, int ml, const int *low, double *r0, double *r1, double *l0, double *l1)
{
    for (int i = 0; i < n; ++i) {
        const double *a = A + (size_t)i * m, *b = B + (size_t)i * m, *c = C + (size_t)i * m;
        for (int k = 0; k < mu; ++k) {
            int j = up[k];
            double mag = fabs(a[j]) * us + fabs(b[j]) * xs + fabs(c[j]);
            int pos = a[j] > 1e-12 * mag;
            r0[(size_t)i * mu + k] = pos ? c[j] / a[j] : INFINITY;
            r1[(size_t)i * mu + k] = pos ? -b[j] / a[j] : 0.0;
        }
        for (int k = 0; k < ml; ++k) {
            int j = low[k];
            double mag = fabs(a[j]) * us + fabs(b[j]) * xs + fabs(c[j]);
            int neg = a[j] < -1e-12 * mag;
            l0[(size_t)i * ml + k] = neg ? c[j] / a[j] : -INFINITY;
            l1[(size_t)i * ml + k] = neg ? -b[j] / a[j] : 0.0;
        }
    }
}

/* The static bounds of one interval: the x-interval where every lower line lies below every
   upper line, within [lo0, hi0]. Newton's method on the concave g(x) = min_m r_m(x) -
   max_j l_j(x), from hi0 leftwards and from lo0 rightwards: at a violated x, the step goes to
   the crossing of the most violated pair (the tangent of g there), so it ends at the
   projection's end in as many steps as g has pieces on the way (1 to 3 in practice).
   Returns 0 on success; 1 when it cannot conclude (an end not finite, a violated pair that
   does not cross on that side, which happens when the set is empty, or NEWTON_STEPS steps):
   then the caller takes the exhaustive crossing of every pair. */
static int topp_static(int mu, int ml, const double *R0, const double *R1, const double *L0,
                       const double *L1, double hi0, double lo0, double *hi_out, double *lo_out)
{
    if (!isfinite(hi0) || !isfinite(lo0)) return 1;
    for (int side = 0; side < 2; ++side) {
        double x = side == 0 ? hi0 : lo0;
        int it = 0;
        for (; it < NEWTON_STEPS; ++it) {
            double U = INFINITY, L = -INFINITY;
            int ms = -1, js = -1;
            for (int m = 0; m < mu; ++m) { double v = R0[m] + R1[m] * x; if (v < U) { U = v; ms = m; } }
            for (int j = 0; j < ml; ++j) { double v = L0[j] + L1[j] * x; if (v > L) { L = v; js = j; } }
            if (L <= U) break;
            double d = L1[js] - R1[ms], e = R0[ms] - L0[js];
            if (side == 0 ? !(d > 0) : !(d < 0)) return 1;
            double q = e / d;
            if (side == 0 ? !(q < x) : !(q > x)) break;
            x = q;
        }
        if (it == NEWTON_STEPS) return 1;
        if (side == 0) *hi_out = x; else *lo_out = x;
    }
    return 0;
}

/* Backward pass. n intervals; rows of r0, r1 (n x mu) and l0, l1 (n x ml) are C-ordered.
   hi[n], lo[n] hold the last point's set on entry. Returns -1, or the first index (from the
   end) where the set is empty; then hi[i], lo[i] hold the bounds found there. exhaustive:
   the static bounds from every pair's crossing on every interval (no Newton). */
int topp_backward(int n, int mu, int ml, const double *r0, const double *r1, const double *l0,
                  const double *l1, const double *hi0, const double *lo0, const double *ds2,
                  const unsigned char *stop, double tol, int exhaustive, double *hi, double *lo)
{
    for (int i = n - 1; i >= 0; --i) {
        const double *R0 = r0 + (size_t)i * mu, *R1 = r1 + (size_t)i * mu;
        const double *L0 = l0 + (size_t)i * ml, *L1 = l1 + (size_t)i * ml;
        double h = hi0[i], lw = lo0[i];
        if (exhaustive || topp_static(mu, ml, R0, R1, L0, L1, hi0[i], lo0[i], &h, &lw)) {
            double ph = INFINITY, pl = -INFINITY;
            int flat = 0;
            h = hi0[i]; lw = lo0[i];
            for (int j = 0; j < ml; ++j) {
                /* branch-free, so that the compiler vectorises it (division is exact either way) */
                const double lj0 = L0[j], lj1 = L1[j];
                for (int m = 0; m < mu; ++m) {
                    double d = lj1 - R1[m], e = R0[m] - lj0;
                    double q = e / (d != 0 ? d : 1.0);
                    ph = (d > 0 && q < ph) ? q : ph;
                    pl = (d < 0 && q > pl) ? q : pl;
                    flat |= (d == 0) & (e < 0);
                }
            }
            if (ph < h) h = ph;
            if (pl > lw) lw = pl;
            if (flat) h = -INFINITY;
        }
        double k = ds2[i], hn = hi[i + 1], ln = lo[i + 1];
        double h1 = INFINITY, l1m = -INFINITY;
        for (int j = 0; j < ml; ++j) {
            double d = k * L1[j] + 1.0, e = hn - k * L0[j];
            if (d > 0) { double q = e / d; if (q < h1) h1 = q; }
            else if (d < 0) { double q = e / d; if (q > l1m) l1m = q; }
        }
        double h2 = INFINITY, l2m = -INFINITY;
        for (int m = 0; m < mu; ++m) {
            double d = -1.0 - k * R1[m], e = k * R0[m] - ln;
            if (d > 0) { double q = e / d; if (q < h2) h2 = q; }
            else if (d < 0) { double q = e / d; if (q > l2m) l2m = q; }
        }
        if (h1 < h) h = h1;
        if (h2 < h) h = h2;
        if (l1m > lw) lw = l1m;
        if (l2m > lw) lw = l2m;
        if (stop[i] && 0.0 < h) h = 0.0;
        if (!(h >= lw - tol)) { hi[i] = h; lo[i] = lw; return i; }
        hi[i] = h;
        lo[i] = h < lw ? h : lw;
    }
    return -1;
}

/* Forward pass from rest: x[0] = 0, the largest admissible u that stays in [lo, hi]. */
void topp_forward(int n, int mu, const double *r0, const double *r1, const double *ds2,
                  const double *hi, const double *lo, double *x)
{
    x[0] = 0.0;
    for (int i = 0; i < n; ++i) {
        const double *R0 = r0 + (size_t)i * mu, *R1 = r1 + (size_t)i * mu;
        double k = ds2[i], xi = x[i], u = INFINITY;
        for (int m = 0; m < mu; ++m) { double v = R0[m] + R1[m] * xi; if (v < u) u = v; }
        double ud = (hi[i + 1] - xi) / k;
        if (ud < u) u = ud;
        double xn = xi + k * u;
        if (lo[i + 1] > xn) xn = lo[i + 1];
        if (0.0 > xn) xn = 0.0;
        if (hi[i + 1] < xn) xn = hi[i + 1];
        x[i + 1] = xn;
    }
}
"""

_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")
_U8 = np.ctypeslib.ndpointer(dtype=np.uint8, flags="C_CONTIGUOUS")
_I32 = np.ctypeslib.ndpointer(dtype=np.int32, flags="C_CONTIGUOUS")


@functools.lru_cache(maxsize=1)
def _kernel() -> Any:
    lib = compile_c(_SOURCE, "delta_ctrl_reachability", ("-O3", "-march=native", "-ffp-contract=off"))
    if lib is None:
        return None
    lib.topp_backward.restype = ctypes.c_int
    lib.topp_backward.argtypes = ([ctypes.c_int] * 3 + [_F64] * 7 + [_U8, ctypes.c_double, ctypes.c_int]
                                  + [_F64, _F64])
    lib.topp_classify.restype = None
    lib.topp_classify.argtypes = [ctypes.c_int] * 2 + [_F64] * 3 + [ctypes.c_double] * 2 + [_U8, _U8, _F64, _F64, _U8]
    lib.topp_split.restype = None
    lib.topp_split.argtypes = ([ctypes.c_int] * 2 + [_F64] * 3 + [ctypes.c_double] * 2
                               + [ctypes.c_int, _I32, ctypes.c_int, _I32] + [_F64] * 4)
    lib.topp_forward.restype = None
    lib.topp_forward.argtypes = [ctypes.c_int] * 2 + [_F64] * 5 + [_F64]
    return lib


def kernel_available() -> bool:
    """True when the compiled kernel is used (a C compiler, and ``DELTA_CTRL_JIT`` not 0).

    Returns
    -------
    bool
        False when the numpy reference runs instead.
    """
    return jit_enabled() and _kernel() is not None


def rows_to_lines(A: NDArray, B: NDArray, C: NDArray, u_scale: float,
                  x_scale: float) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Split rows ``a u + b x <= c`` into upper lines, lower lines and bounds on x (numpy reference).

    An entry limits u when ``|a|`` exceeds 1e-12 of the row's magnitude
    ``|a| u_scale + |b| x_scale + |c|``: ``u <= r0 + r1 x`` for a > 0, ``u >= l0 + l1 x`` for
    a < 0 (``r0 = c/a``, ``r1 = -b/a``); any other entry bounds x (``x <= c/b`` for b > 0,
    ``x >= c/b`` for b < 0) or, with b = 0 and c < 0, cannot be met.

    Parameters
    ----------
    A, B, C : ndarray, shape (n, m)
        The rows of the n intervals.
    u_scale, x_scale : float
        Typical magnitudes of u and x [m/s^2, m^2/s^2].

    Returns
    -------
    r0, r1 : ndarray, shape (n, m)
        Upper lines (``+inf``, slope 0 where an entry is none).
    l0, l1 : ndarray, shape (n, m)
        Lower lines (``-inf``, slope 0 where an entry is none).
    xb_hi, xb_lo : ndarray, shape (n,)
        Bounds on x from the entries without u (``inf``/``-inf`` if none).
    bad : ndarray of bool, shape (n, m)
        Entries violated whatever the motion.
    """
    mag = np.abs(A) * u_scale + np.abs(B) * x_scale + np.abs(C)
    pos = A > 1e-12 * mag
    neg = A < -1e-12 * mag
    with np.errstate(divide="ignore", invalid="ignore"):
        r0 = np.where(pos, C / A, np.inf)
        r1 = np.where(pos, -B / A, 0.0)
        l0 = np.where(neg, C / A, -np.inf)
        l1 = np.where(neg, -B / A, 0.0)
        zero = ~(pos | neg)
        xb_hi = np.where(zero & (B > 0), C / np.where(B > 0, B, 1.0), np.inf).min(axis=1)
        xb_lo = np.where(zero & (B < 0), C / np.where(B < 0, B, -1.0), -np.inf).max(axis=1)
    bad = zero & (B == 0) & (C < 0)
    return r0, r1, l0, l1, xb_hi, xb_lo, bad


def compact_lines(r0: NDArray, r1: NDArray, l0: NDArray, l1: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Drop the columns that are no finite line at any interval.

    Parameters
    ----------
    r0, r1, l0, l1 : ndarray, shape (n, m)
        Lines of :func:`rows_to_lines`.

    Returns
    -------
    r0, r1 : ndarray, shape (n, mu)
        The upper lines of the columns kept.
    l0, l1 : ndarray, shape (n, ml)
        The lower lines of the columns kept.
    """
    keep_u = np.isfinite(r0).any(axis=0)
    keep_l = np.isfinite(l0).any(axis=0)
    return r0[:, keep_u], r1[:, keep_u], l0[:, keep_l], l1[:, keep_l]


def split_rows(A: NDArray, B: NDArray, C: NDArray, u_scale: float, x_scale: float, *,
               kernel: bool | None = None) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """:func:`rows_to_lines` then :func:`compact_lines`, in two passes of the kernel when it is available.

    Parameters
    ----------
    A, B, C : ndarray, shape (n, m)
        The rows of the n intervals.
    u_scale, x_scale : float
        Typical magnitudes of u and x [m/s^2, m^2/s^2].
    kernel : bool, optional
        Use the compiled kernel (default: when available) or the numpy reference; the
        results are identical.

    Returns
    -------
    r0, r1 : ndarray, shape (n, mu)
        Upper lines of the columns kept.
    l0, l1 : ndarray, shape (n, ml)
        Lower lines of the columns kept.
    xb_hi, xb_lo : ndarray, shape (n,)
        Bounds on x from the entries without u.
    bad : ndarray of bool, shape (n,)
        Intervals with an entry violated whatever the motion.
    """
    use = kernel_available() if kernel is None else kernel
    if not use:
        r0, r1, l0, l1, xb_hi, xb_lo, bad = rows_to_lines(A, B, C, u_scale, x_scale)
        return (*compact_lines(r0, r1, l0, l1), xb_hi, xb_lo, bad.any(axis=1))
    A, B, C = (np.ascontiguousarray(a, dtype=float) for a in (A, B, C))
    n, m = A.shape
    col_up, col_low, bad = np.empty(m, np.uint8), np.empty(m, np.uint8), np.empty(n, np.uint8)
    xb_hi, xb_lo = np.empty(n), np.empty(n)
    lib = _kernel()
    lib.topp_classify(n, m, A, B, C, float(u_scale), float(x_scale), col_up, col_low, xb_hi, xb_lo, bad)
    up = np.flatnonzero(col_up).astype(np.int32)
    low = np.flatnonzero(col_low).astype(np.int32)
    r0, r1 = np.empty((n, up.size)), np.empty((n, up.size))
    l0, l1 = np.empty((n, low.size)), np.empty((n, low.size))
    lib.topp_split(n, m, A, B, C, float(u_scale), float(x_scale), up.size, up, low.size, low, r0, r1, l0, l1)
    return r0, r1, l0, l1, xb_hi, xb_lo, bad.astype(bool)


def pair_bounds(r0: NDArray, r1: NDArray, l0: NDArray, l1: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """x-interval where every lower line lies below every upper line, per row (numpy reference).

    Parameters
    ----------
    r0, r1 : ndarray, shape (n, mu)
        Upper lines ``u <= r0 + r1 x``.
    l0, l1 : ndarray, shape (n, ml)
        Lower lines ``u >= l0 + l1 x``.

    Returns
    -------
    hi, lo : ndarray, shape (n,)
        The interval's ends (``inf``/``-inf`` when unbounded).
    flat : ndarray of bool, shape (n,)
        Rows where a lower line lies above a parallel upper line (no x admissible).
    """
    d = l1[:, :, None] - r1[:, None, :]
    e = r0[:, None, :] - l0[:, :, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        q = e / d
    hi = np.where(d > 0, q, np.inf).reshape(d.shape[0], -1).min(axis=1, initial=np.inf)
    lo = np.where(d < 0, q, -np.inf).reshape(d.shape[0], -1).max(axis=1, initial=-np.inf)
    flat = (d == 0) & (e < 0)
    return hi, lo, flat.reshape(d.shape[0], -1).any(axis=1)


def newton_bounds(r0: NDArray, r1: NDArray, l0: NDArray, l1: NDArray, hi0: NDArray,
                  lo0: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """The x-interval of :func:`pair_bounds` within ``[lo0, hi0]``, by Newton's method (numpy reference).

    On each row, ``g(x) = min_m (r0 + r1 x) - max_j (l0 + l1 x)`` is concave and piecewise
    linear, and the interval is where ``g >= 0``. From ``hi0`` leftwards (and from ``lo0``
    rightwards), a violated x steps to the crossing of its most violated pair of lines (the
    tangent of g there); this ends at the interval's end after as many steps as g has pieces
    on the way. The kernel performs the same operations in the same order.

    Parameters
    ----------
    r0, r1 : ndarray, shape (n, mu)
        Upper lines ``u <= r0 + r1 x``.
    l0, l1 : ndarray, shape (n, ml)
        Lower lines ``u >= l0 + l1 x``.
    hi0, lo0 : ndarray, shape (n,)
        Bounds of x besides the lines.

    Returns
    -------
    hi, lo : ndarray, shape (n,)
        ``min(hi0, hi)`` and ``max(lo0, lo)`` of :func:`pair_bounds` (equal up to rounding)
        on the rows where ``ok``.
    ok : ndarray of bool, shape (n,)
        False where the iteration cannot conclude: an end not finite, the most violated pair
        not crossing on that side (the set is then empty, or a pair is parallel), or
        :data:`NEWTON_STEPS` steps. Those rows need :func:`pair_bounds`.
    """
    ok = np.isfinite(hi0) & np.isfinite(lo0)
    if r0.shape[1] == 0 or l0.shape[1] == 0:  # no pair of lines: every x is admissible
        return np.asarray(hi0, dtype=float).copy(), np.asarray(lo0, dtype=float).copy(), ok
    out = []
    for x0, leftwards in ((hi0, True), (lo0, False)):
        x = np.where(ok, x0, 0.0).astype(float)
        todo = ok.copy()
        for _ in range(NEWTON_STEPS):
            rows = np.flatnonzero(todo)
            if rows.size == 0:
                break
            xr = x[rows]
            up = r0[rows] + r1[rows] * xr[:, None]
            low = l0[rows] + l1[rows] * xr[:, None]
            ms = np.argmin(up, axis=1)  # the first of equal values, as the kernel
            js = np.argmax(low, axis=1)
            at = np.arange(rows.size)
            violated = low[at, js] > up[at, ms]
            d = l1[rows, js] - r1[rows, ms]
            e = r0[rows, ms] - l0[rows, js]
            crosses = (d > 0) if leftwards else (d < 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                q = e / np.where(crosses, d, 1.0)
            moves = violated & crosses & ((q < xr) if leftwards else (q > xr))
            ok[rows[violated & ~crosses]] = False
            todo[rows[~moves]] = False
            x[rows[moves]] = q[moves]
        ok &= ~todo  # rows still moving after NEWTON_STEPS steps
        out.append(x)
    return out[0], out[1], ok


def controllable_sets(r0: NDArray, r1: NDArray, l0: NDArray, l1: NDArray, hi0: NDArray, lo0: NDArray,
                      ds2: NDArray, is_stop: NDArray, hi_end: float, tol: float, *,
                      kernel: bool | None = None, exhaustive: bool = False) -> tuple[NDArray, NDArray, int]:
    """The backward pass: controllable sets ``[lo_i, hi_i]`` of x = sd^2 at every grid point.

    Parameters
    ----------
    r0, r1 : ndarray, shape (n, mu)
        Upper lines of the n intervals.
    l0, l1 : ndarray, shape (n, ml)
        Lower lines.
    hi0, lo0 : ndarray, shape (n,)
        Bounds of x at the start of each interval besides the lines (speed limits, rows
        without u).
    ds2 : ndarray, shape (n,)
        ``2 (s_{i+1} - s_i)``.
    is_stop : ndarray of bool, shape (n + 1,)
        Grid points where the plate is at rest (x = 0).
    hi_end : float
        Upper end of the last point's set (its lower end is 0).
    tol : float
        Tolerance of the emptiness test ``hi >= lo - tol``.
    kernel : bool, optional
        Use the compiled kernel (default: when available) or the numpy reference.
    exhaustive : bool, optional
        Find every interval's static bounds from the crossings of all its pairs of lines
        (:func:`pair_bounds`, ``mu x ml`` divisions) instead of :func:`newton_bounds` (the
        default, a few passes over the lines, and :func:`pair_bounds` where it cannot
        conclude). Both give the same bounds up to rounding.

    Returns
    -------
    hi, lo : ndarray, shape (n + 1,)
        The sets; at a failure, index ``fail`` holds the bounds found there (``hi < lo``).
    fail : int
        -1, or the grid point (counted from the end) where the set is empty.
    """
    n = ds2.size
    hi = np.empty(n + 1)
    lo = np.empty(n + 1)
    hi[-1] = 0.0 if is_stop[-1] else hi_end
    lo[-1] = 0.0
    use = kernel_available() if kernel is None else kernel
    if use:
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (r0, r1, l0, l1, hi0, lo0, ds2)]
        fail = _kernel().topp_backward(n, r0.shape[1], l0.shape[1], *arrays,
                                       np.ascontiguousarray(is_stop, dtype=np.uint8), float(tol), int(exhaustive),
                                       hi, lo)
        return hi, lo, int(fail)
    hi0 = np.asarray(hi0, dtype=float)
    lo0 = np.asarray(lo0, dtype=float)
    if exhaustive:
        hi_static, lo_static, ok = hi0.copy(), lo0.copy(), np.zeros(n, dtype=bool)
    else:
        hi_static, lo_static, ok = newton_bounds(r0, r1, l0, l1, hi0, lo0)
    rest = np.flatnonzero(~ok)
    if rest.size:
        p_hi, p_lo, flat = pair_bounds(r0[rest], r1[rest], l0[rest], l1[rest])
        hi_static[rest] = np.where(flat, -np.inf, np.minimum(hi0[rest], p_hi))
        lo_static[rest] = np.maximum(lo0[rest], p_lo)
    for i in range(n - 1, -1, -1):
        k = ds2[i]
        d1 = k * l1[i] + 1.0  # static lower lines vs the dynamic upper line u <= (hi' - x)/k
        e1 = hi[i + 1] - k * l0[i]
        d2 = -1.0 - k * r1[i]  # the dynamic lower line u >= (lo' - x)/k vs static upper lines
        e2 = k * r0[i] - lo[i + 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            q1 = e1 / d1
            q2 = e2 / d2
        h = min(hi_static[i], np.min(q1, where=d1 > 0, initial=np.inf), np.min(q2, where=d2 > 0, initial=np.inf))
        lw = max(lo_static[i], np.max(q1, where=d1 < 0, initial=-np.inf), np.max(q2, where=d2 < 0, initial=-np.inf))
        if is_stop[i]:
            h = min(h, 0.0)
        if not h >= lw - tol:
            hi[i], lo[i] = h, lw
            return hi, lo, i
        hi[i], lo[i] = h, min(lw, h)
    return hi, lo, -1


def forward_pass(r0: NDArray, r1: NDArray, hi: NDArray, lo: NDArray, ds2: NDArray, *,
                 kernel: bool | None = None) -> NDArray[np.float64]:
    """The forward pass: x = sd^2 at every grid point, greedy from rest within the sets.

    Parameters
    ----------
    r0, r1 : ndarray, shape (n, mu)
        Upper lines of the n intervals.
    hi, lo : ndarray, shape (n + 1,)
        The controllable sets of :func:`controllable_sets`.
    ds2 : ndarray, shape (n,)
        ``2 (s_{i+1} - s_i)``.
    kernel : bool, optional
        Use the compiled kernel (default: when available) or the numpy reference.

    Returns
    -------
    ndarray, shape (n + 1,)
        x at every grid point.
    """
    n = ds2.size
    x = np.empty(n + 1)
    use = kernel_available() if kernel is None else kernel
    if use:
        arrays = [np.ascontiguousarray(a, dtype=float) for a in (r0, r1, ds2, hi, lo)]
        _kernel().topp_forward(n, r0.shape[1], *arrays, x)
        return x
    x[0] = 0.0
    for i in range(n):
        k = ds2[i]
        u = min(np.min(r0[i] + r1[i] * x[i], initial=np.inf), (hi[i + 1] - x[i]) / k)
        x[i + 1] = min(max(x[i] + k * u, lo[i + 1], 0.0), hi[i + 1])
    return x
