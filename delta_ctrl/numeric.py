"""Fast numeric evaluation of CasADi Functions on numpy arrays.

Converting CasADi ``DM`` results to numpy costs more than evaluating a compiled model
function, so the batched paths hand CasADi raw numpy buffers instead.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import warnings
import weakref
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Generic, TypeVar

import casadi as ca
import numpy as np
from numpy.typing import NDArray

__all__ = ["MAP_THREADS", "map_threads", "map_points", "thread_limit", "BoundedCache", "evaluate_dense", "evaluate_blocks", "compile_functions", "merge_subexpressions", "compile_c",
           "build_library", "keyed_library", "cache_dir", "compiler", "jit_enabled", "run_solver"]


#: Threads of the mapped (batched) CasADi evaluations: the target machine's two cores,
#: fewer on a smaller CPU. The one definition the model, the bounds, the time laws and
#: the simulator use.
MAP_THREADS: int = max(1, min(2, os.cpu_count() or 1))

_THREAD_LIMITS: list[int] = []


def map_threads() -> int:
    """Threads for the mapped evaluations, the refinement and ``run_many`` built now.

    :data:`MAP_THREADS`, or fewer inside :func:`thread_limit`. Read when a model's mapped
    function, a bounds engine or a simulator is built: they keep it.

    Returns
    -------
    int
        At least 1.
    """
    return max(1, min([MAP_THREADS, *_THREAD_LIMITS]))


#: Mapped evaluations of fewer points run serially: threads cost more than they gain there.
THREAD_MIN_POINTS = 4096


def map_points(fn: ca.Function, n: int) -> ca.Function:
    """``fn`` mapped over ``n`` points: on :func:`map_threads` threads from
    :data:`THREAD_MIN_POINTS` points, serially below (the values are the same either way).

    Parameters
    ----------
    fn : casadi.Function
        The function of one point.
    n : int
        The number of points (columns of each input and output).

    Returns
    -------
    casadi.Function
        The mapped function.
    """
    threads = map_threads() if n >= THREAD_MIN_POINTS else 1
    return fn.map(int(n), "thread", threads) if threads > 1 else fn.map(int(n))


@contextlib.contextmanager
def thread_limit(n: int) -> Iterator[None]:
    """Build models' mapped functions, bounds engines and simulators with at most ``n`` threads.

    For a process that shares the machine with another busy one (the report's two
    processes, each on one core): two threads each on two cores wait on each other's
    barriers. Issue 16 measured the report at 25.8 s with one thread per process against
    29.8 s with two. The results do not depend on the number of threads.

    Parameters
    ----------
    n : int
        The most threads, >= 1.

    Yields
    ------
    None
        Inside the block :func:`map_threads` is at most ``n``.
    """
    _THREAD_LIMITS.append(max(1, int(n)))
    try:
        yield
    finally:
        _THREAD_LIMITS.pop()

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")

T = TypeVar("T")

#: Return statuses of CasADi's solvers that mean the user stopped the solve.
_INTERRUPT_STATUSES = frozenset({"User_Requested_Stop", "SOLVER_RET_USER_REQUESTED"})


def run_solver(call: Callable[[], T], stats: Callable[[], Mapping[str, Any]]) -> T:
    """Run one CasADi solve so that Ctrl-C stops the program instead of only the solve.

    CasADi catches the ``KeyboardInterrupt`` raised inside IPOPT's callbacks, prints
    ``KeyboardInterruptException`` and returns (or raises a ``RuntimeError``) as if the
    solve had failed. This wrapper records a SIGINT received during ``call`` (in the
    main thread) and inspects the solver's return status afterwards; either way an
    interrupted solve re-raises :class:`KeyboardInterrupt`.

    Parameters
    ----------
    call : callable
        Runs the solve, e.g. ``lambda: solver(x0=...)`` or ``opti.solve``.
    stats : callable
        Returns the solver's statistics (``solver.stats`` or ``opti.stats``).

    Returns
    -------
    object
        What ``call`` returned.

    Raises
    ------
    KeyboardInterrupt
        If a SIGINT arrived during the solve or the solver reports a user stop.
    """
    interrupted = False
    previous = None
    main = threading.current_thread() is threading.main_thread()
    if main:
        previous = signal.getsignal(signal.SIGINT)

        def on_sigint(signum: int, frame: Any) -> None:
            nonlocal interrupted
            interrupted = True
            raise KeyboardInterrupt

        signal.signal(signal.SIGINT, on_sigint)
    try:
        try:
            result = call()
        finally:
            if main:
                signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)
    except Exception:
        if interrupted or _stopped(stats):
            raise KeyboardInterrupt from None
        raise
    if interrupted or _stopped(stats):
        raise KeyboardInterrupt
    return result


def _stopped(stats: Callable[[], Mapping[str, Any]]) -> bool:
    try:
        st = stats()
    except Exception:  # noqa: BLE001 - no statistics (the solve did not start): not a user stop
        return False
    return bool({str(st.get("return_status")), str(st.get("unified_return_status"))} & _INTERRUPT_STATUSES)




class _Signature:
    """What :func:`evaluate_dense` needs to know of a Function, looked up once."""

    def __init__(self, fn: ca.Function) -> None:
        self.nnz_in = [fn.nnz_in(i) for i in range(fn.n_in())]
        for i in range(fn.n_out()):
            if not fn.sparsity_out(i).is_dense():
                raise ValueError(f"output {i} of {fn.name()} is sparse")
        self.out_shapes = [(fn.size2_out(i), fn.size1_out(i)) for i in range(fn.n_out())]
        self.local = threading.local()  # one FunctionBuffer per thread, reused call after call

    def buffer(self, fn: ca.Function) -> tuple[Any, Any]:
        """This thread's (buffer, run) of ``fn``, the Function of this signature.

        Parameters
        ----------
        fn : casadi.Function
            Passed in rather than held, so that the weak cache entry goes with it.

        Returns
        -------
        tuple
            CasADi's ``FunctionBuffer`` and its run callable.
        """
        pair = getattr(self.local, "pair", None)
        if pair is None:
            pair = self.local.pair = fn.buffer()
        return pair


#: The signature of each Function evaluated (weak: an entry goes with its Function).
_SIGNATURES: "weakref.WeakKeyDictionary[ca.Function, _Signature]" = weakref.WeakKeyDictionary()


class BoundedCache(Generic[K, V]):
    """A mapping that keeps at most ``maxsize`` entries, dropping the least recently used.

    For module-level caches of built objects (compiled closed loops), so that a long
    session building many variants does not keep all of them alive.

    Parameters
    ----------
    maxsize : int
        The number of entries kept (>= 1).
    """

    def __init__(self, maxsize: int) -> None:
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self.maxsize = maxsize
        self._items: OrderedDict[K, V] = OrderedDict()

    def get_or_build(self, key: K, build: Callable[[], V]) -> V:
        """The entry of ``key``, built by ``build()`` and stored if it is missing.

        Parameters
        ----------
        key : hashable
            Identifies the entry.
        build : callable
            Called without arguments when ``key`` is missing.

        Returns
        -------
        object
            The entry.
        """
        if key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        value = build()
        self._items[key] = value
        while len(self._items) > self.maxsize:
            self._items.popitem(last=False)
        return value

    def __len__(self) -> int:
        return len(self._items)

    def __contains__(self, key: object) -> bool:
        return key in self._items


def evaluate_dense(fn: ca.Function, arrays: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """Evaluate ``fn`` through raw buffers (no DM copies).

    Parameters
    ----------
    fn : casadi.Function
        A function with dense inputs and outputs.
    arrays : list of ndarray
        Input i as an array of shape (cols_i, rows_i): CasADi stores matrices
        column-major, so a ``rows x cols`` input is the C-ordered transpose, e.g. a
        3 x N input is an (N, 3) array with one point per row.

    Returns
    -------
    list of ndarray
        Output i as a ``rows x cols`` array (a transposed view of C-ordered storage).
    """
    sig = _SIGNATURES.get(fn)
    if sig is None:
        sig = _SIGNATURES[fn] = _Signature(fn)
    buf, run = sig.buffer(fn)
    inputs = [np.ascontiguousarray(a, dtype=float) for a in arrays]
    for i, a in enumerate(inputs):
        if a.size != sig.nnz_in[i]:
            raise ValueError(f"input {i} of {fn.name()} needs {sig.nnz_in[i]} numbers, got {a.size}")
        buf.set_arg(i, memoryview(a))
    outs = [np.empty(shape) for shape in sig.out_shapes]
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    run()
    return [o.T for o in outs]


def evaluate_blocks(mapped: Callable[[int], ca.Function], arrays: list[NDArray[np.float64]],
                    block: int) -> list[NDArray[np.float64]]:
    """:func:`evaluate_dense` of a Function mapped over many points, in blocks of ``block`` points.

    Creating a map costs time in proportion to its size (about 80 ms for 50000 points), so
    a large batch reuses one map of ``block`` points; the last block is padded by repeating
    the last point, and the padding is cut off the outputs.

    Parameters
    ----------
    mapped : callable
        ``mapped(k)``: the Function mapped over k points (cached by the caller).
    arrays : list of ndarray
        Input i as an (n, rows_i) array, one point per row (as :func:`evaluate_dense`).
    block : int
        Points per call when n exceeds it.

    Returns
    -------
    list of ndarray
        Output i as ``rows x (n cols)``, points side by side, as one mapped call over n.
    """
    n = arrays[0].shape[0]
    if n <= block:
        return evaluate_dense(mapped(n), arrays)
    fn = mapped(block)
    pad = (-n) % block
    if pad:
        arrays = [np.concatenate([a, np.repeat(a[-1:], pad, axis=0)]) for a in arrays]
    parts = [evaluate_dense(fn, [a[i:i + block] for a in arrays]) for i in range(0, n + pad, block)]
    out = []
    for j in range(len(parts[0])):
        whole = np.concatenate([p[j] for p in parts], axis=1)
        out.append(whole[:, : whole.shape[1] // (n + pad) * n])
    return out


@functools.lru_cache(maxsize=1)
def _cpu_signature() -> str:
    """The machine and its CPU's feature flags: code built with -march=native runs only there (read once)."""
    import platform

    flags = ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    flags = line
                    break
    except OSError:
        pass
    return platform.machine() + "|" + platform.processor() + "|" + flags


