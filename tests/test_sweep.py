"""Sweeps end to end (:mod:`delta_ctrl.sweep`): executors agree, resume after SIGKILL, divergence as a result.

Kept small (a short hold, a few scenarios) for the CI budget.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from delta_ctrl.cli import main
from delta_ctrl.controllers import ControllerSpec
from delta_ctrl.errors import ConfigError
from delta_ctrl.model import DeltaModel
from delta_ctrl.simulate import Reference, Simulator
from delta_ctrl.sweep import SweepStore, analyse, load_scenarios, run_sweep
from delta_ctrl.trajectory import case_trajectory

SMALL = """
[sweep]
seed = 7
cases = [1, 2]
lead_in = 0.2
[parameters.payload_mass]
distribution = "uniform"
[parameters.plate_mass_error]
distribution = "uniform"
[parameters.motor_inertia_error]
distribution = "uniform"
[parameters.coulomb_friction]
distribution = "uniform"
[parameters.gain_error]
distribution = "normal"
mean = 0.0
std = 0.02
"""


@pytest.fixture(scope="module")
def small_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("sweep") / "small.toml"
    p.write_text(SMALL)
    return p


@pytest.fixture(scope="module")
def local_run(small_file: Path, tmp_path_factory: pytest.TempPathFactory):
    spec = load_scenarios(small_file)
    return run_sweep(spec, 6, tmp_path_factory.mktemp("local") / "out", chunk=2, workers=1)


def _assert_tables_equal(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    key_a = np.lexsort((a["controller"], a["case"], a["scenario"]))
    key_b = np.lexsort((b["controller"], b["case"], b["scenario"]))
    for name in a:
        np.testing.assert_array_equal(a[name][key_a], b[name][key_b], err_msg=name)  # bitwise: rtol = 0


def test_each_row_is_the_simulator_on_that_scenario(local_run) -> None:
    """A row of the sweep equals a run of the simulator alone on the scenario's plant, gains
    and offsets, hold and motion in one piece, bit for bit (rtol = 0), in both cases: the
    sweep runs the hold once for both cases and continues each from its end state; and the
    plant's parameters do act on the result."""
    spec, table = local_run.spec, local_run.table
    rows = spec.sample(0, 6)
    model = DeltaModel()
    i = 3
    row = {k: v[i] for k, v in rows.items()}
    plant, gains = spec.scenario_plant(row), spec.scenario_gains(row)
    offset = np.array([row[f"encoder_offset_{j}"] for j in (1, 2, 3)])
    sim = Simulator(model, plant)
    for case in (1, 2):
        traj = case_trajectory(case, model=model)
        ref = Reference.from_trajectory(traj).with_lead_in(spec.lead_in)
        for law in spec.controllers:
            alone = sim.run_many(ref, [gains], [ControllerSpec(law, spec.switch, spec.boundary_layer)],
                                 encoder_offsets=[offset])[0]
            met = alone.after(float(traj.t[0])).metrics()
            sel = (table["scenario"] == i) & (table["controller"] == law) & (table["case"] == case)
            for k in ("rmse", "max_error", "peak_torque", "chattering"):
                assert table[k][sel][0] == getattr(met, k), (case, law, k)  # rtol = 0
    # scenarios differ in their plants, so their RMSE differs (no parameter is ignored)
    npd = table["rmse"][(table["controller"] == "npd")]
    assert len(np.unique(npd)) == len(npd)
    # every scenario records its parameters
    sel = (table["scenario"] == i) & (table["controller"] == "npd")
    for k in ("payload_mass", "plate_mass_error", "gain_error_h", "encoder_offset_2"):
        assert table[k][sel][0] == rows[k][i]


def test_local_workers_and_a_dask_cluster_give_identical_results(small_file: Path, local_run, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = local_run.spec
    pooled = run_sweep(spec, 6, tmp_path / "pool", chunk=2, workers=2)
    _assert_tables_equal(local_run.table, pooled.table)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", processes=True,
                                  dashboard_address=None) as cluster:
        on_dask = run_sweep(spec, 6, tmp_path / "dask", chunk=2, scheduler=cluster.scheduler_address)
    _assert_tables_equal(local_run.table, on_dask.table)
    a = analyse(spec, 6, local_run.table, local_run.bounds).as_dict()
    b = analyse(spec, 6, on_dask.table, on_dask.bounds).as_dict()
    assert a == b


def _task_and_process(k: int) -> tuple[int, int]:
    """A task for :func:`_local_workers`: its number and the process that ran it. The
    sweep's own process is made slow (50 ms a task), the spawned one fast, so that the
    spawned one has tasks left to take once it has started."""
    import multiprocessing

    time.sleep(0.05 if multiprocessing.parent_process() is None else 0.001)
    return k, os.getpid()


