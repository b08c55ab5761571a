"""Control laws (10)-(14) against values computed by hand from the printed formulas."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from delta_ctrl import ConfigError
from delta_ctrl.controllers import ControllerSpec, control_function, evaluate, parameter_vector
from delta_ctrl.gains import Gains

PAPER = Gains.paper()


def _gain_by_hand(x: float, k0: float, alpha: float, delta: float, lo: float, hi: float) -> float:
    # eqs. (13)/(14), branch by branch as printed
    raw = k0 * abs(x) ** (alpha - 1) if abs(x) > delta else k0 * delta ** (alpha - 1)
    if raw >= hi:
        return hi
    if raw <= lo:
        return lo
    return raw


def kp_by_hand(e: float, g: Gains) -> float:
    return _gain_by_hand(e, g.kp0, g.alpha1, g.delta1, g.kp_min, g.kp_max)


def kd_by_hand(ed: float, g: Gains) -> float:
    return _gain_by_hand(ed, g.kd0, g.alpha2, g.delta2, g.kd_min, g.kd_max)


@pytest.mark.parametrize(
    "e, gains, expected, branch",
    [
        (0.1, PAPER, 3.0, "|e| <= delta1, clipped at K_pmax (2.2 * 0.2^-0.6 = 5.78)"),
        (0.1, PAPER.replace(kp_max=10.0), 2.2 * 0.2**-0.6, "|e| <= delta1, unclipped"),
        (-1.0, PAPER, 2.2, "|e| > delta1, unclipped"),
        (2.0, PAPER, 2.2 * 2.0**-0.6, "|e| > delta1, unclipped"),
        (5.0, PAPER, 1.2, "|e| > delta1, clipped at K_pmin (2.2 * 5^-0.6 = 0.84)"),
        (0.0, PAPER.replace(kp_max=10.0), 2.2 * 0.2**-0.6, "e = 0 takes the threshold branch"),
    ],
)
def test_kp_gain_every_branch(e: float, gains: Gains, expected: float, branch: str) -> None:
    assert evaluate("kp", gains, e) == pytest.approx(expected, rel=1e-14), branch
    assert kp_by_hand(e, gains) == pytest.approx(expected, rel=1e-14)


@pytest.mark.parametrize(
    "ed, gains, expected, branch",
    [
        (0.5, PAPER, 0.5 * 0.7**-0.4, "|ed| <= delta2, unclipped"),
        (0.5, PAPER.replace(kd0=1.0), 0.7, "|ed| <= delta2, clipped at K_dmax (0.7^-0.4 = 1.15)"),
        (1.0, PAPER, 0.5, "|ed| > delta2, unclipped"),
        (-2.0, PAPER, 0.5 * 2.0**-0.4, "|ed| > delta2, unclipped"),
        (10.0, PAPER, 0.3, "|ed| > delta2, clipped at K_dmin (0.5 * 10^-0.4 = 0.199)"),
    ],
)
def test_kd_gain_every_branch(ed: float, gains: Gains, expected: float, branch: str) -> None:
    assert evaluate("kd", gains, ed) == pytest.approx(expected, rel=1e-14), branch
    assert kd_by_hand(ed, gains) == pytest.approx(expected, rel=1e-14)


def test_gain_laws_on_a_dense_grid_match_the_printed_branches() -> None:
    e = np.linspace(-6, 6, 2001)
    np.testing.assert_allclose(evaluate("kp", PAPER, e), [kp_by_hand(v, PAPER) for v in e], rtol=1e-14)
    np.testing.assert_allclose(evaluate("kd", PAPER, e), [kd_by_hand(v, PAPER) for v in e], rtol=1e-14)


E = np.array([0.01, -0.02, 0.3])
ED = np.array([0.1, -1.0, 0.0])


def _tau(law: str, switch: str = "sign", phi: float = 1.0) -> np.ndarray:
    return evaluate("tau", PAPER, E, ED, spec=ControllerSpec(law, switch, phi))


def test_npd_by_hand() -> None:
    expected = [kp_by_hand(e, PAPER) * e + kd_by_hand(ed, PAPER) * ed for e, ed in zip(E, ED)]
    np.testing.assert_allclose(_tau("npd"), expected, rtol=1e-14)


@pytest.mark.parametrize(
    "switch, phi, sw",
    [
        ("sign", 1.0, lambda s, phi: math.copysign(1.0, s) if s != 0 else 0.0),
        ("sat", 0.05, lambda s, phi: max(-1.0, min(1.0, s / phi))),
        ("sat", 5.0, lambda s, phi: max(-1.0, min(1.0, s / phi))),
        ("tanh", 0.3, lambda s, phi: math.tanh(s / phi)),
    ],
)
def test_smc_laws_by_hand(switch: str, phi: float, sw) -> None:
    s = ED + PAPER.lam * E
    smc = [PAPER.h * sw(v, phi) for v in s]
    pd = PAPER.kp0 * E + PAPER.kd0 * ED
    npd = [kp_by_hand(e, PAPER) * e + kd_by_hand(ed, PAPER) * ed for e, ed in zip(E, ED)]
    np.testing.assert_allclose(_tau("pd-smc", switch, phi), pd + smc, rtol=1e-14)
    np.testing.assert_allclose(_tau("npd-smc", switch, phi), np.add(npd, smc), rtol=1e-14)


def test_sign_of_zero_sliding_variable_is_zero() -> None:
    tau = evaluate("tau", PAPER, [0.0], [0.0], spec=ControllerSpec("npd-smc", "sign"))
    assert tau[0] == 0.0


def test_control_function_is_the_same_expression() -> None:
    spec = ControllerSpec("npd-smc", "tanh", 0.3)
    f = control_function(spec)
    out = np.asarray(f(E, ED, parameter_vector(PAPER, 0.3))).ravel()
    np.testing.assert_allclose(out, _tau("npd-smc", "tanh", 0.3), rtol=0, atol=0)
    assert isinstance(f, ca.Function)


def test_bad_specs() -> None:
    with pytest.raises(ConfigError, match="unknown control law 'pid'"):
        ControllerSpec("pid")
    with pytest.raises(ConfigError, match="unknown switching function 'relay'"):
        ControllerSpec("npd-smc", "relay")
    with pytest.raises(ConfigError, match="boundary layer phi must be > 0"):
        ControllerSpec("npd-smc", "sat", 0.0)