def cache_dir() -> Path:
    """Where compiled CasADi libraries are kept: ``$DELTA_CTRL_CACHE``, else ``~/.cache/delta_ctrl``.

    An empty ``DELTA_CTRL_CACHE`` (or ``XDG_CACHE_HOME``) counts as unset. Files are named
    by a hash of their C source, compiler and flags, so a library is compiled once per
    machine and reused by every later process; deleting the folder is always safe.

    Returns
    -------
    Path
        The directory (created if missing).

    Raises
    ------
    OSError
        If the folder cannot be created (:func:`compile_functions` then falls back to
        CasADi's virtual machine).
    """
    env = os.environ.get("DELTA_CTRL_CACHE") or None
    xdg = os.environ.get("XDG_CACHE_HOME") or None
    base = Path(env) if env else Path(xdg if xdg else Path.home() / ".cache") / "delta_ctrl"
    base.mkdir(parents=True, exist_ok=True)
    if not base.is_dir():
        raise NotADirectoryError(f"{base} is not a directory")
    return base


def jit_enabled() -> bool:
    """Whether generated code is compiled: a C compiler exists and ``$DELTA_CTRL_JIT`` is not 0/false/no/off.

    Returns
    -------
    bool
        True when generated code is compiled to C.
    """
    if os.environ.get("DELTA_CTRL_JIT", "1").strip() in ("0", "false", "no", "off"):
        return False
    return compiler() is not None


