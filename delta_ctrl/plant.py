"""The simulated robot: the model plus a named mismatch and sensor preset.

The plant integrates the paper's eq. (1), ``M(q) qdd + C(q, qd) qd + G(q) + w(t) = tau``,
for a *true* robot that differs from the controller's nominal model (eq. (2)) by the
preset's payload and mass errors, with joint friction, torque saturation, an encoder,
a velocity estimate and a computation delay on the way:

- friction (joint side): ``tau_f = b qd + f_c tanh(qd / v_s)`` (viscous, smoothed Coulomb);
- saturation: the applied torque is clipped to +-tau_max;
- encoder: ``q_m = Delta round(q / Delta)``, ``Delta = 2 pi / counts`` (counts per joint
  revolution, i.e. motor counts times the gear ratio);
- velocity: the difference of successive q_m over the sample time, through a
  first-order low-pass filter of cut-off f_c, ``v_k = a v_(k-1) + (1 - a) (q_m,k - q_m,k-1) / T``
  with ``a = exp(-2 pi f_c T)``;
- delay: the torque computed at sample k is applied from sample k + 1 on;
- disturbance: ``w_i(t) = A sin(2 pi f t + 2 pi (i - 1) / 3)``, optional.

Presets live in ``delta_ctrl/configs/plant_<name>.toml``: ``nominal`` (the plant is the
model, ideal sensors, no delay, no saturation) and ``lab`` (a small belt-driven Delta
as in the paper's experiments; every value is documented in the file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from typing import Any, Union

import casadi as ca

from .config import check_number_fields, check_range, check_ranges, load_dataclass
from .errors import ConfigError
from .params import MASS_FIELDS, DeltaParams

Expr = Union[ca.SX, ca.MX, ca.DM, float]

__all__ = [
    "PlantSpec", "load_plant", "PLANT_PRESETS", "plant_file", "STRUCTURE_FIELDS",
    "friction_torque", "encoder_reading", "filter_coefficient",
]

#: The shipped presets.
PLANT_PRESETS: tuple[str, ...] = ("nominal", "lab")

#: The properties of a plant that decide the *structure* of the simulated closed loop
#: (what is compiled); every other quantity of a plant is a number fed in at run time
#: (:meth:`delta_ctrl.simulate.Simulator.plant_vector`).
STRUCTURE_FIELDS: tuple[str, ...] = ("saturate", "delay_samples", "ideal_sensors", "quantised")


def friction_torque(qd: Expr, viscous: Expr, coulomb: Expr, smoothing: Expr) -> Expr:
    """Joint friction torque [N m] opposing the motion: ``b qd + f_c tanh(qd / v_s)``.

    Parameters
    ----------
    qd : Expr
        Joint rates [rad/s].
    viscous : Expr
        b [N m s/rad].
    coulomb : Expr
        f_c [N m].
    smoothing : Expr
        v_s [rad/s] of the tanh (the Coulomb term's width).

    Returns
    -------
    Expr
        The torque [N m], the shape of ``qd``.
    """
    return viscous * qd + coulomb * ca.tanh(qd / smoothing)


def encoder_reading(q: Expr, offset: Expr, resolution: Expr) -> Expr:
    """The reading of an encoder of ``resolution`` Delta [rad]: ``Delta round((q - o) / Delta) + o``.

    Parameters
    ----------
    q : Expr
        True joint angles [rad].
    offset : Expr
        o, where the counts lie [rad].
    resolution : Expr
        Delta, one count [rad].

    Returns
    -------
    Expr
        The reading [rad], the shape of ``q``.
    """
    return resolution * ca.floor((q - offset) / resolution + 0.5) + offset


def filter_coefficient(cutoff_hz: float, dt: float) -> float:
    """a = exp(-2 pi f_c T) of the velocity filter (0 without filter: the plain difference).

    Parameters
    ----------
    cutoff_hz : float
        f_c [Hz]; 0 for no filter.
    dt : float
        Sampling period [s].

    Returns
    -------
    float
        a in [0, 1).
    """
    return math.exp(-2.0 * math.pi * cutoff_hz * dt) if cutoff_hz > 0 else 0.0


#: The relative mass errors of a preset, one per mass of :data:`~delta_ctrl.params.MASS_FIELDS`.
_ERROR_FIELDS: tuple[str, ...] = tuple(f"{name}_error" for name in MASS_FIELDS)


#: Physically meaningful range of the plant's non-negative fields, (low, high, unit), ends included.
RANGES: dict[str, tuple[float, float, str]] = {
    "payload_mass": (0.0, 1e3, "kg"),
    "viscous_friction": (0.0, 1e3, "N m s/rad"),
    "coulomb_friction": (0.0, 1e4, "N m"),
    "velocity_filter_hz": (0.0, 1e5, "Hz"),
    "disturbance_amplitude": (0.0, 1e5, "N m"),
    "disturbance_frequency": (0.0, 1e4, "Hz"),
    "encoder_counts": (0, 2**31, "counts/rev"),
}


@dataclass(frozen=True)
class PlantSpec:
    """One simulated robot: mismatch against the nominal model, and the sensor chain.

    Validation raises :class:`~delta_ctrl.errors.ConfigError` naming the field and its
    range: relative errors in (-1, 10], friction, payload, counts, cut-off and
    disturbance within :data:`RANGES`, a delay of 0 or 1 sample.
    """

    name: str
    """Preset name, printed in reports."""
    description: str = ""
    """One line on what the preset stands for."""
    payload_mass: float = 0.0
    """[kg] payload on the plate that the nominal model does not know."""
    plate_mass_error: float = 0.0
    """[-] relative error of the true plate mass against the model's."""
    upper_arm_mass_error: float = 0.0
    """[-] relative error of the true upper-arm mass."""
    forearm_mass_error: float = 0.0
    """[-] relative error of the true forearm mass."""
    elbow_mass_error: float = 0.0
    """[-] relative error of the true elbow mass."""
    motor_inertia_error: float = 0.0
    """[-] relative error of the true rotor inertia."""
    viscous_friction: float = 0.0
    """b [N m s/rad] joint-side viscous friction."""
    coulomb_friction: float = 0.0
    """f_c [N m] joint-side Coulomb friction."""
    friction_smoothing: float = 0.05
    """v_s [rad/s] velocity scale of the smoothed Coulomb term tanh(qd / v_s)."""
    saturate: bool = False
    """Clip the applied torque to the robot's ``torque_limit``."""
    encoder_counts: int = 0
    """Counts per joint revolution of the encoder; 0 for exact position measurement."""
    velocity_filter_hz: float = 0.0
    """f_c [Hz] of the velocity filter; 0 measures the true velocity (ideal sensor)."""
    delay_samples: int = 0
    """Computation delay, 0 or 1 sample."""
    disturbance_amplitude: float = 0.0
    """A [N m] of the external disturbance w(t)."""
    disturbance_frequency: float = 0.0
    """f [Hz] of the external disturbance w(t)."""

    def __post_init__(self) -> None:
        for f in ("name", "description"):
            if not isinstance(getattr(self, f), str):
                raise ConfigError(f"plant: '{f}' must be a string, got {getattr(self, f)!r}")
        if not isinstance(self.saturate, bool):
            raise ConfigError(f"plant '{self.name}': 'saturate' must be true or false, got {self.saturate!r}")
        check_number_fields(self, [*_ERROR_FIELDS,
            "payload_mass", "viscous_friction", "coulomb_friction", "friction_smoothing",
            "velocity_filter_hz", "disturbance_amplitude", "disturbance_frequency",
        ])
        where = f"plant '{self.name}': "
        for f in _ERROR_FIELDS:
            check_range(f, getattr(self, f), -1.0, 10.0, unit="(relative)", lo_open=True, where=where)
        check_ranges(self, RANGES, where=where)
        check_range("friction_smoothing", self.friction_smoothing, 0.0, 1e3, unit="rad/s", lo_open=True, where=where)
        if isinstance(self.encoder_counts, bool) or not isinstance(self.encoder_counts, int):
            raise ConfigError(f"{where}'encoder_counts' must be an integer, got {self.encoder_counts!r}")
        if self.delay_samples not in (0, 1) or isinstance(self.delay_samples, bool):
            raise ConfigError(f"{where}'delay_samples' must be 0 or 1, got {self.delay_samples!r}")

    @property
    def ideal_sensors(self) -> bool:
        """True when q and qd are measured exactly."""
        return self.encoder_counts == 0 and self.velocity_filter_hz == 0

    @property
    def quantised(self) -> bool:
        """True when the encoder rounds q to counts (``encoder_counts > 0``)."""
        return self.encoder_counts > 0

    def structure(self) -> dict[str, Any]:
        """The values of :data:`STRUCTURE_FIELDS`: what a compiled closed loop is specific to.

        Returns
        -------
        dict[str, Any]
            Field name to value: quantised or not, ideal sensors, delay, saturation, ...
        """
        return {name: getattr(self, name) for name in STRUCTURE_FIELDS}

    def true_params(self, nominal: DeltaParams) -> DeltaParams:
        """The true robot: ``nominal`` with the preset's payload and mass errors.

        Parameters
        ----------
        nominal : DeltaParams
            The robot file's (nominal) robot.

        Returns
        -------
        DeltaParams
            The robot the plant simulates.
        """
        return nominal.perturbed({name: getattr(self, f"{name}_error") for name in MASS_FIELDS}, self.payload_mass)

    def friction(self, qd: ca.SX) -> ca.SX:
        """Joint friction torque [N m] opposing the motion: ``b qd + f_c tanh(qd / v_s)``.

        Parameters
        ----------
        qd : casadi.SX
            Joint rates [rad/s].

        Returns
        -------
        casadi.SX
            The friction torque [N m], the shape of ``qd``.
        """
        return friction_torque(qd, self.viscous_friction, self.coulomb_friction, self.friction_smoothing)

    @property
    def encoder_resolution(self) -> float:
        """Delta [rad]: one encoder count (0 for exact measurement)."""
        return 2.0 * math.pi / self.encoder_counts if self.encoder_counts else 0.0

    def measure(self, q: ca.SX, offset: ca.SX | float = 0.0) -> ca.SX:
        """The encoder reading of q [rad]: exact, or rounded to the nearest count.

        ``offset`` [rad], in [0, Delta), is where the encoder's count boundaries lie
        relative to the joint's zero (arbitrary on a real robot; :meth:`Simulator.ensemble`
        draws it at random).

        Parameters
        ----------
        q : casadi.SX
            True joint angles [rad].
        offset : casadi.SX | float, optional
            Where the encoder's counts lie [rad].

        Returns
        -------
        casadi.SX
            The reading [rad], the shape of ``q``.
        """
        if self.encoder_counts == 0:
            return q
        return encoder_reading(q, offset, self.encoder_resolution)

    def filter_coefficient(self, dt: float) -> float:
        """a = exp(-2 pi f_c T) of the velocity filter (0 without filter: the plain difference).

        Parameters
        ----------
        dt : float
            Sampling period [s].

        Returns
        -------
        float
            a in [0, 1).
        """
        return filter_coefficient(self.velocity_filter_hz, dt)

    def disturbance(self, t: ca.SX | float) -> ca.SX:
        """w(t) [N m], one phase-shifted sine per joint.

        Parameters
        ----------
        t : casadi.SX | float
            Time [s] (a row of times gives a column per time).

        Returns
        -------
        casadi.SX
            w [N m], 3 rows.
        """
        w = 2.0 * math.pi * self.disturbance_frequency
        return self.disturbance_amplitude * ca.vertcat(
            *[ca.sin(w * t + 2.0 * math.pi * i / 3.0) for i in range(3)]
        )


def plant_file(name: str) -> Path:
    """The shipped TOML file of preset ``name``.

    Parameters
    ----------
    name : str
        A preset, ``"nominal"`` or ``"lab"``.

    Returns
    -------
    Path
        ``configs/plant_<name>.toml`` inside the package.
    """
    return Path(str(resources.files("delta_ctrl") / "configs" / f"plant_{name}.toml"))


def load_plant(name_or_path: str | Path) -> PlantSpec:
    """A plant preset by name (``"nominal"``, ``"lab"``) or from a TOML file with a ``[plant]`` table.

    Parameters
    ----------
    name_or_path : str | Path
        ``"nominal"``, ``"lab"`` or a plant file.

    Returns
    -------
    PlantSpec
        The validated plant.

    Raises
    ------
    ConfigError
        On an unknown preset name, a malformed file or a value out of range.
    """
    text = str(name_or_path)
    if text in PLANT_PRESETS:
        path = plant_file(text)
    elif text.endswith(".toml") or Path(text).exists():
        path = Path(text)
    else:
        raise ConfigError(f"unknown plant {text!r}: a preset ({', '.join(PLANT_PRESETS)}) or a TOML file")
    return load_dataclass(PlantSpec, path, table="plant")
