"""Faults: Ctrl-C during IPOPT, a writer killed between its renames, concurrent writers,
a damaged compile cache, an unusable cache folder.

Each fault runs in a child process where it needs a real signal or a real ``dlopen``;
the checks compare with an independent reference (a clean cache's numbers and bytes, the
previous report's bytes).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from delta_ctrl.fileio import MARKER, atomic_directory
from delta_ctrl.numeric import compiler, keyed_library, run_solver

ROOT = Path(__file__).resolve().parents[1]


def _python(code: str, *, env: dict[str, str] | None = None, cwd: Path | None = None,
            timeout: float = 300) -> subprocess.CompletedProcess[str]:
    full_env = {**os.environ, **(env or {})}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=full_env, cwd=cwd, timeout=timeout, check=False)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _siblings(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.parent.iterdir() if p.name.startswith("."))


# --------------------------------------------------------------------------- Ctrl-C
def test_sigint_inside_ipopt_raises_keyboard_interrupt() -> None:
    """A SIGINT while IPOPT iterates stops the program; without run_solver CasADi swallows it."""
    n = 200
    x = ca.SX.sym("x", n)
    f = ca.sum1((x[1:] - x[:-1] ** 2) ** 2) + ca.sum1((1 - x) ** 2)
    g = ca.vertcat(*[ca.sum1(ca.sin(k * x)) for k in range(1, 60)])
    solver = ca.nlpsol("slow", "ipopt", {"x": x, "f": f, "g": g},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 10**6,
                        "ipopt.tol": 1e-30, "ipopt.acceptable_iter": 0, "ipopt.max_wall_time": 30.0})
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        run_solver(lambda: solver(x0=[-1.2] * n, lbg=-1, ubg=1), solver.stats)
    timer.cancel()
    assert time.perf_counter() - t0 < 25.0, "the solve was not interrupted"
    assert solver.stats()["return_status"] != "Solve_Succeeded"


_SIGINT_DRIVER = """
import os, signal, sys, threading
from delta_ctrl import bounds
from delta_ctrl.cli import main

real_nlp = bounds.BoundsEngine._nlp

class Interrupting:
    # Sends SIGINT to the process a few ms into the first refinement solve.
    def __init__(self, solver):
        self.solver = solver
    def stats(self):
        return self.solver.stats()
    def __call__(self, **kw):
        threading.Timer(0.003, lambda: os.kill(os.getpid(), signal.SIGINT)).start()
        return self.solver(**kw)

def nlp(self, name):
    solver, meta = real_nlp(self, name)
    return Interrupting(solver), meta

bounds.BoundsEngine._nlp = nlp
sys.exit(main(["report", "--quick", "--format", "html", "--out", sys.argv[1]]))
"""


def test_sigint_during_refinement_exits_130_and_keeps_the_previous_report(tmp_path: Path) -> None:
    out = tmp_path / "latest"
    out.mkdir()
    (out / "report.html").write_text("<html>the previous report</html>")
    (out / MARKER).write_text("previous\n")
    before = _snapshot(out)
    driver = tmp_path / "driver.py"
    driver.write_text(_SIGINT_DRIVER)
    proc = subprocess.run([sys.executable, str(driver), str(out)], capture_output=True, text=True, timeout=300,
                          check=False, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip().splitlines()[-1] == "delta-ctrl report: interrupted"
    assert "Traceback" not in proc.stderr and "wrote" not in proc.stdout
    assert _snapshot(out) == before
    assert _siblings(out) == []


# ------------------------------------------------------------------- report directory
_KILL_BETWEEN_RENAMES = """
import os, signal, sys
from delta_ctrl import fileio

real = os.replace
calls = []

def replace(src, dst):
    real(src, dst)
    calls.append(dst)
    if len(calls) == 1 and str(dst).endswith(".old"):  # the old report moved aside, the new not yet in place
        os.kill(os.getpid(), signal.SIGKILL)

def fill(tmp):
    (tmp / "report.html").write_text("new")
    if sys.argv[2] == "fill":
        os.kill(os.getpid(), signal.SIGKILL)