def compiler() -> str | None:
    """The C compiler used for generated code (``$CC``, else gcc or cc), or None if there is none.

    Returns
    -------
    str | None
        The compiler's command name or path.
    """
    for cand in (os.environ.get("CC"), "gcc", "cc"):
        if cand and shutil.which(cand):
            return cand
    return None


_WARNED: set[str] = set()


def _warn_once(kind: str, message: str) -> None:
    """One warning per kind and process (not one per library)."""
    if kind not in _WARNED:
        _WARNED.add(kind)
        warnings.warn(f"delta_ctrl: {message}", RuntimeWarning, stacklevel=3)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sidecar(lib: Path) -> Path:
    return lib.with_name(lib.name + ".sha256")


def _verified(lib: Path, source_key: str) -> bool:
    """True when ``lib`` and its sidecar exist and the sidecar holds the source's key and the library's SHA-256."""
    try:
        recorded = _sidecar(lib).read_text(encoding="ascii").split()
        return len(recorded) == 2 and recorded[0] == source_key and recorded[1] == _sha256_file(lib)
    except (OSError, UnicodeDecodeError):
        return False


def _build(cc: str, flags: tuple[str, ...], source: str, source_key: str, lib: Path, name: str) -> str | None:
    """Compile ``source`` into ``lib`` (in a private folder, then renames); None, or why it failed.

    The compiler runs in a fresh folder on fixed file names, so that the same source gives
    the same bytes (no temporary name is recorded in the library).
    """
    work = Path(tempfile.mkdtemp(prefix=f".{name}_", suffix=".build", dir=lib.parent))
    try:
        (work / f"{name}.c").write_text(source)
        proc = subprocess.run([cc, *flags, "-fPIC", "-shared", f"{name}.c", "-o", f"{name}.so", "-lm"],
                              capture_output=True, text=True, check=False, cwd=work)
        if proc.returncode != 0:
            return proc.stderr.strip()[:300] or f"{cc} exited with status {proc.returncode}"
        (work / "sum").write_text(f"{source_key} {_sha256_file(work / f'{name}.so')}\n", encoding="ascii")
        # The library first, its checksum last: a reader never trusts a library whose
        # sidecar is missing or stale, and a process killed in between leaves a mismatch
        # that the next one rebuilds.
        os.replace(work / f"{name}.so", lib)
        os.replace(work / "sum", _sidecar(lib))
        return None
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _library(source: str, name: str, cc: str, flags: tuple[str, ...], salt: str = "") -> Path | None:
    """A verified shared library of C ``source`` in :func:`cache_dir`, built when needed; None on failure.

    The file name carries the SHA-256 of the source, compiler, flags, ``salt`` and the CPU
    (flags such as ``-march=native`` make code valid on this machine only). A library is
    reused only when its sidecar (``NAME.so.sha256``) holds that key and the SHA-256 of
    the library's bytes, read just before: a truncated, garbled, one-byte-flipped or
    foreign file is rebuilt, never loaded. A failure to compile, or any ``OSError``
    around the cache (an unusable folder, a full disk), gives None and one warning per
    process.
    """
    return _library_by_key(_library_key(source, cc, flags, salt), lambda: source, name, cc, flags)


