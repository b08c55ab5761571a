"""Affine and second-order enclosures (delta_ctrl.affine) against point evaluations.

Independent check: CasADi's own evaluation of the same Functions at random points of random
boxes (vertices included: the linear part is exact there, so a missing error term shows).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delta_ctrl.affine import AffineFunction, MeanValueAffine
from delta_ctrl.bounds import BoundsEngine
from delta_ctrl.model import DeltaModel
from delta_ctrl.rigorous import RigorousEngine
from delta_ctrl.workspace import Workspace

MODEL = DeltaModel()
_x = ca.SX.sym("x", 3)
#: Every operation the rules treat specially, each on a domain where it is defined.
FUNCTIONS = {
    "poly": ca.vertcat(_x[0] * _x[1] - _x[2] ** 2 + 2 * _x[0], _x[0] * _x[1] * _x[2], -_x[1] / 3.0),
    "trig": ca.vertcat(ca.sin(3 * _x[0]) * ca.cos(_x[1]), ca.atan2(_x[2] - 2.0, _x[0] + 2.5), ca.atan(_x[1])),
    "roots": ca.vertcat(ca.sqrt(_x[0] + 2.0) / (1.5 + _x[1] ** 2), ca.acos(_x[2] / 2.0), ca.asin(_x[1] / 3.0)),
    "exp": ca.vertcat(ca.exp(_x[0]) * ca.log(_x[1] + 2.0), ca.tanh(_x[2]), ca.sinh(_x[0]) + ca.cosh(_x[2])),
    "mixed": ca.vertcat(ca.fmax(_x[0], _x[1]) * ca.fabs(_x[2]), (_x[0] + 1.5) ** 2.5, 1.0 / (2.0 + _x[0])),
}


def _points(lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n points per box: half vertices, half inside; and their noise symbols."""
    N, K = lo.shape
    vert = rng.uniform(0, 1, (n, N, 1)) < 0.5
    eps = np.where(vert, np.where(rng.uniform(0, 1, (n, N, K)) < 0.5, -1.0, 1.0), rng.uniform(-1, 1, (n, N, K)))
    mid, rad = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return mid + eps * rad, eps


def _check(res, fn: ca.Function, lo: np.ndarray, hi: np.ndarray, rng: np.random.Generator) -> None:
    P, eps = _points(lo, hi, rng, 40)
    ok = res.valid
    for k in range(len(P)):
        vals = np.asarray(fn.map(len(lo))(P[k].T), dtype=float).T
        lin = res.c + np.einsum("nij,nj->ni", res.C, eps[k])
        # |f(u) - linear part| <= e, up to the rounding of this check's own sum (1e-13 relative)
        slack = 1e-13 * (np.abs(res.c) + np.abs(res.C).sum(axis=2)) + 1e-300
        assert np.all(np.abs(vals - lin)[ok] <= (res.e + slack)[ok])


_FNS = {name: ca.Function(name, [_x], [expr]) for name, expr in FUNCTIONS.items()}
#: the mean-value form needs a differentiable function: not for fmax and fabs ("mixed")
_FORMS = {name: (AffineFunction(fn), MeanValueAffine(fn) if name != "mixed" else None) for name, fn in _FNS.items()}


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), width=st.sampled_from([1e-3, 1e-2, 0.1, 0.5]))
def test_affine_forms_enclose_point_values(seed: int, width: float) -> None:
    """Both forms, every special operation: 64 boxes x 40 points per example."""
    rng = np.random.default_rng(seed)
    c = rng.uniform(-1, 1, (64, 3))
    lo, hi = c - width * rng.uniform(0.2, 1, (64, 3)), c + width * rng.uniform(0.2, 1, (64, 3))
    for name, fn in _FNS.items():
        aff, mva = _FORMS[name]
        _check(aff([lo], [hi])[0], fn, lo, hi, rng)
        if mva is not None:
            _check(mva(lo, hi), fn, lo, hi, rng)


@pytest.fixture(scope="module")
def coriolis() -> tuple[RigorousEngine, ca.Function]:
    """The composite u -> C_m(q(u)) of the certified K_c, and the same expression for point values."""
    rig = RigorousEngine(BoundsEngine(MODEL, Workspace.default()))
    _, _, u, q = rig.domain()
    x = ca.vertcat(u[0] * ca.cos(u[1]), u[0] * ca.sin(u[1]), u[2])
    E = np.eye(3)
    fn = ca.Function("C3", [u], [ca.vertcat(*[ca.vec(MODEL.functions.coriolis_matrix_xq(q, x, ca.DM(E[:, m])))
                                              for m in range(3)])])
    return rig, fn


def test_coriolis_enclosure_holds_on_random_boxes_to_the_boundary(coriolis) -> None:
    """2000 boxes of the workspace coordinates, some touching the cylinder's wall, floor and ceiling."""
    rig, fn = coriolis
    lo0, hi0, _, _ = rig.domain()
    rng = np.random.default_rng(7)
    w = (hi0 - lo0) * rng.choice([1 / 64, 1 / 16, 1 / 8], (2000, 1))
    lo = lo0 + rng.uniform(0, 1, (2000, 3)) * (hi0 - lo0 - w)
    edge = rng.uniform(0, 1, 2000) < 0.3  # pushed onto the boundary (r = R, z = z_min or z_max)
    lo[edge, 0] = hi0[0] - w[edge, 0]
    lo[edge, 2] = np.where(rng.uniform(0, 1, int(edge.sum())) < 0.5, lo0[2], hi0[2] - w[edge, 2])
    hi = lo + w
    enc = rig._coriolis_basis()
    res = enc(lo, hi)
    assert res.valid.mean() > 0.9  # the small boxes all have an enclosure
    _check(res, fn, lo, hi, rng)


def test_second_order_form_shrinks_as_width_squared(coriolis) -> None:
    """The error term of C_m's enclosure shrinks at least as the width squared (fitted exponent >= 1.8).

    Its quadratic part has CasADi's exact second derivatives (second order); the affine
    remainder of the Jacobian times the width is of the third order and dominates at these
    widths (measured exponent about 3).
    """
    rig, _ = coriolis
    lo0, hi0, _, _ = rig.domain()
    c = lo0 + np.array([0.6, 0.4, 0.5]) * (hi0 - lo0)
    widths = np.array([1 / 32, 1 / 64, 1 / 128, 1 / 256])
    enc = rig._coriolis_basis()
    err = [enc((c - w * (hi0 - lo0))[None], (c + w * (hi0 - lo0))[None]).e.max() for w in widths]
    slope = np.polyfit(np.log(widths), np.log(err), 1)[0]
    assert slope >= 1.8, slope
