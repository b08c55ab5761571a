"""Running a sweep: chunks of scenarios through the batched compiled closed loop, on any executor.

A chunk is a task: :func:`evaluate_chunk` draws its scenarios (:meth:`SweepSpec.sample`,
the same numbers wherever it runs), runs every controller on every case for all of
them in one batched call per case (:meth:`Simulator.run_many` with one plant
realisation per run: the masses, friction, filter and gains are run-time inputs of the
one compiled loop, eq. (1) of the true robot under the laws (10)-(14)), and returns
one row per (scenario, case, controller) with the scenario's parameters, the metrics
(34)-(35) of the motion, the share of saturated samples, a divergence flag with its
time and reason, and the scenario's margin of the certificate's inequality (15).

The hold of the start point before the motion (``lead_in``, 4 s against motions of
0.45-0.51 s) was 89 % of the simulated samples. The cases start at the same point, so a
(scenario, controller) holds once for all of them: the hold runs once, and each case's
motion runs from the hold's whole loop state (:attr:`~delta_ctrl.simulate.SimResult.end_state`:
the plant's state, the encoder's previous reading, the velocity filter, the delayed torque).
That is the unsplit run bit for bit, the same compiled step on the same numbers
(``tests/test_simulate.py``, ``tests/test_sweep.py``), at 55 % of its samples for two cases.
The hold is not shared between controllers or scenarios: its trajectory depends on the law,
the gains, the plant and the encoder offsets.

Executors (the same driver loop, :func:`run_sweep`, consumes the completed tasks):

- local, one worker: the tasks run in this process;
- local, K workers: this process and a ``concurrent.futures.ProcessPoolExecutor`` of K - 1
  spawned processes, which take the tasks from the front while this one, which starts at
  once, takes them from the back (:func:`_local_workers`);
- ``distributed``: the tasks are submitted to an existing Dask scheduler
  (``distributed.Client(address)``).

Each worker process builds the closed loop once (a per-process cache keyed by the
sweep's identity); the compiled library comes from the on-disk compile cache
(:func:`delta_ctrl.numeric.compile_functions`), so gcc runs once per machine. The
driver writes each finished chunk atomically (:class:`SweepStore`): a killed sweep
resumes from its complete chunks. A diverging run does not stop anything: the batch
is bisected until the diverging runs are isolated, and they are recorded with the
simulator's reason and time.
"""

from __future__ import annotations

import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..controllers import ControllerSpec
from ..errors import ConfigError, SimulationError
from ..params import DeltaParams
from .scenarios import SweepSpec
from .storage import SweepStore

__all__ = ["ChunkTask", "evaluate_chunk", "run_sweep", "certificate_bounds", "DEFAULT_CHUNK",
           "METRICS", "Progress"]

#: Scenarios per chunk (per task): large enough to amortise a task's overhead over a
#: batched call, small enough that a killed sweep loses little.
DEFAULT_CHUNK = 25

#: Per-run result columns besides the scenario's parameters.
METRICS: tuple[str, ...] = ("rmse", "rmse_x", "rmse_y", "rmse_z", "max_error", "rms_torque",
                            "peak_torque", "chattering", "saturation", "diverged_t", "margin15")

#: Sobol samples per bound of the certificate's nominal bounds (computed once per sweep).
CERTIFICATE_SAMPLES = 20_000

Progress = Callable[[int, int, float], None]


@dataclass(frozen=True)
class ChunkTask:
    """One task: scenarios [start, stop) of a sweep."""

    spec: SweepSpec
    """The sweep."""
    robot: DeltaParams
    """The nominal robot."""
    index: int
    """The chunk's number."""
    start: int
    """First scenario."""
    stop: int
    """One past the last scenario."""
    bounds: dict[int, dict[str, float]]
    """Per case, the certificate's bound values except alpha (:func:`certificate_bounds`)."""
    threads: int = 1
    """Threads of the batched evaluation inside the task: 1, so that a worker is a core
    (K local workers or Dask worker threads use K cores, and scale with K)."""


