"""Interval evaluation of CasADi SX Functions, vectorised over many boxes, outward rounded.

A certified bound needs an *enclosure*: an interval that provably contains every value a
function takes on a box of its inputs. This module computes one for any SX
``casadi.Function`` by walking its instructions (``Function.instruction_id``,
``instruction_input``, ``instruction_output``, ``instruction_constant``) in interval
arithmetic, for N boxes at once: every work variable is a pair of numpy arrays
``(lo, hi)`` of shape (N,). It serves the rigorous bounds of
:mod:`delta_ctrl.rigorous` (beta_1, beta_2 of (4), K_c, K_G of (5), mu and l_d of the
theorem) over the same CasADi graph the sampled bounds evaluate.

Rounding (the enclosure must hold in floating point, not only in exact arithmetic):

- ``+ - * /`` and ``sqrt`` are correctly rounded in IEEE 754 (round to nearest), so moving
  each computed end one ulp outwards (``np.nextafter``) encloses the exact result;
- the transcendental functions of numpy (sin, cos, atan2, acos, exp, log, pow, ...) are
  not guaranteed correctly rounded (numpy's SIMD kernels document errors of a few ulp):
  their ends are widened by 8 relative ulps plus the smallest subnormal;
- where the sign of a result is known (a square, a sum or product of non-negative
  intervals) the lower end is clipped at 0, so that ``sqrt(a^2 + b^2)`` of a box with
  ``a = b = 0`` is not refused for a rounding artefact;
- negation, doubling and multiplication by 2 are exact and not widened.

Domain: an operation whose argument interval leaves its domain on the box (division by an
interval containing 0, sqrt or log of an interval reaching below 0, acos/asin beyond
[-1, 1], atan2 of a box containing the origin) does not yield an enclosure. With
``strict=True`` (the default) evaluation raises :class:`IntervalDomainError` naming the
operation and the first such box; with ``strict=False`` the box is marked invalid in
:attr:`IntervalResult.valid` (its outputs are ``[-inf, inf]``), so that a branch-and-bound
can split it. It is never a wrong enclosure.

sin and cos are exact on wide arguments: the interval is checked for the extremal
points ``pi/2 + k pi`` (with a relative safety margin, so that an extremum at an end is
not missed by rounding), and any interval of width ``>= 2 pi`` gives ``[-1, 1]``.

The mean-value (first-order) form :class:`MeanValueForm` uses CasADi's exact Jacobian
(``casadi.jacobian`` of the same expression) evaluated in intervals over the box::

    f(X) subset f(c) + J(X) (X - c),     c = mid X,

whose overestimation shrinks with the square of the box width (plain interval evaluation:
linearly), intersected with the natural enclosure.

Library choice (measured by ``benchmarks/bench_rigorous.py``): ``pyinterval`` (PyPI, last
release 2017) does not install on this Python (its ``crlibm`` dependency fails to build),
and ``mpmath.iv`` evaluates one box at a time in pure Python, thousands of times slower
than this vectorised walk on the 10^4-10^5 boxes a bound needs; hence this module.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import IntervalDomainError

__all__ = [
    "IntervalDomainError",
    "IntervalFunction",
    "IntervalResult",
    "MeanValueForm",
    "SUPPORTED_OPS",
    "outward",
]

Arr = NDArray[np.float64]

_INF = math.inf
_TINY = 5e-324
#: Relative widening of the ends of transcendental functions (8 ulps).
_REL = 8.0 * np.finfo(float).eps
_PI_HI = float(np.nextafter(math.pi, _INF))
_TWO_PI = 2.0 * math.pi


# ---------------------------------------------------------------------------- rounding
def _dn(x: Arr) -> Arr:
    return np.nextafter(x, -_INF)


def _up(x: Arr) -> Arr:
    return np.nextafter(x, _INF)


def _wdn(x: Arr) -> Arr:
    """Lower end of a transcendental result: 8 relative ulps and a subnormal below."""
    return x - np.abs(x) * _REL - _TINY


def _wup(x: Arr) -> Arr:
    return x + np.abs(x) * _REL + _TINY


def outward(lo: ArrayLike, hi: ArrayLike) -> tuple[Arr, Arr]:
    """``(lo, hi)`` moved one ulp outwards (an enclosure of a correctly rounded result).

    Parameters
    ----------
    lo : array_like
        Lower ends.
    hi : array_like
        Upper ends, the shape of ``lo``.

    Returns
    -------
    tuple[Arr, Arr]
        ``nextafter(lo, -inf)`` and ``nextafter(hi, +inf)``.
    """
    return _dn(np.asarray(lo, dtype=float)), _up(np.asarray(hi, dtype=float))


# ---------------------------------------------------------------------------- operations
# Each takes (lo, hi) arrays (or Python floats for constants) and returns (lo, hi, bad) with
# bad a boolean array (or None) of boxes where the argument leaves the domain.
def _add(a, b):
    lo, hi = _dn(a[0] + b[0]), _up(a[1] + b[1])
    nonneg = (a[0] >= 0) & (b[0] >= 0)
    return np.where(nonneg, np.maximum(lo, 0.0), lo), hi, None


def _sub(a, b):
    return _dn(a[0] - b[1]), _up(a[1] - b[0]), None


def _mul(a, b):
    if isinstance(b[0], float):
        a, b = b, a
    if isinstance(a[0], float):  # constant times interval
        c = a[0]
        if c >= 0:
            lo, hi = c * b[0], c * b[1]
        else:
            lo, hi = c * b[1], c * b[0]
        if c == 2.0 or c == 1.0 or c == -1.0:
            return lo, hi, None
        lo, hi = _dn(lo), _up(hi)
        return lo, hi, _nan(lo, hi)
    p1, p2, p3, p4 = a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]
    lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
    hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
    lo, hi = _dn(lo), _up(hi)
    nonneg = ((a[0] >= 0) & (b[0] >= 0)) | ((a[1] <= 0) & (b[1] <= 0))
    return np.where(nonneg, np.maximum(lo, 0.0), lo), hi, _nan(lo, hi)


def _nan(lo, hi):
    bad = np.isnan(lo) | np.isnan(hi)
    return bad if np.any(bad) else None


def _div(a, b):
    bad = (b[0] <= 0) & (b[1] >= 0)
    if isinstance(b[0], float):
        if b[0] == 0.0:
            raise IntervalDomainError("division by the constant 0")
        c = b[0]
        lo, hi = (a[0] / c, a[1] / c) if c > 0 else (a[1] / c, a[0] / c)
        return _dn(lo), _up(hi), None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        q1, q2, q3, q4 = a[0] / b[0], a[0] / b[1], a[1] / b[0], a[1] / b[1]
    lo = np.minimum(np.minimum(q1, q2), np.minimum(q3, q4))
    hi = np.maximum(np.maximum(q1, q2), np.maximum(q3, q4))
    lo, hi = _dn(lo), _up(hi)
    nonneg = ((a[0] >= 0) & (b[0] > 0)) | ((a[1] <= 0) & (b[1] < 0))
    lo = np.where(nonneg, np.maximum(lo, 0.0), lo)
    return lo, hi, bad if np.any(bad) else None


def _neg(a):
    return -a[1], -a[0], None


def _twice(a):
    return 2.0 * a[0], 2.0 * a[1], None


def _sq(a):
    l2, h2 = a[0] * a[0], a[1] * a[1]
    lo = np.where(a[0] >= 0, l2, np.where(a[1] <= 0, h2, 0.0))
    hi = np.where(a[0] >= 0, h2, np.where(a[1] <= 0, l2, np.maximum(l2, h2)))
    return np.maximum(_dn(lo), 0.0), _up(hi), None


def _sqrt(a):
    bad = a[0] < 0
    with np.errstate(invalid="ignore"):
        lo, hi = np.sqrt(np.maximum(a[0], 0.0)), np.sqrt(np.maximum(a[1], 0.0))
    return np.maximum(_dn(lo), 0.0), _up(hi), bad if np.any(bad) else None


def _inv(a):
    return _div((1.0, 1.0), a)


def _fabs(a):
    lo = np.where(a[0] >= 0, a[0], np.where(a[1] <= 0, -a[1], 0.0))
    hi = np.maximum(np.abs(a[0]), np.abs(a[1]))
    return lo, hi, None


def _fmin(a, b):
    return np.minimum(a[0], b[0]), np.minimum(a[1], b[1]), None


def _fmax(a, b):
    return np.maximum(a[0], b[0]), np.maximum(a[1], b[1]), None


def _monotone(f, lo_dom=None, hi_dom=None, lo_val=-_INF, hi_val=_INF, increasing=True):
    """An op increasing (or decreasing) on its domain [lo_dom, hi_dom] (closed)."""

    def op(a):
        bad = np.zeros(np.shape(a[0]), dtype=bool)
        lo_in, hi_in = a[0], a[1]
        if lo_dom is not None:
            bad |= lo_in < lo_dom
            lo_in = np.maximum(lo_in, lo_dom)
            hi_in = np.maximum(hi_in, lo_dom)
        if hi_dom is not None:
            bad |= hi_in > hi_dom
            hi_in = np.minimum(hi_in, hi_dom)
            lo_in = np.minimum(lo_in, hi_dom)
        with np.errstate(all="ignore"):
            fl, fh = f(lo_in), f(hi_in)
        if not increasing:
            fl, fh = fh, fl
        lo = np.maximum(_wdn(fl), lo_val)
        hi = np.minimum(_wup(fh), hi_val)
        return lo, hi, bad if np.any(bad) else None

    return op


_exp = _monotone(np.exp, lo_val=0.0)
_log = _monotone(np.log, lo_dom=0.0)
_atan = _monotone(np.arctan, lo_val=-_PI_HI / 2, hi_val=_PI_HI / 2)
_asin = _monotone(np.arcsin, -1.0, 1.0, -_PI_HI / 2, _PI_HI / 2)
_acos = _monotone(np.arccos, -1.0, 1.0, 0.0, _PI_HI, increasing=False)
_tanh = _monotone(np.tanh, lo_val=-1.0, hi_val=1.0)
_sinh = _monotone(np.sinh)


def _cosh(a):
    """cosh: even, increasing in |x|; its minimum 1 at 0."""
    m_lo = np.where((a[0] <= 0) & (a[1] >= 0), 0.0, np.minimum(np.abs(a[0]), np.abs(a[1])))
    m_hi = np.maximum(np.abs(a[0]), np.abs(a[1]))
    with np.errstate(over="ignore"):
        lo, hi = np.cosh(m_lo), np.cosh(m_hi)
    return np.maximum(_wdn(lo), 1.0), _wup(hi), None


def _contains_critical(lo, hi, phase):
    """Whether [lo, hi] contains a point phase + 2 k pi (with a relative safety margin)."""
    margin = 1e-12 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    k = np.ceil((lo - margin - phase) / _TWO_PI)
    return phase + _TWO_PI * k <= hi + margin


def _sin_like(f, max_phase, min_phase):
    def op(a):
        lo, hi = a[0], a[1]
        with np.errstate(invalid="ignore"):
            fl, fh = f(lo), f(hi)
        vlo, vhi = np.minimum(fl, fh), np.maximum(fl, fh)
        vlo, vhi = np.maximum(_wdn(vlo), -1.0), np.minimum(_wup(vhi), 1.0)
        wide = ~(hi - lo < _TWO_PI)  # also catches inf / nan
        has_max = wide | _contains_critical(lo, hi, max_phase)
        has_min = wide | _contains_critical(lo, hi, min_phase)
        return np.where(has_min, -1.0, vlo), np.where(has_max, 1.0, vhi), None

    return op


_sin = _sin_like(np.sin, math.pi / 2, -math.pi / 2)
_cos = _sin_like(np.cos, 0.0, math.pi)


def _atan2(y, x):
    """atan2 over a box: extremes at the corners unless it contains 0 or straddles the cut."""
    ylo, yhi = np.broadcast_arrays(np.asarray(y[0], dtype=float), np.asarray(y[1], dtype=float))
    xlo, xhi = np.broadcast_arrays(np.asarray(x[0], dtype=float), np.asarray(x[1], dtype=float))
    bad = (ylo <= 0) & (yhi >= 0) & (xlo <= 0) & (xhi >= 0)
    cut = (ylo < 0) & (yhi >= 0) & (xlo < 0)
    c = [np.arctan2(yy, xx) for yy in (ylo, yhi) for xx in (xlo, xhi)]
    lo = np.minimum(np.minimum(c[0], c[1]), np.minimum(c[2], c[3]))
    hi = np.maximum(np.maximum(c[0], c[1]), np.maximum(c[2], c[3]))
    lo = np.where(cut, -_PI_HI, np.maximum(_wdn(lo), -_PI_HI))
    hi = np.where(cut, _PI_HI, np.minimum(_wup(hi), _PI_HI))
    return lo, hi, bad if np.any(bad) else None


def _pow(a, b):
    """x^y for x > 0 (monotone in each argument: extremes at the corners)."""
    if isinstance(b[0], float) and b[0] == b[1]:
        return _constpow(a, b)
    bad = a[0] <= 0
    xl, xh = np.maximum(a[0], _TINY), np.maximum(a[1], _TINY)
    with np.errstate(all="ignore"):
        c = [np.power(xx, yy) for xx in (xl, xh) for yy in (b[0], b[1])]
    lo = np.minimum(np.minimum(c[0], c[1]), np.minimum(c[2], c[3]))
    hi = np.maximum(np.maximum(c[0], c[1]), np.maximum(c[2], c[3]))
    return np.maximum(_wdn(lo), 0.0), _wup(hi), bad if np.any(bad) else None


def _constpow(a, b):
    if not isinstance(b[0], float):
        return _pow(a, b)
    e = b[0]
    if e == 2.0:
        return _sq(a)
    if e == int(e):
        n = int(e)
        if n == 0:
            return np.ones_like(a[0]), np.ones_like(a[0]), None
        if n < 0:
            return _inv(_constpow(a, (float(-n), float(-n))))
        with np.errstate(all="ignore"):
            pl, ph = np.power(a[0], n), np.power(a[1], n)
        if n % 2 == 1:
            return _wdn(pl), _wup(ph), None
        lo = np.where(a[0] >= 0, pl, np.where(a[1] <= 0, ph, 0.0))
        hi = np.where(a[0] >= 0, ph, np.where(a[1] <= 0, pl, np.maximum(pl, ph)))
        return np.maximum(_wdn(lo), 0.0), _wup(hi), None
    bad = a[0] < 0 if e > 0 else a[0] <= 0
    xl, xh = np.maximum(a[0], 0.0), np.maximum(a[1], 0.0)
    with np.errstate(all="ignore"):
        pl, ph = np.power(xl, e), np.power(xh, e)
    if e < 0:
        pl, ph = ph, pl
    return np.maximum(_wdn(pl), 0.0), _wup(ph), bad if np.any(bad) else None


_UNARY = {
    ca.OP_NEG: _neg, ca.OP_TWICE: _twice, ca.OP_SQ: _sq, ca.OP_SQRT: _sqrt, ca.OP_INV: _inv,
    ca.OP_FABS: _fabs, ca.OP_EXP: _exp, ca.OP_LOG: _log, ca.OP_SIN: _sin, ca.OP_COS: _cos,
    ca.OP_ATAN: _atan, ca.OP_ASIN: _asin, ca.OP_ACOS: _acos, ca.OP_TANH: _tanh, ca.OP_SINH: _sinh,
    ca.OP_COSH: _cosh,
}
_BINARY = {
    ca.OP_ADD: _add, ca.OP_SUB: _sub, ca.OP_MUL: _mul, ca.OP_DIV: _div, ca.OP_FMIN: _fmin,
    ca.OP_FMAX: _fmax, ca.OP_ATAN2: _atan2, ca.OP_POW: _pow, ca.OP_CONSTPOW: _constpow,
}
_OP_NAMES = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}

#: The CasADi operations the interval evaluation supports (besides input, output, constants).
SUPPORTED_OPS: tuple[str, ...] = tuple(sorted(_OP_NAMES[o] for o in (*_UNARY, *_BINARY)))


# ---------------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class IntervalResult:
    """Enclosures of a Function's outputs over N boxes.

    Attributes
    ----------
    lo, hi : list of ndarray, shape (N, nnz_out_i)
        Lower and upper ends of the nonzeros of output i (column-major, as CasADi stores).
    valid : ndarray of bool, shape (N,)
        False where some operation left its domain on the box (then that box's outputs are
        ``[-inf, inf]``).
    reason : str
        The first domain failure met (empty when every box is valid).
    """

    lo: list[Arr]
    hi: list[Arr]
    valid: NDArray[np.bool_]
    reason: str = ""

    def dense(self, i: int, shape: tuple[int, int]) -> tuple[Arr, Arr]:
        """Output ``i`` as (N, rows, cols) arrays of lower and upper ends (dense outputs only).

        Parameters
        ----------
        i : int
            The output's index.
        shape : tuple[int, int]
            Its (rows, cols), e.g. (3, 3) for M.

        Returns
        -------
        tuple[Arr, Arr]
            Lower and upper ends, each (N, rows, cols).
        """
        n = self.lo[i].shape[0]
        rows, cols = shape
        return (self.lo[i].reshape(n, cols, rows).transpose(0, 2, 1),
                self.hi[i].reshape(n, cols, rows).transpose(0, 2, 1))


class IntervalFunction:
    """An SX ``casadi.Function`` evaluated in outward-rounded interval arithmetic over many boxes.

    Parameters
    ----------
    fn : casadi.Function
        An SX Function (MX Functions are expanded first) whose instructions are all among
        :data:`SUPPORTED_OPS`.

    Raises
    ------
    NotImplementedError
        If ``fn`` uses an operation without an interval rule (named in the message).
    """

    def __init__(self, fn: ca.Function) -> None:
        if not fn.is_a("SXFunction"):
            fn = fn.expand()
        self.fn = fn
        self.name = fn.name()
        prog = []
        for k in range(fn.n_instructions()):
            op = fn.instruction_id(k)
            ins = tuple(int(i) for i in fn.instruction_input(k))
            out = tuple(int(i) for i in fn.instruction_output(k))
            if op == ca.OP_CONST:
                prog.append((op, ins, out, float(fn.instruction_constant(k))))
            elif op in (ca.OP_INPUT, ca.OP_OUTPUT) or op in _UNARY or op in _BINARY:
                prog.append((op, ins, out, None))
            else:
                raise NotImplementedError(
                    f"{self.name}: operation {_OP_NAMES.get(op, op)!r} has no interval rule "
                    f"(supported: {', '.join(SUPPORTED_OPS)})")
        self._prog = prog
        self._sz_w = int(fn.sz_w())
        self.nnz_in = [int(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.nnz_out = [int(fn.nnz_out(i)) for i in range(fn.n_out())]

    def boxes(self, lo: Sequence[ArrayLike], hi: Sequence[ArrayLike]) -> tuple[list[Arr], list[Arr], int]:
        """The boxes ``[lo_i, hi_i]`` as 2-D float arrays, checked against the Function's inputs.

        Parameters
        ----------
        lo, hi : sequence of array_like, shape (N, nnz_in_i) each
            Lower and upper ends of every input's nonzeros, one row per box.

        Returns
        -------
        L, H : list of ndarray, shape (N, nnz_in_i) each
            The lower and upper ends.
        n : int
            The number of boxes N (1 for a Function without inputs).

        Raises
        ------
        ValueError
            On a wrong number of inputs, inputs of the wrong shape, or ``lo > hi``.
        """
        L = [np.atleast_2d(np.asarray(a, dtype=float)) for a in lo]
        H = [np.atleast_2d(np.asarray(a, dtype=float)) for a in hi]
        if len(L) != len(self.nnz_in) or len(H) != len(self.nnz_in):
            raise ValueError(f"{self.name} takes {len(self.nnz_in)} inputs, got {len(L)} and {len(H)}")
        n = L[0].shape[0] if L else 1
        for i, (a, b) in enumerate(zip(L, H)):
            if a.shape != (n, self.nnz_in[i]) or b.shape != a.shape:
                raise ValueError(f"input {i} of {self.name} must have shape ({n}, {self.nnz_in[i]}), "
                                 f"got {a.shape} and {b.shape}")
            if np.any(a > b):
                raise ValueError(f"input {i} of {self.name}: lower end above upper end")
        return L, H, n

    def __call__(self, lo: Sequence[ArrayLike], hi: Sequence[ArrayLike], *, strict: bool = True) -> IntervalResult:
        """Enclose the outputs over the boxes ``[lo_i, hi_i]`` of each input i.

        Parameters
        ----------
        lo, hi : sequence of array_like, shape (N, nnz_in_i) each
            Lower and upper ends of every input's nonzeros, one row per box (equal ends:
            a point, whose enclosure is then a few ulps wide).
        strict : bool
            Raise on a box where an operation leaves its domain (default); else mark it
            invalid in the result.

        Returns
        -------
        IntervalResult

        Raises
        ------
        IntervalDomainError
            With ``strict``, naming the operation and the first box where it fails.
        ValueError
            On inputs of the wrong shape or with ``lo > hi``.
        """
        L, H, n = self.boxes(lo, hi)
        w: list = [None] * self._sz_w
        out_lo = [np.zeros((n, k)) for k in self.nnz_out]
        out_hi = [np.zeros((n, k)) for k in self.nnz_out]
        valid = np.ones(n, dtype=bool)
        reason = ""
        for k_ins, (op, ins, out, const) in enumerate(self._prog):
            if op == ca.OP_CONST:
                w[out[0]] = (const, const)
                continue
            if op == ca.OP_INPUT:
                w[out[0]] = (L[ins[0]][:, ins[1]], H[ins[0]][:, ins[1]])
                continue
            if op == ca.OP_OUTPUT:
                a = w[ins[0]]
                out_lo[out[0]][:, out[1]] = a[0]
                out_hi[out[0]][:, out[1]] = a[1]
                continue
            if op in _UNARY:
                a = w[ins[0]]
                if isinstance(a[0], float):
                    a = (np.full(n, a[0]), np.full(n, a[1]))
                lo_r, hi_r, bad = _UNARY[op](a)
            else:
                a, b = w[ins[0]], w[ins[1]]
                if isinstance(a[0], float) and isinstance(b[0], float):
                    a = (np.full(n, a[0]), np.full(n, a[1]))
                if op not in (ca.OP_MUL, ca.OP_DIV, ca.OP_CONSTPOW, ca.OP_POW):
                    if isinstance(a[0], float):
                        a = (np.full(n, a[0]), np.full(n, a[1]))
                    if isinstance(b[0], float):
                        b = (np.full(n, b[0]), np.full(n, b[1]))
                elif isinstance(a[0], float) and op != ca.OP_MUL:
                    a = (np.full(n, a[0]), np.full(n, a[1]))
                lo_r, hi_r, bad = _BINARY[op](a, b)
            if bad is not None:
                if not reason:
                    i = int(np.argmax(bad))
                    reason = (f"{self.name}: {_OP_NAMES[op]} at instruction {k_ins} leaves its "
                              f"domain on box {i} (arguments " + ", ".join(
                                  f"[{float(np.broadcast_to(x[0], (n,))[i]):.6g}, "
                                  f"{float(np.broadcast_to(x[1], (n,))[i]):.6g}]"
                                  for x in ([w[ins[0]]] + ([w[ins[1]]] if len(ins) > 1 else []))) + ")")
                    if op in (ca.OP_DIV, ca.OP_INV):
                        reason = reason.replace(" leaves its domain", ": division by an interval containing 0")
                    if strict:
                        raise IntervalDomainError(reason)
                valid &= ~bad
                lo_r = np.where(bad, -_INF, lo_r)
                hi_r = np.where(bad, _INF, hi_r)
            w[out[0]] = (lo_r, hi_r)
        if not valid.all():
            for k in range(len(out_lo)):
                out_lo[k][~valid] = -_INF
                out_hi[k][~valid] = _INF
        return IntervalResult(out_lo, out_hi, valid, reason)

    def point(self, x: Sequence[ArrayLike]) -> list[Arr]:
        """The ordinary (floating point) value at points, through CasADi, for checks: (N, nnz_out_i) each.

        Parameters
        ----------
        x : Sequence[array_like]
            One array per input of the function, each (N, nnz_in_i).

        Returns
        -------
        list[Arr]
            One array per output, (N, nnz_out_i).
        """
        X = [np.atleast_2d(np.asarray(a, dtype=float)) for a in x]
        n = X[0].shape[0]
        fm = self.fn.map(n)
        res = fm(*[a.T for a in X])
        res = res if isinstance(res, (list, tuple)) else [res]
        return [np.asarray(r, dtype=float).T.reshape(n, -1) for r in res]


# ---------------------------------------------------------------------------- mean-value form
def _interval_mul(a_lo, a_hi, b_lo, b_hi):
    p = np.stack([a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi])
    with np.errstate(invalid="ignore"):
        return _dn(np.nanmin(p, axis=0)), _up(np.nanmax(p, axis=0))


class MeanValueForm:
    """First-order (mean-value) enclosure of an SX Function with one box input.

    ``f(X) subset f(c) + J(X) (X - c)`` with ``c`` the centre of box X and ``J`` the exact
    Jacobian of CasADi (``casadi.jacobian``) enclosed in intervals over X; the result is
    intersected with the natural interval enclosure ``f(X)``. The overestimation of the
    first term shrinks as the square of the box width.

    Parameters
    ----------
    fn : casadi.Function
        SX Function whose first input is the box variable (a column vector, dense); other
        inputs are held at given points (degenerate intervals) or boxes.
    """

    def __init__(self, fn: ca.Function) -> None:
        if not fn.is_a("SXFunction"):
            fn = fn.expand()
        self.fn = fn
        syms = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
        outs = fn.call(syms)
        flat = ca.vertcat(*[ca.vec(ca.densify(o)) for o in outs])
        jac = ca.jacobian(flat, syms[0])
        self.n_var = int(fn.nnz_in(0))
        self.n_out = int(flat.numel())
        self.sizes = [int(o.numel()) for o in outs]
        self.f = IntervalFunction(ca.Function(fn.name() + "_flat", syms, [flat]))
        self.jac = IntervalFunction(ca.Function(fn.name() + "_jac", syms, [ca.densify(jac)]))

    def __call__(self, lo: ArrayLike, hi: ArrayLike, others_lo: Sequence[ArrayLike] = (),
                 others_hi: Sequence[ArrayLike] = ()) -> tuple[Arr, Arr, NDArray[np.bool_], Arr]:
        """Enclose the (flattened, column-major) outputs over the boxes ``[lo, hi]`` (N, n_var).

        Returns
        -------
        lo, hi : ndarray, shape (N, n_out)
            The enclosure (mean-value form intersected with the natural one).
        valid : ndarray of bool, shape (N,)
            Boxes where an enclosure exists (invalid ones: ``[-inf, inf]``).
        mag : ndarray, shape (N, n_out, n_var)
            ``max |J_ij|`` over the box (inf where the Jacobian has no enclosure): with the
            widths, what each variable contributes to the enclosure (:meth:`contributions`).
        """
        X_lo = np.atleast_2d(np.asarray(lo, dtype=float))
        X_hi = np.atleast_2d(np.asarray(hi, dtype=float))
        n = X_lo.shape[0]
        c = 0.5 * (X_lo + X_hi)
        c = np.minimum(np.maximum(c, X_lo), X_hi)
        ol = list(others_lo)
        oh = list(others_hi)
        nat = self.f([X_lo, *ol], [X_hi, *oh], strict=False)
        ctr = self.f([c, *ol], [c, *oh], strict=False)
        J_lo, J_hi, j_ok = self.jacobian(X_lo, X_hi, ol, oh)
        d_lo = _dn(X_lo - c)[:, None, :]
        d_hi = _up(X_hi - c)[:, None, :]
        t_lo, t_hi = _interval_mul(J_lo, J_hi, d_lo, d_hi)
        # sum over the variables, rounding outwards at each addition
        s_lo = ctr.lo[0].copy()
        s_hi = ctr.hi[0].copy()
        for j in range(self.n_var):
            s_lo = _dn(s_lo + t_lo[:, :, j])
            s_hi = _up(s_hi + t_hi[:, :, j])
        mv_ok = j_ok & ctr.valid
        lo_r = np.where(mv_ok[:, None], s_lo, -_INF)
        hi_r = np.where(mv_ok[:, None], s_hi, _INF)
        nat_lo = np.where(nat.valid[:, None], nat.lo[0], -_INF)
        nat_hi = np.where(nat.valid[:, None], nat.hi[0], _INF)
        lo_r = np.maximum(lo_r, nat_lo)
        hi_r = np.minimum(hi_r, nat_hi)
        valid = mv_ok | nat.valid
        mag = np.maximum(np.abs(J_lo), np.abs(J_hi))
        mag = np.where(mv_ok[:, None, None] & np.isfinite(mag), mag, np.inf)
        return lo_r, hi_r, valid, mag

    def jacobian(self, lo: ArrayLike, hi: ArrayLike, others_lo: Sequence[ArrayLike] = (),
                 others_hi: Sequence[ArrayLike] = ()) -> tuple[Arr, Arr, NDArray[np.bool_]]:
        """Enclosure of the Jacobian (outputs by the box variable) over the boxes ``[lo, hi]``.

        Parameters
        ----------
        lo, hi : array_like, shape (N, n_var)
            The boxes of the first input.
        others_lo, others_hi : sequence of array_like
            The other inputs (points or boxes).

        Returns
        -------
        J_lo, J_hi : ndarray, shape (N, n_out, n_var)
            Lower and upper ends of every entry of the Jacobian over each box.
        valid : ndarray of bool, shape (N,)
            Boxes where the Jacobian has an enclosure.
        """
        X_lo = np.atleast_2d(np.asarray(lo, dtype=float))
        X_hi = np.atleast_2d(np.asarray(hi, dtype=float))
        n = X_lo.shape[0]
        jr = self.jac([X_lo, *others_lo], [X_hi, *others_hi], strict=False)
        J_lo = jr.lo[0].reshape(n, self.n_var, self.n_out).transpose(0, 2, 1)  # (N, out, var)
        J_hi = jr.hi[0].reshape(n, self.n_var, self.n_out).transpose(0, 2, 1)
        return J_lo, J_hi, jr.valid

    @staticmethod
    def contributions(mag: Arr, width: Arr) -> Arr:
        """Per variable j, ``max_i |J_ij| w_j`` (N, n_var): how much of the enclosure is due to
        the width of variable j (the branch-and-bound splits the largest).

        Parameters
        ----------
        mag : Arr
            Magnitudes of the Jacobian's enclosure, (N, n_out, n_var).
        width : Arr
            Half-widths of the boxes, (N, n_var).

        Returns
        -------
        Arr
            Shape (N, n_var), >= 0.
        """
        with np.errstate(invalid="ignore"):
            c = (mag * np.asarray(width)[:, None, :]).max(axis=1)
        return np.where(np.isfinite(c), c, np.asarray(width) * 1e300)
