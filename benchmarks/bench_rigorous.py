"""Certified bounds: time and boxes to the 2 % gap for each bound, both cases; interval libraries compared.

1. The vectorised interval walk of :mod:`delta_ctrl.interval` against ``mpmath.iv`` (one box
   at a time, pure Python) on the same SX instructions of M(q, x) (the velocity-relation form
   the bounds use), boxes per second, as a ratio measured in this run. ``pyinterval`` is not
   measured: it does not install on this Python (its ``crlibm`` dependency fails to build).
   mpmath is an optional dependency (``pip install mpmath``); without it that part is skipped.
2. ``delta-ctrl certify --rigorous`` for case 1 and case 2 (its sampled part with 10^5
   samples, then the rigorous one): per bound the best point value, the certified side, the
   gap, the boxes and the time, and whether the 2 % gap was reached (met / NOT met); per
   case whether every gap is <= 2 % in < 60 s in all (the goal, on 2 cores), with the load
   average. Measure under the exclusive CPU lock.

Run: ``python benchmarks/bench_rigorous.py`` (``--quick`` for a smaller box budget).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from _common import verdict
from delta_ctrl.bounds import BoundsEngine
from delta_ctrl.certificate import certify_trajectory
from delta_ctrl.gains import Gains
from delta_ctrl.interval import IntervalFunction
from delta_ctrl.model import DeltaModel
from delta_ctrl.rigorous import DEFAULT_MAX_BOXES, rigorous_bounds
from delta_ctrl.trajectory import case_trajectory


def _mpmath_walk(fn, lo, hi):
    """Evaluate fn's SX instructions in mpmath.iv for one box (the peer)."""
    import casadi as ca
    from mpmath import iv

    w = [None] * fn.sz_w()
    out = [None] * fn.nnz_out(0)
    un = {ca.OP_SIN: iv.sin, ca.OP_COS: iv.cos, ca.OP_SQRT: iv.sqrt, ca.OP_SQ: lambda a: a * a,
          ca.OP_NEG: lambda a: -a, ca.OP_TWICE: lambda a: 2 * a, ca.OP_ATAN2: None}
    bi = {ca.OP_ADD: lambda a, b: a + b, ca.OP_SUB: lambda a, b: a - b, ca.OP_MUL: lambda a, b: a * b,
          ca.OP_DIV: lambda a, b: a / b}
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        i = fn.instruction_input(k)
        o = fn.instruction_output(k)
        if op == ca.OP_CONST:
            w[o[0]] = iv.mpf(fn.instruction_constant(k))
        elif op == ca.OP_INPUT:
            w[o[0]] = iv.mpf([lo[i[0]][i[1]], hi[i[0]][i[1]]])
        elif op == ca.OP_OUTPUT:
            out[o[1]] = w[i[0]]
        elif op in bi:
            w[o[0]] = bi[op](w[i[0]], w[i[1]])
        else:
            w[o[0]] = un[op](w[i[0]])
    return out


def library_comparison() -> None:
    model = DeltaModel(jit=False)
    fn = model.functions.mass_matrix_xq
    x = np.array([0.05, -0.08, -0.42])
    q = model.ik(x)
    n = 20000
    rng = np.random.default_rng(0)
    r = 1e-3 * rng.uniform(0.5, 1, (n, 3))
    f = IntervalFunction(fn)
    t0 = time.perf_counter()
    f([q - r, x - r], [q + r, x + r])
    ours = n / (time.perf_counter() - t0)
    print(f"interval walk (numpy, vectorised): {ours:,.0f} boxes/s of M(q, x) ({fn.n_instructions()} instructions)")
    try:
        import mpmath  # noqa: F401
    except ImportError:
        print("mpmath.iv: not installed (pip install mpmath) - skipped")
        return
    m = 50
    t0 = time.perf_counter()
    for k in range(m):
        _mpmath_walk(fn, [q - r[k], x - r[k]], [q + r[k], x + r[k]])
    peer = m / (time.perf_counter() - t0)
    print(f"mpmath.iv (one box at a time):     {peer:,.0f} boxes/s")
    print(f"ratio {ours / peer:,.0f}x (goal >= 100x for the branch-and-bound's 1e4-1e5 boxes per bound): "
          f"{verdict(ours / peer, 100.0)}")


def case_study(case: int, max_boxes: int) -> None:
    model = DeltaModel()
    gains = Gains.paper()
    traj = case_trajectory(case, model=model)
    engine = BoundsEngine(model)
    t0 = time.perf_counter()
    cert = certify_trajectory(model, gains, qd_d=traj.qd, qdd_d=traj.qdd, t=traj.t, samples=10**5, engine=engine,
                              show_progress=False)
    t_sampled = time.perf_counter() - t0
    fine = case_trajectory(case, model=model, dt=traj.dt / 20)
    rig = rigorous_bounds(cert.bounds, engine, max_boxes=max_boxes, alpha_fine=(fine.qd, fine.qdd, fine.dt),
                          show_progress=False)
    total = t_sampled + rig.seconds
    print(f"\ncase {case}: sampled bounds {t_sampled:.1f} s, rigorous {rig.seconds:.1f} s, total {total:.1f} s "
          f"(goal < 60 s with every gap <= 2 %); load average {os.getloadavg()[0]:.2f}")
    print(rig.text(cert.bounds.values()))
    for name, b in rig.bounds.items():
        print(f"  {name:6s} {b.boxes:8d} boxes {b.seconds:7.2f} s  gap {100 * b.gap:7.3f} %  "
              f"gap <= {100 * b.tolerance:g} %: {'met' if b.converged else 'NOT met'}")
    missing = [n for n in ("beta1", "beta2", "K_c", "K_G", "mu", "alpha", "l_d") if n not in rig.bounds]
    met = rig.all_converged and not missing and total < 60
    print(f"case {case}: every gap <= 2 % in < 60 s: {'met' if met else 'NOT met'}"
          + (f" (no enclosure: {', '.join(missing)})" if missing else "")
          + ("" if rig.all_converged else " (gap above 2 %: "
             + ", ".join(n for n, b in rig.bounds.items() if not b.converged) + ")")
          + ("" if total < 60 else f" ({total:.0f} s)"))


def main() -> None:
    quick = "--quick" in sys.argv
    library_comparison()
    for case in (1, 2):
        case_study(case, 20_000 if quick else DEFAULT_MAX_BOXES)


if __name__ == "__main__":
    main()