def _library_key(text: str, cc: str, flags: tuple[str, ...], salt: str) -> str:
    """The SHA-256 that names a library: of ``text`` (its source, or what determines it), compiler, flags,
    ``salt`` and the CPU."""
    return hashlib.sha256("\0".join([text, cc, *flags, salt, _cpu_signature()]).encode()).hexdigest()


def _library_by_key(source_key: str, source: Callable[[], str], name: str, cc: str,
                    flags: tuple[str, ...]) -> Path | None:
    """:func:`_library` of the library named by ``source_key``; ``source()`` is generated only to build it."""
    try:
        lib = cache_dir() / f"{name}_{source_key[:20]}.so"
        if _verified(lib, source_key):
            return lib
        why = _build(cc, flags, source(), source_key, lib, name)
        if why is not None:
            _warn_once("compile", f"compiling {name} failed ({why}); using the slower fallback")
            return None
        if _verified(lib, source_key):
            return lib
        _warn_once("cache", f"the compile cache does not keep {lib.name} intact; using the slower fallback")
        return None
    except OSError as exc:
        _warn_once("cache", f"the compile cache is unusable ({exc.strerror or exc}); using the CasADi virtual "
                            "machine (set DELTA_CTRL_CACHE to a writable folder)")
        return None


def _load(library: Callable[[], Path | None], name: str, loader: Callable[[Path], T]) -> T | None:
    """``loader(lib)`` on the verified ``library()``; a library that does not load is rebuilt once; None on failure."""
    for attempt in range(2):
        lib = library()
        if lib is None:
            return None
        try:
            return loader(lib)
        except (RuntimeError, OSError):  # verified, but it does not load: rebuild it once
            if attempt == 0:
                for p in (lib, _sidecar(lib)):
                    try:
                        p.unlink()
                    except OSError:
                        pass
    _warn_once("load", f"the compiled library {name} cannot be loaded; using the slower fallback")
    return None


