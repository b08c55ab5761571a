"""The scrambled Sobol sequence of the bounds' sampling, without importing :mod:`scipy.stats`.

The bounds of properties P1-P2 and assumptions 1-3 (eqs. (4), (5), (8); :mod:`delta_ctrl.bounds`)
are sampled at the points of a scrambled Sobol sequence. These are the points of
``scipy.stats.qmc.Sobol(dim, scramble=True, seed=seed).random(n)`` bit for bit (the tests
compare them): the same direction numbers (Joe and Kuo, "Constructing Sobol sequences with
better two-dimensional projections", SIAM J. Sci. Comput. 30(5), 2008; their first
:data:`TABLE_DIMENSIONS` dimensions are below, more are read from scipy's own table), the same
linear matrix scrambling and digital shift drawn in the same order from
``numpy.random.default_rng(seed)`` (Matousek, "On the L2-discrepancy for anchored boxes",
J. Complexity 14(4), 1998), 30 bits, and the same Gray-code order of the points.

Why not scipy's engine: ``import scipy.stats`` costs 0.9-1.2 s on the target machine (it
parses the docstrings of every distribution), more than the rest of a default ``delta-ctrl
certify``; the points are the same, so the bounds are too.
"""

from __future__ import annotations

import ctypes
import functools
import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError
from .numeric import compile_c, jit_enabled

__all__ = ["ScrambledSobol", "BITS", "TABLE_DIMENSIONS"]

#: Bits of the generator (scipy's default): at most 2**30 distinct points.
BITS = 30

#: Primitive polynomials (as bit patterns; dimension 0 is the identity) and initial
#: direction numbers m_1..m_deg of the first dimensions (Joe and Kuo 2008, the table
#: ``new-joe-kuo-6.21201`` that scipy ships).
_POLY = (1, 3, 7, 11, 13, 19, 25, 37, 41, 47, 55, 59, 61, 67, 91, 97, 103, 109, 115, 131, 137, 143, 145,
         157, 167, 171, 185, 191, 193, 203, 211, 213, 229, 239, 241, 247, 253, 285, 299, 301)
_VINIT = (
    (1,), (1,), (1, 3), (1, 3, 1), (1, 1, 1), (1, 1, 3, 3), (1, 3, 5, 13), (1, 1, 5, 5, 17), (1, 1, 5, 5, 5),
    (1, 1, 7, 11, 19), (1, 1, 5, 1, 1), (1, 1, 1, 3, 11), (1, 3, 5, 5, 31), (1, 3, 3, 9, 7, 49),
    (1, 1, 1, 15, 21, 21), (1, 3, 1, 13, 27, 49), (1, 1, 1, 15, 7, 5), (1, 3, 1, 15, 13, 25),
    (1, 1, 5, 5, 19, 61), (1, 3, 7, 11, 23, 15, 103), (1, 3, 7, 13, 13, 15, 69), (1, 1, 3, 13, 7, 35, 63),
    (1, 3, 5, 9, 1, 25, 53), (1, 3, 1, 13, 9, 35, 107), (1, 3, 1, 5, 27, 61, 31), (1, 1, 5, 11, 19, 41, 61),
    (1, 3, 5, 3, 3, 13, 69), (1, 1, 7, 13, 1, 19, 1), (1, 3, 7, 5, 13, 19, 59), (1, 1, 3, 9, 25, 29, 41),
    (1, 3, 5, 13, 23, 1, 55), (1, 3, 7, 3, 13, 59, 17), (1, 3, 1, 3, 5, 53, 69), (1, 1, 5, 5, 23, 33, 13),
    (1, 1, 7, 7, 1, 61, 123), (1, 1, 7, 9, 13, 61, 49), (1, 3, 3, 5, 3, 55, 33), (1, 3, 1, 15, 31, 13, 49, 245),
    (1, 3, 5, 15, 31, 59, 63, 97), (1, 3, 1, 11, 11, 11, 77, 249),
)

#: Dimensions whose direction numbers are in this module (the bounds use at most 21).
TABLE_DIMENSIONS = len(_POLY)

#: The largest dimension (that of the table scipy ships).
MAX_DIMENSION = 21201


