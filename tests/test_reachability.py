"""The compiled reachability kernel against its numpy reference, and against brute force.

The kernel performs the same IEEE operations as the numpy reference, so their results must be
identical (tolerance 0); the reference itself is checked on random small problems against a
brute-force projection of each interval's polygon on a fine x-grid.
"""

from __future__ import annotations

import numpy as np
import pytest

from delta_ctrl import reachability as R
from delta_ctrl import timelaws as T
from delta_ctrl.model import DeltaModel
from delta_ctrl.paths import paper_path

needs_kernel = pytest.mark.skipif(not R.kernel_available(), reason="no C compiler: the numpy reference only")


def _paper_lines(model: DeltaModel, limits: T.Limits, kind: str, n: int):
    pc = T.path_constraints(paper_path(), model, limits, kind, n=n)
    r0, r1, l0, l1, xb_hi, xb_lo, _ = T._lines(pc.A, pc.B, pc.C, limits.a_max, 1.0)
    r0, r1, l0, l1 = T._compact(r0, r1, l0, l1)
    stop = np.zeros(pc.s.size, dtype=bool)
    stop[pc.stops] = True
    return (r0, r1, l0, l1, np.minimum(pc.x_hi[:-1], xb_hi), np.maximum(xb_lo, 0.0), 2 * np.diff(pc.s), stop,
            float(pc.x_hi[-1]), 1e-12)


@needs_kernel
@pytest.mark.parametrize("kind", ["norm", "axis", "tangential"])
@pytest.mark.parametrize("limits", [T.Limits(7.5, 15.0, 25.0, 3.5), T.Limits(1.0, 60.0, 8.0, 0.3)],
                         ids=["case1", "stress"])
def test_kernel_equals_numpy_on_the_paper_path(kind: str, limits: T.Limits) -> None:
    args = _paper_lines(DeltaModel(), limits, kind, 600)
    hi_k, lo_k, f_k = R.controllable_sets(*args, kernel=True)
    hi_n, lo_n, f_n = R.controllable_sets(*args, kernel=False)
    assert f_k == f_n == -1
    np.testing.assert_array_equal(hi_k, hi_n)
    np.testing.assert_array_equal(lo_k, lo_n)
    r0, r1, ds2 = args[0], args[1], args[6]
    np.testing.assert_array_equal(R.forward_pass(r0, r1, hi_k, lo_k, ds2, kernel=True),
                                  R.forward_pass(r0, r1, hi_n, lo_n, ds2, kernel=False))


def _random_problem(rng: np.random.Generator, n: int, mu: int, ml: int):
    """Lines through a box of admissible (u, x): u in [-1, 1] needs x in [0, 1] or so."""
    r1 = rng.uniform(-1, 1, (n, mu))
    r0 = rng.uniform(0.5, 2.0, (n, mu))
    l1 = rng.uniform(-1, 1, (n, ml))
    l0 = -rng.uniform(0.5, 2.0, (n, ml))
    r0[rng.random((n, mu)) < 0.2] = np.inf  # inactive entries, as the compaction leaves them
    r1[~np.isfinite(r0)] = 0.0
    l0[rng.random((n, ml)) < 0.2] = -np.inf
    l1[~np.isfinite(l0)] = 0.0
    hi0 = rng.uniform(0.5, 3.0, n)
    lo0 = np.zeros(n)
    ds2 = rng.uniform(0.01, 0.1, n)
    stop = np.zeros(n + 1, dtype=bool)
    stop[[0, n]] = True
    return r0, r1, l0, l1, hi0, lo0, ds2, stop, 1.0, 1e-12


@needs_kernel
@pytest.mark.parametrize("seed", range(5))
def test_kernel_equals_numpy_on_random_lines(seed: int) -> None:
    rng = np.random.default_rng(seed)
    args = _random_problem(rng, 200, 7, 5)
    hi_k, lo_k, f_k = R.controllable_sets(*args, kernel=True)
    hi_n, lo_n, f_n = R.controllable_sets(*args, kernel=False)
    assert f_k == f_n
    np.testing.assert_array_equal(hi_k[f_k + 1:] if f_k >= 0 else hi_k, hi_n[f_n + 1:] if f_n >= 0 else hi_n)
    if f_k >= 0:
        assert (hi_k[f_k], lo_k[f_k]) == (hi_n[f_n], lo_n[f_n])
    else:
        r0, r1, ds2 = args[0], args[1], args[6]
        np.testing.assert_array_equal(R.forward_pass(r0, r1, hi_k, lo_k, ds2, kernel=True),
                                      R.forward_pass(r0, r1, hi_n, lo_n, ds2, kernel=False))


