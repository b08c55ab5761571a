"""The reachability recursion of TOPP-RA (Pham and Pham, 2018) on linear limits, compiled.

Used by :func:`delta_ctrl.timelaws.time_optimal`. On every interval i of a grid the limits
are lines in (u, x) = (sdd, sd^2): upper lines ``u <= r0 + r1 x`` and lower lines
``u >= l0 + l1 x`` (inactive entries are ``+inf``/``-inf`` with slope 0), plus bounds
``lo0 <= x <= hi0``. With ``x_{i+1} = x_i + k_i u_i`` (``k_i = 2 (s_{i+1} - s_i)``):

- :func:`controllable_sets` (backward pass): ``K_i = [lo_i, hi_i]``, the projection on x
  of the polygon of limits at i intersected with ``lo_{i+1} <= x + k u <= hi_{i+1}``, from
  the crossings of every lower line with every upper line (static) and with the two
  dynamic lines (exact, no LP solver).
- :func:`forward_pass`: from rest, the largest admissible u that stays controllable.

Both are sequential in i, so they run in a small hand-written C kernel compiled once per
machine (:func:`delta_ctrl.numeric.compile_c`, cached on disk) with IEEE arithmetic as
written, operation for operation the same as the numpy reference (``kernel=False``), which
is used when there is no C compiler or ``DELTA_CTRL_JIT=0``.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .numeric import compile_c, jit_enabled

__all__ = ["controllable_sets", "forward_pass", "pair_bounds", "kernel_available"]

_SOURCE = r"""
#include <math.h>
#include <stddef.h>

/* Backward pass. n intervals; rows of r0, r1 (n x mu) and l0, l1 (n x ml) are C-ordered.
   hi[n], lo[n] hold the last point's set on entry. Returns -1, or the first index (from the
   end) where the set is empty; then hi[i], lo[i] hold the bounds found there. */
int topp_backward(int n, int mu, int ml, const double *r0, const double *r1, const double *l0,
                  const double *l1, const double *hi0, const double *lo0, const double *ds2,
                  const unsigned char *stop, double tol, double *hi, double *lo)
{
    for (int i = n - 1; i >= 0; --i) {
        const double *R0 = r0 + (size_t)i * mu, *R1 = r1 + (size_t)i * mu;
        const double *L0 = l0 + (size_t)i * ml, *L1 = l1 + (size_t)i * ml;
        double h = hi0[i], lw = lo0[i], ph = INFINITY, pl = -INFINITY;
        int flat = 0;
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


@functools.lru_cache(maxsize=1)
def _kernel() -> Any:
    lib = compile_c(_SOURCE, "delta_ctrl_reachability", ("-O3", "-march=native", "-ffp-contract=off"))
    if lib is None:
        return None
    lib.topp_backward.restype = ctypes.c_int
    lib.topp_backward.argtypes = [ctypes.c_int] * 3 + [_F64] * 7 + [_U8, ctypes.c_double, _F64, _F64]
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


def controllable_sets(r0: NDArray, r1: NDArray, l0: NDArray, l1: NDArray, hi0: NDArray, lo0: NDArray,
                      ds2: NDArray, is_stop: NDArray, hi_end: float, tol: float, *,
                      kernel: bool | None = None) -> tuple[NDArray, NDArray, int]:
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
                                       np.ascontiguousarray(is_stop, dtype=np.uint8), float(tol), hi, lo)
        return hi, lo, int(fail)
    p_hi, p_lo, flat = pair_bounds(r0, r1, l0, l1)
    hi_static = np.minimum(hi0, p_hi)
    lo_static = np.maximum(lo0, p_lo)
    hi_static[flat] = -np.inf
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
