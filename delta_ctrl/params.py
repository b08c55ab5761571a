"""Robot parameters: geometry and lumped masses of the Delta robot (paper, Table 1).

The paper's Table 1 gives the arm lengths and the masses; docs/conventions.md records how it
is read (the two length labels swapped) and the values the paper does not give (base
and plate radii, rotor inertia, peak torque). ``delta_ctrl/configs/paper_robot.toml``
holds every value with its source beside it.

The lumped masses and inertia of Codourey's model (the paper's ref. [13]) derived here
are used by :mod:`delta_ctrl.model`:

- ``m_nt = m_plate + m_payload + 3 (1 - share) m_forearm`` (travelling mass),
- ``I_b = L_A^2 (m_upper / 3 + m_elbow + share m_forearm) + I_motor r_g^2``
  (joint-side inertia of one arm about its motor axis).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from .config import Record, check_number_fields, check_ranges, load_dataclass
from .errors import ConfigError

__all__ = ["DeltaParams", "load_params", "PAPER_ROBOT_FILE", "INERTIAL_PARAMETERS", "MASS_FIELDS", "lumped_masses", "SYMBOLS",
           "LUMPED", "RANGES"]

#: The shipped robot file with the paper's values and their sources.
PAPER_ROBOT_FILE: Path = Path(str(resources.files("delta_ctrl") / "configs" / "paper_robot.toml"))

#: The lumped inertial parameters of Codourey's model, in the order of
#: :meth:`DeltaParams.inertial_vector`: the travelling mass m_nt [kg], the joint-side arm
#: inertia I_b [kg m^2] and the arm's gravity mass m_g = m_upper / 2 + m_elbow + share
#: m_forearm [kg] (the upper arm's centre of mass at L_A / 2, the elbow lump at L_A).
#: The dynamics M, C, G of :mod:`delta_ctrl.model` depend on the masses only through them.
INERTIAL_PARAMETERS: tuple[str, str, str] = ("travelling_mass", "arm_inertia", "arm_gravity_mass")

#: The masses a plant preset (:class:`~delta_ctrl.plant.PlantSpec`) and a mismatch model
#: (:class:`~delta_ctrl.mismatch.Mismatch`) perturb, each by a relative error named
#: ``<mass>_error``: see :meth:`DeltaParams.perturbed`, the one rule both use.
MASS_FIELDS: tuple[str, ...] = ("plate_mass", "upper_arm_mass", "forearm_mass", "elbow_mass", "motor_inertia")


def lumped_masses(
    plate: Any, payload: Any, upper_arm: Any, forearm: Any, elbow: Any, motor_inertia: Any,
    *, upper_arm_length: float, gear_ratio: float, share: float,
) -> tuple[Any, Any, Any]:
    """Codourey's lumped masses from the link masses: (m_nt, I_b, m_g).

    One definition for numbers and CasADi expressions alike (so that the masses can be
    run-time inputs of compiled functions):

    - ``m_nt = m_plate + m_payload + 3 (1 - share) m_forearm``,
    - ``I_b = L_A^2 (m_upper / 3 + m_elbow + share m_forearm) + I_motor r_g^2``,
    - ``m_g = m_upper / 2 + m_elbow + share m_forearm``.

    Parameters
    ----------
    plate, payload, upper_arm, forearm, elbow : float or casadi expression
        Masses [kg].
    motor_inertia : float or casadi expression
        Rotor inertia, motor side [kg m^2].
    upper_arm_length, gear_ratio, share : float
        L_A [m], r_g [-] and the forearm's elbow share [-] (geometry: not run-time).

    Returns
    -------
    tuple
        (m_nt [kg], I_b [kg m^2], m_g [kg]).
    """
    elbow_lumped = elbow + share * forearm
    m_nt = plate + payload + 3.0 * (1.0 - share) * forearm
    i_b = (upper_arm_length * upper_arm_length * (upper_arm / 3.0 + elbow + share * forearm)
           + motor_inertia * gear_ratio**2)
    return m_nt, i_b, 0.5 * upper_arm + elbow_lumped


_UNITS = {
    "base_radius": "m",
    "platform_radius": "m",
    "upper_arm_length": "m",
    "forearm_length": "m",
    "plate_mass": "kg",
    "upper_arm_mass": "kg",
    "forearm_mass": "kg",
    "elbow_mass": "kg",
    "motor_inertia": "kg m^2",
    "gear_ratio": "-",
    "payload_mass": "kg",
    "gravity": "m/s^2",
    "forearm_elbow_share": "-",
    "torque_limit": "N m",
}

#: Physically meaningful range of each field, (low, high, unit), both ends included: from a
#: desktop Delta of a few centimetres to an industrial one of a few metres, with margins. Values
#: outside overflow or lose all precision in the model (1e308 m, 1e-300 kg) and are rejected.
RANGES: dict[str, tuple[float, float, str]] = {
    "base_radius": (1e-3, 10.0, "m"),
    "platform_radius": (1e-3, 10.0, "m"),
    "upper_arm_length": (1e-3, 10.0, "m"),
    "forearm_length": (1e-3, 10.0, "m"),
    "plate_mass": (1e-6, 1e3, "kg"),
    "upper_arm_mass": (1e-6, 1e3, "kg"),
    "forearm_mass": (1e-6, 1e3, "kg"),
    "elbow_mass": (1e-6, 1e3, "kg"),
    "motor_inertia": (1e-12, 10.0, "kg m^2"),
    "gear_ratio": (1e-2, 1e3, "-"),
    "payload_mass": (0.0, 1e3, "kg"),
    "gravity": (1e-3, 100.0, "m/s^2"),
    "forearm_elbow_share": (0.0, 1.0, "-"),
    "torque_limit": (1e-6, 1e5, "N m"),
}


#: The symbol of each field in the formulas of :data:`LUMPED` (and the report).
SYMBOLS: dict[str, str] = {
    "base_radius": "R", "platform_radius": "r", "upper_arm_length": "L_A", "forearm_length": "L_B",
    "plate_mass": "m_n", "upper_arm_mass": "m_br", "forearm_mass": "m_fb", "elbow_mass": "m_c",
    "motor_inertia": "I_m", "gear_ratio": "r_g", "payload_mass": "m_p", "gravity": "g",
    "forearm_elbow_share": "share", "torque_limit": "tau_max",
}

#: The lumped quantities of Codourey's model: property name to (title, unit, formula in the
#: symbols of :data:`SYMBOLS`). The properties of :class:`DeltaParams` below compute them; a
#: test evaluates each formula on the fields and compares, so that the text cannot drift.
LUMPED: dict[str, tuple[str, str, str]] = {
    "travelling_mass": ("m_nt, travelling mass", "kg", "m_n + m_p + 3 (1 - share) m_fb"),
    "elbow_lumped_mass": ("elbow lumped mass", "kg", "m_c + share m_fb"),
    "arm_inertia": ("I_b, arm inertia (joint side)", "kg m^2", "L_A^2 (m_br/3 + m_c + share m_fb) + I_m r_g^2"),
}


@dataclass(frozen=True)
class DeltaParams(Record):
    """Geometric and inertial parameters of a Delta robot (SI units).

    Every field is validated on construction against its physically meaningful range
    (:data:`RANGES`: lengths 1 mm to 10 m, masses 1 mg to 1 t, the payload >= 0, the
    forearm share in [0, 1], ...). A violation raises
    :class:`~delta_ctrl.errors.ConfigError` naming the field, the value and the range.
    """

    base_radius: float
    """R [m]: distance from the base centre to each motor axis."""
    platform_radius: float
    """r [m]: distance from the plate centre to each forearm's lower joint."""
    upper_arm_length: float
    """L_A [m]: motor axis to elbow."""
    forearm_length: float
    """L_B [m]: elbow to the plate joint (the parallelogram's long side)."""
    plate_mass: float
    """m_n [kg]: travelling plate."""
    upper_arm_mass: float
    """m_br [kg]: one upper arm, taken as a uniform rod about the motor axis."""
    forearm_mass: float
    """m_fb [kg]: one forearm (its parallelogram pair), split between elbow and plate."""
    elbow_mass: float
    """m_c [kg]: the lumped mass at one elbow."""
    motor_inertia: float
    """I_m [kg m^2]: motor rotor inertia, motor side."""
    gear_ratio: float
    """r_g [-]: belt reduction; joint-side inertia is I_m r_g^2."""
    payload_mass: float = 0.0
    """m_p [kg]: payload carried by the plate (>= 0)."""
    gravity: float = 9.81
    """g [m/s^2]: gravitational acceleration, along -z."""
    forearm_elbow_share: float = 2.0 / 3.0
    """share [-]: fraction of each forearm's mass lumped at the elbow, in [0, 1]."""
    torque_limit: float = 3.5
    """tau_max [N m]: peak joint-side torque of each actuator."""

    def __post_init__(self) -> None:
        check_number_fields(self)
        check_ranges(self, RANGES)

    @classmethod
    def paper(cls) -> "DeltaParams":
        """The paper's robot (Table 1 read as in docs/conventions.md), from the shipped file.

        Returns
        -------
        DeltaParams
            The robot of ``configs/paper_robot.toml``.
        """
        return load_params(PAPER_ROBOT_FILE)

    @staticmethod
    def unit(name: str) -> str:
        """The SI unit of field ``name``.

        Parameters
        ----------
        name : str
            A field of :class:`DeltaParams`.

        Returns
        -------
        str
            E.g. ``"m"``, ``"kg"``, ``"kg m^2"``; ``"-"`` for ratios.
        """
        return _UNITS[name]

    def perturbed(self, relative_errors: Mapping[str, float], extra_payload: float = 0.0) -> "DeltaParams":
        """A true robot that differs from this nominal one by relative mass errors and a payload.

        Each mass of :data:`MASS_FIELDS` becomes ``nominal * (1 + error)``; the payload
        becomes ``nominal payload + extra_payload``. A payload in a plant preset or a
        mismatch model always means this extra payload, the part the nominal model does
        not know.

        Parameters
        ----------
        relative_errors : mapping of str to float
            Signed relative error of some of :data:`MASS_FIELDS` (others stay nominal).
        extra_payload : float, optional
            Payload [kg] beyond the nominal's (default 0).

        Returns
        -------
        DeltaParams
            The true robot (validated: masses > 0, payload >= 0).

        Raises
        ------
        ConfigError
            On a name that is not one of :data:`MASS_FIELDS`, or an invalid result.
        """
        unknown = sorted(set(relative_errors) - set(MASS_FIELDS))
        if unknown:
            raise ConfigError(f"unknown mass field {unknown[0]!r} (known: {', '.join(MASS_FIELDS)})")
        changes = {name: getattr(self, name) * (1.0 + float(e)) for name, e in relative_errors.items()}
        return self.replace(payload_mass=self.payload_mass + float(extra_payload), **changes)

    def inertial_vector(self) -> tuple[float, float, float]:
        """(m_nt, I_b, m_g) of :data:`INERTIAL_PARAMETERS` (:func:`lumped_masses`).

        Returns
        -------
        tuple[float, float, float]
            m_nt [kg], I_b [kg m^2], m_g [kg].
        """
        return lumped_masses(
            self.plate_mass, self.payload_mass, self.upper_arm_mass, self.forearm_mass, self.elbow_mass,
            self.motor_inertia, upper_arm_length=self.upper_arm_length, gear_ratio=self.gear_ratio,
            share=self.forearm_elbow_share,
        )

    @property
    def travelling_mass(self) -> float:
        """m_nt [kg]: plate, payload and the plate's share of the three forearms."""
        return float(self.inertial_vector()[0])

    @property
    def arm_inertia(self) -> float:
        """I_b [kg m^2]: joint-side inertia of one arm about its motor axis."""
        return float(self.inertial_vector()[1])

    @property
    def elbow_lumped_mass(self) -> float:
        """[kg]: point mass at each elbow, elbow plus the elbow's share of the forearm."""
        return self.elbow_mass + self.forearm_elbow_share * self.forearm_mass

    @property
    def arm_gravity_mass(self) -> float:
        """m_g [kg]: the arm's mass as gravity sees it at L_A, ``m_upper / 2 + m_elbow + share m_forearm``."""
        return float(self.inertial_vector()[2])


def load_params(path: str | Path) -> DeltaParams:
    """Read robot parameters from a TOML file with a ``[robot]`` table.

    Every field of :class:`DeltaParams` must be given: a robot file is complete.

    Parameters
    ----------
    path : str or Path
        The robot file (see ``delta_ctrl/configs/paper_robot.toml``).

    Returns
    -------
    DeltaParams
        The validated robot.

    Raises
    ------
    ConfigError
        On a malformed file, an unknown or missing key, or a value out of range; the
        message names the file, the key and the value.
    """
    return load_dataclass(DeltaParams, path, table="robot", require_all=True)
