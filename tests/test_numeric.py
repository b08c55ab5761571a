"""Evaluation helpers of delta_ctrl.numeric: blocks of a mapped call equal one mapped call."""

from __future__ import annotations

import numpy as np

from delta_ctrl.model import DeltaModel
from delta_ctrl.numeric import evaluate_blocks, evaluate_dense


def test_blocks_equal_one_map() -> None:
    """Outputs of matrix and vector shape, a padded last block: identical to one map (tolerance 0)."""
    model = DeltaModel()
    fn = model.functions.coriolis_matrix
    rng = np.random.default_rng(5)
    n = 2503
    X = np.column_stack([rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n), rng.uniform(-0.45, -0.35, n)])
    Q = model.batch("ik", X)
    V = rng.normal(size=(n, 3))
    whole = evaluate_dense(fn.map(n), [Q, V])[0]
    maps: dict[int, object] = {}
    blocks = evaluate_blocks(lambda k: maps.setdefault(k, fn.map(k)), [Q, V], 1000)[0]
    assert sorted(maps) == [1000]
    np.testing.assert_array_equal(blocks, whole)
    g = evaluate_blocks(lambda k: model.functions.gravity.map(k), [Q], 1000)[0]
    np.testing.assert_array_equal(g, evaluate_dense(model.functions.gravity.map(n), [Q])[0])


def test_thread_limit_caps_the_threads_of_what_is_built_inside(model) -> None:
    """Inside thread_limit(1) a bounds engine is built with one refinement thread (the report's
    two processes, one core each); nested limits take the least; outside, MAP_THREADS again."""
    from delta_ctrl.bounds import BoundsEngine
    from delta_ctrl.numeric import MAP_THREADS, map_threads, thread_limit

    assert map_threads() == MAP_THREADS
    with thread_limit(1):
        assert map_threads() == 1
        assert BoundsEngine(model).refine_threads == 1
        with thread_limit(8):
            assert map_threads() == 1
    assert map_threads() == MAP_THREADS
    assert BoundsEngine(model).refine_threads == MAP_THREADS
