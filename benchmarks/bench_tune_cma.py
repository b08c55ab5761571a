"""Differential evolution (delta_ctrl.tuning.tune) against CMA-ES on the same tuning problem, budget and seeds.

Case 1, NPD-SMC with sign on the lab plant, the default stability requirement, 8 encoder
offsets. DE exactly as ``delta-ctrl tune`` runs it (population 24, the paper's gains in the
first generation); CMA-ES from the ``cma`` package (not a dependency: ``pip install cma``) in
the same search coordinates scaled to [0, 1], x0 the paper's gains, sigma0 0.3, population 24,
the same batched evaluation of a whole population. Prints the best feasible search RMSE after
a quarter, half and all of the budget, per seed.

    .venv/bin/python benchmarks/bench_tune_cma.py [BUDGET] [SEEDS]     (default 480 0,1,2)
"""
import sys
import time

import numpy as np

try:
    import cma
except ImportError:  # not a dependency of delta_ctrl: skipped, so that `make bench` runs through
    print("bench_tune_cma.py: skipped, it needs the cma package (pip install cma)")
    sys.exit(0)
from delta_ctrl.tuning import case_problem, tune
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.plant import load_plant
from delta_ctrl.gains import Gains

budget = int(sys.argv[1]) if len(sys.argv) > 1 else 480
seeds = [int(s) for s in (sys.argv[2] if len(sys.argv) > 2 else "0,1,2").split(",")]
for seed in seeds:
    # DE exactly as delta-ctrl tune runs it (popsize 24, the paper's gains in the first generation)
    p = case_problem(1, ControllerSpec("npd-smc", "sign"), plant=load_plant("lab"), with_margins=False, seed=seed)
    t0 = time.perf_counter()
    r = tune(p, budget, seed=seed, show_progress=False, start=[Gains.paper()], verify_top=1)
    t_de = time.perf_counter() - t0
    it, best = r.convergence()
    de = [float(np.nanmin(best[:k])) if np.isfinite(best[:k]).any() else np.nan for k in (budget // 4, budget // 2, len(best))]
    # CMA-ES: the same search coordinates scaled to [0, 1], x0 the paper's gains, sigma0 0.3, popsize 24
    q = case_problem(1, ControllerSpec("npd-smc", "sign"), plant=load_plant("lab"), with_margins=False, seed=seed)
    lo, hi = np.array(q.scipy_bounds).T
    x0 = (q.encode(Gains.paper()) - lo) / (hi - lo)
    es = cma.CMAEvolutionStrategy(x0, 0.3, {"bounds": [0, 1], "popsize": 24, "seed": seed + 1, "verbose": -9,
                                            "maxfevals": budget, "tolfun": 0, "tolx": 0, "tolfunhist": 0,
                                            "tolstagnation": 10**9})
    hist = []
    t0 = time.perf_counter()
    while len(hist) + 24 <= budget:
        X = es.ask()
        evs = q.evaluate([q.decode(lo + np.clip(x, 0, 1) * (hi - lo)) for x in X])
        es.tell(X, [e.objective for e in evs])
        hist += [e.objective if e.feasible else np.nan for e in evs]
    t_cma = time.perf_counter() - t0
    h = np.array(hist)
    cm = [float(np.nanmin(h[:k])) if np.isfinite(h[:k]).any() else np.nan for k in (budget // 4, budget // 2, len(h))]
    best_cma = q.verify(*q.decode(lo + np.clip(es.result.xbest if es.result.xbest is not None else x0, 0, 1) * (hi - lo)))
    print(f"seed {seed}: best feasible search RMSE [mm] after {budget // 4}/{budget // 2}/{budget} evaluations: "
          f"DE {1e3 * de[0]:.3f}/{1e3 * de[1]:.3f}/{1e3 * de[2]:.3f} ({t_de:.0f} s, verified {1e3 * r.best.summary['rmse']:.3f}) "
          f"CMA-ES {1e3 * cm[0]:.3f}/{1e3 * cm[1]:.3f}/{1e3 * cm[2]:.3f} ({t_cma:.0f} s, {len(h)} evals)", flush=True)