def _table(dim: int) -> tuple[list[int], list[list[int]]]:
    """The polynomials and initial direction numbers of the first ``dim`` dimensions."""
    if dim <= TABLE_DIMENSIONS:
        return list(_POLY[:dim]), [list(v) for v in _VINIT[:dim]]
    spec = importlib.util.find_spec("scipy")  # locates the package without importing it
    if spec is None or not spec.submodule_search_locations:
        raise ConfigError(f"Sobol points in {dim} > {TABLE_DIMENSIONS} dimensions need scipy's direction numbers")
    with np.load(Path(list(spec.submodule_search_locations)[0]) / "stats" / "_sobol_direction_numbers.npz") as f:
        poly, vinit = f["poly"][:dim], f["vinit"][:dim]
    return [int(p) for p in poly], [[int(x) for x in row] for row in vinit]


def _direction_numbers(dim: int) -> NDArray[np.uint64]:
    """The unscrambled direction numbers v (dim, BITS), as Bratley and Fox (ACM TOMS 14(1), 1988)."""
    poly, vinit = _table(dim)
    v = [[1] * BITS]
    for d in range(1, dim):
        p = poly[d]
        m = p.bit_length() - 1  # the polynomial's degree
        row = vinit[d][:m] + [0] * (BITS - m)
        for j in range(m, BITS):
            new = row[j - m]
            for k in range(m):
                if (p >> (m - 1 - k)) & 1:
                    new ^= row[j - k - 1] << (k + 1)
            row[j] = new
        v.append(row)
    return np.array(v, dtype=np.uint64) << (BITS - 1 - np.arange(BITS, dtype=np.uint64))


def _parity(x: NDArray[np.uint64]) -> NDArray[np.uint64]:
    """The parity (0 or 1) of the set bits of each entry (entries below 2**32)."""
    x = x ^ (x >> np.uint64(16))
    x = x ^ (x >> np.uint64(8))
    x = x ^ (x >> np.uint64(4))
    x = x ^ (x >> np.uint64(2))
    x = x ^ (x >> np.uint64(1))
    return x & np.uint64(1)


def _trailing_zeros(i: NDArray[np.uint64]) -> NDArray[np.intp]:
    """The number of trailing zero bits of each entry (> 0, below 2**53)."""
    low = i & (~i + np.uint64(1))  # the lowest set bit
    return np.log2(low.astype(np.float64)).astype(np.intp)  # exact: a power of two


_SOURCE = r"""
#include <stdint.h>
/* Points first .. first+n-1 of the sequence, in Gray-code order: point i is point i-1 XOR
   sv[ctz(i)] (point 0 is the shift). q holds point first-1 on entry (ignored when first is 0)
   and the last point on return; svT is (BITS, dim), out (n, dim). */
void sobol_draw(int64_t n, int64_t dim, uint64_t first, const uint64_t *shift, const uint64_t *svT,
                uint64_t *q, double *out, double scale) {
    for (int64_t i = 0; i < n; ++i) {
        uint64_t k = first + (uint64_t)i;
        double *row = out + i * dim;
        if (k == 0) {
            for (int64_t j = 0; j < dim; ++j) { q[j] = shift[j]; row[j] = (double)q[j] * scale; }
        } else {
            const uint64_t *v = svT + (int64_t)__builtin_ctzll(k) * dim;
            for (int64_t j = 0; j < dim; ++j) { q[j] ^= v[j]; row[j] = (double)q[j] * scale; }
        }
    }
}
"""

_U64 = np.ctypeslib.ndpointer(dtype=np.uint64, flags="C_CONTIGUOUS")
_F64 = np.ctypeslib.ndpointer(dtype=np.float64, flags="C_CONTIGUOUS")


@functools.lru_cache(maxsize=1)
def _kernel() -> Any:
    """The compiled ``sobol_draw`` (cached on disk by :func:`compile_c`), or None (numpy then)."""
    if not jit_enabled():
        return None
    lib = compile_c(_SOURCE, "delta_ctrl_sobol", ("-O2",))
    if lib is None:
        return None
    lib.sobol_draw.restype = None
    lib.sobol_draw.argtypes = [ctypes.c_int64, ctypes.c_int64, ctypes.c_uint64, _U64, _U64, _U64, _F64,
                               ctypes.c_double]
    return lib


