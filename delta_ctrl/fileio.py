"""Writing files atomically: a failed write leaves the previous file intact and no partial file.

Every file the workbench writes (trajectories, simulation series, figures, reports) goes
through :func:`atomic_write`: the content is written to a temporary file in the target's
folder, then renamed over the target. A set of files that belong together (the report's
directory) goes through :func:`atomic_directory`: it is filled in a temporary sibling
directory, which then replaces the target by renames; concurrent writers are serialised
by a lock on the parent, a writer killed part-way is recovered from at the next call, and
a directory that is not a previous output (no :data:`MARKER` file) is not replaced unless
asked to. :func:`check_file_target` and :func:`check_directory_target` check a target
before any work starts, by creating a probe beside it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import secrets
import shutil
import stat
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

from .errors import ConfigError, DeltaCtrlError, OutputError

__all__ = ["atomic_write", "atomic_directory", "check_directory_target", "check_file_target", "MARKER"]


def atomic_write(path: str | Path, writer: Callable[[IO[Any]], Any], *, binary: bool = False) -> Path:
    """Write ``path`` by calling ``writer`` on an open temporary file, then renaming it.

    Parameters
    ----------
    path : str or Path
        The target file.
    writer : callable
        Called with the open file object (text, or binary with ``binary=True``).
    binary : bool, optional
        Open the temporary file in binary mode.

    Returns
    -------
    Path
        The target.

    Raises
    ------
    ConfigError
        If the target's folder does not exist, or the target is a directory.
    OutputError
        If the file cannot be written (no space, no permission, a read-only file system).
    """
    target = check_file_target(path, probe=False)
    parent = _parent(target)
    try:
        fd, tmp = _new_temporary(parent, target.name, directory=False)
    except OSError as exc:
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    try:
        with os.fdopen(fd, "wb" if binary else "w") as fh:
            writer(fh)
        os.replace(tmp, target)
    except OSError as exc:
        _unlink_quietly(tmp)
        raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
    except BaseException:
        _unlink_quietly(tmp)
        raise
    return target


def check_file_target(path: str | Path, *, probe: bool = True) -> Path:
    """Check, before any work, that :func:`atomic_write` can write the file ``path``; return it.

    Parameters
    ----------
    path : str or Path
        The target file.
    probe : bool, optional
        Create and remove a temporary file beside the target: the only reliable test of
        writability (``os.access`` says yes to root on ``/proc`` and ``/sys``).

    Returns
    -------
    Path
        The target.

    Raises
    ------
    ConfigError
        If the folder does not exist or is not writable, or the target is a directory or
        exists and is not a regular file.
    """
    target = Path(path)
    parent = _parent(target)
    if not parent.is_dir():
        raise ConfigError(f"cannot write {target}: directory {parent} does not exist")
    if target.is_dir():
        raise ConfigError(f"cannot write {target}: it is a directory")
    if target.exists() and not target.is_file():
        raise ConfigError(f"cannot write {target}: it exists and is not a regular file")
    if probe:
        _probe(target, parent)
    return target


def _probe(target: Path, parent: Path) -> None:
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".probe", dir=parent)
    except OSError as exc:
        raise ConfigError(f"cannot write {target}: directory {parent} is not writable ({exc.strerror or exc})") from None
    os.close(fd)
    _unlink_quietly(tmp)


def _parent(target: Path) -> Path:
    return target.parent if str(target.parent) else Path(".")


def _unlink_quietly(path: str | Path) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


#: Age after which an empty probe directory (left by a process killed while checking) is removed [s].
_STALE_PROBE_SECONDS = 60.0

#: The file that marks a directory written by :func:`atomic_directory`: only such a directory
#: (or an empty one) is replaced without ``force``.
MARKER = ".delta_ctrl_output"


def atomic_directory(path: str | Path, fill: Callable[[Path], Any], *, force: bool = False) -> Path:
    """Create or replace the directory ``path`` with what ``fill`` writes into a fresh one.

    ``fill`` is called with an empty temporary directory beside the target (same file
    system); when it returns, a marker file (:data:`MARKER`) is added, the previous
    directory (if any) is moved aside, the new one renamed into place, and the previous
    one removed. If ``fill`` or a rename fails, the temporary directory is removed and the
    previous directory is left (or put back) as it was.

    A process killed part-way leaves at most a ``.NAME.*.tmp`` and a ``.NAME.*.old``
    sibling; the next call recovers (a missing target with a ``.old`` beside it is put
    back) and removes the leftovers of writers that are no longer running (each writer
    holds an ``flock`` on its temporary directory while it fills it). Concurrent writers
    are serialised by an ``flock`` on the parent directory around the recovery and the
    swap, so that every call either replaces the target or raises a
    :class:`~delta_ctrl.errors.DeltaCtrlError`.

    Parameters
    ----------
    path : str or Path
        The target directory; its parent must exist.
    fill : callable
        Called with the temporary directory's path; writes the files.
    force : bool, optional
        Replace an existing non-empty directory that has no marker (that is not a previous
        output of the workbench). Never the working directory or one of its parents.

    Returns
    -------
    Path
        The target.

    Raises
    ------
    ConfigError
        If the parent does not exist or is not writable, the target is not a directory,
        or it holds files but no marker and ``force`` is not given.
    OutputError
        If creating or renaming the directories fails (no space, permissions).
    """
    target = check_directory_target(path, force=force)
    parent = _parent(target)
    with _flocked(parent):
        _recover(target)
        try:
            tmp = Path(_new_temporary(parent, target.name, directory=True)[1])
        except OSError as exc:
            raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
        tmp_fd = os.open(tmp, os.O_RDONLY)
        fcntl.flock(tmp_fd, fcntl.LOCK_EX)  # "a live writer fills this": recovery leaves it alone
    old: Path | None = None
    try:
        fill(tmp)
        (tmp / MARKER).write_text("written by delta_ctrl; this directory is replaced as a whole\n")
        with _flocked(parent):
            _recover(target)
            if target.exists():
                _check_replaceable(target, force)
                old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
                os.replace(target, old)  # an empty directory is replaced by the rename
            os.replace(tmp, target)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
                old = None
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None and not target.exists():
            os.replace(old, target)
        elif old is not None:
            shutil.rmtree(old, ignore_errors=True)
        if isinstance(exc, OSError) and not isinstance(exc, DeltaCtrlError):
            raise OutputError(f"cannot write {target}: {exc.strerror or exc}") from None
        raise
    finally:
        os.close(tmp_fd)
    return target


def check_directory_target(path: str | Path, *, force: bool = False, probe: bool = True) -> Path:
    """Check, before any work, that :func:`atomic_directory` can write ``path``; return it.

    Parameters
    ----------
    path : str or Path
        The target directory.
    force : bool, optional
        Accept an existing directory without the marker.
    probe : bool, optional
        Create and remove a temporary directory beside the target (``os.access`` says yes
        to root on ``/proc`` and ``/sys``).

    Returns
    -------
    Path
        ``path`` as a :class:`~pathlib.Path`.

    Raises
    ------
    ConfigError
        If the parent does not exist or is not a writable directory, ``path`` exists and
        is not a directory, is the working directory or one of its parents, or holds files
        but no marker (without ``force``).
    """
    target = Path(path)
    parent = _parent(target)
    if not parent.is_dir():
        raise ConfigError(f"cannot write {target}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"cannot write {target}: directory {parent} is not writable")
    try:  # one stat: another writer may swap the target between two calls
        is_file = not stat.S_ISDIR(os.stat(target).st_mode)
    except FileNotFoundError:
        is_file = False
    if is_file:
        raise ConfigError(f"cannot write {target}: it exists and is not a directory")
    if target.name in ("", ".", "..") or _contains_cwd(target):
        raise ConfigError(f"cannot write {target}: it is the working directory or one of its parents")
    if target.exists():
        _check_replaceable(target, force)
    if probe:
        try:
            d = tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".probe", dir=parent)
        except OSError as exc:
            raise ConfigError(f"cannot write {target}: directory {parent} is not writable "
                              f"({exc.strerror or exc})") from None
        _rmdir_quietly(Path(d))
    return target


def _contains_cwd(target: Path) -> bool:
    try:
        t, cwd = target.resolve(), Path.cwd().resolve()
    except OSError:
        return False
    return t == cwd or t in cwd.parents


def _check_replaceable(target: Path, force: bool) -> None:
    if force:
        return
    # One listing of one directory: another writer may swap the target between two looks
    # (a marker test on the old one, gone, then a listing of its full replacement).
    try:
        fd = os.open(target, os.O_RDONLY | os.O_DIRECTORY)
    except FileNotFoundError:  # another writer is swapping it (the check under the lock decides)
        return
    except OSError as exc:
        raise ConfigError(f"cannot replace {target}: {exc.strerror or exc}") from None
    try:
        names = os.listdir(fd)
    except OSError as exc:
        raise ConfigError(f"cannot replace {target}: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if names and MARKER not in names:
        raise ConfigError(f"{target} exists and does not hold a previous output of delta_ctrl "
                          f"(no {MARKER} file): refusing to replace it; give --force to replace it anyway")


@contextlib.contextmanager
def _flocked(directory: Path) -> Iterator[None]:
    """Hold an exclusive ``flock`` on ``directory`` (released when the process dies)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError as exc:
        raise OutputError(f"cannot lock {directory}: {exc.strerror or exc}") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def _leftovers(target: Path) -> list[tuple[Path, str]]:
    # .tmp from _new_temporary (12 hex digits); .old and .probe from tempfile (8 characters)
    pattern = re.compile(r"^\." + re.escape(target.name) + r"\.(?:[0-9a-f]{12}|[A-Za-z0-9_]{8})\.(tmp|old|probe)$")
    out = []
    try:
        entries = list(os.scandir(_parent(target)))
    except OSError:
        return out
    for e in entries:
        m = pattern.match(e.name)
        if m:
            out.append((Path(e.path), m.group(1)))
    return out


