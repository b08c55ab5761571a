"""Writing files atomically: a failed write leaves the previous file intact and no partial file.

Every file the workbench writes (trajectories, simulation series, figures, reports) goes
through :func:`atomic_write`: the content is written to a temporary file in the target's
folder, then renamed over the target.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from .errors import ConfigError

__all__ = ["atomic_write"]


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
        If the target's folder does not exist.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if not parent.is_dir():
        raise ConfigError(f"cannot write {target}: directory {parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=parent)
    try:
        with os.fdopen(fd, "wb" if binary else "w") as fh:
            writer(fh)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the usual mode
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