def merge_subexpressions(fn: ca.Function, outputs: Sequence[int] | None = None) -> ca.Function:
    """``fn`` with the common subexpressions of its outputs computed once (``casadi.cse``).

    The same inputs, outputs and names; each output is the same sequence of IEEE
    operations (merging equal subexpressions changes no value).

    Parameters
    ----------
    fn : casadi.Function
        An SX Function.
    outputs : sequence of int, optional
        The outputs merged (together); the others are left as they are. Default: all.

    Returns
    -------
    casadi.Function
        The merged Function.
    """
    args = [ca.SX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outs = list(fn.call(args))
    which = range(len(outs)) if outputs is None else list(outputs)
    for i, merged in zip(which, ca.cse([outs[i] for i in which])):
        outs[i] = merged
    return ca.Function(fn.name(), args, outs, fn.name_in(), fn.name_out())


def compile_functions(
    functions: list[ca.Function], name: str, flags: tuple[str, ...] = ("-O3", "-march=native"), *,
    merge: bool = False,
) -> list[ca.Function]:
    """Generate C code for ``functions``, compile it with gcc into one library, load it.

    The library is cached on disk (:func:`cache_dir`), keyed by the SHA-256 of the
    functions' serialisation (which determines their C: on a miss the source is generated
    from the deserialised functions), the compiler, the flags, CasADi's version and the CPU
    (``-march=native``): a process that finds the library generates no C. It heals itself
    (see :func:`_library`): each library is compiled under a temporary name and renamed
    into place with a sidecar holding the key and the library's own SHA-256, which is
    checked before every ``dlopen``, so a damaged file is rebuilt and never loaded.
    Without a C compiler, if compiling or loading fails, or if the cache is unusable, the
    functions are returned uncompiled (CasADi's virtual machine: the same numbers,
    slower) with one warning per process.

    Parameters
    ----------
    functions : list of casadi.Function
        Functions with distinct names; their dependencies are generated with them.
    name : str
        A readable prefix of the library's file name.
    flags : tuple of str, optional
        Compiler flags.
    merge : bool, optional
        Compile (or return) each function with its outputs' common subexpressions merged
        (:func:`merge_subexpressions`); only on a miss is the merging done.

    Returns
    -------
    list of casadi.Function
        The compiled functions (``casadi.external``), in the order given.
    """
    def final(fns: list[ca.Function]) -> list[ca.Function]:
        return [merge_subexpressions(f) for f in fns] if merge else list(fns)

    cc = compiler()
    if cc is None:
        _warn_once("compiler", "no C compiler found; using the CasADi virtual machine (slower)")
        return final(functions)
    texts = [f.serialize() for f in functions]

    def source() -> str:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        for f in final([ca.Function.deserialize(t) for t in texts]):
            gen.add(f)
        return gen.dump()

    key = "\0".join(["compile_functions", "merged" if merge else "as given", *texts])
    loaded = keyed_library(key, source, name, lambda lib: [ca.external(f.name(), str(lib)) for f in functions],
                           flags)
    return final(functions) if loaded is None else loaded


def compile_c(source: str, name: str, flags: tuple[str, ...] = ("-O2", "-ffp-contract=off")) -> ctypes.CDLL | None:
    """Compile a hand-written C ``source`` (cached and verified like :func:`compile_functions`) and load it.

    Parameters
    ----------
    source : str
        A C translation unit defining the exported functions.
    name : str
        A readable prefix of the library's file name.
    flags : tuple of str, optional
        Compiler flags; the default keeps IEEE arithmetic as written (no fused
        multiply-add), so results equal numpy's operation by operation.

    Returns
    -------
    ctypes.CDLL or None
        The loaded library; None when there is no C compiler, compiling fails or the
        cache is unusable (the caller then uses its numpy path).
    """
    lib = build_library(source, name, flags)
    return None if lib is None else ctypes.CDLL(str(lib))


def build_library(source: str, name: str, flags: tuple[str, ...] = ("-O2",)) -> Path | None:
    """Compile C ``source`` into a shared library cached on disk and verified (as :func:`compile_functions`).

    Parameters
    ----------
    source : str
        A C translation unit.
    name : str
        A readable prefix of the library's file name.
    flags : tuple of str, optional
        Compiler flags.

    Returns
    -------
    Path or None
        The library, its checksum verified just now; None when there is no C compiler,
        compiling fails or the cache is unusable (with one warning).
    """
    cc = compiler()
    if cc is None:
        return None
    return _library(source, name, cc, flags, ca.__version__)


def keyed_library(key: str, source: Callable[[], str], name: str, loader: Callable[[Path], T],
                  flags: tuple[str, ...] = ("-O2",)) -> T | None:
    """``loader`` of a shared library cached on disk under ``key``, its C ``source()`` generated and compiled
    only when the library is missing.

    For sources that cost time to generate: ``key`` must determine the source (e.g. the
    serialised CasADi Function it is generated from, with the generator's options);
    CasADi's version, the compiler, the flags and the CPU are added to it here. The library
    is verified as in :func:`compile_functions` (its own SHA-256 in the sidecar, checked
    just before it is loaded; one that does not load is rebuilt once).

    Parameters
    ----------
    key : str
        What determines the source (any text; hashed with the rest).
    source : callable
        Returns the C translation unit; called only when the library must be built.
    name : str
        A readable prefix of the library's file name.
    loader : callable
        Loads the library from its path (e.g. ``casadi.external``); a ``RuntimeError`` or
        ``OSError`` from it counts as a library that does not load.
    flags : tuple of str, optional
        Compiler flags.

    Returns
    -------
    object or None
        What ``loader`` returned; None when there is no C compiler, compiling or loading
        fails, or the cache is unusable (with one warning).
    """
    cc = compiler()
    if cc is None:
        return None
    source_key = _library_key(key, cc, flags, ca.__version__)
    return _load(lambda: _library_by_key(source_key, source, name, cc, flags), name, loader)