@needs_kernel
def test_kernel_reports_the_same_failure() -> None:
    rng = np.random.default_rng(7)
    r0, r1, l0, l1, hi0, lo0, ds2, stop, hi_end, tol = _random_problem(rng, 50, 4, 4)
    lo0 = lo0.copy()
    lo0[20] = hi0[20] + 1.0  # an empty set at interval 20
    args = (r0, r1, l0, l1, hi0, lo0, ds2, stop, hi_end, tol)
    hi_k, lo_k, f_k = R.controllable_sets(*args, kernel=True)
    hi_n, lo_n, f_n = R.controllable_sets(*args, kernel=False)
    assert f_k == f_n >= 20
    assert (hi_k[f_k], lo_k[f_k]) == (hi_n[f_n], lo_n[f_n])
    assert hi_k[f_k] < lo_k[f_k]


@pytest.mark.parametrize("seed", range(3))
def test_pair_bounds_against_a_brute_force_projection(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    r0, r1, l0, l1, *_ = _random_problem(rng, 20, 5, 4)
    hi, lo, flat = R.pair_bounds(r0, r1, l0, l1)
    xs = np.linspace(-20, 20, 400001)
    for i in range(r0.shape[0]):
        up = np.min(r0[i][:, None] + r1[i][:, None] * xs, axis=0)
        low = np.max(l0[i][:, None] + l1[i][:, None] * xs, axis=0)
        ok = xs[low <= up]
        assert not flat[i]
        step = xs[1] - xs[0]
        # the projection of the polygon on x, to the grid's resolution
        assert min(hi[i], 20.0) == pytest.approx(ok.max(), abs=step)
        assert max(lo[i], -20.0) == pytest.approx(ok.min(), abs=step)


@pytest.mark.parametrize("kernel", [True, False], ids=["kernel", "numpy"])
@pytest.mark.parametrize("kind", ["norm", "axis", "tangential"])
def test_newton_static_bounds_equal_the_exhaustive_crossings(kind: str, kernel: bool) -> None:
    """The default static bounds (Newton on the lines) against every pair's crossing (the previous method).

    Both find the same vertex of each interval's polygon by the same division, so they agree to
    rounding: sets and the forward pass's x to 1e-12 relative, the duration to 1e-12 relative.
    """
    if kernel and not R.kernel_available():
        pytest.skip("no C compiler")
    model = DeltaModel()
    for limits in (T.Limits(7.5, 15.0, 25.0, 3.5), T.Limits(1.0, 60.0, 8.0, 0.3)):
        for scheme in ("interpolation", "collocation"):
            pc = T.path_constraints(paper_path(), model, limits, kind, n=500, scheme=scheme)
            r0, r1, l0, l1, xb_hi, xb_lo, _ = T._lines(pc.A, pc.B, pc.C, limits.a_max, 1.0)
            r0, r1, l0, l1 = T._compact(r0, r1, l0, l1)
            stop = np.zeros(pc.s.size, dtype=bool)
            stop[pc.stops] = True
            args = (r0, r1, l0, l1, np.minimum(pc.x_hi[:-1], xb_hi), np.maximum(xb_lo, 0.0), 2 * np.diff(pc.s),
                    stop, float(pc.x_hi[-1]), 1e-12)
            *_, ok = R.newton_bounds(*args[:6])
            assert ok.all()  # no interval of the paper path needs the exhaustive fallback
            hi_n, lo_n, f_n = R.controllable_sets(*args, kernel=kernel)
            hi_e, lo_e, f_e = R.controllable_sets(*args, kernel=kernel, exhaustive=True)
            assert f_n == f_e == -1
            scale = float(np.max(hi_e))
            np.testing.assert_allclose(hi_n, hi_e, rtol=1e-12, atol=1e-12 * scale)
            np.testing.assert_allclose(lo_n, lo_e, rtol=1e-12, atol=1e-12 * scale)
            x_n = R.forward_pass(r0, r1, hi_n, lo_n, args[6], kernel=kernel)
            x_e = R.forward_pass(r0, r1, hi_e, lo_e, args[6], kernel=kernel)
            np.testing.assert_allclose(x_n, x_e, rtol=1e-12, atol=1e-12 * scale)
            t_n = T.NodeTiming(pc.s, x_n).duration
            assert t_n == pytest.approx(T.NodeTiming(pc.s, x_e).duration, rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_newton_static_bounds_on_random_lines(seed: int) -> None:
    """On random line sets (empty sets included) Newton's bounds equal the pairwise ones within
    1e-12 (relative) where it concludes, and it hands the other rows to the exhaustive method."""
    rng = np.random.default_rng(200 + seed)
    r0, r1, l0, l1, hi0, lo0, *_ = _random_problem(rng, 300, 6, 5)
    raised = rng.random(300) < 0.4  # lower lines raised: on some rows the set is empty, on some not
    l0 = l0 + np.where(raised, rng.uniform(0.0, 4.0, 300), 0.0)[:, None]
    hi, lo, ok = R.newton_bounds(r0, r1, l0, l1, hi0, lo0)
    p_hi, p_lo, flat = R.pair_bounds(r0, r1, l0, l1)
    ref_hi, ref_lo = np.minimum(hi0, p_hi), np.maximum(lo0, p_lo)
    nonempty = (ref_hi >= ref_lo) & ~flat
    assert 10 < nonempty.sum() < 290  # both kinds of row occur
    assert ok[nonempty].all()  # where the set is not empty Newton concludes
    np.testing.assert_allclose(hi[ok], ref_hi[ok], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lo[ok], ref_lo[ok], rtol=1e-12, atol=1e-12)
    assert not ok[~nonempty].any() or np.all(hi[ok & ~nonempty] < lo[ok & ~nonempty])


@needs_kernel
@pytest.mark.parametrize("seed", range(3))
def test_kernel_equals_numpy_where_newton_hands_over(seed: int) -> None:
    """Rows Newton cannot conclude (empty sets) go to the exhaustive crossings in both, identically (tolerance 0)."""
    rng = np.random.default_rng(300 + seed)
    r0, r1, l0, l1, hi0, lo0, ds2, stop, hi_end, tol = _random_problem(rng, 100, 6, 5)
    l0 = l0.copy()
    l0[50:] += 2.5  # the sets at the end are empty or nearly so
    args = (r0, r1, l0, l1, hi0, lo0, ds2, stop, hi_end, tol)
    assert not R.newton_bounds(r0, r1, l0, l1, hi0, lo0)[2].all()
    hi_k, lo_k, f_k = R.controllable_sets(*args, kernel=True)
    hi_n, lo_n, f_n = R.controllable_sets(*args, kernel=False)
    assert f_k == f_n >= 0
    np.testing.assert_array_equal(hi_k[f_k:], hi_n[f_n:])
    np.testing.assert_array_equal(lo_k[f_k:], lo_n[f_n:])


@needs_kernel
@pytest.mark.parametrize("kind", ["norm", "axis", "tangential"])
def test_kernel_split_of_the_rows_equals_numpy(kind: str) -> None:
    """The kernel's two passes over the rows give the numpy reference's lines exactly (tolerance 0)."""
    model = DeltaModel()
    for limits in (T.Limits(7.5, 15.0, 25.0, 3.5), T.Limits(1.0, 60.0, 8.0, 0.3)):
        for scheme in ("interpolation", "collocation"):
            pc = T.path_constraints(paper_path(), model, limits, kind, n=400, scheme=scheme)
            k = R.split_rows(pc.A, pc.B, pc.C, limits.a_max, 2.0, kernel=True)
            n = R.split_rows(pc.A, pc.B, pc.C, limits.a_max, 2.0, kernel=False)
            for a, b in zip(k, n):
                assert a.shape == b.shape
                np.testing.assert_array_equal(a, b)


@needs_kernel
def test_kernel_split_of_random_rows_equals_numpy() -> None:
    """Rows with and without u, bounds on x, violated rows and columns never a line: identical (tolerance 0)."""
    rng = np.random.default_rng(11)
    n, m = 300, 9
    A = rng.normal(size=(n, m))
    B = rng.normal(size=(n, m))
    C = rng.normal(size=(n, m))
    A[rng.random((n, m)) < 0.25] = 0.0  # rows that bound x only (or nothing, or are violated)
    B[rng.random((n, m)) < 0.1] = 0.0
    A[:, 3] = -np.abs(A[:, 3]) - 0.1  # a column that is never an upper line
    A[:, 7] = 0.0  # never a line
    A[5, 2] = 1e-15  # below the threshold: no u
    k = R.split_rows(A, B, C, 3.0, 2.0, kernel=True)
    r = R.split_rows(A, B, C, 3.0, 2.0, kernel=False)
    assert k[6].any() and not k[6].all()
    assert k[0].shape[1] < m and k[2].shape[1] < m
    for a, b in zip(k, r):
        assert a.shape == b.shape
        np.testing.assert_array_equal(a, b)
