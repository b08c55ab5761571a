"""The workspace over which the bounds of properties P1-P2 are taken, and the speed bound V_m.

The paper's theorem (section 3.2) needs constants that hold "for all q" along the motion:
beta_1, beta_2 of (4), K_c and K_G of (5), mu of the theorem, and the joint speed bound
V_m of Assumption 1, eq. (7). A :class:`Workspace` states the set of configurations they
are taken over, and how V_m is obtained:

- a region of plate positions or joint angles: :class:`CylinderRegion` (the default, the
  cylinder of docs/conventions.md, 'Reading of the paper': radius 0.15 m, z in [-0.47, -0.33] m, axis through the base
  centre), :class:`BoxRegion` (Cartesian box) or :class:`JointBoxRegion` (box of joint
  angles);
- V_m [rad/s] given directly (``joint_speed_bound``), or derived from a trajectory as its
  peak ``||qdot_d||`` times ``speed_safety_factor`` (default 1.2: the actual speed
  ``qdot = qdot_d - qtilde_dot`` exceeds the desired one by the tracking error rate; 20 % is
  our stated allowance for it, not a value from the paper).

Sampling is quasi-random (scrambled Sobol: the points of :mod:`scipy.stats.qmc`'s, drawn by
:mod:`delta_ctrl.sobol`) on the unit cube,
mapped onto the region (area-uniform on the cylinder's disc). Every point of the region
must be reachable and away from singularities: an unreachable point is an error
(:class:`~delta_ctrl.errors.WorkspaceError` naming it), never silently skipped.

A workspace file is TOML with a ``[workspace]`` table::

    [workspace]
    kind = "cylinder"          # "cylinder", "box" or "joint_box"
    radius = 0.15              # m     (cylinder)
    z_min = -0.47              # m     (cylinder, box)
    z_max = -0.33              # m     (cylinder, box)
    # x_min, x_max, y_min, y_max  m   (box)
    # q_min = [a, b, c], q_max = [a, b, c]   rad (joint_box)
    joint_speed_bound = 8.0    # rad/s, optional: V_m; omitted = from the trajectory
    speed_safety_factor = 1.2  # optional, applied to the trajectory's peak speed
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import Record, check_finite, check_number_fields, check_positive, check_range, error_prefix, from_mapping, read_toml
from .errors import ConfigError
from .model import DeltaModel
from .sobol import ScrambledSobol

__all__ = [
    "CylinderRegion",
    "BoxRegion",
    "JointBoxRegion",
    "Region",
    "Workspace",
    "SpeedBound",
    "load_workspace",
    "DEFAULT_SPEED_SAFETY_FACTOR",
    "sobol",
    "sobol_chunks",
]

#: Factor applied to a trajectory's peak joint speed to obtain V_m (stated assumption).
DEFAULT_SPEED_SAFETY_FACTOR = 1.2


#: Largest extent of a Cartesian workspace [m] (coordinates and radius): no Delta robot
#: reaches farther than 10 m from its base.
MAX_EXTENT = 10.0
#: Largest joint angle of a joint-box workspace [rad] in absolute value.
MAX_JOINT_ANGLE = 2 * math.pi
#: Largest joint speed bound V_m [rad/s] (a hundred times a fast servo's) and safety factor.
MAX_JOINT_SPEED_BOUND = 1e4
MAX_SPEED_SAFETY_FACTOR = 100.0


def _check_interval(lo_name: str, lo: float, hi_name: str, hi: float, limit: float = MAX_EXTENT,
                    unit: str = "m") -> None:
    check_range(lo_name, lo, -limit, limit, unit=unit)
    check_range(hi_name, hi, -limit, limit, unit=unit)
    if not lo < hi:
        raise ConfigError(f"'{lo_name}' = {lo!r} must be < '{hi_name}' = {hi!r}")


@dataclass(frozen=True)
class CylinderRegion:
    """Plate positions in a vertical cylinder about the base axis (x = y = 0).

    ``x^2 + y^2 <= radius^2`` and ``z_min <= z <= z_max`` [m].
    """

    radius: float = 0.15
    """Radius of the cylinder [m]."""
    z_min: float = -0.47
    """Lowest plate height [m]."""
    z_max: float = -0.33
    """Highest plate height [m]."""

    kind = "cylinder"
    space = "cartesian"

    def __post_init__(self) -> None:
        check_number_fields(self)
        check_range("radius", self.radius, 0.0, MAX_EXTENT, unit="m", lo_open=True)
        _check_interval("z_min", self.z_min, "z_max", self.z_max)

    def from_unit(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map rows of the unit cube (N, 3) onto the cylinder, area-uniform on the disc.

        Parameters
        ----------
        u : ndarray
            Rows of the unit cube [0, 1)^3, shape (N, 3).

        Returns
        -------
        ndarray
            Shape (N, 3): plate positions [m] in the cylinder.
        """
        r = self.radius * np.sqrt(u[:, 0])
        th = 2.0 * math.pi * u[:, 1]
        z = self.z_min + (self.z_max - self.z_min) * u[:, 2]
        return np.column_stack([r * np.cos(th), r * np.sin(th), z])

    def variable_bounds(self) -> tuple[list[float], list[float]]:
        """Box bounds of the decision variable (x) for local optimisation.

        Returns
        -------
        tuple[list[float], list[float]]
            Lower and upper bounds of x, y, z [m] (the cylinder's bounding box).
        """
        R = self.radius
        return [-R, -R, self.z_min], [R, R, self.z_max]

    def constraints(self, p: ca.SX) -> tuple[list[ca.SX], list[float], list[float]]:
        """Constraints g(p) with bounds, beyond the box: ``x^2 + y^2 <= R^2``.

        Parameters
        ----------
        p : casadi.SX
            The plate position [m], a 3-vector symbol.

        Returns
        -------
        tuple[list[casadi.SX], list[float], list[float]]
            The expressions g and their lower and upper bounds [m^2].
        """
        return [p[0] ** 2 + p[1] ** 2], [0.0], [self.radius**2]

    def project(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """The nearest point of the region (pulls a slightly infeasible optimum back).

        Parameters
        ----------
        p : ndarray
            A plate position [m], shape (3,).

        Returns
        -------
        ndarray
            Shape (3,): radius clipped to R, z clipped to [z_min, z_max].
        """
        out = np.array(p, dtype=float)
        rho = math.hypot(out[0], out[1])
        if rho > self.radius:
            out[:2] *= self.radius / rho
        out[2] = min(max(out[2], self.z_min), self.z_max)
        return out

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            E.g. ``"cylinder r <= 0.15 m, z in [-0.47, -0.33] m"``.
        """
        return f"cylinder r <= {self.radius:g} m, z in [{self.z_min:g}, {self.z_max:g}] m"


@dataclass(frozen=True)
class BoxRegion:
    """Plate positions in an axis-aligned box [m]."""

    x_min: float
    """Lower x [m]."""
    x_max: float
    """Upper x [m]."""
    y_min: float
    """Lower y [m]."""
    y_max: float
    """Upper y [m]."""
    z_min: float
    """Lower z [m]."""
    z_max: float
    """Upper z [m]."""

    kind = "box"
    space = "cartesian"

    def __post_init__(self) -> None:
        check_number_fields(self)
        for a in "xyz":
            _check_interval(f"{a}_min", getattr(self, f"{a}_min"), f"{a}_max", getattr(self, f"{a}_max"))

    @property
    def lower(self) -> NDArray[np.float64]:
        """Lower corner [m]."""
        return np.array([self.x_min, self.y_min, self.z_min])

    @property
    def upper(self) -> NDArray[np.float64]:
        """Upper corner [m]."""
        return np.array([self.x_max, self.y_max, self.z_max])

    def from_unit(self, u: NDArray[np.float64]) -> NDArray[np.float64]:
        """Map rows of the unit cube (N, 3) onto the box.

        Parameters
        ----------
        u : ndarray
            Rows of the unit cube [0, 1)^3, shape (N, 3).

        Returns
        -------
        ndarray
            Shape (N, 3): points of the box, in its unit ([m], or [rad] for joint boxes).
        """
        return self.lower + (self.upper - self.lower) * u[:, :3]

    def variable_bounds(self) -> tuple[list[float], list[float]]:
        """Box bounds of the decision variable (x).

        Returns
        -------
        tuple[list[float], list[float]]
            The box's lower and upper corners.
        """
        return list(self.lower), list(self.upper)

    def constraints(self, p: ca.SX) -> tuple[list[ca.SX], list[float], list[float]]:
        """No constraints beyond the box.

        Parameters
        ----------
        p : casadi.SX
            The point, a 3-vector symbol.

        Returns
        -------
        tuple[list[casadi.SX], list[float], list[float]]
            Empty lists: the box bounds are all.
        """
        return [], [], []

    def project(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """Clip into the box.

        Parameters
        ----------
        p : ndarray
            A point, shape (3,).

        Returns
        -------
        ndarray
            Shape (3,): ``p`` clipped to the box.
        """
        return np.clip(np.asarray(p, dtype=float), self.lower, self.upper)

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            E.g. ``"box x in [-0.1, 0.1], y in [...], z in [...] m"``.
        """
        return (f"box x in [{self.x_min:g}, {self.x_max:g}], y in [{self.y_min:g}, {self.y_max:g}], "
                f"z in [{self.z_min:g}, {self.z_max:g}] m")


@dataclass(frozen=True)
class JointBoxRegion(BoxRegion):
    """Joint angles in a box [rad] (``q_min <= q <= q_max`` componentwise)."""

    x_min: float = field(init=False, repr=False)
    x_max: float = field(init=False, repr=False)
    y_min: float = field(init=False, repr=False)
    y_max: float = field(init=False, repr=False)
    z_min: float = field(init=False, repr=False)
    z_max: float = field(init=False, repr=False)
    q_min: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Lower joint angles [rad]."""
    q_max: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Upper joint angles [rad]."""

    kind = "joint_box"
    space = "joint"

    def __post_init__(self) -> None:
        for i in range(3):
            check_finite(f"q_min[{i}]", self.q_min[i])
            check_finite(f"q_max[{i}]", self.q_max[i])
            _check_interval(f"q_min[{i}]", self.q_min[i], f"q_max[{i}]", self.q_max[i],
                            limit=MAX_JOINT_ANGLE, unit="rad")
        for k, a in enumerate("xyz"):  # reuse the box's mapping, clipping and bounds
            object.__setattr__(self, f"{a}_min", float(self.q_min[k]))
            object.__setattr__(self, f"{a}_max", float(self.q_max[k]))

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            The lower and upper joint angles [rad].
        """
        return ("joint box q in [" + ", ".join(f"{v:g}" for v in self.q_min) + "] .. ["
                + ", ".join(f"{v:g}" for v in self.q_max) + "] rad")


Region = Union[CylinderRegion, BoxRegion, JointBoxRegion]

_KINDS: dict[str, type] = {"cylinder": CylinderRegion, "box": BoxRegion, "joint_box": JointBoxRegion}


@dataclass(frozen=True)
class SpeedBound(Record):
    """The joint speed bound V_m of Assumption 1, eq. (7), and where it came from."""

    value: float
    """V_m [rad/s]."""
    source: str
    """``"given"`` or ``"trajectory"``."""
    peak: float | None = None
    """Peak ``||qdot_d||`` of the trajectory [rad/s] (source ``"trajectory"``)."""
    index: int | None = None
    """Sample index of that peak."""
    safety_factor: float | None = None
    """The factor applied to the peak."""


@dataclass(frozen=True)
class Workspace(Record):
    """A region of configurations and the rule giving the joint speed bound V_m.

    Parameters
    ----------
    region : CylinderRegion, BoxRegion or JointBoxRegion
        The set of plate positions (or joint angles); the cylinder of docs/conventions.md, 'Reading of the paper' by default.
    joint_speed_bound : float, optional
        V_m [rad/s], given directly. When None, V_m comes from a trajectory
        (:meth:`speed_bound`).
    speed_safety_factor : float
        Factor (>= 1) applied to a trajectory's peak ``||qdot_d||``; default 1.2.
    """

    region: Region = field(default_factory=CylinderRegion)
    joint_speed_bound: float | None = None
    speed_safety_factor: float = DEFAULT_SPEED_SAFETY_FACTOR

    def __post_init__(self) -> None:
        if not isinstance(self.region, (CylinderRegion, BoxRegion)):
            raise ConfigError(f"'region' must be a workspace region, got {self.region!r}")
        if self.joint_speed_bound is not None:
            check_range("joint_speed_bound", self.joint_speed_bound, 0.0, MAX_JOINT_SPEED_BOUND,
                        unit="rad/s", lo_open=True)
        check_range("speed_safety_factor", self.speed_safety_factor, 1.0, MAX_SPEED_SAFETY_FACTOR)

    @classmethod
    def default(cls) -> "Workspace":
        """The cylinder of docs/conventions.md, 'Reading of the paper', V_m from the trajectory with factor 1.2.

        Returns
        -------
        Workspace
            The cylinder of docs/conventions.md, V_m from the trajectory with the default safety factor.
        """
        return cls()

    @property
    def space(self) -> str:
        """``"cartesian"`` (points are plate positions x) or ``"joint"`` (joint angles q)."""
        return self.region.space

    # ---------------------------------------------------------------- points
    def from_unit(self, u: ArrayLike) -> NDArray[np.float64]:
        """Map rows of the unit cube (N, >= 3; the first three columns are used) to points.

        Parameters
        ----------
        u : array_like
            Rows in [0, 1), shape (N, >= 3).

        Returns
        -------
        ndarray
            Shape (N, 3): plate positions [m] or joint angles [rad], by the region.
        """
        ua = np.atleast_2d(np.asarray(u, dtype=float))
        return self.region.from_unit(ua[:, :3])

    def sample(self, n: int, *, seed: int = 0) -> NDArray[np.float64]:
        """The first ``n`` points of a scrambled Sobol sequence mapped onto the region.

        Parameters
        ----------
        n : int
            Number of points, >= 1.
        seed : int, optional
            Seed of the random (or scrambled Sobol) draws.

        Returns
        -------
        ndarray, shape (n, 3)
            Plate positions [m] (Cartesian regions) or joint angles [rad].
        """
        return self.from_unit(sobol(3, n, seed=seed))

    def joint_angles(self, model: DeltaModel, points: ArrayLike) -> NDArray[np.float64]:
        """Joint angles (N, 3) of workspace points, every one validated.

        Parameters
        ----------
        model : DeltaModel
            The robot's model.
        points : array_like
            Shape (N, 3): plate positions [m] or, for a joint-space region, joint angles [rad].

        Returns
        -------
        ndarray
            Shape (N, 3) [rad].

        Raises
        ------
        WorkspaceError
            If a point is unreachable or near a singularity (naming the first one).
        """
        P = np.atleast_2d(np.asarray(points, dtype=float))
        if self.space == "cartesian":
            return model.check_x_batch(P)
        model.check_q_batch(P)
        return P.copy()

    def q_expr(self, model: DeltaModel, p: ca.SX) -> ca.SX:
        """Joint angles as a CasADi expression of the decision variable p (x or q).

        Parameters
        ----------
        model : DeltaModel
            The robot's model.
        p : casadi.SX
            The decision variable: plate position [m] or joint angles [rad].

        Returns
        -------
        casadi.SX
            The joint angles [rad] (inverse kinematics, or ``p`` itself in joint space).
        """
        return model.functions.ik(p) if self.space == "cartesian" else p

    def contains(self, p: ArrayLike, *, atol: float = 1e-9) -> bool:
        """Whether point p (x or q) lies in the region, within ``atol``.

        Parameters
        ----------
        p : array_like
            A point, 3 entries ([m], or [rad] in joint space).
        atol : float, optional
            Tolerance in the point's unit.

        Returns
        -------
        bool
            True inside the region or on its boundary.
        """
        pa = np.asarray(p, dtype=float)
        return bool(np.linalg.norm(self.region.project(pa) - pa) <= atol)

    # ---------------------------------------------------------------- speed bound
    def speed_bound(self, qd: ArrayLike | None = None) -> SpeedBound:
        """V_m of Assumption 1: given, or from trajectory samples ``qd`` (N, 3) [rad/s].

        Parameters
        ----------
        qd : array_like, shape (N, 3), optional
            Desired joint speeds along the trajectory. Ignored when V_m is given.

        Returns
        -------
        SpeedBound
            ``peak ||qd|| * speed_safety_factor`` with the index of the peak, or the given value.

        Raises
        ------
        ConfigError
            If V_m is not given and no (finite, nonzero) trajectory speeds are.
        """
        if self.joint_speed_bound is not None:
            return SpeedBound(float(self.joint_speed_bound), "given")
        if qd is None:
            raise ConfigError(
                "the joint speed bound V_m is neither given (joint_speed_bound) nor derivable "
                "(no trajectory)"
            )
        Qd = np.atleast_2d(np.asarray(qd, dtype=float))
        if Qd.ndim != 2 or Qd.shape[1] != 3 or Qd.shape[0] == 0 or not np.all(np.isfinite(Qd)):
            raise ConfigError(f"trajectory speeds must be a finite (N, 3) array, got shape {Qd.shape}")
        speed = np.linalg.norm(Qd, axis=1)
        i = int(np.argmax(speed))
        if not speed[i] > 0:
            raise ConfigError("the trajectory never moves: cannot derive V_m from it")
        f = self.speed_safety_factor
        return SpeedBound(float(speed[i] * f), "trajectory", float(speed[i]), i, f)

    def describe(self) -> str:
        """One line for people.

        Returns
        -------
        str
            The region and how V_m is obtained.
        """
        vm = (f"V_m = {self.joint_speed_bound:g} rad/s (given)" if self.joint_speed_bound is not None
              else f"V_m = {self.speed_safety_factor:g} x peak ||qd_d|| of the trajectory")
        return f"{self.region.describe()}; {vm}"

    def as_dict(self) -> dict[str, Any]:
        """Plain dict (the fields of a workspace file).

        Returns
        -------
        dict[str, Any]
            Region kind and sizes, speed bound and safety factor, as a workspace file holds them.
        """
        reg = {"kind": self.region.kind}
        if isinstance(self.region, JointBoxRegion):
            reg.update(q_min=list(self.region.q_min), q_max=list(self.region.q_max))
        else:
            reg.update({f.name: getattr(self.region, f.name) for f in dataclasses.fields(self.region)})
        reg["joint_speed_bound"] = self.joint_speed_bound
        reg["speed_safety_factor"] = self.speed_safety_factor
        return reg


def load_workspace(path: str | Path) -> Workspace:
    """Read a workspace from a TOML file with a ``[workspace]`` table (see the module docstring).

    Parameters
    ----------
    path : str | Path
        The workspace file (TOML).

    Returns
    -------
    Workspace
        The validated workspace.

    Raises
    ------
    ConfigError
        On a malformed file, an unknown kind or key, a missing key or a value out of
        range; the message names the file and the key.
    """
    doc = read_toml(path)
    source = f"{path} [workspace]"
    unknown = sorted(set(doc) - {"workspace"})
    if unknown:
        raise ConfigError(f"{path}: unknown table or key '{unknown[0]}' (expected [workspace])")
    if "workspace" not in doc or not isinstance(doc["workspace"], dict):
        raise ConfigError(f"{path}: missing table [workspace]")
    table = dict(doc["workspace"])
    kind = table.pop("kind", "cylinder")
    if kind not in _KINDS:
        raise ConfigError(f"{source}: 'kind' must be one of {', '.join(map(repr, _KINDS))}, got {kind!r}")
    speed_keys = {k: table.pop(k) for k in ("joint_speed_bound", "speed_safety_factor") if k in table}
    with error_prefix(source):
        region = from_mapping(_KINDS[kind], table, source, require_all=kind != "cylinder")
        speed = from_mapping(_SpeedSettings, speed_keys, source)
        return Workspace(region, speed.joint_speed_bound, speed.speed_safety_factor)


@dataclass(frozen=True)
class _SpeedSettings:
    joint_speed_bound: float | None = None
    speed_safety_factor: float = DEFAULT_SPEED_SAFETY_FACTOR


def sobol(dim: int, n: int, *, seed: int = 0) -> NDArray[np.float64]:
    """The first ``n`` points of a scrambled Sobol sequence in ``[0, 1)^dim``.

    A prefix of the sequence (any ``n``, not only powers of two), so that the samples of
    a smaller run are the first ones of a larger run.

    Parameters
    ----------
    dim : int
        Dimension of the unit cube.
    n : int
        Number of points, >= 1.
    seed : int, optional
        Seed of the random (or scrambled Sobol) draws.

    Returns
    -------
    ndarray
        Shape (n, dim), in [0, 1).
    """
    return np.vstack(list(sobol_chunks(dim, n, n, seed=seed)))


def sobol_chunks(dim: int, n: int, chunk: int, *, seed: int = 0) -> Iterator[NDArray[np.float64]]:
    """The first ``n`` points of a scrambled Sobol sequence, in consecutive chunks of ``chunk`` rows.

    Parameters
    ----------
    dim : int
        Dimension of the unit cube.
    n : int
        Total number of points, >= 1.
    chunk : int
        Rows per chunk (the last one may be shorter).
    seed : int, optional
        Seed of the random (or scrambled Sobol) draws.

    Returns
    -------
    Iterator[ndarray]
        Arrays of shape (<= chunk, dim) in [0, 1), together the same points as :func:`sobol`.

    Raises
    ------
    ConfigError
        If ``n < 1``.
    """
    if n < 1:
        raise ConfigError(f"the number of samples must be >= 1, got {n}")
    eng = ScrambledSobol(dim, seed=seed)  # scipy.stats.qmc.Sobol's points, without importing scipy.stats
    done = 0
    while done < n:
        k = min(chunk, n - done)
        yield eng.random(k)
        done += k
