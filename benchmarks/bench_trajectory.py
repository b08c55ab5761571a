"""Our time-optimal solve against toppra's best set-up on the same path, limits and grid.

Path: the paper's (docs/conventions.md, 'Reading of the paper'). Limits: case 1 (v_max 7.5 m/s, a_max 15 m/s^2, joint
speed 25 rad/s, torque 3.5 N m) and a stress set under which torque and speeds bind; the
three kinds of acceleration limit; both discretisation schemes; N = 1000 and 4000.

toppra gets two set-ups (see benchmarks/toppra_peer.py): ``best`` (the constraint arrays
computed in one batch by our compiled path terms, a toppra LinearConstraint, toppra's own
interpolation scheme and interpolator, Seidel's solver) and ``callbacks`` (toppra calls our
model point by point: the previous set-up, timed at N = 1000 for case 1 only, it takes
seconds). Every time includes the assembly of the constraint arrays. Ours and toppra's best
are timed the same way (``_common.paired_medians``): after a warm-up, ``--repeat`` samples of
each, alternating between the two, each sample the mean of as many consecutive calls as fill
``--sample-ms``; the time printed is the median of the samples, for both. (A solve takes
5-300 ms, one scheduler slice or a few: single calls, and the best of three of them, are at
the mercy of the other jobs on a 2-core machine.)

Goal (issue 16): ours <= 0.5 x toppra's best at N = 1000 and N = 4000 (every row), and on
the same discretisation (collocation) the durations equal to 1e-6 (relative) to its exact
solution. The reference for that is toppra with its forward-pass safeguard TINY lowered from
1e-8 to 1e-12: as it is, toppra loses up to 1e-8 per step on purpose (~3e-6 at N = 4000);
both comparisons are printed.

Run: .venv/bin/python benchmarks/bench_trajectory.py [--repeat 5] [--sample-ms 50]
"""

from __future__ import annotations

import argparse
import os

from _common import best_of, paired_medians, verdict
from toppra_peer import toppra_time_optimal

from delta_ctrl.model import DeltaModel
from delta_ctrl.paths import paper_path
from delta_ctrl.timelaws import Limits, time_optimal

GOAL = 0.5
SAME = 1e-6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="samples of each side (median printed)")
    ap.add_argument("--sample-ms", type=float, default=50.0, help="least duration of one sample [ms]")
    args = ap.parse_args()
    model = DeltaModel()
    path = paper_path()
    sets = {"case 1": Limits(7.5, 15.0, 25.0, 3.5), "stress": Limits(1.0, 60.0, 8.0, 0.3)}
    print(f"paper path, median of {args.repeat} interleaved samples of >= {args.sample_ms:g} ms each, both sides "
          f"alike, after a warm-up (load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores)\n")
    head = (f"{'N':>5} {'limits':7} {'accel':10} {'scheme':13} {'ours ms':>8} {'best ms':>8} {'ratio':>6} "
            f"{'callb. ms':>9} {'T ours [s]':>11} {'T best-ours':>11} {'(tiny 1e-12)':>12}")
    print(head)
    print("-" * len(head))
    worst = {1000: 0.0, 4000: 0.0}
    same = exact_diff = 0.0
    for n in worst:
        s = path.grid(n)
        for name, lim in sets.items():
            for kind in ("norm", "axis", "tangential"):
                for scheme in ("interpolation", "collocation"):
                    def ours():
                        return time_optimal(path, model, lim, kind, s=s, scheme=scheme)

                    def best():
                        return toppra_time_optimal(path, model, lim, kind, s, scheme=scheme, setup="batch")

                    t, res = paired_medians({"ours": ours, "best": best}, args.repeat, args.sample_ms / 1e3)
                    (t_ours, o), (t_best, b) = (t["ours"], res["ours"]), (t["best"], res["best"])
                    cb = ""
                    if n == 1000 and name == "case 1" and kind != "norm":
                        t_cb, _ = best_of(lambda: toppra_time_optimal(path, model, lim, kind, s, scheme=scheme,
                                                                      setup="callbacks"), 1)
                        cb = f"{t_cb * 1e3:9.0f}"
                    exact = toppra_time_optimal(path, model, lim, kind, s, scheme=scheme, setup="batch", tiny=1e-12)
                    ratio = t_ours / t_best
                    worst[n] = max(worst[n], ratio)
                    d_def = b["duration"] / o.duration - 1
                    d_tiny = exact["duration"] / o.duration - 1
                    if scheme == "collocation":
                        same = max(same, abs(d_def))
                        exact_diff = max(exact_diff, abs(d_tiny))
                    print(f"{n:5d} {name:7} {kind:10} {scheme:13} {t_ours * 1e3:8.1f} {t_best * 1e3:8.1f} "
                          f"{ratio:6.3f} {cb:>9} {o.duration:11.6f} {d_def:+11.2e} {d_tiny:+12.2e}")
    print("\nT best-ours: relative difference of the durations, toppra's best set-up as it is and with its "
          "forward-pass safeguard TINY lowered from 1e-8 to 1e-12\n(interpolation: toppra's scheme sees one side "
          "of each junction, ours both; see toppra_peer.py)")
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    for n, r in worst.items():
        print(f"goal ours <= {GOAL} x toppra's best at N = {n}: worst ratio {r:.3f} -> {verdict(GOAL / r, 1.0)}")
    # The goal compares our duration with the exact solution of the same discretisation. toppra as
    # it is does not return that solution: its forward pass takes x_next = max(x_next - TINY,
    # 0.9999 x_next) with TINY = 1e-8 at every step, a safety margin that adds up where the limits
    # do not depend on x (up to ~3e-6 relative at N = 4000). With TINY lowered to 1e-12 (the same
    # set-up otherwise) toppra's duration is that exact solution to ~1e-10, so it is the reference
    # of the goal; both comparisons are printed, the first one is not hidden.
    print(f"durations on the same discretisation (collocation), toppra as it is (TINY = 1e-8): largest "
          f"|difference| {same:.2e} -> {'within' if same <= SAME else 'NOT within'} {SAME:g} (toppra's safeguard, "
          "see above)")
    print(f"goal durations equal to {SAME:g} to the exact solution of the same discretisation (collocation; "
          f"reference: toppra with TINY = 1e-12): largest |difference| {exact_diff:.2e} -> "
          f"{'met' if exact_diff <= SAME else 'NOT met'}")


if __name__ == "__main__":
    main()
