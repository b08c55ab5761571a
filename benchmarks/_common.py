"""Helpers shared by the benchmarks: timing and printing ratios measured in the same run."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    """The best wall time of ``repeat`` calls of ``fn`` [s], and the last result."""
    best = float("inf")
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def cylinder_points(n: int, seed: int = 0) -> np.ndarray:
    """``n`` plate positions spread over the default workspace cylinder (docs/conventions.md, 'Reading of the paper')."""
    rng = np.random.default_rng(seed)
    rho = 0.15 * np.sqrt(rng.random(n))
    th = 2 * np.pi * rng.random(n)
    return np.column_stack([rho * np.cos(th), rho * np.sin(th), rng.uniform(-0.47, -0.33, n)])


def verdict(ratio: float, goal: float) -> str:
    """'met' or 'NOT met' for a speed-up ``ratio`` against its ``goal``."""
    return "met" if ratio >= goal else "NOT met"


def paired_medians(fns: dict[str, Callable[[], Any]], samples: int = 5,
                   min_sample: float = 0.05) -> tuple[dict[str, float], dict[str, Any]]:
    """Time several functions the same way, interleaved, and estimate each one's time per call.

    Each function is called once to warm up and to size its samples: a sample is the mean
    wall time of ``k`` consecutive calls, ``k`` chosen so that one sample lasts at least
    ``min_sample`` seconds (a call of a few ms is one scheduler slice; its mean over k calls
    is not). The samples of the functions alternate (round 1: a, b, ...; round 2: a, b, ...),
    so that a burst of load falls on all of them alike, and each function's estimate is the
    median of its ``samples`` samples: the same estimator for every function.

    Returns the estimates [s per call] and each function's last result.
    """
    calls: dict[str, int] = {}
    results: dict[str, Any] = {}
    for name, fn in fns.items():
        t0 = time.perf_counter()
        results[name] = fn()
        first = time.perf_counter() - t0
        calls[name] = max(1, int(np.ceil(min_sample / max(first, 1e-9))))
    times: dict[str, list[float]] = {name: [] for name in fns}
    for _ in range(samples):
        for name, fn in fns.items():
            k = calls[name]
            t0 = time.perf_counter()
            for _ in range(k):
                results[name] = fn()
            times[name].append((time.perf_counter() - t0) / k)
    return {name: float(np.median(t)) for name, t in times.items()}, results