fileio.os.replace = replace
fileio.atomic_directory(sys.argv[1], fill)
"""


@pytest.mark.parametrize("when", ["renames", "fill"])
def test_sigkill_then_a_new_run_recovers(tmp_path: Path, when: str) -> None:
    out = tmp_path / "latest"
    atomic_directory(out, lambda d: (d / "report.html").write_text("old"))
    driver = tmp_path / "driver.py"
    driver.write_text(_KILL_BETWEEN_RENAMES)
    proc = subprocess.run([sys.executable, str(driver), str(out), when], capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == -signal.SIGKILL
    left = _siblings(out)
    assert left and all(n.endswith((".old", ".tmp")) for n in left), left  # the damage the kill did
    if when == "renames":
        assert not out.exists()
    # The next run restores the previous report, then replaces it; nothing else remains.
    atomic_directory(out, lambda d: (d / "report.html").write_text("newer"))
    assert (out / "report.html").read_text() == "newer"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["driver.py", "latest"]


def test_missing_report_with_old_beside_it_is_restored(tmp_path: Path) -> None:
    out = tmp_path / "latest"
    atomic_directory(out, lambda d: (d / "report.html").write_text("old"))
    os.replace(out, tmp_path / ".latest.abcd1234.old")  # what a kill between the renames leaves
    from delta_ctrl.fileio import _flocked, _recover

    with _flocked(tmp_path):
        _recover(out)
    assert (out / "report.html").read_text() == "old"
    assert _siblings(out) == []


def _writer(target: str, wid: int, calls: int, errors: "multiprocessing.Queue[str]") -> None:
    for k in range(calls):
        try:
            atomic_directory(target, lambda d, k=k: (d / "who").write_text(f"{wid} {k}"))
        except Exception as exc:  # noqa: BLE001 - the test reports any error
            errors.put(f"{type(exc).__name__}: {exc}")


def test_concurrent_writers_are_serialised(tmp_path: Path) -> None:
    """2 processes x 50 calls on one target: no error at all, no leftovers, one writer's content."""
    target = tmp_path / "latest"
    ctx = multiprocessing.get_context("fork")
    errors = ctx.Queue()
    procs = [ctx.Process(target=_writer, args=(str(target), w, 50, errors)) for w in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    found = []
    while not errors.empty():
        found.append(errors.get())
    assert found == []
    assert all(p.exitcode == 0 for p in procs)
    assert sorted(p.name for p in target.iterdir()) == sorted([MARKER, "who"])
    wid, k = (target / "who").read_text().split()
    assert wid in ("0", "1") and 0 <= int(k) < 50
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest"]


def test_concurrent_threads_are_serialised(tmp_path: Path) -> None:
    target = tmp_path / "latest"
    errors: list[str] = []

    def work(wid: int) -> None:
        for k in range(50):
            try:
                atomic_directory(target, lambda d, k=k: (d / "who").write_text(f"{wid} {k}"))
            except Exception as exc:  # noqa: BLE001
                errors.append(repr(exc))

    threads = [threading.Thread(target=work, args=(w,)) for w in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["latest"]


# ------------------------------------------------------------------------ compile cache
_NUMBERS = """
import numpy as np
from delta_ctrl import DeltaModel
m = DeltaModel()
rng = np.random.default_rng(3)
Q = m.home() + 0.2 * rng.uniform(-1, 1, (64, 3))
M = m.batch("mass_matrix", Q)
G = m.batch("gravity", Q)
np.save("numbers.npy", np.concatenate([M.ravel(), G.ravel()]))
print("ok")
"""


@pytest.fixture(scope="module")
def clean_cache(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray, dict[str, bytes]]:
    """Numbers and libraries of a run on an empty cache (the reference)."""
    folder = tmp_path_factory.mktemp("clean")
    cache = folder / "cache"
    proc = _python(_NUMBERS, env={"DELTA_CTRL_CACHE": str(cache)}, cwd=folder)
    assert proc.returncode == 0, proc.stderr
    libs = {p.name: p.read_bytes() for p in cache.iterdir()}
    return cache, np.load(folder / "numbers.npy"), libs


def _damage(lib: Path, how: str, other: Path) -> None:
    data = bytearray(lib.read_bytes())
    if how == "truncated":
        lib.write_bytes(bytes(data[: len(data) // 3]))
    elif how == "garbled":
        rng = np.random.default_rng(0)
        lib.write_bytes(bytes(data[:64]) + rng.integers(0, 256, len(data) - 64, dtype=np.uint8).tobytes())
    elif how == "flipped":
        data[len(data) // 2] ^= 0x01  # one bit of one byte, in the code
        lib.write_bytes(bytes(data))
    elif how == "foreign":
        lib.write_bytes(other.read_bytes())  # a valid library of other functions


@pytest.mark.parametrize("how", ["truncated", "garbled", "flipped", "foreign"])
def test_damaged_library_is_detected_and_rebuilt(tmp_path: Path, clean_cache, how: str) -> None:
    ref_cache, ref_numbers, ref_libs = clean_cache
    cache = tmp_path / "cache"
    cache.mkdir()
    for name, data in ref_libs.items():
        (cache / name).write_bytes(data)
    mm = next(p for p in cache.glob("delta_ctrl_mass_matrix*.so"))
    other = next(p for p in cache.glob("delta_ctrl_gravity*.so"))
    _damage(mm, how, other)
    assert mm.read_bytes() != ref_libs[mm.name]
    proc = _python(_NUMBERS, env={"DELTA_CTRL_CACHE": str(cache)}, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok" and "Warning" not in proc.stderr
    np.testing.assert_array_equal(np.load(tmp_path / "numbers.npy"), ref_numbers)  # bit for bit, tolerance 0
    assert mm.read_bytes() == ref_libs[mm.name]  # rebuilt, identical to the clean build
    assert sorted(p.name for p in cache.iterdir()) == sorted(ref_libs)  # no temporary files left


@pytest.mark.skipif(compiler() is None, reason="needs a C compiler")
def test_keyed_library_generates_its_source_only_when_missing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A library cached under a key is loaded without generating its source; a damaged one is rebuilt
    from the source, never loaded; another key is another library."""
    import ctypes

    monkeypatch.setenv("DELTA_CTRL_CACHE", str(tmp_path))
    generated: list[str] = []

    def source(value: int) -> str:
        generated.append(str(value))
        return f"int answer(void) {{ return {value}; }}\n"

    def load(lib: Path) -> int:
        return ctypes.CDLL(str(lib)).answer()

    assert keyed_library("one", lambda: source(42), "keyed", load) == 42 and generated == ["42"]
    assert keyed_library("one", lambda: source(42), "keyed", load) == 42 and generated == ["42"]  # found
    (lib,) = tmp_path.glob("keyed_*.so")
    damaged = tmp_path / "damaged"
    damaged.write_bytes(lib.read_bytes()[:200])  # truncated: its checksum no longer matches
    os.replace(damaged, lib)  # a new file: the loaded library's pages stay mapped
    assert keyed_library("one", lambda: source(42), "keyed", load) == 42 and generated == ["42", "42"]
    assert keyed_library("two", lambda: source(7), "keyed", load) == 7 and generated == ["42", "42", "7"]
    assert len(list(tmp_path.glob("keyed_*.so"))) == 2


@pytest.mark.parametrize("where", ["/dev/null", "afile", "/proc/delta_ctrl_cache", ""])
def test_unusable_cache_directory_runs_with_one_warning(tmp_path: Path, clean_cache, where: str) -> None:
    _, ref_numbers, _ = clean_cache
    (tmp_path / "afile").write_text("not a folder")
    env = {"DELTA_CTRL_CACHE": where}
    if where == "":  # empty counts as unset: the XDG folder is used
        env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    proc = _python(_NUMBERS, env=env, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    np.testing.assert_allclose(np.load(tmp_path / "numbers.npy"), ref_numbers, rtol=1e-12, atol=1e-15)
    if where == "":
        assert "cache" not in proc.stderr and any((tmp_path / "xdg" / "delta_ctrl").iterdir())
    else:
        assert proc.stderr.count("compile cache is unusable") == 1, proc.stderr


def test_cli_with_unusable_cache_warns_once_and_succeeds(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "delta_ctrl.cli", "bounds", "--samples", "1000"],
                          capture_output=True, text=True, timeout=300, check=False, cwd=tmp_path,
                          env={**os.environ, "DELTA_CTRL_CACHE": "/dev/null"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("compile cache is unusable") == 1
    assert "beta1" in proc.stdout