class _Context:
    """What a worker builds once per sweep: the model, the compiled loop, the references.

    The hold before the motion (``lead_in``) is most of a run's samples. Cases whose holds
    are the same samples (the same start point and times, hence the same reference and
    disturbance inputs) share one: :attr:`groups` lists, per distinct hold, the cases that
    continue it; each continues from the hold's whole loop state
    (:attr:`~delta_ctrl.simulate.SimResult.end_state`), which is the unsplit run exactly.
    A hold is shared between cases only, never between controllers or scenarios: its
    trajectory depends on the law, the gains, the plant and the encoder offsets.
    """

    def __init__(self, spec: SweepSpec, robot: DeltaParams) -> None:
        from ..model import DeltaModel
        from ..simulate import Reference, Simulator
        from ..trajectory import case_trajectory

        self.model = DeltaModel(robot)
        self.sim = Simulator(self.model, spec.plant)
        self.trajectories = {c: case_trajectory(c, law=spec.time_law, model=self.model) for c in spec.cases}
        self.references = {c: Reference.from_trajectory(tr).with_lead_in(spec.lead_in)
                           for c, tr in self.trajectories.items()}
        #: per case, the motion after the hold (None: no hold of at least 2 samples to split off)
        self.motions: dict[int, Reference | None] = {}
        #: (hold, cases continuing it); hold None: each of the cases runs unsplit
        self.groups: list[tuple[Reference | None, list[int]]] = []
        for c, full in self.references.items():
            n0 = len(full.t) - len(self.trajectories[c].t)
            if n0 < 2:  # a Reference needs 2 samples
                self.motions[c] = None
                self.groups.append((None, [c]))
                continue
            hold = Reference(full.t[:n0], full.q[:n0], full.qd[:n0], full.x[:n0])
            self.motions[c] = Reference(full.t[n0:], full.q[n0:], full.qd[n0:], full.x[n0:])
            for h, cases in self.groups:
                if h is not None and all(np.array_equal(getattr(h, k), getattr(hold, k)) for k in ("t", "q", "qd", "x")):
                    cases.append(c)
                    break
            else:
                self.groups.append((hold, [c]))


_CONTEXTS: dict[tuple[str, DeltaParams], _Context] = {}


def _context(spec: SweepSpec, robot: DeltaParams) -> _Context:
    key = (spec.identity(), robot)
    ctx = _CONTEXTS.get(key)
    if ctx is None:
        _CONTEXTS.clear()  # one sweep at a time per process
        ctx = _CONTEXTS[key] = _Context(spec, robot)
    return ctx


_T_RE = re.compile(r"at t = (-?[0-9.]+(?:e[-+]?\d+)?) s")


#: Runs per call of the simulator: a call's arrays (states, torques, positions, conditioning
#: of every sample of every run, ~0.2 MB per run of 4000 samples) stay a few MB, reused
#: from call to call rather than a fresh allocation of every page per chunk.
BATCH_RUNS = 16


def _run_isolating(sim: Any, ref: Any, gains: list, specs: list, offsets: list, plants: list,
                   starts: list | None = None) -> list[Any]:
    """``sim.run_many`` on the runs (from the loop states ``starts``, if given), in batches of
    at most :data:`BATCH_RUNS`; a diverging batch is bisected until each diverging run is
    alone, and comes back as its :class:`SimulationError` (the others as results)."""
    if len(specs) > BATCH_RUNS:
        out: list[Any] = []
        for a in range(0, len(specs), BATCH_RUNS):
            sl = slice(a, a + BATCH_RUNS)
            out += _run_isolating(sim, ref, gains[sl], specs[sl], offsets[sl], plants[sl], starts and starts[sl])
        return out
    try:
        return sim.run_many(ref, gains, specs, encoder_offsets=offsets, plants=plants, initial_states=starts)
    except SimulationError as exc:
        if len(specs) == 1:
            return [exc]
        h = len(specs) // 2
        return (_run_isolating(sim, ref, gains[:h], specs[:h], offsets[:h], plants[:h], starts and starts[:h])
                + _run_isolating(sim, ref, gains[h:], specs[h:], offsets[h:], plants[h:], starts and starts[h:]))


def _run_cases(ctx: _Context, gains: list, specs: list, offsets: list, plants: list) -> dict[int, list[Any]]:
    """Per case, the runs (result of the motion, or the :class:`SimulationError` of the run)
    of the batch: each distinct hold once, then every case sharing it from its end state.
    A run that diverges in the hold is that error for each of those cases, as in the
    unsplit run."""
    out: dict[int, list[Any]] = {}
    for hold, cases in ctx.groups:
        if hold is None:
            for case in cases:
                out[case] = _run_isolating(ctx.sim, ctx.references[case], gains, specs, offsets, plants)
            continue
        held = _run_isolating(ctx.sim, hold, gains, specs, offsets, plants)
        ok = [k for k, r in enumerate(held) if not isinstance(r, SimulationError)]
        for case in cases:
            runs = list(held)
            if ok:
                pick = lambda items: [items[k] for k in ok]  # noqa: E731
                moved = _run_isolating(ctx.sim, ctx.motions[case], pick(gains), pick(specs), pick(offsets),
                                       pick(plants), [held[k].end_state for k in ok])
                for k, r in zip(ok, moved):
                    runs[k] = r
            out[case] = runs
    return out


