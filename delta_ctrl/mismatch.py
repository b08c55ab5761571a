"""The mismatch between the real robot and its nominal model: the set behind d(t) of eq. (3).

The paper writes the real dynamics (1) as the nominal model plus a lumped disturbance,
eq. (2)-(3)::

    d(t) = Delta M(q) qdd + Delta C(q, qd) qd + Delta G(q) + w(t),

and assumes ``||d(t)|| <= l_d`` (Assumption 2, eq. (8)) without saying what makes up
``Delta`` or ``w``. A :class:`Mismatch` states it, so that l_d can be computed
(:func:`delta_ctrl.bounds.compute_bounds`):

- the payload beyond the robot file's (the part the nominal model does not know, as a
  plant preset's ``payload_mass``) lies in ``[payload_min, payload_max]``;
- each mass of the nominal model (plate, upper arm, forearm, elbow, rotor inertia) is
  off by at most a stated relative error;
- joint friction ``w_f = b qd + f_c sgn(qd)`` (viscous b, Coulomb f_c, joint side) and an
  external disturbance ``||w_ext|| <= disturbance_bound`` make up ``w(t)``;
- ``Delta M qdd`` needs a bound on the real acceleration: ``acceleration_bound`` when given,
  otherwise (the default) every acceleration the true plant can reach with joint torques
  within the actuators' limit ``|tau_i| <= DeltaParams.torque_limit``, i.e.
  ``qdd = M_true^-1 (tau - C_true qd - G_true - w)``.

``delta_ctrl/configs/mismatch_default.toml`` documents the default values. The same
dataclass yields concrete perturbed robots (:meth:`Mismatch.perturbed`), by the rule a
plant preset uses (:meth:`DeltaParams.perturbed <delta_ctrl.params.DeltaParams.perturbed>`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .config import Record, check_number_fields, check_range, check_ranges, load_dataclass
from .errors import ConfigError
from .params import MASS_FIELDS, DeltaParams
from .tables import Cell, Column, Table

__all__ = ["Mismatch", "load_mismatch", "MISMATCH_DEFAULT_FILE"]

#: The shipped default mismatch model.
MISMATCH_DEFAULT_FILE: Path = Path(str(resources.files("delta_ctrl") / "configs" / "mismatch_default.toml"))



#: Physically meaningful range of each field, (low, high, unit), both ends included: a relative
#: error stays below 1 (a mass cannot be off by 100 % and stay positive).
RANGES: dict[str, tuple[float, float, str]] = {
    "payload_min": (0.0, 1e3, "kg"),
    "payload_max": (0.0, 1e3, "kg"),
    **{f"{name}_error": (0.0, 0.999, "-") for name in MASS_FIELDS},
    "viscous_friction": (0.0, 1e3, "N m s/rad"),
    "coulomb_friction": (0.0, 1e4, "N m"),
    "disturbance_bound": (0.0, 1e5, "N m"),
}

_MEANING: dict[str, tuple[str, str]] = {
    "payload_min": ("lowest true payload", "kg"),
    "payload_max": ("highest true payload", "kg"),
    "plate_mass_error": ("relative error of the plate mass", "-"),
    "upper_arm_mass_error": ("relative error of each upper arm's mass", "-"),
    "forearm_mass_error": ("relative error of each forearm's mass", "-"),
    "elbow_mass_error": ("relative error of each elbow mass", "-"),
    "motor_inertia_error": ("relative error of the rotor inertia", "-"),
    "viscous_friction": ("viscous friction of each joint", "N m s/rad"),
    "coulomb_friction": ("Coulomb friction of each joint", "N m"),
    "disturbance_bound": ("norm of the external disturbance w_ext", "N m"),
    "acceleration_bound": ("||qdd|| in Delta M qdd", "rad/s^2"),
}


@dataclass(frozen=True)
class Mismatch(Record):
    """What may differ between the real robot and the nominal model (SI units, joint side).

    All values within :data:`RANGES` (finite, >= 0, relative errors < 1);
    ``payload_min <= payload_max``; a violation raises
    :class:`~delta_ctrl.errors.ConfigError` naming the field and the range.
    """

    payload_min: float = 0.0
    """Lowest payload beyond the robot file's [kg]."""
    payload_max: float = 0.0
    """Highest payload beyond the robot file's [kg]."""
    plate_mass_error: float = 0.05
    """Relative error of the plate mass [-]."""
    upper_arm_mass_error: float = 0.05
    """Relative error of each upper arm's mass [-]."""
    forearm_mass_error: float = 0.05
    """Relative error of each forearm's mass [-]."""
    elbow_mass_error: float = 0.05
    """Relative error of each elbow mass [-]."""
    motor_inertia_error: float = 0.20
    """Relative error of the rotor inertia [-]."""
    viscous_friction: float = 0.005
    """b [N m s/rad]: viscous friction of each joint."""
    coulomb_friction: float = 0.02
    """f_c [N m]: Coulomb friction of each joint."""
    disturbance_bound: float = 0.05
    """Bound on the Euclidean norm of the external disturbance w_ext [N m]."""
    acceleration_bound: float | None = None
    """Bound on ||qdd|| [rad/s^2] for Delta M qdd; None: from the torque limit."""

    def __post_init__(self) -> None:
        names = [f.name for f in dataclasses.fields(self) if f.name != "acceleration_bound"]
        check_number_fields(self, names)
        check_ranges(self, RANGES)
        if self.payload_min > self.payload_max:
            raise ConfigError(
                f"'payload_min' = {self.payload_min!r} must be <= 'payload_max' = {self.payload_max!r}"
            )
        if self.acceleration_bound is not None:
            check_range("acceleration_bound", self.acceleration_bound, 0.0, 1e7, unit="rad/s^2", lo_open=True)

    @classmethod
    def default(cls) -> "Mismatch":
        """The shipped default (``configs/mismatch_default.toml``).

        Returns
        -------
        Mismatch
            The mismatch of ``configs/mismatch_default.toml``.
        """
        return load_mismatch(MISMATCH_DEFAULT_FILE)

    @classmethod
    def none(cls) -> "Mismatch":
        """No mismatch at all: the real robot is the nominal model (l_d = 0).

        Returns
        -------
        Mismatch
            Every error, friction and disturbance 0; acceleration through the torque limit.
        """
        zero = {f.name: 0.0 for f in dataclasses.fields(cls) if f.name != "acceleration_bound"}
        return cls(**zero)

    def table(self) -> Table:
        """The mismatch as rows: field, value, what it bounds (for the report and notebooks).

        Returns
        -------
        Table
            One row per field: name, value, unit and what it bounds.
        """
        rows = []
        for name, value in self.as_dict().items():
            what, unit = _MEANING[name]
            if value is None:
                rows.append((name, Cell("from the torque limit"), unit, what))
            else:
                rows.append((name, value, unit, what))
        return Table((Column("field"), Column("value", fmt=".4g"), Column("unit"), Column("what it bounds")),
                     tuple(rows), title="Mismatch between the real robot and the model, behind l_d of eq. (3)")

    # ------------------------------------------------------------ the parameter set
    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Fields of DeltaParams that vary: the masses, then ``payload_mass``."""
        return MASS_FIELDS + ("payload_mass",)

    def parameter_box(self, params: DeltaParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Lower and upper true values of :attr:`parameter_names` for the nominal robot ``params``.

        Parameters
        ----------
        params : DeltaParams
            The nominal robot.

        Returns
        -------
        tuple[ndarray, ndarray]
            Lower and upper true masses [kg] (each (6,): the mass fields, then the payload).
        """
        nominal = np.array([getattr(params, n) for n in MASS_FIELDS])
        err = np.array([getattr(self, f"{n}_error") for n in MASS_FIELDS])
        lo = np.append(nominal * (1.0 - err), params.payload_mass + self.payload_min)
        hi = np.append(nominal * (1.0 + err), params.payload_mass + self.payload_max)
        return lo, hi

    def perturbed(
        self,
        params: DeltaParams,
        errors: Mapping[str, float] | None = None,
        payload: float | None = None,
    ) -> DeltaParams:
        """A concrete true robot within this mismatch (:meth:`DeltaParams.perturbed`).

        Parameters
        ----------
        params : DeltaParams
            The nominal robot.
        errors : mapping, optional
            Signed relative error of some of :data:`MASS_FIELDS` (e.g.
            ``{"plate_mass": -0.05}``), each within its stated bound; others stay nominal.
        payload : float, optional
            The payload beyond the nominal's [kg], within ``[payload_min, payload_max]``;
            default 0 if that range holds it, otherwise ``payload_max``.

        Returns
        -------
        DeltaParams
            The true robot.

        Raises
        ------
        ConfigError
            On an unknown field, or a value outside the stated mismatch.
        """
        errors = dict(errors or {})
        for name, e in errors.items():
            if name not in MASS_FIELDS:
                raise ConfigError(f"unknown mass field {name!r} (known: {', '.join(MASS_FIELDS)})")
            bound = getattr(self, f"{name}_error")
            if not abs(e) <= bound:
                raise ConfigError(f"relative error of '{name}' = {e!r} exceeds the stated bound {bound!r}")
        if payload is None:
            payload = 0.0 if self.payload_min <= 0.0 <= self.payload_max else self.payload_max
        if not self.payload_min <= payload <= self.payload_max:
            raise ConfigError(
                f"payload {payload!r} kg is outside [{self.payload_min!r}, {self.payload_max!r}] kg"
            )
        return params.perturbed(errors, payload)


def load_mismatch(path: str | Path) -> Mismatch:
    """Read a mismatch model from a TOML file with a ``[mismatch]`` table.

    Keys left out take the defaults of :class:`Mismatch` (those of the shipped file).

    Parameters
    ----------
    path : str | Path
        The mismatch file (see ``delta_ctrl/configs/mismatch_default.toml``).

    Returns
    -------
    Mismatch
        The validated mismatch model.

    Raises
    ------
    ConfigError
        On a malformed file, an unknown key, or a value out of range; the message names
        the file and the key.
    """
    return load_dataclass(Mismatch, path, table="mismatch")