def test_local_workers_run_each_task_once_this_process_taking_from_the_back() -> None:
    """K = 2 local workers are this process and one spawned process: every task runs exactly
    once; this process runs the last task and a contiguous run of tasks from the back (it
    takes the last one no spawned process has started), the spawned one those from the front;
    and the spawned process is gone afterwards (reaped, no orphan)."""
    from delta_ctrl.sweep.runner import _local_workers

    n = 40
    got = list(_local_workers(list(range(n)), 2, _task_and_process))
    assert sorted(k for k, _ in got) == list(range(n))  # each exactly once
    mine = sorted(k for k, pid in got if pid == os.getpid())
    theirs = sorted(k for k, pid in got if pid != os.getpid())
    assert mine[-1] == n - 1 and mine == list(range(mine[0], n))
    assert theirs == list(range(len(theirs))) and theirs, "the spawned process took the front"
    (child,) = {pid for k, pid in got if pid != os.getpid()}
    def alive(pid: int) -> bool:  # a zombie still exists: True until the process is reaped
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True

    deadline = time.monotonic() + 60
    while alive(child) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(child)


def test_resume_after_sigkill_completes_every_scenario_exactly_once(small_file: Path, local_run, tmp_path: Path) -> None:
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "delta_ctrl.cli", "sweep", "--scenarios", str(small_file), "--n", "6",
           "--chunk", "1", "--local-workers", "1", "--out", str(out), "--json"]
    env = {**os.environ, "CI": "true"}
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    store = SweepStore(out)
    deadline = time.monotonic() + 120
    while len(store.done()) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = store.done()
    assert 2 <= len(done) < 6, f"the kill came too late or too early ({done})"
    before = {k: store.path(k).stat().st_mtime_ns for k in done}
    # without --resume the directory is refused; with it, only missing chunks are computed
    assert main(["sweep", "--scenarios", str(small_file), "--n", "6", "--chunk", "1",
                 "--local-workers", "1", "--out", str(out)]) == 2
    spec = load_scenarios(small_file)
    res = run_sweep(spec, 6, out, chunk=1, workers=1, resume=True)
    assert res.computed == 6 - len(done)
    assert {k: store.path(k).stat().st_mtime_ns for k in done} == before  # finished chunks untouched
    counts = np.bincount(res.table["scenario"], minlength=6)
    assert np.all(counts == len(spec.controllers) * len(spec.cases))
    _assert_tables_equal(local_run.table, res.table)
    # another sweep's parameters are refused
    with pytest.raises(ConfigError, match="cannot resume"):
        run_sweep(spec.replace(seed=8), 6, out, chunk=1, resume=True)


def test_a_diverging_scenario_is_a_result_with_time_and_reason(tmp_path: Path) -> None:
    p = tmp_path / "wild.toml"
    p.write_text("""
[sweep]
cases = [1]
lead_in = 0.2
plant = "nominal"
[parameters.disturbance_amplitude]
distribution = "uniform"
low = 0.0
high = 20.0
[parameters.disturbance_frequency]
distribution = "fixed"
value = 2.0
""")
    spec = load_scenarios(p)
    res = run_sweep(spec, 4, None, chunk=4)
    t = res.table
    div = t["diverged"]
    assert div.any() and not div.all(), "the disturbance range should make some, not all, runs diverge"
    amp = t["disturbance_amplitude"]
    assert amp[div].min() > amp[~div].max() * 0.5  # the large disturbances are the diverging ones
    assert np.all(np.isnan(t["rmse"][div])) and np.all(np.isfinite(t["rmse"][~div]))
    assert np.all(np.isfinite(t["diverged_t"][div])) and all("diverged" in r for r in t["reason"][div])
    s = analyse(spec, 4, t).controller_stats(1, "npd")
    assert s["failed"] == int(div[t["controller"] == "npd"].sum())


def test_quantile_interval_needs_the_sample_size_of_its_closed_form() -> None:
    """The 5 % quantile's two-sided 95 % order-statistic interval needs P(no sample below it) =
    0.95^n <= 0.025, i.e. n >= log(0.025) / log(0.95) = 71.9: 72 (and 72 for 95 %, by symmetry)."""
    import math as _math

    from delta_ctrl.sweep.analysis import quantile_ci, quantile_ci_min_n

    n_closed = _math.ceil(_math.log(0.025) / _math.log(0.95))
    assert quantile_ci_min_n(0.05) == quantile_ci_min_n(0.95) == n_closed == 72
    rng = np.random.default_rng(0)
    for p in (0.05, 0.95):
        _, lo, hi = quantile_ci(rng.random(n_closed), p)
        assert _math.isfinite(lo) and _math.isfinite(hi)
        _, lo, hi = quantile_ci(rng.random(n_closed - 1), p)
        assert not (_math.isfinite(lo) and _math.isfinite(hi))