def evaluate_chunk(task: ChunkTask) -> dict[str, NDArray[Any]]:
    """Run one chunk: every controller on every case for scenarios [start, stop).

    Parameters
    ----------
    task : ChunkTask
        The chunk: spec, robot, scenario range, bounds and seed.

    Returns
    -------
    dict of ndarray
        One row per (case, controller, scenario): ``scenario``, ``case``, ``controller``,
        the scenario's parameters (:meth:`SweepSpec.columns`), the metrics of
        :data:`METRICS` over the motion (NaN where the run diverged), ``diverged`` and
        ``reason`` (empty when it did not).
    """
    from ..bounds import alpha_bound
    from ..certificate import inequalities

    spec = task.spec
    ctx = _context(spec, task.robot)
    ctx.sim.threads = task.threads
    rows = spec.sample(task.start, task.stop)
    m = task.stop - task.start
    scen = [{k: v[i] for k, v in rows.items()} for i in range(m)]
    plants = [spec.scenario_plant(r) for r in scen]
    gains = [spec.scenario_gains(r) for r in scen]
    offsets = [np.array([r[f"encoder_offset_{j}"] for j in (1, 2, 3)], dtype=float) for r in scen]
    specs = [ControllerSpec(law, spec.switch, spec.boundary_layer) for law in spec.controllers]
    limit = ctx.model.params.torque_limit
    cols: dict[str, list[Any]] = {"case": [], "controller": [], "diverged": [], "reason": []}
    cols.update({k: [] for k in METRICS})
    param_cols: dict[str, list[Any]] = {k: [] for k in rows}
    by_case = _run_cases(ctx, gains * len(specs), [s for s in specs for _ in range(m)], offsets * len(specs),
                         plants * len(specs))
    for case in spec.cases:
        traj = ctx.trajectories[case]
        t0 = float(traj.t[0])
        margins = []
        for g in gains:
            b = {**task.bounds[case], "alpha": alpha_bound(traj.qd, traj.qdd, g.lam).value}
            margins.append(inequalities(g, b)[0].margin)
        runs = by_case[case]
        for j, s in enumerate(specs):
            for i in range(m):
                res = runs[j * m + i]
                for k in rows:
                    param_cols[k].append(rows[k][i])
                cols["case"].append(case)
                cols["controller"].append(s.law)
                cols["margin15"].append(margins[i])
                if isinstance(res, SimulationError):
                    found = _T_RE.search(str(res))
                    cols["diverged"].append(True)
                    cols["reason"].append(str(res))
                    cols["diverged_t"].append(float(found.group(1)) if found else math.nan)
                    for k in METRICS[:9]:
                        cols[k].append(math.nan)
                    continue
                motion = res.after(t0)
                met = motion.metrics()
                cols["diverged"].append(False)
                cols["reason"].append("")
                cols["diverged_t"].append(math.nan)
                for k in ("rmse", "rmse_x", "rmse_y", "rmse_z", "max_error", "peak_torque", "chattering"):
                    cols[k].append(getattr(met, k))
                cols["rms_torque"].append(met.rms_torque_all)
                cols["saturation"].append(float(np.mean(np.abs(motion.tau).max(axis=1) >= limit * (1 - 1e-9))))
    out: dict[str, NDArray[Any]] = {k: np.asarray(v) for k, v in param_cols.items()}
    out["case"] = np.asarray(cols.pop("case"), dtype=np.int64)
    out["controller"] = np.asarray(cols.pop("controller"), dtype="<U8")
    out["diverged"] = np.asarray(cols.pop("diverged"), dtype=bool)
    out["reason"] = np.asarray(cols.pop("reason"), dtype=str)
    out.update({k: np.asarray(v, dtype=float) for k, v in cols.items()})
    return out