def _recover(target: Path) -> None:
    """Undo what a killed writer left (call with the parent locked).

    A missing target with a ``.old`` beside it is put back; then every ``.old``, and every
    ``.tmp`` whose writer no longer holds its ``flock``, is removed.
    """
    left = _leftovers(target)
    olds = [p for p, kind in left if kind == "old"]
    if not target.exists() and olds:
        newest = max(olds, key=lambda p: p.stat().st_mtime)
        os.replace(newest, target)
        olds.remove(newest)
    for p in olds:
        shutil.rmtree(p, ignore_errors=True)
    for p, kind in left:
        if kind == "old":
            continue
        if kind == "probe":  # another writer's check may be using it right now: only old ones
            try:
                if time.time() - p.stat().st_mtime > _STALE_PROBE_SECONDS:
                    _rmdir_quietly(p)
            except OSError:
                pass
            continue
        try:
            fd = os.open(p, os.O_RDONLY)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            continue  # a live writer is filling it
        else:
            shutil.rmtree(p, ignore_errors=True)
        finally:
            os.close(fd)


def _rmdir_quietly(path: Path) -> None:
    try:
        os.rmdir(path)
    except OSError:
        pass


def _new_temporary(parent: Path, name: str, *, directory: bool) -> tuple[int, str]:
    """Create ``parent/.name.<random>.tmp`` exclusively, with the usual mode.

    A file is created 0o666 and a directory 0o777, less the umask, which the kernel
    applies: the process umask is never read or changed (it is shared by every thread).
    Returns the open descriptor (-1 for a directory) and the path.
    """
    for _ in range(100):
        candidate = os.path.join(parent, f".{name}.{secrets.token_hex(6)}.tmp")
        try:
            if directory:
                os.mkdir(candidate, 0o777)
                return -1, candidate
            return os.open(candidate, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), candidate
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary name for {name} in {parent}")
