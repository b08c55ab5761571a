"""Scenario files of a robustness sweep and their reproducible sampling.

A scenario is one realisation of everything the nominal model does not know: the true
robot's payload and mass errors, its friction, the external disturbance, the sensor
chain, the gains actually in the drive, and where the encoder's count boundaries lie.
The set a realisation is drawn from is the mismatch behind ``d(t)`` of the paper's
eq. (3) (:class:`~delta_ctrl.mismatch.Mismatch`); a scenario file
(``delta_ctrl/configs/sweep_*.toml``) states a distribution per parameter:

``uniform``
    ``low`` and ``high``; left out, the range of the mismatch model (the mass errors
    ``+-error``, the payload ``[payload_min, payload_max]``, the friction coefficients
    ``[0, b]`` and ``[0, f_c]``, the disturbance amplitude ``[0, bound / sqrt(3/2)]``:
    the plant's three phase-shifted sines have the Euclidean norm ``A sqrt(3/2)`` at all
    times, so this is the amplitude that reaches the mismatch's bound).
``normal``
    ``mean`` and ``std`` (>= 0); left out, the centre of the mismatch range and a
    quarter of its width (the range is +-2 std). Truncated to the parameter's domain
    (e.g. friction >= 0) by the inverse-CDF method: exact, never clipped.
``fixed``
    ``value``; left out, the plant preset's value.

Parameters the file does not list keep the plant preset's value. ``gain_error`` is a
relative error drawn independently for each of the twelve gains (the same for every
controller of the scenario, so the comparison stays paired); the encoder offsets are
uniform in one count per joint (:meth:`~delta_ctrl.simulate.Simulator.encoder_offsets`),
always drawn for a quantising encoder.

Sampling is reproducible whatever runs it: parameter k of scenario i is the inverse CDF
of the i-th number of the uniform stream ``numpy.random.default_rng([seed, k])``, so
scenario i is the same for any N, chunk size or executor, and every scenario records all
its parameters (:meth:`SweepSpec.sample`). The structural fields of the plant
(saturation, delay in samples, ideal sensors or encoder and filter) are the same for
every scenario: one compiled closed loop serves the whole sweep, the continuous
quantities being run-time inputs; a distribution on a structural field is rejected.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.special import ndtr, ndtri

from ..config import Record, read_toml
from ..controllers import CONTROL_LAWS, DEFAULT_BOUNDARY_LAYER, SWITCHES
from ..errors import ConfigError
from ..gains import PAPER_GAINS_FILE, Gains, load_gains
from ..mismatch import Mismatch, load_mismatch
from ..plant import PLANT_PRESETS, PlantSpec, load_plant

__all__ = [
    "DISTRIBUTIONS",
    "PARAMETERS",
    "STRUCTURAL",
    "Distribution",
    "SweepSpec",
    "load_scenarios",
    "sweep_file",
    "SWEEP_DEFAULT_FILE",
    "GAIN_NAMES",
]

#: The distribution kinds of a scenario file.
DISTRIBUTIONS: tuple[str, ...] = ("uniform", "normal", "fixed")

#: Sampled parameters, in stream order (k of ``default_rng([seed, k])``), with their
#: domain (low, high, low_open) and unit.
PARAMETERS: dict[str, tuple[float, float, bool, str]] = {
    "payload_mass": (0.0, math.inf, False, "kg"),
    "plate_mass_error": (-1.0, math.inf, True, "-"),
    "upper_arm_mass_error": (-1.0, math.inf, True, "-"),
    "forearm_mass_error": (-1.0, math.inf, True, "-"),
    "elbow_mass_error": (-1.0, math.inf, True, "-"),
    "motor_inertia_error": (-1.0, math.inf, True, "-"),
    "viscous_friction": (0.0, math.inf, False, "N m s/rad"),
    "coulomb_friction": (0.0, math.inf, False, "N m"),
    "friction_smoothing": (0.0, math.inf, True, "rad/s"),
    "disturbance_amplitude": (0.0, math.inf, False, "N m"),
    "disturbance_frequency": (0.0, math.inf, False, "Hz"),
    "velocity_filter_hz": (0.0, math.inf, True, "Hz"),
    "gain_error": (-1.0, math.inf, True, "-"),
}

#: Plant fields that change the compiled closed loop's structure: one value per sweep.
STRUCTURAL: tuple[str, ...] = ("saturate", "delay_samples", "encoder_counts")

#: The gains, in the order of the ``gain_error_<name>`` columns.
GAIN_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(Gains))

_GAIN_STREAM = len(PARAMETERS)  # streams k, k+1, ... for the gains, then the encoder offsets
_OFFSET_STREAM = _GAIN_STREAM + len(GAIN_NAMES)

#: The shipped default scenario file.
SWEEP_DEFAULT_FILE: Path = Path(str(resources.files("delta_ctrl") / "configs" / "sweep_default.toml"))

_MISMATCH_FILES = {"default": "mismatch_default.toml", "lab": "mismatch_lab.toml"}


def sweep_file(name: str) -> Path:
    """The shipped scenario file ``configs/sweep_<name>.toml``.

    Parameters
    ----------
    name : str
        The file's name part, e.g. ``"default"``.

    Returns
    -------
    Path
        The file inside the package.
    """
    return Path(str(resources.files("delta_ctrl") / "configs" / f"sweep_{name}.toml"))


@dataclass(frozen=True)
class Distribution:
    """The distribution of one parameter: ``uniform(low, high)``, ``normal(mean, std)`` truncated
    to the parameter's domain, or ``fixed(value)``."""

    kind: str
    """``"uniform"``, ``"normal"`` or ``"fixed"``."""
    a: float
    """low, mean or the value."""
    b: float
    """high, std, or equal to ``a`` (fixed)."""
    domain: tuple[float, float] = (-math.inf, math.inf)
    """The parameter's domain, which a normal is truncated to."""

    def transform(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Values from uniform numbers ``u`` in [0, 1) (the inverse CDF).

        Parameters
        ----------
        u : ndarray
            Uniform numbers in [0, 1).

        Returns
        -------
        ndarray
            The parameter's values, one per entry of ``u``.
        """
        if self.kind == "fixed":
            return np.full(u.shape, self.a)
        if self.kind == "uniform":
            return self.a + (self.b - self.a) * u
        if self.b == 0.0:
            return np.full(u.shape, self.a)
        lo = ndtr((self.domain[0] - self.a) / self.b)
        hi = ndtr((self.domain[1] - self.a) / self.b)
        # keep clear of the open ends of the domain (a mass error of exactly -1)
        p = np.clip(lo + (hi - lo) * u, np.nextafter(lo, 1.0), np.nextafter(hi, 0.0))
        return self.a + self.b * ndtri(p)

    def as_dict(self) -> dict[str, Any]:
        """``{"distribution": kind, ...}`` as a scenario file writes it.

        Returns
        -------
        dict[str, Any]
            The kind and its parameters (``low``/``high``, ``mean``/``std``, ``values``, ...).
        """
        keys = {"uniform": ("low", "high"), "normal": ("mean", "std"), "fixed": ("value",)}[self.kind]
        return {"distribution": self.kind, **dict(zip(keys, (self.a, self.b)))}


@dataclass(frozen=True)
class SweepSpec(Record):
    """A robustness sweep: the nominal set-up and a distribution per uncertain parameter.

    Build it with :func:`load_scenarios`; :meth:`sample` draws scenarios.
    """

    seed: int
    """Seed of the scenario streams."""
    controllers: tuple[str, ...]
    """Laws compared in every scenario (paired: same plant, gains and offsets)."""
    cases: tuple[int, ...]
    """The paper's cases (1, 2) run in every scenario."""
    time_law: str
    """Time law of the references."""
    switch: str
    """Switching function of the SMC laws."""
    boundary_layer: float
    """phi of ``sat`` / ``tanh`` [rad/s]."""
    lead_in: float
    """Hold of the start point before the motion [s]."""
    plant: PlantSpec
    """The structure and the unsampled values of the plant."""
    mismatch: Mismatch
    """The mismatch model: default ranges, and the certificate's l_d."""
    gains: Gains
    """The nominal gains."""
    parameters: dict[str, Distribution] = field(default_factory=dict)
    """Distribution of every parameter in :data:`PARAMETERS` (listed or the plant's value)."""
    source: str = ""
    """The file it came from."""
    names: dict[str, str] = field(default_factory=dict)
    """The plant, mismatch and gains as the file names them."""

    @property
    def varied(self) -> tuple[str, ...]:
        """The parameters whose distribution is not fixed."""
        return tuple(k for k, d in self.parameters.items() if d.kind != "fixed")

    def identity(self) -> str:
        """A hash of everything that decides the results (resuming checks it).

        Returns
        -------
        str
            16 hexadecimal digits: the start of the SHA-256 of :meth:`as_dict` as sorted JSON.
        """
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def as_dict(self) -> dict[str, Any]:
        """The spec as plain data (JSON, the results' manifest).

        Returns
        -------
        dict[str, Any]
            Settings and every parameter's distribution.
        """
        return {
            "seed": self.seed, "controllers": list(self.controllers), "cases": list(self.cases),
            "time_law": self.time_law, "switch": self.switch, "boundary_layer": self.boundary_layer,
            "lead_in": self.lead_in, "plant": dataclasses.asdict(self.plant),
            "mismatch": self.mismatch.as_dict(), "gains": self.gains.as_dict(),
            "parameters": {k: d.as_dict() for k, d in self.parameters.items()},
        }

    def columns(self) -> tuple[str, ...]:
        """The names of a scenario's recorded parameters (the columns of :meth:`sample`).

        Returns
        -------
        tuple[str, ...]
            Column names, in a fixed order.
        """
        return (("scenario",) + tuple(p for p in PARAMETERS if p != "gain_error") + tuple(f"gain_error_{g}" for g in GAIN_NAMES)
                + ("encoder_offset_1", "encoder_offset_2", "encoder_offset_3"))

    def sample(self, start: int, stop: int) -> dict[str, NDArray[Any]]:
        """Scenarios ``start`` to ``stop - 1``: every recorded parameter, one column each.

        Parameters
        ----------
        start, stop : int
            The scenario indices [start, stop).

        Returns
        -------
        dict of ndarray
            ``scenario`` (the indices), the parameters of :data:`PARAMETERS`,
            ``gain_error_<gain>`` for each gain (the drawn relative error), and
            ``encoder_offset_1..3`` [rad].
        """
        if not 0 <= start <= stop:
            raise ConfigError(f"scenario range [{start}, {stop}) is invalid")
        out: dict[str, NDArray[Any]] = {"scenario": np.arange(start, stop, dtype=np.int64)}

        def stream(k: int) -> NDArray[np.float64]:
            return np.random.default_rng([self.seed, k]).random(stop)[start:]

        for k, (name, dist) in enumerate(self.parameters.items()):
            if name != "gain_error":  # drawn per gain below
                out[name] = dist.transform(stream(k)) if dist.kind != "fixed" else np.full(stop - start, dist.a)
        gain_dist = self.parameters["gain_error"]
        for j, g in enumerate(GAIN_NAMES):
            out[f"gain_error_{g}"] = gain_dist.transform(stream(_GAIN_STREAM + j))
        step = self.plant.encoder_resolution
        for j in range(3):
            out[f"encoder_offset_{j + 1}"] = step * stream(_OFFSET_STREAM + j)
        return out

    def scenario_plant(self, row: Mapping[str, Any]) -> PlantSpec:
        """The plant of one scenario (a row of :meth:`sample`).

        Parameters
        ----------
        row : Mapping[str, Any]
            Column name to the scenario's value.

        Returns
        -------
        PlantSpec
            The spec's plant with the scenario's parameters applied.
        """
        changes = {k: float(row[k]) for k in PARAMETERS if k != "gain_error"}
        return dataclasses.replace(self.plant, **changes)

    def scenario_gains(self, row: Mapping[str, Any]) -> Gains:
        """The gains of one scenario: each nominal gain times ``1 + gain_error_<gain>``.

        Parameters
        ----------
        row : Mapping[str, Any]
            Column name to the scenario's value.

        Returns
        -------
        Gains
            The perturbed gains (validated).

        Raises
        ------
        ConfigError
            If the errors invert ``kp_min <= kp_max`` or ``kd_min <= kd_max``.
        """
        g = self.gains.as_dict()
        try:
            return Gains(**{k: v * (1.0 + float(row[f"gain_error_{k}"])) for k, v in g.items()})
        except ConfigError as exc:
            raise ConfigError(f"scenario {int(row['scenario'])}: its gain errors give invalid gains ({exc}); "
                              "narrow 'gain_error'") from None


def _resolve(value: str, base: Path, presets: Mapping[str, Path], what: str) -> Path:
    if value in presets:
        return presets[value]
    p = Path(value)
    p = p if p.is_absolute() else base / p
    if not p.exists():
        raise ConfigError(f"{what} {value!r}: neither a preset ({', '.join(presets)}) nor a file")
    return p


def _number(table: Mapping[str, Any], key: str, where: str) -> float:
    v = table[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{where}: '{key}' must be a finite number, got {v!r}")
    return float(v)


def _default_range(name: str, mm: Mismatch, plant: PlantSpec) -> tuple[float, float] | None:
    """The mismatch model's range of parameter ``name``, or None if it has none."""
    if name == "payload_mass":
        return mm.payload_min, mm.payload_max
    if name.endswith("_mass_error") or name == "motor_inertia_error":
        e = getattr(mm, name)
        return -e, e
    if name in ("viscous_friction", "coulomb_friction"):
        return 0.0, getattr(mm, name)
    if name == "disturbance_amplitude":
        return 0.0, mm.disturbance_bound / math.sqrt(1.5)
    return None


def _distribution(name: str, table: Any, mm: Mismatch, plant: PlantSpec, where: str) -> Distribution:
    """Parse and check ``[parameters.<name>]``."""
    lo_dom, hi_dom, open_low, unit = PARAMETERS[name]
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where}: expected a table with 'distribution', got {table!r}")
    kind = table.get("distribution")
    if kind not in DISTRIBUTIONS:
        raise ConfigError(f"{where}: 'distribution' must be one of {', '.join(DISTRIBUTIONS)}, got {kind!r}")
    allowed = {"uniform": ("low", "high"), "normal": ("mean", "std"), "fixed": ("value",)}[kind]
    unknown = sorted(set(table) - {"distribution", *allowed})
    if unknown:
        raise ConfigError(f"{where}: unknown key '{unknown[0]}' for a {kind} distribution "
                          f"(known: {', '.join(allowed)})")
    given = {k: _number(table, k, where) for k in allowed if k in table}
    rng = _default_range(name, mm, plant)
    preset = 0.0 if name == "gain_error" else float(getattr(plant, name))
    if kind == "fixed":
        a = b = given.get("value", preset)
    elif set(allowed) - set(given) and rng is None:
        missing = [k for k in allowed if k not in given][0]
        raise ConfigError(f"{where}: '{missing}' is required: the mismatch model gives no range for '{name}'")
    elif kind == "uniform":
        a, b = given.get("low", rng[0] if rng else 0.0), given.get("high", rng[1] if rng else 0.0)
        if a > b:
            raise ConfigError(f"{where}: inverted range of '{name}': low = {a!r} > high = {b!r}")
    else:
        centre = 0.5 * (rng[0] + rng[1]) if rng else 0.0
        a, b = given.get("mean", centre), given.get("std", 0.25 * (rng[1] - rng[0]) if rng else 0.0)
        if b < 0:
            raise ConfigError(f"{where}: negative standard deviation of '{name}': std = {b!r}")
    # the values must lie in the domain (a normal's mean: it is truncated there)
    for v in ((a, b) if kind == "uniform" else (a,)):
        if (v <= lo_dom if open_low else v < lo_dom) or v > hi_dom:
            rel = ">" if open_low else ">="
            raise ConfigError(f"{where}: '{name}' must stay {rel} {lo_dom:g} {unit}, got {v!r}")
    return Distribution(kind, float(a), float(b), (lo_dom, hi_dom))


_SWEEP_KEYS = {"seed", "controllers", "cases", "time_law", "switch", "boundary_layer", "lead_in",
               "plant", "mismatch", "gains"}


def load_scenarios(path: str | Path) -> SweepSpec:
    """Read a scenario file: ``[sweep]`` settings and one ``[parameters.<name>]`` table per parameter.

    Parameters
    ----------
    path : str or Path
        The TOML file (see :data:`SWEEP_DEFAULT_FILE` for a commented example).

    Returns
    -------
    SweepSpec
        The validated specification.

    Raises
    ------
    ConfigError
        Naming the file and the problem: an unknown table, key or parameter, a distribution
        on a structural field, an inverted range, a negative standard deviation, a value
        outside a parameter's domain, an unknown controller, case, time law or switch.
    """
    from ..trajectory import TIME_LAWS

    path = Path(path)
    doc = read_toml(path)
    src = str(path)
    unknown = sorted(set(doc) - {"sweep", "parameters"})
    if unknown:
        raise ConfigError(f"{src}: unknown table '{unknown[0]}' (expected [sweep] and [parameters.*])")
    sw = doc.get("sweep", {})
    where = f"{src} [sweep]"
    if not isinstance(sw, Mapping):
        raise ConfigError(f"{where}: expected a table")
    bad = sorted(set(sw) - _SWEEP_KEYS)
    if bad:
        raise ConfigError(f"{where}: unknown key '{bad[0]}' (known keys: {', '.join(sorted(_SWEEP_KEYS))})")
    seed = sw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{where}: 'seed' must be an integer >= 0, got {seed!r}")
    controllers = tuple(sw.get("controllers", CONTROL_LAWS))
    for c in controllers:
        if c not in CONTROL_LAWS:
            raise ConfigError(f"{where}: unknown controller {c!r} (known: {', '.join(CONTROL_LAWS)})")
    if not controllers or len(set(controllers)) != len(controllers):
        raise ConfigError(f"{where}: 'controllers' must list distinct controllers, got {list(controllers)!r}")
    cases = tuple(sw.get("cases", (1, 2)))
    for c in cases:
        if c not in (1, 2) or isinstance(c, bool):
            raise ConfigError(f"{where}: unknown case {c!r} (the paper's cases are 1 and 2)")
    if not cases or len(set(cases)) != len(cases):
        raise ConfigError(f"{where}: 'cases' must list distinct cases, got {list(cases)!r}")
    time_law = sw.get("time_law", "paper")
    if time_law not in TIME_LAWS:
        raise ConfigError(f"{where}: unknown time_law {time_law!r} (known: {', '.join(TIME_LAWS)})")
    switch = sw.get("switch", "sign")
    if switch not in SWITCHES:
        raise ConfigError(f"{where}: unknown switch {switch!r} (known: {', '.join(SWITCHES)})")
    phi = _number(sw, "boundary_layer", where) if "boundary_layer" in sw else DEFAULT_BOUNDARY_LAYER
    if not phi > 0:
        raise ConfigError(f"{where}: 'boundary_layer' must be > 0, got {phi!r}")
    lead_in = _number(sw, "lead_in", where) if "lead_in" in sw else 8.0
    if lead_in < 0:
        raise ConfigError(f"{where}: 'lead_in' must be >= 0 s, got {lead_in!r}")
    base = path.parent
    names = {k: str(sw.get(k, d)) for k, d in (("plant", "lab"), ("mismatch", "lab"), ("gains", "paper"))}
    plant = load_plant(names["plant"] if names["plant"] in PLANT_PRESETS
                       else _resolve(names["plant"], base, {}, "plant"))
    mm = load_mismatch(_resolve(names["mismatch"], base, {
        k: Path(str(resources.files("delta_ctrl") / "configs" / v)) for k, v in _MISMATCH_FILES.items()}, "mismatch"))
    gains = load_gains(_resolve(names["gains"], base, {"paper": PAPER_GAINS_FILE}, "gains"))

    tables = doc.get("parameters", {})
    if not isinstance(tables, Mapping):
        raise ConfigError(f"{src} [parameters]: expected tables [parameters.<name>]")
    for name in tables:
        if name in STRUCTURAL or name == "saturate":
            raise ConfigError(f"{src} [parameters.{name}]: '{name}' is structural (one compiled loop per sweep): "
                              f"set it in the plant file, not as a distribution")
        if name not in PARAMETERS:
            raise ConfigError(f"{src}: unknown parameter '{name}' (known: {', '.join(PARAMETERS)})")
    if plant.ideal_sensors and "velocity_filter_hz" in tables:
        raise ConfigError(f"{src} [parameters.velocity_filter_hz]: plant '{plant.name}' has ideal sensors; "
                          "a velocity filter would change the loop's structure")
    params = {}
    for name in PARAMETERS:
        if name in tables:
            params[name] = _distribution(name, tables[name], mm, plant, f"{src} [parameters.{name}]")
        else:
            value = 0.0 if name == "gain_error" else float(getattr(plant, name))
            params[name] = Distribution("fixed", value, value, PARAMETERS[name][:2])
    return SweepSpec(seed=seed, controllers=controllers, cases=cases, time_law=time_law, switch=switch,
                     boundary_layer=phi, lead_in=lead_in, plant=plant, mismatch=mm, gains=gains,
                     parameters=params, source=src, names=names)