def certificate_bounds(spec: SweepSpec, robot: DeltaParams, samples: int = CERTIFICATE_SAMPLES
                       ) -> dict[int, dict[str, float]]:
    """The bounds of (15) per case, except alpha (which depends on each scenario's lambda).

    beta2, K_c, K_G over the default workspace, V_m from the case's trajectory, and l_d
    over the sweep's mismatch model (the set every scenario is drawn from), computed
    once per sweep with ``samples`` Sobol samples and the local refinement
    (:func:`delta_ctrl.bounds.compute_bounds`). They depend only on the robot, the
    mismatch, the cases, the time law and the code of :mod:`delta_ctrl.bounds`, and are kept
    in the compile cache's folder (:func:`delta_ctrl.numeric.cache_dir`) under a hash of
    those: computed once per machine.

    Parameters
    ----------
    spec : SweepSpec
        The sweep (its cases, plant and mismatch).
    robot : DeltaParams
        The nominal robot.
    samples : int, optional
        Sobol samples per bound.

    Returns
    -------
    dict
        ``{case: {"beta2", "K_c", "K_G", "mu", "V_m", "l_d"}}``.
    """
    import hashlib
    import json

    from ..bounds import BoundsEngine, compute_bounds
    from ..fileio import atomic_write
    from ..model import DeltaModel
    from ..numeric import cache_dir
    from ..trajectory import case_trajectory

    from .. import bounds as bounds_module

    code = hashlib.sha256(Path(bounds_module.__file__).read_bytes()).hexdigest()  # a change of the bounds' code
    out: dict[int, dict[str, float]] = {}
    model = engine = None
    for case in spec.cases:
        key = json.dumps([repr(robot), spec.mismatch.as_dict(), case, spec.time_law, samples, code], sort_keys=True)
        path = cache_dir() / f"sweep_bounds_{hashlib.sha256(key.encode()).hexdigest()[:20]}.json"
        try:
            out[case] = {k: float(v) for k, v in json.loads(path.read_text()).items()}
            continue
        except (OSError, ValueError):
            pass  # not computed on this machine yet (or unreadable): compute and keep it
        if model is None:
            model = DeltaModel(robot)
            engine = BoundsEngine(model, mismatch=spec.mismatch)
        tr = case_trajectory(case, law=spec.time_law, model=model)
        vals = compute_bounds(model, qd_d=tr.qd, samples=samples, engine=engine, show_progress=False).values()
        out[case] = {k: float(vals[k]) for k in ("beta2", "K_c", "K_G", "mu", "V_m", "l_d")}
        atomic_write(path, lambda fh, v=out[case]: json.dump(v, fh, indent=2))
    return out


def _connect(scheduler: str) -> Any:
    """A ``distributed.Client`` of the scheduler at ``scheduler``, or ConfigError naming it."""
    try:
        from distributed import Client
        from distributed.comm.addressing import parse_address, parse_host_port
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ConfigError(f"--scheduler needs the 'distributed' package ({exc})") from None
    try:
        scheme, loc = parse_address(scheduler)
        if scheme in ("tcp", "tls", "ws", "wss"):
            parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"invalid Dask scheduler address {scheduler!r}: {exc}") from None
    try:
        return Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from None


def _executor(tasks: Sequence[ChunkTask], workers: int, client: Any = None) -> Iterator[dict[str, NDArray[Any]]]:
    """The results of ``tasks`` as they complete: on the Dask ``client``'s cluster, in this
    process (``workers == 1``) or on ``workers`` local processes."""
    if client is not None:
        from distributed import as_completed

        futures = [client.submit(evaluate_chunk, t, key=f"delta-ctrl-sweep-{t.spec.identity()}-{t.index}",
                                 pure=False) for t in tasks]
        for fut in as_completed(futures, loop=client.loop):
            yield fut.result()
            fut.release()
        return
    if workers == 1 or len(tasks) <= 1:
        for t in tasks:
            yield evaluate_chunk(t)
        return
    yield from _local_workers(tasks, workers, evaluate_chunk)


