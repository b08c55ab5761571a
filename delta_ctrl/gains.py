"""Controller gains of the paper (section 4) and their validation.

The gains enter the control law (10) with the nonlinear gains (13)-(14), the PD-SMC
comparison law (fixed gains K_p0, K_d0 and H), and the theorem's conditions (15)-(17).
``delta_ctrl/configs/paper_gains.toml`` holds the paper's values.

Note (docs/conventions.md, 'Reading of the paper'): with alpha1, alpha2 < 1 the gains (13)-(14) grow as the error
shrinks, the reverse of the paper's Remark 3. The laws are implemented as written.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from .config import Record, check_number_fields, check_range, load_dataclass
from .errors import ConfigError

__all__ = ["Gains", "load_gains", "PAPER_GAINS_FILE", "RANGES"]

#: The shipped gains file with the paper's values.
PAPER_GAINS_FILE: Path = Path(str(resources.files("delta_ctrl") / "configs" / "paper_gains.toml"))


#: Physically meaningful range of each gain, (low, high, unit), low end excluded: a joint-side
#: torque of at most 1e5 N m per unit of error, exponents of (13)-(14) up to 10, thresholds from
#: 1e-9 up to 1e3 (rad, rad/s). Outside, (13)-(14) overflow or underflow in double precision.
RANGES: dict[str, tuple[float, float, str]] = {
    "kp0": (0.0, 1e5, "N m/rad"),
    "kd0": (0.0, 1e5, "N m s/rad"),
    "kp_min": (0.0, 1e5, "N m/rad"),
    "kp_max": (0.0, 1e5, "N m/rad"),
    "kd_min": (0.0, 1e5, "N m s/rad"),
    "kd_max": (0.0, 1e5, "N m s/rad"),
    "lam": (0.0, 1e4, "1/s"),
    "alpha1": (0.0, 10.0, "-"),
    "alpha2": (0.0, 10.0, "-"),
    "delta1": (1e-9, 1e3, "rad"),
    "delta2": (1e-9, 1e3, "rad/s"),
    "h": (0.0, 1e5, "N m"),
}


@dataclass(frozen=True)
class Gains(Record):
    """Gains of NPD (13)-(14), PD-SMC and NPD-SMC (10), joint-side units.

    All gains must be finite, > 0 and within :data:`RANGES`, with ``kp_min <= kp_max``
    and ``kd_min <= kd_max``; a violation raises :class:`~delta_ctrl.errors.ConfigError`
    naming the field, the value and the range.
    """

    kp0: float
    """K_p0 [N m/rad]: base proportional gain of (13); PD-SMC's fixed K_p."""
    kd0: float
    """K_d0 [N m s/rad]: base derivative gain of (14); PD-SMC's fixed K_d."""
    kp_min: float
    """K_pmin [N m/rad]: lower clip of K_p(q~) in (13)."""
    kp_max: float
    """K_pmax [N m/rad]: upper clip of K_p(q~) in (13)."""
    kd_min: float
    """K_dmin [N m s/rad]: lower clip of K_d(q~dot) in (14)."""
    kd_max: float
    """K_dmax [N m s/rad]: upper clip of K_d(q~dot) in (14)."""
    lam: float
    """lambda [1/s]: slope of the sliding variable s = q~dot + lambda q~."""
    alpha1: float
    """alpha_1 [-]: exponent of the nonlinear proportional gain (13)."""
    alpha2: float
    """alpha_2 [-]: exponent of the nonlinear derivative gain (14)."""
    delta1: float
    """delta_1 [rad]: error threshold of (13)."""
    delta2: float
    """delta_2 [rad/s]: error-rate threshold of (14)."""
    h: float
    """H [N m]: switching gain of the sliding-mode term in (10)."""

    def __post_init__(self) -> None:
        check_number_fields(self)
        for name, (lo, hi, unit) in RANGES.items():
            check_range(name, getattr(self, name), lo, hi, unit=unit, lo_open=True)
        if self.kp_min > self.kp_max:
            raise ConfigError(
                f"gain 'kp_min' = {self.kp_min!r} must be <= 'kp_max' = {self.kp_max!r}"
            )
        if self.kd_min > self.kd_max:
            raise ConfigError(
                f"gain 'kd_min' = {self.kd_min!r} must be <= 'kd_max' = {self.kd_max!r}"
            )

    @classmethod
    def paper(cls) -> "Gains":
        """The paper's gains (section 4), from the shipped file.

        Returns
        -------
        Gains
            The gains of ``configs/paper_gains.toml``.
        """
        return load_gains(PAPER_GAINS_FILE)


def load_gains(path: str | Path) -> Gains:
    """Read gains from a TOML file with a ``[gains]`` table holding every field.

    Parameters
    ----------
    path : str | Path
        The gains file (see ``delta_ctrl/configs/paper_gains.toml``).

    Returns
    -------
    Gains
        The validated gains.

    Raises
    ------
    ConfigError
        On a malformed file, an unknown or missing key, a non-positive gain, or
        ``kp_min > kp_max`` / ``kd_min > kd_max``; the message names the field.
    """
    return load_dataclass(Gains, path, table="gains", require_all=True)
