"""Results of a sweep on disk: one NPZ file per chunk and a manifest, so nothing is ever half-written.

Layout of the output directory::

    manifest.json              what the sweep is (the spec's identity, N, chunk size)
    chunks/chunk_000000.npz    the rows of scenarios [0, C): one array per column
    chunks/chunk_000001.npz    ...

Why NPZ and not Parquet: the results are a fixed set of numeric columns (and two short
string columns) that numpy reads and writes without a dependency; a chunk file is
written to a temporary name and renamed into place (:func:`~delta_ctrl.fileio.atomic_write`),
so a chunk is either complete or absent, and "appending" is adding a file. Parquet
would bring pandas and pyarrow (tens of MB) for a format whose only gain here,
reading by other tools, is one ``pandas.DataFrame(load(...))`` away. Reading uses
``allow_pickle=False``: a results file cannot execute code.

Resuming reads the manifest, refuses a directory made by another sweep (another
spec, N or chunk size, naming what differs), removes temporary files a killed run
left, and reports which chunks are complete; only the others are computed again.
Loading checks that every scenario of the finished chunks occurs exactly once.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..fileio import atomic_write

__all__ = ["SweepStore", "MANIFEST", "FORMAT_VERSION"]

MANIFEST = "manifest.json"
#: Bumped when the columns change: an older directory is then not resumed.
FORMAT_VERSION = 1
_CHUNK_RE = re.compile(r"^chunk_(\d{6})\.npz$")


class SweepStore:
    """The output directory of one sweep.

    Parameters
    ----------
    root : str or Path
        The directory (created, with its parent, if missing).
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.chunks = self.root / "chunks"

    # ------------------------------------------------------------ set-up
    def open(self, meta: dict[str, Any], *, resume: bool) -> list[int]:
        """Create the directory, or resume it; return the chunks already complete.

        Parameters
        ----------
        meta : dict
            The manifest: ``identity``, ``n``, ``chunk`` and the spec (JSON data).
        resume : bool
            Continue a directory this sweep started; without it an existing sweep
            directory is an error (nothing is overwritten).

        Returns
        -------
        list of int
            The indices of complete chunks (empty for a new sweep).

        Raises
        ------
        ConfigError
            If the directory holds another sweep, or results exist and ``resume`` is False,
            or ``resume`` is asked of a directory without a manifest.
        """
        manifest = self.root / MANIFEST
        meta = {"format": FORMAT_VERSION, **meta}
        if manifest.exists():
            if not resume:
                raise ConfigError(f"{self.root} already holds a sweep: pass --resume to continue it, "
                                  "or choose another --out")
            try:
                old = json.loads(manifest.read_text())
            except (OSError, ValueError) as exc:
                raise ConfigError(f"{manifest}: unreadable manifest ({exc})") from None
            for key in ("format", "identity", "n", "chunk"):
                if old.get(key) != meta.get(key):
                    raise ConfigError(f"{self.root}: cannot resume: its sweep has {key} = {old.get(key)!r}, "
                                      f"this one {meta.get(key)!r}")
            for leftover in self.chunks.glob(".*.tmp"):
                leftover.unlink(missing_ok=True)
            return self.done()
        if resume:
            raise ConfigError(f"{self.root}: nothing to resume (no {MANIFEST})")
        if self.root.exists() and any(self.root.iterdir()):
            raise ConfigError(f"{self.root} exists and is not empty: choose another --out")
        self.chunks.mkdir(parents=True, exist_ok=True)
        atomic_write(manifest, lambda fh: json.dump(meta, fh, indent=2, sort_keys=True))
        return []

    def done(self) -> list[int]:
        """The indices of complete chunk files, sorted.

        Returns
        -------
        list[int]
            Chunk indices, increasing.
        """
        if not self.chunks.is_dir():
            return []
        return sorted(int(m.group(1)) for p in self.chunks.iterdir() if (m := _CHUNK_RE.match(p.name)))

    def manifest(self) -> dict[str, Any]:
        """The manifest's content.

        Returns
        -------
        dict[str, Any]
            The spec's identity and settings the directory was created for.
        """
        return json.loads((self.root / MANIFEST).read_text())

    # ------------------------------------------------------------ chunks
    def path(self, k: int) -> Path:
        """The file of chunk ``k``.

        Parameters
        ----------
        k : int
            The chunk index, from 0.

        Returns
        -------
        Path
            Inside the results directory.
        """
        return self.chunks / f"chunk_{k:06d}.npz"

    def write(self, k: int, columns: dict[str, NDArray[Any]]) -> Path:
        """Write chunk ``k`` atomically (a temporary file renamed into place).

        Parameters
        ----------
        k : int
            The chunk index, from 0.
        columns : dict[str, ndarray]
            Column name to values, one row per (scenario, case, controller).

        Returns
        -------
        Path
            The chunk's file.
        """
        return atomic_write(self.path(k), lambda fh: np.savez(fh, **columns), binary=True)

    def read(self, k: int) -> dict[str, NDArray[Any]]:
        """The columns of chunk ``k``.

        Parameters
        ----------
        k : int
            The chunk index, from 0.

        Returns
        -------
        dict[str, ndarray]
            Column name to values.
        """
        with np.load(self.path(k), allow_pickle=False) as z:
            return {name: z[name] for name in z.files}

    def load(self) -> dict[str, NDArray[Any]]:
        """Every complete chunk's rows, concatenated in chunk order.

        Returns
        -------
        dict[str, ndarray]
            Column name to values; an empty dict when no chunk is done.

        Raises
        ------
        ConfigError
            If the chunks disagree on their columns or a (scenario, case, controller)
            row occurs twice.
        """
        parts = [self.read(k) for k in self.done()]
        if not parts:
            return {}
        names = list(parts[0])
        for k, p in zip(self.done(), parts):
            if list(p) != names:
                raise ConfigError(f"{self.path(k)}: columns differ from the first chunk's")
        table = {n: np.concatenate([p[n] for p in parts]) for n in names}
        key = np.rec.fromarrays([table["scenario"], table["case"], table["controller"]])
        if len(np.unique(key)) != len(key):
            raise ConfigError(f"{self.root}: a scenario occurs more than once")
        return table