def _local_workers(tasks: Sequence[Any], workers: int, run: Callable[[Any], Any]) -> Iterator[Any]:
    """``run(task)`` of each of ``tasks``, as they complete, on ``workers`` local processes:
    this one and ``workers - 1`` spawned ones (``run`` must be importable by name).

    The spawned processes take the tasks in order from the front (a
    ``ProcessPoolExecutor``); this process takes them from the back, by cancelling the last
    task no spawned process has started (:meth:`concurrent.futures.Future.cancel` fails for a
    started one, so no task runs twice). This process has imported everything and starts at
    once, while a spawned one first starts an interpreter, imports casadi and builds the
    closed loop (about a second): no core waits for it, and the two ends meet at the end,
    wherever each side's speed puts the meeting point. Once every task has been taken the
    pool is shut down without waiting, so a spawned process exits (a few tenths of a second)
    while this one computes its last chunk, and the sweep returns with the last result; the
    pool's own thread reaps the process (and the interpreter's exit waits for that thread).
    """
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(workers - 1, mp_context=multiprocessing.get_context("spawn"))
    futures = []
    try:
        # the last task is this process's: it starts on it before the pool has started anything
        futures = [pool.submit(run, t) for t in tasks[:-1]]
        yield run(tasks[-1])
        pending = set(futures)
        back = len(futures) - 1  # the next task this process tries to take
        while pending:
            for fut in [f for f in pending if f.done()]:
                pending.discard(fut)
                yield fut.result()
            if back >= 0 and futures[back].cancel():
                pending.discard(futures[back])
                yield run(tasks[back])
                back -= 1
                continue
            if back >= 0:  # the pool has started it, hence every earlier one: nothing left to take
                back = -1
                pool.shutdown(wait=False)
            if pending:
                wait(pending, return_when=FIRST_COMPLETED)
    except BaseException:
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown(wait=False)


