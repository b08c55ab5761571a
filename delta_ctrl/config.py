"""Reading settings from TOML into frozen dataclasses, range checks, and limits of work.

One place for what every settings file of the workbench needs: the robot, the gains,
the workspace, the mismatch model, the cases. A file is rejected, naming the key and
the file, when it is not a regular file under :data:`MAX_INPUT_BYTES` (a FIFO or
``/dev/zero`` is never opened for a blocking read), when it is not UTF-8 or not valid
TOML, when it has a key the dataclass does not know, when a required key is missing,
or when a value has the wrong type. Range checks belong to each dataclass's
``__post_init__`` (with :func:`check_range`, whose message states the range), so they
also guard direct construction.

Limits of work (:class:`WorkLimits`) bound what one call may cost: Sobol samples per
bound, ensemble realisations, samples of one trajectory, wall time of one solve.
Code that is about to start such work calls :func:`check_work` with its estimate; the
:class:`~delta_ctrl.errors.LimitError` names the limit and the option that raises it
(the CLI's ``--max-*`` options, or :func:`use_work_limits` from Python).
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
import numbers
import os
import stat
import tomllib
import types
import typing
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Self, TypeVar

from .errors import ConfigError, DeltaCtrlError, LimitError

T = TypeVar("T")


class Record:
    """Mixin of the package's frozen dataclasses (robot, gains, mismatch, workspace, settings, ...):
    a validated copy with :meth:`replace` and a plain dict with :meth:`as_dict`."""

    __slots__ = ()

    def replace(self, **changes: Any) -> Self:
        """A copy with some fields changed, validated again by the class's ``__post_init__``.

        Parameters
        ----------
        **changes : Any
            Fields of the dataclass and their new values (in the fields' SI units).

        Returns
        -------
        Self
            A new instance of the same class; ``self`` is unchanged.

        Raises
        ------
        ConfigError
            If a new value is out of its range (the class's own checks).
        TypeError
            If a name is not a field.
        """
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """The fields as a plain dict in declaration order (nested dataclasses as dicts too).

        Returns
        -------
        dict[str, Any]
            Field name to value, ready for JSON and TOML.
        """
        return dataclasses.asdict(self)  # type: ignore[call-overload]

__all__ = [
    "Record",
    "error_prefix",
    "read_toml",
    "read_text",
    "MAX_INPUT_BYTES",
    "check_range",
    "check_ranges",
    "WorkLimits",
    "work_limits",
    "use_work_limits",
    "check_work",
    "check_count",
    "LIMIT_OPTIONS",
    "as_array",
    "from_mapping",
    "load_dataclass",
    "check_positive",
    "check_finite",
    "check_number_fields",
]


#: Largest settings file read [bytes]: a TOML file of the workbench is a few kB.
MAX_INPUT_BYTES: int = 1 << 20


def read_text(path: str | Path, *, max_bytes: int = MAX_INPUT_BYTES) -> str:
    """Read a small UTF-8 text file, refusing anything but a regular file.

    The file is opened without blocking and checked with ``fstat`` before any read, so
    a FIFO, a device (``/dev/zero``) or a directory is rejected at once.

    Parameters
    ----------
    path : str or Path
        The file.
    max_bytes : int, optional
        Largest size accepted.

    Returns
    -------
    str
        The decoded text.

    Raises
    ------
    ConfigError
        If the file does not exist, is not a regular file, is larger than
        ``max_bytes``, cannot be read, or is not UTF-8 (naming the byte offset).
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a TOML file") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{p}: cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise ConfigError(f"{p}: is a directory, not a TOML file")
        if not stat.S_ISREG(st.st_mode):
            raise ConfigError(f"{p}: not a regular file (a pipe, socket or device is not read)")
        if st.st_size > max_bytes:
            raise ConfigError(f"{p}: {st.st_size} bytes, larger than the {max_bytes}-byte limit of a settings file")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "rb", closefd=True) as fh:
            fd = -1
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ConfigError(f"{p}: cannot be read: {exc.strerror or exc}") from None
    finally:
        if fd >= 0:
            os.close(fd)
    if len(data) > max_bytes:
        raise ConfigError(f"{p}: larger than the {max_bytes}-byte limit of a settings file")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (invalid byte 0x{data[exc.start]:02x} at offset {exc.start})") from None


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file (a regular UTF-8 file under :data:`MAX_INPUT_BYTES`).

    Parameters
    ----------
    path : str or Path
        The file.

    Returns
    -------
    dict
        The parsed document.

    Raises
    ------
    ConfigError
        As :func:`read_text`, and if the text is not valid TOML.
    """
    text = read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{Path(path)}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{Path(path)}: not valid TOML: nested too deeply") from None


def _coerce(value: Any, typ: Any, key: str, source: str) -> Any:
    origin = typing.get_origin(typ)
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{source}: '{key}' must be a number, got {value!r}")
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: '{key}' must be an integer, got {value!r}")
        return value
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{source}: '{key}' must be true or false, got {value!r}")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{source}: '{key}' must be a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(typ)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{source}: '{key}' must be an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], key, source) for v in value)
        if len(value) != len(args):
            raise ConfigError(
                f"{source}: '{key}' must have {len(args)} entries, got {len(value)}"
            )
        return tuple(_coerce(v, a, key, source) for v, a in zip(value, args))
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(typ) if a is not type(None)]
        if value is None:
            return None
        return _coerce(value, args[0], key, source)
    return value


@contextmanager
def error_prefix(source: str) -> Iterator[None]:
    """Re-raise a :class:`ConfigError` of the block with ``source: `` in front, unless it has it.

    The one place where a loader's messages get the file (and table) they are about.

    Parameters
    ----------
    source : str
        What the block reads, e.g. ``"robot.toml [robot]"``.

    Yields
    ------
    None
        Inside the block, a ConfigError's message gains the prefix.
    """
    try:
        yield
    except ConfigError as exc:
        msg = str(exc)
        if msg.startswith(source.split(" [", 1)[0]):
            raise
        raise ConfigError(f"{source}: {msg}") from None


def from_mapping(
    cls: type[T], data: Mapping[str, Any], source: str, *, require_all: bool = False
) -> T:
    """Build dataclass ``cls`` from a mapping, strictly.

    Parameters
    ----------
    cls : type
        A dataclass whose fields are annotated with ``float``, ``int``, ``bool``,
        ``str`` or tuples of those.
    data : Mapping
        Key-value pairs, e.g. one table of a TOML file.
    source : str
        Where the data came from, for the error messages (a file name and table).
    require_all : bool, optional
        Require every field, also those with a default (a complete file).

    Returns
    -------
    cls
        The instance (its ``__post_init__`` runs the range checks).

    Raises
    ------
    ConfigError
        Naming the key, on an unknown key, a missing required key or a wrong type.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: expected a table of keys, got {data!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(
            f"{source}: unknown key '{unknown[0]}' (known keys: {', '.join(sorted(fields))})"
        )
    kwargs = {}
    for name, f in fields.items():
        if name not in data:
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            if required or require_all:
                raise ConfigError(f"{source}: missing key '{name}'")
            continue
        kwargs[name] = _coerce(data[name], hints[name], name, source)
    with error_prefix(source):  # the range checks of __post_init__ name the key, not the file
        return cls(**kwargs)


def load_dataclass(
    cls: type[T], path: str | Path, table: str | None = None, *, require_all: bool = False
) -> T:
    """Read dataclass ``cls`` from a TOML file, optionally from one of its tables.

    Parameters
    ----------
    cls : type
        The dataclass.
    path : str or Path
        The TOML file.
    table : str, optional
        Name of the table holding the fields; the whole document when omitted.
    require_all : bool, optional
        Require every field, also those with a default.

    Returns
    -------
    cls
        The instance.

    Raises
    ------
    ConfigError
        As :func:`read_toml` and :func:`from_mapping`; also when ``table`` is missing.
    """
    doc = read_toml(path)
    source = str(path)
    if table is not None:
        unknown = sorted(set(doc) - {table})
        if unknown:
            raise ConfigError(f"{source}: unknown table or key '{unknown[0]}' (expected [{table}])")
        if table not in doc:
            raise ConfigError(f"{source}: missing table [{table}]")
        doc = doc[table]
        source = f"{source} [{table}]"
    return from_mapping(cls, doc, source, require_all=require_all)


def check_finite(name: str, value: float) -> None:
    """Raise :class:`ConfigError` unless ``value`` is a finite number.

    Parameters
    ----------
    name : str
        The field's name, quoted in the message.
    value : float
        The value to check (a bool, string or None is not a number).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise ConfigError(f"'{name}' must be a number, got {value!r}")
    try:
        finite = math.isfinite(value)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"'{name}' must be a number, got {value!r}") from None
    if not finite:
        raise ConfigError(f"'{name}' must be finite, got {value!r}")


def check_positive(name: str, value: float, *, unit: str = "") -> None:
    """Raise :class:`ConfigError` unless ``value`` is finite and > 0, naming it.

    Parameters
    ----------
    name : str
        The field's name, quoted in the message.
    value : float
        The value to check.
    unit : str, optional
        SI unit printed after the value in the message.
    """
    check_finite(name, value)
    if not value > 0:
        u = f" {unit}" if unit else ""
        raise ConfigError(f"'{name}' must be > 0, got {value!r}{u}")


def check_number_fields(obj: Any, names: Any = None) -> None:
    """Raise :class:`ConfigError` unless every (named) field of dataclass ``obj`` is a finite number.

    Parameters
    ----------
    obj : dataclass instance
        The settings object, typically from its ``__post_init__``.
    names : iterable of str, optional
        The fields to check; all fields when omitted.
    """
    for name in names if names is not None else (f.name for f in dataclasses.fields(obj)):
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{name}' must be a number, got {value!r}")
        check_finite(name, value)


def _fmt_bound(v: float) -> str:
    return "inf" if math.isinf(v) else f"{v:g}"


def check_range(name: str, value: float, lo: float, hi: float, *, unit: str = "",
                lo_open: bool = False, hi_open: bool = False, where: str = "") -> None:
    """Raise :class:`ConfigError` unless ``value`` is a finite number in the interval; the message states it.

    Parameters
    ----------
    name : str
        The key, quoted in the message.
    value : float
        The value.
    lo, hi : float
        The interval's ends.
    unit : str, optional
        The unit, printed after the interval.
    lo_open, hi_open : bool, optional
        Exclude the end.
    where : str, optional
        A prefix naming the object (e.g. ``"plant 'lab': "``).

    Raises
    ------
    ConfigError
        Naming the key, the value and the interval.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}'{name}' must be a number, got {value!r}")
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and (value < hi if hi_open else value <= hi)
    if not ok:
        interval = ("(" if lo_open else "[") + _fmt_bound(lo) + ", " + _fmt_bound(hi) + (")" if hi_open else "]")
        u = f" {unit}" if unit else ""
        raise ConfigError(f"{where}'{name}' must be in {interval}{u}, got {value!r}")


def check_ranges(obj: Any, ranges: Mapping[str, tuple[float, float, str]], *, where: str = "") -> None:
    """Apply :func:`check_range` to fields of ``obj``: ``ranges[name] = (lo, hi, unit)``, both ends closed.

    Parameters
    ----------
    obj : dataclass instance
        The settings object.
    ranges : mapping
        Field name to (low, high, unit).
    where : str, optional
        A prefix naming the object in the message.

    Raises
    ------
    ConfigError
        For the first field out of its range.
    """
    for name, (lo, hi, unit) in ranges.items():
        check_range(name, getattr(obj, name), lo, hi, unit=unit, where=where)


def as_array(value: Any, name: str, shape: tuple[int | None, ...], *, max_abs: float = math.inf,
             unit: str = "", min_rows: int = 1, error: type[DeltaCtrlError] = ConfigError) -> Any:
    """An array-like argument as a finite float array of the given shape, or a named error.

    Parameters
    ----------
    value : array_like
        The argument.
    name : str
        Its name in the message.
    shape : tuple of int or None
        The expected shape; None matches any length (e.g. ``(None, 3)`` for points).
    max_abs : float, optional
        Largest magnitude of an entry (the range is stated in the message).
    unit : str, optional
        Unit of the entries, for the message.
    min_rows : int, optional
        Smallest length of the first axis when it is free.
    error : type, optional
        The :class:`~delta_ctrl.errors.DeltaCtrlError` subclass raised (default ConfigError).

    Returns
    -------
    ndarray
        A float array (a copy when conversion was needed).

    Raises
    ------
    ConfigError
        (or ``error``) naming the argument: not numbers, wrong shape, too few rows, not
        finite, or out of range.
    """
    import numpy as np  # noqa: PLC0415 - config stays importable without numpy for the CLI's start

    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise error(f"'{name}' must be an array of numbers, got {type(value).__name__}") from None
    want = "(" + ", ".join("n" if d is None else str(d) for d in shape) + ("," if len(shape) == 1 else "") + ")"
    if arr.ndim != len(shape) or any(d is not None and d != k for d, k in zip(shape, arr.shape)):
        raise error(f"'{name}' must have shape {want}, got {arr.shape}")
    if shape and shape[0] is None and arr.shape[0] < min_rows:
        raise error(f"'{name}' needs at least {min_rows} row(s), got {arr.shape[0]}")
    finite = np.isfinite(arr)
    u = f" {unit}" if unit else ""
    if not finite.all():
        idx = tuple(int(i) for i in np.argwhere(~finite)[0])
        raise error(f"{_where(arr, idx, name)} is not finite")
    if math.isfinite(max_abs) and arr.size and float(np.max(np.abs(arr))) > max_abs:
        idx = tuple(int(i) for i in np.unravel_index(int(np.argmax(np.abs(arr))), arr.shape))
        raise error(f"{_where(arr, idx, name)} is outside [-{max_abs:g}, {max_abs:g}]{u}")
    return arr


def _where(arr: Any, idx: tuple[int, ...], name: str) -> str:
    """``point i: name = (a, b, c)`` for a row of points, else ``name[i] = v``."""
    if arr.ndim == 2:
        row = ", ".join(f"{float(v):g}" for v in arr[idx[0]])
        return f"point {idx[0]}: {name} = ({row})"
    if arr.ndim == 1 and arr.size <= 6:
        return f"{name} = (" + ", ".join(f"{float(v):g}" for v in arr) + ")"
    return f"{name}{list(idx)} = {float(arr[idx]):g}" if idx else f"{name} = {float(arr):g}"


# ---------------------------------------------------------------- limits of work

@dataclasses.dataclass(frozen=True)
class WorkLimits:
    """Limits of the work one call may start; each has a CLI option that raises it (:data:`LIMIT_OPTIONS`)."""

    samples: int = 10**8
    """Sobol samples per bound (``--samples`` of bounds/certify/report); 1e8 takes minutes."""
    ensemble: int = 10**4
    """Encoder-offset realisations per controller (``--ensemble``)."""
    trajectory_samples: int = 2 * 10**6
    """Samples of one trajectory (duration / dt): 2e6 at 1 ms is 33 minutes of motion."""
    solver_seconds: float = 120.0
    """Wall time of one IPOPT solve of a time law (optimal-jerk) [s]."""
    memory_bytes: float = 4e9
    """Estimated memory of one batch of work (samples, realisations) [bytes]."""


#: The CLI option that raises each limit.
LIMIT_OPTIONS: dict[str, str] = {
    "samples": "--max-samples",
    "ensemble": "--max-ensemble",
    "trajectory_samples": "--max-trajectory-samples",
    "solver_seconds": "--max-solver-time",
    "memory_bytes": "--max-memory",
}

_LIMIT_UNITS: dict[str, str] = {
    "samples": "samples per bound",
    "ensemble": "realisations per controller",
    "trajectory_samples": "trajectory samples",
    "solver_seconds": "s of solver time",
    "memory_bytes": "bytes of memory",
}

_LIMITS: contextvars.ContextVar[WorkLimits] = contextvars.ContextVar("delta_ctrl_work_limits", default=WorkLimits())


def work_limits() -> WorkLimits:
    """The limits in force (the defaults of :class:`WorkLimits` unless :func:`use_work_limits` changed them).

    Returns
    -------
    WorkLimits
        The limits of the current context (a ``contextvars`` value: threads and tasks keep their own).
    """
    return _LIMITS.get()


@contextlib.contextmanager
def use_work_limits(**changes: float) -> Iterator[WorkLimits]:
    """Raise (or lower) limits of work inside a ``with`` block.

    Parameters
    ----------
    **changes : float
        Fields of :class:`WorkLimits`, each > 0.

    Yields
    ------
    WorkLimits
        The limits in force inside the block.

    Raises
    ------
    ConfigError
        On an unknown field or a value that is not a number > 0.
    """
    for k, v in changes.items():
        if k not in LIMIT_OPTIONS:
            raise ConfigError(f"unknown limit {k!r} (known: {', '.join(LIMIT_OPTIONS)})")
        check_range(k, v, 0.0, math.inf, lo_open=True, hi_open=False)
    token = _LIMITS.set(dataclasses.replace(_LIMITS.get(), **changes))
    try:
        yield _LIMITS.get()
    finally:
        _LIMITS.reset(token)


def check_count(value: int, limit: str, *, invalid: str, what: str) -> int:
    """Check a count of work units (samples, realisations): an integer >= 1 within limit ``limit``.

    Parameters
    ----------
    value : int
        The count (a bool is not a count).
    limit : str
        The field of :class:`WorkLimits` that caps it (``"samples"``, ``"ensemble"``).
    invalid : str
        The :class:`ConfigError` message for a value that is not an integer >= 1, before
        ``", got <value>"``.
    what : str
        What the count asks for, in the :class:`LimitError` message: a format string of the
        value, e.g. ``"{:.3g} Sobol samples per bound"``.

    Returns
    -------
    int
        ``value`` as a Python int.

    Raises
    ------
    ConfigError
        If ``value`` is not an integer >= 1.
    LimitError
        If it exceeds the limit.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:  # numpy's ints too
        raise ConfigError(f"{invalid}, got {value!r}")
    check_work(limit, value, what.format(value))
    return int(value)


def check_work(limit: str, requested: float, what: str, *, estimate: str = "") -> None:
    """Raise :class:`LimitError` when ``requested`` exceeds limit ``limit`` of :func:`work_limits`.

    Parameters
    ----------
    limit : str
        A field of :class:`WorkLimits`.
    requested : float
        The estimate of the work (same unit as the limit).
    what : str
        What is requested, e.g. ``"--ensemble 100000000"``.
    estimate : str, optional
        How the estimate was made, added to the message.

    Raises
    ------
    LimitError
        Naming the limit and the option that raises it.
    """
    cap = getattr(work_limits(), limit)
    if not (requested <= cap):  # also catches NaN
        how = f" ({estimate})" if estimate else ""
        raise LimitError(f"{what}{how} exceeds the limit of {cap:g} {_LIMIT_UNITS[limit]}; "
                         f"{LIMIT_OPTIONS[limit]} raises it (Python: config.use_work_limits({limit}=...))")
