"""First-order affine (Taylor-type) enclosures of CasADi SX Functions, vectorised over many boxes.

Plain interval arithmetic (:mod:`delta_ctrl.interval`) forgets that two quantities depend on
the same inputs, and so overestimates a range by a term linear in the box width (the
dependency problem). The Coriolis matrix through the velocity relation and the lumped
disturbance d of eq. (3) are differences of large, strongly correlated terms: their plain
enclosures are hundreds of times too wide on boxes a branch-and-bound must prune.

Here every work variable of the instruction walk is an *affine form* over the box::

    x = x0 + sum_j x_j eps_j + x_e eta,      eps_j, eta in [-1, 1],

with one noise symbol eps_j per input (``u_j = mid_j + rad_j eps_j``) shared by all
variables, and a non-negative error term ``x_e`` (eta a fresh symbol, not shared). The
linear dependence on the inputs is carried exactly through every operation; only the
nonlinear remainders go into ``x_e``, and they are of the second order in the box width
(an enclosure whose overestimation shrinks as ``width^2``):

- ``+ - neg twice`` and multiplication by constants are linear;
- ``a b = a0 b0 + sum (a0 b_j + b0 a_j) eps_j`` plus the quadratic part, whose diagonal
  ``sum a_j b_j eps_j^2 in [min(0, .), max(0, .)]`` is centred and the rest bounded by
  ``rad(a) rad(b) - sum |a_j b_j| / 2``;
- a unary function f (sqrt, inv, sin, cos, exp, log, atan, asin, acos, tanh, sinh, cosh, powers)
  by the mean-value theorem about the centre c of the argument's range I:
  ``f(x) = f(c) + alpha (x - c) + (f'(xi) - alpha)(x - c)`` with ``alpha = f'(c)``, so the
  error grows by ``max |[f'](I) - alpha| rad(x)`` (f' enclosed over I in interval
  arithmetic); atan2 likewise with its gradient;
- where the radius of the result's interval range is below the form's error term alone
  (wide boxes, where the linearisation is poor), the form falls back to that interval
  (centre of the interval, error its radius); fmin, fmax, pow of two variables, fabs across 0 always do.

Rounding: each new coefficient is computed in floating point; the error term absorbs
``32 eps`` times the magnitudes involved (each operation of correctly rounded IEEE
arithmetic errs by at most ``eps / 2`` of its result), every error term is rounded
upwards, and the values at the centre (``f(c)``) are enclosed by the outward-rounded
interval operations of :mod:`delta_ctrl.interval` (8 ulps for numpy's transcendental
functions). An operation leaving its domain on a box (division by an interval containing
0, ...) marks the box invalid, never a wrong enclosure.

This serves the certified K_c, mu (property P2, eq. (5)) and l_d (eq. (8)) of
:mod:`delta_ctrl.rigorous`: a norm of an affine matrix or vector is convex in the noise
symbols, so its maximum over the box of the linear part is at a vertex (exact), and the
error terms add by the triangle inequality.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import interval as _iv

__all__ = ["AffineFunction", "AffineResult", "MeanValueAffine"]

Arr = NDArray[np.float64]
_EPS = float(np.finfo(float).eps)
_R = 32.0 * _EPS  # relative rounding slack per operation (sums of up to ~30 terms)
_TINY = 5e-324
_INF = math.inf


@dataclass(frozen=True)
class AffineResult:
    """Affine enclosures of a Function's outputs over N boxes.

    Attributes
    ----------
    c : ndarray, shape (N, n_out)
        Centres.
    C : ndarray, shape (N, n_out, K)
        Coefficients of the K noise symbols (the inputs' nonzeros, in order), each
        ``eps_j = (u_j - mid_j) / rad_j`` in [-1, 1].
    e : ndarray, shape (N, n_out)
        Error terms (>= 0): every value of output i on the box is
        ``c_i + sum_j C_ij eps_j + t`` for some eps in the cube and ``|t| <= e_i``.
    valid : ndarray of bool, shape (N,)
        False where an operation left its domain (then e is inf).
    """

    c: Arr
    C: Arr
    e: Arr
    valid: NDArray[np.bool_]
    e_parts: Arr | None = None
    """Optionally (N, n_out, K): the share of the error term due to each input's width
    (:class:`MeanValueAffine`), to choose which input a branch-and-bound splits."""

    def interval(self) -> tuple[Arr, Arr]:
        """The interval hull ``c -+ (sum |C_j| + e)`` of each output, rounded outwards.

        Returns
        -------
        lo, hi : ndarray, shape (N, n_out)
            Lower and upper ends.
        """
        rad = _up(np.abs(self.C).sum(axis=2) + self.e)
        return np.nextafter(self.c - rad, -_INF), np.nextafter(self.c + rad, _INF)


def _up(x: Arr) -> Arr:
    """A non-negative sum of a few (<= 30) rounded terms, rounded upwards: times (1 + 32 eps), plus a subnormal.

    ``fl(x (1 + 32 eps)) >= x (1 + 31 eps)`` in round-to-nearest, which covers the
    rounding of such a sum; adding the smallest subnormal keeps a zero from underflow.
    """
    return x * (1.0 + 32 * _EPS) + _TINY


class _Form:
    """One affine form over N boxes: centre c (N,), coefficients C (K, N), error e (N,)."""

    __slots__ = ("c", "C", "e", "_s")

    def __init__(self, c: Arr, C: Arr, e: Arr) -> None:
        self.c, self.C, self.e = c, C, e
        self._s: Arr | None = None

    def csum(self) -> Arr:
        """``sum_j |C_j|`` (cached)."""
        if self._s is None:
            self._s = np.abs(self.C).sum(axis=0)
        return self._s

    def rad(self) -> Arr:
        return _up(self.csum() + self.e)

    def range(self) -> tuple[Arr, Arr]:
        r = self.rad()
        return np.nextafter(self.c - r, -_INF), np.nextafter(self.c + r, _INF)


def _rounding(c: Arr, C: Arr) -> Arr:
    return _R * (np.abs(c) + np.abs(C).sum(axis=0))


def _const(k: float, n: int, K: int) -> _Form:
    return _Form(np.full(n, k), np.zeros((K, n)), np.zeros(n))


def _add(a: _Form, b: _Form, sign: float = 1.0) -> _Form:
    c = a.c + sign * b.c
    C = a.C + sign * b.C
    return _Form(c, C, _up(a.e + b.e + _rounding(c, C)))


def _scale(a: _Form, k: Arr | float) -> _Form:
    c = k * a.c
    C = k * a.C
    return _Form(c, C, _up(np.abs(k) * a.e + _rounding(c, C)))


def _mul(a: _Form, b: _Form) -> _Form:
    prod = a.C * b.C
    diag = prod.sum(axis=0)
    adiag = np.abs(prod).sum(axis=0)
    c = a.c * b.c + 0.5 * diag
    C = a.c * b.C + b.c * a.C
    quad = np.maximum(a.rad() * b.rad() - 0.5 * adiag, 0.0)
    aa, ab = np.abs(a.c), np.abs(b.c)
    e = aa * b.e + ab * a.e + quad + _R * (aa * ab + adiag + aa * b.csum() + ab * a.csum())
    return _Form(c, C, _up(e))


def _from_interval(lo: Arr, hi: Arr, K: int) -> _Form:
    c = 0.5 * (lo + hi)
    r = np.maximum(hi - c, c - lo)
    return _Form(c, np.zeros((K, len(c))), _up(r))


def _better(f: _Form, lo: Arr, hi: Arr) -> _Form:
    """``f``, or per box the interval [lo, hi] as a form where its radius is below the form's error alone."""
    K = f.C.shape[0]
    alt = _from_interval(lo, hi, K)
    use = ~(alt.e > f.e)
    if not use.any():
        return f
    return _Form(np.where(use, alt.c, f.c), np.where(use, 0.0, f.C), np.where(use, alt.e, f.e))


# Interval derivatives of the unary operations (arguments and results (lo, hi, bad)).
def _chain(*steps: Callable) -> Callable:
    def op(a):
        bad = None
        for s in steps:
            lo, hi, b = s(a)
            if b is not None:
                bad = b if bad is None else (bad | b)
            a = (lo, hi)
        return a[0], a[1], bad
    return op


def _affine_iv(k: float, m: float) -> Callable:
    """x -> k x + m in interval arithmetic (outward)."""
    def op(a):
        lo, hi = k * a[0], k * a[1]
        if k < 0:
            lo, hi = hi, lo
        return _iv._dn(lo + m), _iv._up(hi + m), None
    return op


_DERIV: dict[int, Callable] = {
    ca.OP_SQRT: _chain(_iv._sqrt, lambda a: _iv._div((0.5, 0.5), a)),
    ca.OP_INV: _chain(_iv._sq, _iv._inv, _iv._neg),
    ca.OP_EXP: _iv._exp,
    ca.OP_LOG: _iv._inv,
    ca.OP_SIN: _iv._cos,
    ca.OP_COS: _chain(_iv._sin, _iv._neg),
    ca.OP_ATAN: _chain(_iv._sq, _affine_iv(1.0, 1.0), _iv._inv),
    ca.OP_ASIN: _chain(_iv._sq, _affine_iv(-1.0, 1.0), _iv._sqrt, _iv._inv),
    ca.OP_ACOS: _chain(_iv._sq, _affine_iv(-1.0, 1.0), _iv._sqrt, _iv._inv, _iv._neg),
    ca.OP_TANH: _chain(_iv._tanh, _iv._sq, _affine_iv(-1.0, 1.0)),
    ca.OP_SINH: _iv._cosh,
    ca.OP_COSH: _iv._sinh,
}


class AffineFunction:
    """An SX ``casadi.Function`` evaluated in affine arithmetic over many boxes (see the module).

    Every input nonzero is a noise symbol (K = total nonzeros of the inputs).

    Parameters
    ----------
    fn : casadi.Function
        An SX Function (MX is expanded) of operations among
        :data:`delta_ctrl.interval.SUPPORTED_OPS`.

    Raises
    ------
    NotImplementedError
        If ``fn`` uses an operation without a rule.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.interval = _iv.IntervalFunction(fn)  # checks the operations
        self.fn = self.interval.fn
        self.name = self.fn.name()
        self.nnz_in = list(self.interval.nnz_in)
        self.nnz_out = list(self.interval.nnz_out)
        self.K = int(sum(self.nnz_in))
        self._offsets = np.cumsum([0] + self.nnz_in)

    def __call__(self, lo: Sequence[ArrayLike], hi: Sequence[ArrayLike]) -> list[AffineResult]:
        """Affine enclosures of the outputs over the boxes ``[lo_i, hi_i]`` of the inputs.

        Parameters
        ----------
        lo, hi : sequence of array_like, shape (N, nnz_in_i) each
            The boxes, one row per box.

        Returns
        -------
        list of AffineResult
            One per output.

        Raises
        ------
        ValueError
            On inputs of the wrong shape or with ``lo > hi``.
        """
        L, H, n = self.interval.boxes(lo, hi)
        K = self.K
        w: list = [None] * self.interval._sz_w
        outs_c = [np.zeros((n, k)) for k in self.nnz_out]
        outs_C = [np.zeros((n, k, K)) for k in self.nnz_out]
        outs_e = [np.zeros((n, k)) for k in self.nnz_out]
        valid = np.ones(n, dtype=bool)
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):  # NaN/inf mark invalid boxes below
            self._walk(L, H, n, K, w, outs_c, outs_C, outs_e, valid)
        results = []
        for c, C, e in zip(outs_c, outs_C, outs_e):
            e = np.where(valid[:, None] & np.isfinite(e) & np.all(np.isfinite(C), axis=2) & np.isfinite(c), e, _INF)
            results.append(AffineResult(c, C, e, valid & np.all(np.isfinite(e), axis=1)))
        return results

    def _walk(self, L: list, H: list, n: int, K: int, w: list, outs_c: list, outs_C: list, outs_e: list,
              valid: NDArray[np.bool_]) -> None:
        """The instruction walk: fills the outputs and clears ``valid`` where a domain fails."""
        for op, ins, out, const in self.interval._prog:
            if op == ca.OP_CONST:
                w[out[0]] = const
                continue
            if op == ca.OP_INPUT:
                lo_j, hi_j = L[ins[0]][:, ins[1]], H[ins[0]][:, ins[1]]
                c = 0.5 * (lo_j + hi_j)
                r = np.nextafter(np.maximum(hi_j - c, c - lo_j), _INF)
                C = np.zeros((K, n))
                C[self._offsets[ins[0]] + ins[1]] = r
                w[out[0]] = _Form(c, C, np.zeros(n))
                continue
            if op == ca.OP_OUTPUT:
                a = w[ins[0]]
                if isinstance(a, float):
                    a = _const(a, n, K)
                outs_c[out[0]][:, out[1]] = a.c
                outs_C[out[0]][:, out[1], :] = a.C.T
                outs_e[out[0]][:, out[1]] = a.e
                continue
            args = [w[i] for i in ins]
            if all(isinstance(a, float) for a in args):
                w[out[0]] = self._const_op(op, args)
                continue
            res, bad = self._op(op, args, n, K)
            if bad is not None and np.any(bad):
                valid &= ~bad  # in place: the caller's array
                res = _Form(np.where(bad, 0.0, res.c), np.where(bad, 0.0, res.C), np.where(bad, _INF, res.e))
            w[out[0]] = res

    # ------------------------------------------------------------ operations
    @staticmethod
    def _const_op(op: int, args: list[float]) -> float:
        """An operation on constants only: evaluated exactly as CasADi would (it folds them rarely)."""
        x = ca.SX.sym("x", len(args))
        f = ca.Function("c", [x], [ca.SX.binary(op, x[0], x[1]) if len(args) == 2 else ca.SX.unary(op, x[0])])
        v = float(f(args))
        return v

    def _op(self, op: int, args: list, n: int, K: int) -> tuple[_Form, NDArray[np.bool_] | None]:
        if op == ca.OP_NEG:
            a = args[0]
            return _Form(-a.c, -a.C, a.e), None
        if op == ca.OP_TWICE:
            a = args[0]
            return _Form(2.0 * a.c, 2.0 * a.C, 2.0 * a.e), None
        if op in (ca.OP_ADD, ca.OP_SUB):
            a, b = args
            sign = 1.0 if op == ca.OP_ADD else -1.0
            if isinstance(b, float):
                c = a.c + sign * b
                return _Form(c, a.C, _up(a.e + _R * np.abs(c))), None
            if isinstance(a, float):
                c = a + sign * b.c
                return _Form(c, sign * b.C, _up(b.e + _R * np.abs(c))), None
            return _add(a, b, sign), None
        if op == ca.OP_MUL:
            a, b = args
            if isinstance(a, float):
                return _scale(b, a), None
            if isinstance(b, float):
                return _scale(a, b), None
            return _mul(a, b), None
        if op == ca.OP_SQ:
            return _mul(args[0], args[0]), None
        if op == ca.OP_DIV:
            a, b = args
            if isinstance(b, float):
                if b == 0.0:
                    return _const(0.0, n, K), np.ones(n, dtype=bool)
                c = a.c / b
                C = a.C / b
                return _Form(c, C, _up(a.e / abs(b) + _rounding(c, C))), None
            inv, bad = self._unary(ca.OP_INV, b, n, K)
            if isinstance(a, float):
                return _scale(inv, a), bad
            return _mul(a, inv), bad
        if op == ca.OP_CONSTPOW and isinstance(args[1], float):
            return self._constpow(args[0], args[1], n, K)
        if op == ca.OP_ATAN2:
            return self._atan2(args[0], args[1], n, K)
        if len(args) == 1 and op in _DERIV:
            return self._unary(op, args[0], n, K)
        return self._fallback(op, args, n, K)

    def _ranges(self, args: list, n: int) -> list[tuple[Arr, Arr]]:
        out = []
        for a in args:
            if isinstance(a, float):
                out.append((np.full(n, a), np.full(n, a)))
            else:
                out.append(a.range())
        return out

    def _fallback(self, op: int, args: list, n: int, K: int) -> tuple[_Form, NDArray[np.bool_] | None]:
        """The interval range of the result as a form (no linear part)."""
        rng = self._ranges(args, n)
        f = _iv._UNARY.get(op) if len(args) == 1 else _iv._BINARY.get(op)
        lo, hi, bad = f(*rng)
        return _from_interval(lo, hi, K), bad

    def _unary(self, op: int, a: _Form, n: int, K: int) -> tuple[_Form, NDArray[np.bool_] | None]:
        f = _iv._UNARY[op]
        df = _DERIV[op]
        I = a.range()
        r_lo, r_hi, bad1 = f(I)
        d_lo, d_hi, bad2 = df(I)
        if bad2 is not None:  # f' unbounded on the range (sqrt at 0, acos at 1): the interval only
            d_lo, d_hi = np.where(bad2, -_INF, d_lo), np.where(bad2, _INF, d_hi)
        fc_lo, fc_hi, bad3 = f((a.c, a.c))
        dc_lo, dc_hi, _ = df((a.c, a.c))
        bad = _or(bad1, bad3)
        return self._linearised(a, r_lo, r_hi, d_lo, d_hi, fc_lo, fc_hi, 0.5 * (dc_lo + dc_hi)), bad

    def _linearised(self, a: _Form, r_lo: Arr, r_hi: Arr, d_lo: Arr, d_hi: Arr, fc_lo: Arr, fc_hi: Arr,
                    alpha: Arr) -> _Form:
        with np.errstate(invalid="ignore"):
            alpha = np.where(np.isfinite(alpha), alpha, 0.0)
            dev = np.maximum(np.abs(d_hi - alpha), np.abs(alpha - d_lo))
            c = 0.5 * (fc_lo + fc_hi)
            C = alpha * a.C
            e = (np.abs(alpha) * a.e + dev * a.rad() + (fc_hi - c) + _rounding(c, C))
        e = np.where(np.isfinite(e), _up(e), _INF)
        return _better(_Form(c, C, e), r_lo, r_hi)

    def _constpow(self, a: _Form, k: float, n: int, K: int) -> tuple[_Form, NDArray[np.bool_] | None]:
        if k == 2.0:
            return _mul(a, a), None
        I = a.range()
        r_lo, r_hi, bad1 = _iv._constpow(I, (k, k))
        d_lo, d_hi, bad2 = _iv._constpow(I, (k - 1.0, k - 1.0))
        if bad2 is not None:
            d_lo, d_hi = np.where(bad2, -_INF, d_lo), np.where(bad2, _INF, d_hi)
        d_lo, d_hi = (k * d_lo, k * d_hi) if k >= 0 else (k * d_hi, k * d_lo)
        d_lo, d_hi = _iv._dn(d_lo), _iv._up(d_hi)
        fc_lo, fc_hi, bad3 = _iv._constpow((a.c, a.c), (k, k))
        alpha = k * np.power(np.abs(a.c), k - 1.0) * (np.sign(a.c) if float(k - 1.0).is_integer() and int(k - 1) % 2 else 1.0)
        return self._linearised(a, r_lo, r_hi, d_lo, d_hi, fc_lo, fc_hi, alpha), _or(bad1, bad3)

    def _atan2(self, y, x, n: int, K: int) -> tuple[_Form, NDArray[np.bool_] | None]:
        y = _const(y, n, K) if isinstance(y, float) else y
        x = _const(x, n, K) if isinstance(x, float) else x
        Iy, Ix = y.range(), x.range()
        r_lo, r_hi, bad = _iv._atan2(Iy, Ix)
        fc_lo, fc_hi, _ = _iv._atan2((y.c, y.c), (x.c, x.c))
        # gradient (x, -y) / (x^2 + y^2), at the centre and enclosed over the box
        den = _iv._add(_iv._sq(Ix)[:2], _iv._sq(Iy)[:2])[:2]
        dy = _iv._div(Ix, den)
        dx = _iv._div(_iv._neg(Iy)[:2], den)
        with np.errstate(all="ignore"):
            r2 = x.c * x.c + y.c * y.c
            gy, gx = x.c / r2, -y.c / r2
            gy, gx = np.where(np.isfinite(gy), gy, 0.0), np.where(np.isfinite(gx), gx, 0.0)
            dev_y = np.maximum(np.abs(dy[1] - gy), np.abs(gy - dy[0]))
            dev_x = np.maximum(np.abs(dx[1] - gx), np.abs(gx - dx[0]))
            c = 0.5 * (fc_lo + fc_hi)
            C = gy * y.C + gx * x.C
            e = (np.abs(gy) * y.e + np.abs(gx) * x.e + dev_y * y.rad() + dev_x * x.rad() + (fc_hi - c)
                 + _R * (np.abs(c) + np.abs(gy) * y.csum() + np.abs(gx) * x.csum()))
        # across the cut (x < 0, y through 0) atan2 jumps: no mean value, only the interval
        cut = (Iy[0] < 0) & (Iy[1] >= 0) & (Ix[0] < 0)
        e = np.where(np.isfinite(e) & ~cut, _up(e), _INF)
        bad_d = _or(dy[2], dx[2])
        if bad_d is not None:
            e = np.where(bad_d, _INF, e)
        return _better(_Form(c, C, e), r_lo, r_hi), bad


def _or(*bads: NDArray[np.bool_] | None) -> NDArray[np.bool_] | None:
    out = None
    for b in bads:
        if b is not None:
            out = b if out is None else (out | b)
    return out


class MeanValueAffine:
    """Second-order enclosure: the mean-value form with the Jacobian in affine arithmetic.

    For u in the box ``mid + r eps`` (eps in [-1, 1]^K) and the affine form of the Jacobian
    over the box, ``J(u) = J0 + sum_k L_k eps_k + [-e_J, e_J]``, the mean-value theorem
    along the segment from the centre gives (``J`` at ``mid + t (u - mid)`` has noise
    ``t eps``)::

        f(u) = f(mid) + (J0 + L eps / 2 + [-e_J, e_J]) (r * eps)

    i.e. an affine form in eps plus a quadratic part with CasADi's exact second
    derivatives (up to rounding) and an error ``e_J r`` of the third order in the box
    width. The quadratic part is folded into the centre and error (``eps_j^2 in [0, 1]``
    centred; the cross terms by magnitude), so the result is an :class:`AffineResult`:
    a linear part that is exact at first order and an error of the second order whose
    coefficient is the function's own curvature, not the compounded rounding of an
    affine evaluation of the whole expression (many times smaller on expressions with
    cancellation, such as the Coriolis matrix through the velocity relation).

    Parameters
    ----------
    fn : casadi.Function
        An SX Function of one input (the box variable, dense column).
    """

    def __init__(self, fn: ca.Function) -> None:
        if not fn.is_a("SXFunction"):
            fn = fn.expand()
        if fn.n_in() != 1:
            raise ValueError(f"{fn.name()}: MeanValueAffine takes a Function of one input")
        x = ca.SX.sym("x", fn.sparsity_in(0))
        out = ca.vertcat(*[ca.vec(ca.densify(o)) for o in fn.call([x])])
        self.n_var = int(x.numel())
        self.n_out = int(out.numel())
        self.f = _iv.IntervalFunction(ca.Function(fn.name() + "_flat", [x], [out]))
        self.jac = AffineFunction(ca.Function(fn.name() + "_jac", [x], [ca.cse(ca.vec(ca.densify(ca.jacobian(out, x))))]))

    def __call__(self, lo: ArrayLike, hi: ArrayLike) -> AffineResult:
        """The enclosure over the boxes ``[lo, hi]`` (N, n_var).

        Parameters
        ----------
        lo, hi : array_like, shape (N, n_var)

        Returns
        -------
        AffineResult
            Noise symbols ``eps_j = (u_j - mid_j) / r_j``, as :class:`AffineFunction`'s.
        """
        X_lo = np.atleast_2d(np.asarray(lo, dtype=float))
        X_hi = np.atleast_2d(np.asarray(hi, dtype=float))
        n, K, m = X_lo.shape[0], self.n_var, self.n_out
        mid = 0.5 * (X_lo + X_hi)
        r = np.nextafter(np.maximum(X_hi - mid, mid - X_lo), _INF)
        fc = self.f([mid], [mid], strict=False)
        jr = self.jac([X_lo], [X_hi])[0]
        # Jacobian entry (i, j) is output j * m + i (column-major vec of the m x K Jacobian)
        J0 = jr.c.reshape(n, K, m).transpose(0, 2, 1)  # (N, m, K)
        JL = jr.C.reshape(n, K, m, K).transpose(0, 2, 1, 3)  # (N, m, j, k): coefficient of eps_k in J_ij
        Je = jr.e.reshape(n, K, m).transpose(0, 2, 1)
        lin = J0 * r[:, None, :]
        # quadratic part (1/2) sum_jk JL_ijk r_j eps_j eps_k
        Q = 0.5 * JL * r[:, None, :, None]
        diag = np.einsum("nijj->nij", Q)
        sym = Q + Q.transpose(0, 1, 3, 2)
        iu = np.triu_indices(K, 1)
        off = np.abs(sym[:, :, iu[0], iu[1]]).sum(axis=2)
        c0 = 0.5 * (fc.lo[0] + fc.hi[0]) + 0.5 * diag.sum(axis=2)
        with np.errstate(invalid="ignore"):
            e = ((fc.hi[0] - 0.5 * (fc.lo[0] + fc.hi[0])) + 0.5 * np.abs(diag).sum(axis=2) + off
                 + (Je * r[:, None, :]).sum(axis=2)
                 + _R * (np.abs(c0) + np.abs(lin).sum(axis=2) + np.abs(Q).sum(axis=(2, 3))))
        valid = fc.valid & jr.valid
        e = np.where(valid[:, None] & np.isfinite(e), _up(e), _INF)
        with np.errstate(invalid="ignore"):
            parts = 0.5 * np.abs(diag) + 0.5 * (np.abs(sym).sum(axis=3) - np.abs(np.einsum("nijj->nij", sym))) \
                + Je * r[:, None, :]
        return AffineResult(c0, lin, e, valid & np.all(np.isfinite(e), axis=1), parts)
