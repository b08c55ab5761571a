"""Time per point of M, C, G and J: a Python loop over the numpy wrappers against the
batched ``Function.map`` path, for the same points, in one run.

Goal (issue 2): the batched path at least 50x faster per point.

    .venv/bin/python benchmarks/bench_model.py [--points N]
"""

from __future__ import annotations

import argparse

import numpy as np

from _common import best_of, cylinder_points, verdict
from delta_ctrl import DeltaModel

GOAL = 50.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    n = ap.parse_args().points

    model = DeltaModel()
    Q = model.check_x_batch(cylinder_points(n))
    Qd = np.random.default_rng(1).uniform(-10, 10, (n, 3))
    cases = [
        ("M", "mass_matrix", (Q,), model.mass_matrix),
        ("C", "coriolis_matrix", (Q, Qd), model.coriolis_matrix),
        ("G", "gravity", (Q,), model.gravity),
        ("J", "jacobian", (Q,), model.jacobian),
    ]
    print(f"{n} points of the default workspace, checked evaluation on both paths")
    print(f"{'':3s} {'loop us/pt':>11s} {'batch us/pt':>12s} {'ratio':>8s}")
    ratios = []
    for label, name, args, single in cases:
        model.batch(name, *[a[:10] for a in args])  # build the mapped function outside the timing
        model.mapped(name, n)
        model.mapped("conditioning", n)
        t_loop, ref = best_of(lambda: [single(*row) for row in zip(*args)], repeat=1)
        t_batch, out = best_of(lambda: model.batch(name, *args), repeat=3)
        np.testing.assert_allclose(out, np.array(ref), rtol=1e-14, atol=1e-15)
        ratio = t_loop / t_batch
        ratios.append(ratio)
        print(f"{label:3s} {1e6 * t_loop / n:11.2f} {1e6 * t_batch / n:12.3f} {ratio:8.1f}x")
    worst = min(ratios)
    print(f"smallest ratio {worst:.1f}x, goal >= {GOAL:.0f}x: {verdict(worst, GOAL)}")


if __name__ == "__main__":
    main()
