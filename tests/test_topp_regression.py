"""The faster TOPP gives what the previous one gave (issue 16, session 3).

Session 3 changed how the time-optimal law is computed, not what it is: the backward pass's
static bounds by Newton's method instead of every pair's crossing, the rows split into lines
in the kernel, the path terms with common subexpressions eliminated before compiling, the
semi-ellipse's arc-length inversion from a tabulated guess, the interpolation rows assembled
in place. The values below are what main a245191 (before those changes) computed on the
paper's path at N = 1000: its duration, and the sum and peak of sd over the grid (a check of
the whole profile). Measured against a245191 on all 24 set-ups (N = 1000 and 4000), the new
code agrees to 2.2e-16 in duration and 7e-16 of the peak in sd; the test allows 1e-12
(relative), far above rounding and far below any change of the solution. The independent
checks are in test_timelaws.py (toppra, 1e-6 / 1e-8) and test_reachability.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from delta_ctrl.model import DeltaModel
from delta_ctrl.paths import paper_path
from delta_ctrl.timelaws import Limits, time_optimal

LIMITS = {"case1": Limits(7.5, 15.0, 25.0, 3.5), "stress": Limits(1.0, 60.0, 8.0, 0.3)}

#: (duration [s], sum of sd [m/s], max of sd [m/s]) from main a245191, N = 1000.
PREVIOUS = {
    "case1 norm interpolation": (0.5148116062592011, 803.2312220791101, 1.18164300264425),
    "case1 norm collocation": (0.5143021255116721, 803.7223279318141, 1.181861567307129),
    "case1 axis interpolation": (0.4599659379498207, 924.7742882916816, 1.2649057502766134),
    "case1 axis collocation": (0.45905801635090493, 926.2356467873907, 1.2663233729694119),
    "case1 tangential interpolation": (0.4231472088326412, 1073.4967304078132, 1.7283735894226455),
    "case1 tangential collocation": (0.4231472088326412, 1073.4967304078132, 1.7283735894226455),
    "stress norm interpolation": (0.8474221069387018, 546.0109034895856, 1.0),
    "stress norm collocation": (0.8427460057644963, 548.6805035030327, 1.0),
    "stress axis interpolation": (0.8474221069387018, 546.0109034895856, 1.0),
    "stress axis collocation": (0.8427460057644963, 548.6805035030327, 1.0),
    "stress tangential interpolation": (0.8474221069387018, 546.0109034895856, 1.0),
    "stress tangential collocation": (0.8427460057644963, 548.6805035030327, 1.0),
}


@pytest.mark.parametrize("key", sorted(PREVIOUS))
def test_time_optimal_equals_the_previous_implementation(model: DeltaModel, key: str) -> None:
    limits, kind, scheme = key.split()
    law = time_optimal(paper_path(), model, LIMITS[limits], kind, n=1000, scheme=scheme)
    duration, sd_sum, sd_max = PREVIOUS[key]
    assert law.duration == pytest.approx(duration, rel=1e-12)
    assert float(np.sum(law.sd)) == pytest.approx(sd_sum, rel=1e-12)
    assert float(np.max(law.sd)) == pytest.approx(sd_max, rel=1e-12)