class ScrambledSobol:
    """The points of ``scipy.stats.qmc.Sobol(dim, scramble=True, seed=seed)``, drawn in order.

    Parameters
    ----------
    dim : int
        Dimension of the unit cube, 1 to :data:`MAX_DIMENSION`.
    seed : int, optional
        Seed of ``numpy.random.default_rng``, which draws the scrambling.

    Raises
    ------
    ConfigError
        If ``dim`` is out of range.
    """

    def __init__(self, dim: int, seed: int = 0) -> None:
        if not 1 <= int(dim) <= MAX_DIMENSION:
            raise ConfigError(f"the Sobol dimension must be in [1, {MAX_DIMENSION}], got {dim}")
        self.dim = int(dim)
        sv = _direction_numbers(self.dim)
        rng = np.random.default_rng(seed)
        powers = np.uint64(1) << np.arange(BITS, dtype=np.uint64)
        # the digital shift first, then the lower triangular scrambling matrices (scipy's order of draws)
        shift_bits = rng.integers(2, size=(self.dim, BITS), dtype=np.uint32).astype(np.uint64)
        self._shift = (shift_bits * powers).sum(axis=1)
        ltm = np.tril(rng.integers(2, size=(self.dim, BITS, BITS), dtype=np.uint32)).astype(np.uint64)
        ltm[:, np.arange(BITS), np.arange(BITS)] = 1
        # row p of each matrix as a number whose most significant bit is its first column ...
        rows = (ltm * powers[::-1]).sum(axis=2)  # (dim, BITS)
        # ... and bit BITS-1-p of the scrambled v[d, j] the parity of row p AND v[d, j]
        par = _parity(rows[:, :, None] & sv[:, None, :])  # (dim, p, j)
        self._sv = (par * powers[::-1][None, :, None]).sum(axis=1)  # (dim, BITS)
        self._svT = np.ascontiguousarray(self._sv.T)
        self._q = self._shift.copy()  # the last point drawn
        self.num_generated = 0

    def _point(self, i: int) -> NDArray[np.uint64]:
        """The integer point number ``i``: the shift XOR the direction numbers of the bits of gray(i)."""
        g = i ^ (i >> 1)
        x = self._shift.copy()
        for b in range(BITS):
            if (g >> b) & 1:
                x ^= self._sv[:, b]
        return x

    def random(self, n: int, *, compiled: bool | None = None) -> NDArray[np.float64]:
        """The next ``n`` points.

        Parameters
        ----------
        n : int
            Number of points, >= 0.
        compiled : bool, optional
            Draw them with the compiled kernel (default when a C compiler is there) or numpy
            (the same points; the tests compare both with scipy).

        Returns
        -------
        ndarray, shape (n, dim)
            Points in [0, 1), multiples of 2**-30.

        Raises
        ------
        ConfigError
            If more than 2**30 points in all would be drawn.
        """
        a = self.num_generated
        if a + n > 2**BITS:
            raise ConfigError(f"at most 2**{BITS} Sobol points, asked for {a + n}")
        if n <= 0:
            return np.empty((0, self.dim))
        lib = _kernel() if compiled is None or compiled else None
        if lib is not None:
            out = np.empty((n, self.dim))
            lib.sobol_draw(n, self.dim, a, self._shift, self._svT, self._q, out, 1.0 / 2**BITS)
            self.num_generated = a + n
            return out
        # point i is point i-1 XOR v[:, ctz(i)] (Gray-code order): a running XOR from point a
        steps = np.empty((n, self.dim), dtype=np.uint64)
        steps[0] = self._point(a)
        if n > 1:
            steps[1:] = self._sv.T[_trailing_zeros(np.arange(a + 1, a + n, dtype=np.uint64))]
        np.bitwise_xor.accumulate(steps, axis=0, out=steps)
        self._q = steps[-1].copy()
        self.num_generated = a + n
        return steps.astype(np.float64) * (1.0 / 2**BITS)