def terminal_progress() -> Progress | None:
    """A one-line progress bar on stderr when it is a terminal and not under CI; else None."""
    if not sys.stderr.isatty() or os.environ.get("CI"):
        return None
    width = 30

    def show(done: int, total: int, rate: float) -> None:
        filled = int(width * done / max(total, 1))
        eta = (total - done) / rate if rate > 0 else math.inf
        tail = f"{rate:.1f} scenarios/s, ETA {eta:.0f} s" if math.isfinite(eta) else ""
        sys.stderr.write(f"\rsweep [{'#' * filled}{'.' * (width - filled)}] {done}/{total} {tail}   ")
        if done >= total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def run_sweep(
    spec: SweepSpec,
    n: int,
    out: str | Path | None,
    *,
    chunk: int = DEFAULT_CHUNK,
    workers: int = 1,
    scheduler: str | None = None,
    resume: bool = False,
    robot: DeltaParams | None = None,
    progress: Progress | None = None,
    certificate_samples: int = CERTIFICATE_SAMPLES,
) -> "SweepRun":
    """Run (or resume) a sweep of ``n`` scenarios into the directory ``out``.

    Parameters
    ----------
    spec : SweepSpec
        The sweep (:func:`load_scenarios`).
    n : int
        Number of scenarios (>= 1).
    out : str or Path or None
        The results directory (:class:`SweepStore`); None keeps the results in memory
        only (no resume), e.g. for the report and the notebooks.
    chunk : int, optional
        Scenarios per task (default :data:`DEFAULT_CHUNK`).
    workers : int, optional
        Local processes computing chunks (default 1: this process alone; K > 1: this process
        and K - 1 spawned ones, :func:`_local_workers`); ignored with ``scheduler``.
    scheduler : str, optional
        Address of an existing Dask scheduler (e.g. ``tcp://127.0.0.1:8786``).
    resume : bool, optional
        Continue a sweep started in ``out``: only missing chunks are computed.
    robot : DeltaParams, optional
        The nominal robot (default the paper's).
    progress : callable, optional
        Called as ``progress(scenarios_done, n, scenarios_per_second)`` after each chunk.
    certificate_samples : int, optional
        Sobol samples of the certificate's bounds (:func:`certificate_bounds`).

    Returns
    -------
    SweepRun
        The loaded results and what this call computed.

    Raises
    ------
    ConfigError
        On bad arguments, an output directory that holds another sweep, or an unreachable
        scheduler.
    """
    for name, v in (("n", n), ("chunk", chunk), ("workers", workers)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")
    robot = robot if robot is not None else DeltaParams.paper()
    client = _connect(scheduler) if scheduler is not None else None  # before anything is written
    try:
        n_chunks = -(-n // chunk)
        store = SweepStore(out) if out is not None else None
        done: set[int] = set()
        if store is not None:
            meta = {"identity": spec.identity(), "n": int(n), "chunk": int(chunk), "spec": spec.as_dict(),
                    "source": spec.source}
            done = set(store.open(meta, resume=resume))
        bounds = certificate_bounds(spec, robot, certificate_samples)
        todo = [ChunkTask(spec, robot, k, k * chunk, min(n, (k + 1) * chunk), bounds)
                for k in range(n_chunks) if k not in done]
        sizes = {t.index: t.stop - t.start for t in todo}
        finished = sum(min(n, (k + 1) * chunk) - k * chunk for k in done)
        t_start = time.perf_counter()
        computed = 0
        parts: dict[int, dict[str, NDArray[Any]]] = {}
        if progress and finished:
            progress(finished, n, 0.0)
        for result in _executor(todo, workers, client):
            k = int(result["scenario"][0]) // chunk
            if store is not None:
                store.write(k, result)
            else:
                parts[k] = result
            computed += sizes[k]
            finished += sizes[k]
            if progress:
                progress(finished, n, computed / max(time.perf_counter() - t_start, 1e-9))
    finally:
        if client is not None:
            client.close()
    seconds = time.perf_counter() - t_start
    table = store.load() if store is not None else _concatenate([parts[k] for k in sorted(parts)])
    return SweepRun(spec=spec, n=n, table=table, computed=computed, seconds=seconds, bounds=bounds,
                    out=store.root if store is not None else None)


def _concatenate(parts: list[dict[str, NDArray[Any]]]) -> dict[str, NDArray[Any]]:
    if not parts:
        return {}
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


@dataclass(frozen=True)
class SweepRun:
    """What :func:`run_sweep` returns: the results table and what this call did."""

    spec: SweepSpec
    """The sweep."""
    n: int
    """Scenarios asked for."""
    table: dict[str, NDArray[Any]]
    """Every row of the results directory (:meth:`SweepStore.load`)."""
    computed: int
    """Scenarios computed by this call (the others were resumed)."""
    seconds: float
    """Wall time of the computation [s]."""
    bounds: dict[int, dict[str, float]]
    """The certificate's bounds per case."""
    out: Path | None
    """The results directory (None: in memory only)."""

    @property
    def scenarios_done(self) -> int:
        """Distinct scenarios in the table."""
        return int(len(np.unique(self.table["scenario"]))) if self.table else 0


def hold_study(spec: SweepSpec, n: int, holds: Sequence[float] = (8.0, 4.0, 2.0, 1.0, 0.5), *,
               workers: int = 1, chunk: int = DEFAULT_CHUNK, robot: DeltaParams | None = None,
               progress: Progress | None = None) -> list[dict[str, Any]]:
    """How short a hold before the motion gives the sweep's result (docs/conventions.md, what the paper leaves open: the hold is
    most of a run's cost).

    The same ``n`` scenarios run with each hold; the first hold is the reference. For each
    hold, per case: the median RMSE of each controller with its 95 % interval, its change
    against the reference's [%], the paired differences' means with their intervals, the
    share of the paper's ranking, and the wall time of the sweep.

    Parameters
    ----------
    spec : SweepSpec
        The sweep; its ``lead_in`` is replaced by each hold.
    n : int
        Scenarios per hold (the same scenarios for every hold: the comparison is paired).
    holds : sequence of float
        The holds [s], the reference first.
    workers, chunk, robot, progress : optional
        As :func:`run_sweep` (the runs stay in memory).

    Returns
    -------
    list of dict
        One row per hold: ``{"lead_in", "seconds", "cases": {case: {...}}, "max_median_change"}``
        (the largest relative change of a controller's median RMSE against the reference).
    """
    from .analysis import analyse

    rows: list[dict[str, Any]] = []
    ref_medians: dict[tuple[int, str], float] = {}
    for h in holds:
        s = spec.replace(lead_in=float(h))
        run = run_sweep(s, n, None, chunk=chunk, workers=workers, robot=robot, progress=progress)
        a = analyse(s, n, run.table, run.bounds)
        cases: dict[int, Any] = {}
        worst = 0.0
        for case in s.cases:
            med = {law: a.controller_stats(case, law)["rmse"]["q50"] for law in s.controllers}
            for law, v in med.items():
                ref_medians.setdefault((case, law), v["value"])
                worst = max(worst, abs(v["value"] / ref_medians[(case, law)] - 1.0))
            cases[case] = {"median_rmse": med,
                           "paired_mean": {k: p["mean"] for k, p in a.as_paired(case).items()},
                           "ranking_share": a.ranking(case)["share"]}
        rows.append({"lead_in": float(h), "seconds": run.seconds, "cases": cases, "max_median_change": worst})
    return rows
