"""Robustness sweeps: Monte-Carlo over the robot's uncertainty, on local cores or a Dask cluster.

- :mod:`.scenarios`: scenario files (``configs/sweep_*.toml``) and reproducible sampling;
- :mod:`.runner`: chunks of scenarios through the one compiled closed loop, executors;
- :mod:`.storage`: per-chunk NPZ files and a manifest (resume, never a corrupt file);
- :mod:`.analysis`: quantiles with intervals, failure rates, paired differences,
  sensitivity, the certificate's margin of (15);
- :mod:`.plots`: the figures.
"""

from typing import TYPE_CHECKING, Any

from .runner import DEFAULT_CHUNK, ChunkTask, SweepRun, evaluate_chunk, run_sweep
from .scenarios import SWEEP_DEFAULT_FILE, Distribution, SweepSpec, load_scenarios, sweep_file
from .storage import SweepStore

if TYPE_CHECKING:  # pragma: no cover
    from .analysis import SweepAnalysis, analyse


def __getattr__(name: str) -> Any:
    """The analysis on first use: it imports scipy.stats (~1 s), which a sweep's worker
    processes (they import :mod:`.runner`, hence this package) never need."""
    if name in ("SweepAnalysis", "analyse"):
        from . import analysis

        return getattr(analysis, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "DEFAULT_CHUNK",
    "ChunkTask",
    "Distribution",
    "SWEEP_DEFAULT_FILE",
    "SweepAnalysis",
    "SweepRun",
    "SweepSpec",
    "SweepStore",
    "analyse",
    "evaluate_chunk",
    "load_scenarios",
    "run_sweep",
    "sweep_file",
]
