"""Paths: semi-ellipse arc length against quadrature, derivatives against finite differences,
the paper's path, TOML input and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from delta_ctrl.errors import ConfigError, WorkspaceError
from delta_ctrl.model import DeltaModel
from delta_ctrl.paths import CompositePath, Line, SemiEllipse, load_path, paper_path


@pytest.fixture(scope="module")
def model() -> DeltaModel:
    return DeltaModel()


def _quad_length(a: float, b: float, theta: float) -> float:
    return quad(lambda t: math.hypot(a * math.sin(t), b * math.cos(t)), 0.0, theta, epsabs=0, epsrel=1e-13, limit=200)[0]


@pytest.mark.parametrize("height", [0.01, 0.03, 0.0566, 0.2])
def test_ellipse_arc_length_matches_quadrature(height: float) -> None:
    e = SemiEllipse((0, 0, -0.37), (0.08, 0.08, -0.37), height)
    for th in (0.1, 1.0, math.pi / 2, 2.5, math.pi):
        assert float(e.arc_length(th)) == pytest.approx(_quad_length(e.a, e.b, th), rel=1e-11)


@settings(max_examples=60, deadline=None)
@given(a=st.floats(0.005, 0.2), b=st.floats(0.005, 0.2), frac=st.floats(0.0, 1.0))
def test_arc_length_inversion_relative_error(a: float, b: float, frac: float) -> None:
    e = SemiEllipse((0, 0, -0.4), (2 * a, 0, -0.4), b)
    s = frac * e.length
    th = e.theta_of(np.array([s]))
    assert abs(float(e.arc_length(th)[0]) - s) <= 1e-9 * e.length  # relative error <= 1e-9 (issue)


@pytest.mark.parametrize("a, b", [(0.04, 0.0566), (0.005, 0.2), (0.2, 0.005), (0.1, 0.1)])
def test_arc_length_inversion_on_a_grid_from_the_tabulated_guess(a: float, b: float) -> None:
    """theta_of on many points at once (ends included, where the guess is exact) meets its own
    tolerance, |S(theta(s)) - s| <= 1e-14 length, and is increasing; eccentric ellipses too."""
    e = SemiEllipse((0, 0, -0.4), (2 * a, 0, -0.4), b)
    s = np.concatenate([np.linspace(0.0, e.length, 3001), np.random.default_rng(0).uniform(0, e.length, 500)])
    th = e.theta_of(s)
    assert np.max(np.abs(e.arc_length(th) - s)) <= 1e-14 * e.length
    assert th[0] == 0.0 and th[3000] == pytest.approx(math.pi, abs=1e-12)
    assert np.all(np.diff(th[:3001]) > 0)


@pytest.mark.parametrize("seg", [
    SemiEllipse((0, 0, -0.37), (0.08, 0.08, -0.37), 0.03),
    SemiEllipse((0.05, 0, -0.4), (-0.05, 0.02, -0.42), 0.02, up=(0, 1, 0)),
    Line((0, 0, -0.37), (0.1, -0.05, -0.4)),
])
def test_derivatives_against_finite_differences(seg) -> None:
    s = np.linspace(0.01, seg.length - 0.01, 9)
    h = 1e-5
    p, ps, pss = seg.evaluate(s)
    pp, psp, _ = seg.evaluate(s + h)
    pm, psm, _ = seg.evaluate(s - h)
    np.testing.assert_allclose(np.linalg.norm(ps, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.sum(ps * pss, axis=1), 0.0, atol=1e-9)
    np.testing.assert_allclose((pp - pm) / (2 * h), ps, atol=1e-6)  # O(h^2 |p'''|) truncation
    np.testing.assert_allclose((psp - psm) / (2 * h), pss, atol=1e-4 * max(1.0, np.abs(pss).max()))


def test_ellipse_in_another_plane() -> None:
    e = SemiEllipse((0, 0, -0.4), (0.1, 0, -0.4), 0.02, up=(0, 1, 0))
    p, _, _ = e.evaluate(np.linspace(0, e.length, 11))
    np.testing.assert_allclose(p[:, 2], -0.4, atol=1e-15)
    assert p[:, 1].max() == pytest.approx(0.02, rel=1e-12)


def test_paper_path_structure() -> None:
    P = paper_path()
    assert len(P.segments) == 3
    assert P.cusps == (2,)  # line -> second arc reverses; first arc -> line only changes curvature
    assert P.turn_angles[0] == pytest.approx(0.0, abs=1e-7)
    assert P.turn_angles[1] == pytest.approx(math.pi, rel=1e-12)
    np.testing.assert_allclose(P.start, (0, 0, -0.37), atol=0)
    np.testing.assert_allclose(P.end, (0, 0, -0.43), atol=1e-15)
    np.testing.assert_allclose(P.stops, [0.0, P.breaks[2], P.length], rtol=1e-15)
    g = P.grid(1000)
    assert g.size == 1000 and np.all(np.diff(g) > 0)
    assert np.all(np.isin(P.breaks, g))


def test_path_evaluate_sides_at_a_junction() -> None:
    P = paper_path()
    sb = P.breaks[1]
    _, _, pss_l = P.evaluate([sb], side="left")
    _, _, pss_r = P.evaluate([sb], side="right")
    assert np.linalg.norm(pss_l) == pytest.approx(P.segments[0].a / P.segments[0].b**2, rel=1e-9)
    np.testing.assert_allclose(pss_r, 0.0, atol=0)


def test_path_in_workspace_and_outside(model: DeltaModel) -> None:
    paper_path().check_workspace(model)
    bad = CompositePath([Line((0, 0, -0.40), (0, 0, -0.75))], name="too deep")
    with pytest.raises(WorkspaceError, match=r"too deep leaves the workspace at s = .* m") as exc:
        bad.check_workspace(model)
    assert exc.value.reason.startswith("x = (0, 0, -0.5") and "is not reachable" in exc.value.reason
    # the batch check says which row failed as data, not only in its message
    pts = np.array([[0.0, 0.0, -0.40], [0.0, 0.0, -0.45], [0.0, 0.0, -0.80], [0.0, 0.0, -0.90]])
    with pytest.raises(WorkspaceError) as batch:
        model.check_x_batch(pts)
    assert batch.value.index == 2 and str(batch.value) == f"point 2: {batch.value.reason}"


@pytest.mark.parametrize("make, match", [
    (lambda: Line((0, 0, -0.4), (0, 0, -0.4)), "degenerate line"),
    (lambda: SemiEllipse((0, 0, -0.4), (0, 0, -0.4), 0.03), "degenerate semi-ellipse"),
    (lambda: SemiEllipse((0, 0, -0.4), (0.1, 0, -0.4), 0.0), "'height' must be in \\(0, 10\\] m, got 0.0"),
    (lambda: SemiEllipse((0, 0, -0.4), (0.1, 0, -0.4), -0.01), "'height' must be in \\(0, 10\\] m"),
    (lambda: SemiEllipse((0, 0, -0.4), (0, 0, -0.3), 0.03), "parallel to the chord"),
    (lambda: Line((0, 0, float("nan")), (0, 0, -0.4)), "'start' must be 3 finite numbers"),
    (lambda: CompositePath([Line((0, 0, -0.4), (0.1, 0, -0.4)), Line((0.2, 0, -0.4), (0.3, 0, -0.4))]), "gap"),
    (lambda: CompositePath([]), "at least one segment"),
])
def test_bad_segments(make, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make()


def test_load_path_roundtrip(tmp_path) -> None:
    f = tmp_path / "p.toml"
    f.write_text(
        'name = "paper again"\n'
        '[[segment]]\nkind = "semi-ellipse"\nstart = [0, 0, -0.37]\nend = [0.08, 0.08, -0.37]\nheight = 0.03\n'
        '[[segment]]\nkind = "line"\nstart = [0.08, 0.08, -0.37]\nend = [0.08, 0.08, -0.43]\n'
        '[[segment]]\nkind = "semi-ellipse"\nstart = [0.08, 0.08, -0.43]\nend = [0, 0, -0.43]\nheight = 0.03\n'
    )
    P, Q = load_path(f), paper_path()
    s = np.linspace(0, Q.length, 101)
    for a, b in zip(P.evaluate(s), Q.evaluate(s)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15)
    assert P.name == "paper again"


@pytest.mark.parametrize("text, match", [
    ("[[segment]\n", "not valid TOML"),
    ("x = 1\n", "unknown key 'x'"),
    ('[[segment]]\nkind = "circle"\nstart = [0,0,-0.4]\nend = [0.1,0,-0.4]\n', r"segment\]\] 1: 'kind' must be"),
    ('[[segment]]\nkind = "line"\nstart = [0,0,-0.4]\n', "missing key 'end'"),
    ('[[segment]]\nkind = "line"\nstart = [0,0,-0.4]\nend = [0,0,-0.4]\n', "degenerate line"),
    ('[[segment]]\nkind = "semi-ellipse"\nstart = [0,0,-0.4]\nend = [0.1,0,-0.4]\nheight = -1\n', "'height' must be in \\(0, 10\\] m"),
])
def test_load_path_bad_input(tmp_path, text: str, match: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_path(f)
