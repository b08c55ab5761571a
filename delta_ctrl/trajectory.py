"""Reference trajectories: a path and a time law, sampled at the control period (paper, section 4).

A :class:`Trajectory` carries, on a uniform time grid (1 ms by default, the paper's
sampling time), the plate motion x, xdot, xddot and the joint motion q, qdot, qddot
obtained through the inverse kinematics and the Jacobian:
``qdot = J^-1 xdot``, ``qddot = J^-1 (xddot - Jdot qdot)``, and the feed-forward torque
of the nominal inverse dynamics, eq. (1) with w = 0: ``tau_ff = M qddot + C qdot + G``.
It is the reference ``q_d, qdot_d, qddot_d`` of the controllers (10)-(14) and the
``x_des`` (the paper's x_d) of the RMSE (34)-(35).

The paper's two cases (section 4) are shipped as ``configs/case1.toml`` and
``configs/case2.toml``; :func:`case_trajectory` builds either on the paper's path with any
time law.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .config import check_number_fields, check_positive, check_range, check_work, load_dataclass
from .errors import ConfigError, InfeasibleLimitsError
from .fileio import atomic_write
from .model import DeltaModel
from .paths import CompositePath, paper_path
from .tables import Cell, Column, Table
from .timelaws import (
    ACCEL_LIMIT_KINDS,
    Limits,
    PathTiming,
    paper_timing,
    time_optimal,
    time_optimal_jerk,
)

__all__ = ["Trajectory", "TrajectorySummary", "CaseSpec", "TIME_LAWS", "load_case", "case_file", "case_limits",
           "build_trajectory", "make_trajectory", "case_trajectory", "peaks_table", "PEAK_UNITS"]

#: The time laws.
TIME_LAWS: tuple[str, ...] = ("paper", "optimal", "optimal-jerk")

#: Uniform slow-downs :func:`make_trajectory` tries on the optimal-jerk law before it gives up.
MAX_SLOWDOWNS = 8

#: Order of the quantities in :meth:`Trajectory.peaks` and the CLI.
PEAK_UNITS: dict[str, str] = {
    "speed": "m/s",
    "accel_tangential": "m/s^2",
    "accel_norm": "m/s^2",
    "accel_axis": "m/s^2",
    "joint_speed": "rad/s",
    "torque": "N m",
    "jerk_path": "m/s^3",
}


#: Physically meaningful range of a case's limits, (low, high, unit), ends included.
LIMIT_RANGES: dict[str, tuple[float, float, str]] = {
    "v_max": (1e-3, 100.0, "m/s"),
    "a_max": (1e-3, 1e4, "m/s^2"),
    "joint_speed_limit": (1e-3, 1e4, "rad/s"),
    "jerk_limit": (1e-3, 1e7, "m/s^3"),
}


@dataclass(frozen=True)
class CaseSpec:
    """One experiment of the paper: its limits (a ``[case]`` table of TOML)."""

    name: str
    """Label."""
    v_max: float
    """Cartesian speed limit [m/s]."""
    a_max: float
    """Acceleration limit [m/s^2]."""
    joint_speed_limit: float
    """Joint speed limit [rad/s] (an assumption: the paper gives none)."""
    jerk_limit: float
    """Path jerk limit [m/s^3] of the optimal-jerk law (an assumption)."""
    description: str = ""
    """Free text."""

    def __post_init__(self) -> None:
        check_number_fields(self, ("v_max", "a_max", "joint_speed_limit", "jerk_limit"))
        for name, (lo, hi, unit) in LIMIT_RANGES.items():
            check_range(name, getattr(self, name), lo, hi, unit=unit)


def case_file(case: int) -> Path:
    """The shipped file of case 1 or 2.

    Parameters
    ----------
    case : int
        The paper's case, 1 or 2.

    Returns
    -------
    Path
        configs/case<case>.toml inside the package.
    """
    if isinstance(case, bool) or case not in (1, 2):
        raise ConfigError(f"case must be 1 or 2, got {case!r}")
    return Path(str(resources.files("delta_ctrl") / "configs" / f"case{case}.toml"))


def load_case(path: str | Path) -> CaseSpec:
    """Read a case file (a ``[case]`` table; see ``configs/case1.toml``).

    Parameters
    ----------
    path : str | Path
        The case file (TOML).

    Returns
    -------
    CaseSpec
        The validated case: its limits and the paper's time law.
    """
    return load_dataclass(CaseSpec, path, table="case")


def case_limits(spec: CaseSpec, torque_limit: float) -> Limits:
    """The :class:`Limits` of a case, with the robot's joint torque limit [N m].

    Parameters
    ----------
    spec : CaseSpec
        The case.
    torque_limit : float
        The robot's joint torque limit [N m].

    Returns
    -------
    Limits
        Speed, acceleration, joint speed, jerk and torque limits in SI units.
    """
    return Limits(spec.v_max, spec.a_max, spec.joint_speed_limit, torque_limit, spec.jerk_limit)


@dataclass(frozen=True)
class TrajectorySummary:
    """What is quoted about a trajectory (:meth:`Trajectory.summary`): one schema for the
    certificate, ``delta-ctrl certify --json`` and the report."""

    case: int | None
    """The case number, if any."""
    law: str
    """The time law."""
    duration: float
    """Duration of the motion [s]."""
    dt: float
    """Sampling period [s]."""
    samples: int
    """Number of samples."""
    peak_joint_speed: float
    """max_k ||qdot_d(t_k)|| [rad/s], the norm over the joints (V_m of Assumption 1 is based on it)."""
    peak_joint_accel: float
    """max_k ||qddot_d(t_k)|| [rad/s^2]."""
    peak_cartesian_speed: float
    """max_k ||xdot(t_k)|| [m/s]."""
    peak_cartesian_accel: float
    """max_k ||xddot(t_k)|| [m/s^2]."""
    peaks: dict[str, float] = field(default_factory=dict)
    """:meth:`Trajectory.peaks`, the quantities compared with the limits (its ``joint_speed``
    is the largest single |qdot_d,i|, not the norm)."""

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for JSON.

        Returns
        -------
        dict[str, Any]
            The CLI's keys (``duration``, ``peak_joint_speed``, ...) and ``peaks``.
        """
        return {**{f.name: getattr(self, f.name) for f in fields(self) if f.name != "peaks"},
                "peaks": dict(self.peaks)}


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory sampled uniformly at ``dt`` from t = 0 (frozen).

    The last sample is the first at or after the end of the motion (the plate at rest).
    """

    t: NDArray[np.float64]
    """(N,) time [s]."""
    x: NDArray[np.float64]
    """(N, 3) plate position [m]."""
    xdot: NDArray[np.float64]
    """(N, 3) plate velocity [m/s]."""
    xddot: NDArray[np.float64]
    """(N, 3) plate acceleration [m/s^2]."""
    q: NDArray[np.float64]
    """(N, 3) joint angles [rad] (inverse kinematics)."""
    qd: NDArray[np.float64]
    """(N, 3) joint speeds [rad/s] (J^-1 xdot)."""
    qdd: NDArray[np.float64]
    """(N, 3) joint accelerations [rad/s^2] (J^-1 (xddot - Jdot qdot))."""
    tau_ff: NDArray[np.float64]
    """(N, 3) feed-forward torques [N m] (nominal inverse dynamics)."""
    dt: float
    """Sampling period [s]."""
    law: str
    """Time law: "paper", "optimal" or "optimal-jerk"."""
    s: NDArray[np.float64]
    """(N,) arc length [m]."""
    sd: NDArray[np.float64]
    """(N,) path speed [m/s]."""
    sdd: NDArray[np.float64]
    """(N,) tangential acceleration [m/s^2]."""
    sddd: NDArray[np.float64]
    """(N,) path jerk [m/s^3] (0 where the law's acceleration jumps)."""
    limits: Limits
    """The limits the law was built for (and is checked against)."""
    accel_limit: str
    """Kind of the acceleration limit: tangential, norm or axis."""
    motion_time: float
    """Exact duration of the time law [s]."""
    path_name: str = "path"
    """Label of the path."""
    case: str = ""
    """Label of the case, if any."""
    info: dict[str, Any] = field(default_factory=dict, compare=False)
    """Solver facts (grid, solve times, sections)."""

    @property
    def duration(self) -> float:
        """Duration of the motion [s] (of the time law, not rounded to dt)."""
        return self.motion_time

    def peaks(self) -> dict[str, float]:
        """Peak speed, accelerations (tangential, norm, per axis), joint speed, torque, path jerk.

        Returns
        -------
        dict[str, float]
            :data:`PEAK_UNITS` name to peak, in SI units (m/s, m/s^2, rad/s, N m, m/s^3).
        """
        return {
            "speed": float(np.max(np.linalg.norm(self.xdot, axis=1))),
            "accel_tangential": float(np.max(np.abs(self.sdd))),
            "accel_norm": float(np.max(np.linalg.norm(self.xddot, axis=1))),
            "accel_axis": float(np.max(np.abs(self.xddot))),
            "joint_speed": float(np.max(np.abs(self.qd))),
            "torque": float(np.max(np.abs(self.tau_ff))),
            "jerk_path": float(np.max(np.abs(self.sddd))) if self.law == "optimal-jerk" else math.nan,
        }

    def limit_of(self, name: str) -> float:
        """The limit a peak of :meth:`peaks` is compared with (the acceleration limit
        applies to the kind chosen, but every kind is compared with a_max).

        Parameters
        ----------
        name : str
            A key of :meth:`peaks`.

        Returns
        -------
        float
            The limit in the peak's unit (inf where none is set).
        """
        L = self.limits
        return {"speed": L.v_max, "accel_tangential": L.a_max, "accel_norm": L.a_max, "accel_axis": L.a_max,
                "joint_speed": L.joint_speed, "torque": L.torque, "jerk_path": L.jerk}[name]

    def report(self) -> dict[str, dict[str, Any]]:
        """Each peak with its limit, unit, ratio, and whether the law is bound by it.

        Returns
        -------
        dict[str, dict[str, Any]]
            Peak name to peak, limit, unit, ratio (peak / limit) and applies.
        """
        out = {}
        for name, peak in self.peaks().items():
            lim = self.limit_of(name)
            binding = {"accel_tangential": "tangential", "accel_norm": "norm", "accel_axis": "axis"}.get(name)
            applies = binding is None or binding == self.accel_limit
            if name == "jerk_path":
                applies = self.law == "optimal-jerk"
            if self.law == "paper":  # the parabolic profile imposes v_max and a tangential a_max only
                applies = name in ("speed", "accel_tangential")
            out[name] = {"peak": peak, "limit": lim, "unit": PEAK_UNITS[name],
                         "ratio": peak / lim if math.isfinite(lim) else math.nan, "applies": applies}
        return out

    def summary(self, case: int | None = None) -> "TrajectorySummary":
        """The facts a certificate, the CLI and the report quote about this trajectory.

        Parameters
        ----------
        case : int, optional
            The case number, recorded.

        Returns
        -------
        TrajectorySummary
            Law, case, duration, peaks, samples and V_m's source facts.
        """
        return TrajectorySummary(
            case=case, law=self.law, duration=float(self.duration), dt=float(self.dt), samples=int(self.t.size),
            peak_joint_speed=float(np.max(np.linalg.norm(self.qd, axis=1))),
            peak_joint_accel=float(np.max(np.linalg.norm(self.qdd, axis=1))),
            peak_cartesian_speed=float(np.max(np.linalg.norm(self.xdot, axis=1))),
            peak_cartesian_accel=float(np.max(np.linalg.norm(self.xddot, axis=1))),
            peaks=self.peaks(),
        )

    def table(self) -> Table:
        """Duration and each peak against its limit (see :func:`peaks_table`).

        Returns
        -------
        Table
            One row per peak: value, limit, unit, per cent of the limit.
        """
        return peaks_table([self])

    def text(self) -> str:
        """The trajectory as text: what it is, and :meth:`table`.

        Returns
        -------
        str
            Several lines for a terminal.
        """
        head = (f"{self.case}, law '{self.law}', acceleration limit '{self.accel_limit}', {self.path_name}\n"
                f"duration {self.duration:.6f} s ({self.t.size} samples at {self.dt * 1e3:g} ms)\n")
        return head + "\n" + self.table().text()

    def __str__(self) -> str:
        return self.text()

    def plot(self, **kwargs: Any) -> Any:
        """The trajectory figure (see :func:`delta_ctrl.plotting.plot_trajectories`).

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plotting import plot_trajectories  # noqa: PLC0415

        return plot_trajectories([self], **kwargs)

    def columns(self) -> dict[str, NDArray[np.float64]]:
        """Every sampled quantity as named 1-D columns (for the exports).

        Returns
        -------
        dict[str, ndarray]
            Column name (``t``, ``x_x``, ..., ``xdot_x``, ..., ``tau_ff1``, ...) to its (N,) samples in SI units.
        """
        cols: dict[str, NDArray[np.float64]] = {"t": self.t, "s": self.s, "sd": self.sd, "sdd": self.sdd,
                                                "sddd": self.sddd}
        for name in ("x", "xdot", "xddot", "q", "qd", "qdd", "tau_ff"):
            arr = getattr(self, name)
            for k in range(3):
                cols[f"{name}{k + 1}" if name not in ("x", "xdot", "xddot") else f"{name}_{'xyz'[k]}"] = arr[:, k]
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the samples as CSV (one header line, SI units), atomically; return the path.

        Parameters
        ----------
        path : str | Path
            The file to write (replaced atomically if it exists).

        Returns
        -------
        Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        cols = self.columns()
        data = np.column_stack(list(cols.values()))
        header = ",".join(cols)
        return atomic_write(path, lambda fh: np.savetxt(fh, data, delimiter=",", header=header,
                                                         comments="", fmt="%.10g"))

    def to_npz(self, path: str | Path) -> Path:
        """Write the arrays and the metadata as NPZ, atomically; return the path.

        Parameters
        ----------
        path : str | Path
            The file to write (replaced atomically if it exists).

        Returns
        -------
        Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        arrays = {k: getattr(self, k) for k in ("t", "x", "xdot", "xddot", "q", "qd", "qdd", "tau_ff", "s", "sd", "sdd", "sddd")}
        meta = {"dt": self.dt, "law": self.law, "accel_limit": self.accel_limit, "duration": self.duration,
                "v_max": self.limits.v_max, "a_max": self.limits.a_max, "joint_speed": self.limits.joint_speed,
                "torque": self.limits.torque, "jerk": self.limits.jerk, "case": self.case, "path": self.path_name}
        return atomic_write(path, lambda fh: np.savez(fh, **arrays, **{k: np.asarray(v) for k, v in meta.items()}),
                             binary=True)


def peaks_table(trajectories: list[Trajectory]) -> Table:
    """One table of several time laws on the same limits: duration, then each peak with its
    percentage of the limit; ``*`` marks a limit the law imposes (the others are reported).

    Parameters
    ----------
    trajectories : list of Trajectory
        Usually the laws of one case on the same path.

    Returns
    -------
    Table
        One row per trajectory.
    """
    reports = [tr.report() for tr in trajectories]
    cols = (Column("quantity"), Column("unit"), Column("limit"),
            *[Column(f"{tr.law}: peak (% of limit)") for tr in trajectories])
    rows: list[tuple[Any, ...]] = [("duration", "ms", Cell("none"),
                                    *[Cell(f"{1e3 * tr.duration:.1f}", numeric=True) for tr in trajectories])]
    for name, unit in PEAK_UNITS.items():
        if name == "jerk_path" and not any(rp[name]["applies"] for rp in reports):
            continue
        cells = []
        for rp in reports:
            v = rp[name]
            if not math.isfinite(v["peak"]):
                cells.append(Cell("not computed"))
                continue
            ratio = f" ({100 * v['ratio']:.0f} %)" if math.isfinite(v["ratio"]) else ""
            cells.append(Cell(f"{v['peak']:.4g}{ratio}{' *' if v['applies'] else ''}", numeric=True))
        lim = reports[0][name]["limit"]
        rows.append((name, unit, lim if math.isfinite(lim) else Cell("none"), *cells))
    case = trajectories[0].case if trajectories else ""
    title = f"{case[:1].upper()}{case[1:]}: duration and peaks against the limits" if case else \
        "Duration and peaks against the limits"
    return Table(cols, tuple(rows), title=title,
                 notes=("* the law imposes this limit; the others are reported.",))


#: Memory of one trajectory sample while it is built [bytes]: ~ 60 doubles of series and temporaries.
_BYTES_PER_SAMPLE = 480


def build_trajectory(path: CompositePath, timing: PathTiming, model: DeltaModel, limits: Limits, accel_limit: str,
                     *, dt: float = 1e-3, law: str | None = None, case: str = "") -> Trajectory:
    """Sample a time law on a path at period ``dt``, in Cartesian and joint space.

    Parameters
    ----------
    path : CompositePath
        The plate's geometric path.
    timing : PathTiming
        The time law s(t).
    model : DeltaModel
        The robot's model.
    limits : Limits
        Recorded on the trajectory, for its report.
    accel_limit : str
        Kind of the acceleration limit, recorded likewise.
    dt : float
        Sampling period [s] (default 1 ms).
    law : str, optional
        Label; ``timing.law`` when omitted.
    case : str, optional
        Label of the case.

    Returns
    -------
    Trajectory
        Samples at t = 0, dt, ... until the plate is at rest.

    Raises
    ------
    WorkspaceError
        If a sample is unreachable or near a singularity.
    ConfigError
        If ``dt`` is outside [1e-6, 1] s or the duration is not finite.
    LimitError
        If the trajectory would have more samples than the limit (``--max-trajectory-samples``).
    """
    check_range("dt", dt, 1e-6, 1.0, unit="s")
    duration = float(timing.duration)
    if not math.isfinite(duration) or duration <= 0:
        raise ConfigError(f"the time law's duration is {duration!r} s: check the limits ({limits})")
    n_est = duration / dt + 1
    check_work("trajectory_samples", n_est, f"a trajectory of {duration:.6g} s at dt = {dt:g} s",
               estimate=f"{n_est:.3g} samples, about {n_est * _BYTES_PER_SAMPLE / 1e9:.3g} GB")
    n = int(math.ceil(duration / dt - 1e-9)) + 1
    t = dt * np.arange(n)
    s, sd, sdd, sddd = timing.sample(t)
    x, ps, pss = path.evaluate(s)
    xdot = ps * sd[:, None]
    xddot = ps * sdd[:, None] + pss * (sd * sd)[:, None]
    q = model.check_x_batch(x)
    J = model.batch("jacobian", q, check=False)
    qd = np.linalg.solve(J, xdot[:, :, None])[:, :, 0]
    Jd = model.batch("jacobian_dot", q, qd, check=False)
    qdd = np.linalg.solve(J, (xddot - np.einsum("nij,nj->ni", Jd, qd))[:, :, None])[:, :, 0]
    tau_ff = model.batch("inverse_dynamics", q, qd, qdd, check=False)
    return Trajectory(t=t, x=x, xdot=xdot, xddot=xddot, q=q, qd=qd, qdd=qdd, tau_ff=tau_ff, dt=float(dt),
                      law=law or timing.law, s=s, sd=sd, sdd=sdd, sddd=sddd, limits=limits,
                      accel_limit=accel_limit, motion_time=float(timing.duration), path_name=path.name,
                      case=case, info=dict(getattr(timing, "info", {})))


def make_trajectory(path: CompositePath, limits: Limits, law: str = "optimal", accel_limit: str = "norm", *,
                    model: DeltaModel | None = None, dt: float = 1e-3, n: int = 1000,
                    case: str = "") -> Trajectory:
    """Build the trajectory of ``path`` under ``limits`` with time law ``law``.

    Parameters
    ----------
    path : CompositePath
        The plate's geometric path.
    limits : Limits
        The limits the law must meet.
    law : {"paper", "optimal", "optimal-jerk"}
        ``paper``: the parabolic profile per segment with (v_max, a_max), whatever the
        other limits (its report says which it breaks); the others time-optimal.
    accel_limit : {"norm", "tangential", "axis"}
        Kind of acceleration limit of the optimal laws (and of the report).
    model : DeltaModel, optional
        The paper's robot when omitted.
    dt : float
        Sampling period [s].
    n : int
        Grid size of the optimal laws.
    case : str
        Label.

    Returns
    -------
    Trajectory
        The sampled trajectory (it meets every limit the law imposes).

    Raises
    ------
    InfeasibleLimitsError
        If the limits cannot be met (an optimal law), or the optimal-jerk law still breaks
        one on the samples after :data:`MAX_SLOWDOWNS` slow-downs.
    """
    if law not in TIME_LAWS:
        raise ConfigError(f"law must be one of {', '.join(TIME_LAWS)}, got {law!r}")
    if accel_limit not in ACCEL_LIMIT_KINDS:
        raise ConfigError(f"accel_limit must be one of {', '.join(ACCEL_LIMIT_KINDS)}, got {accel_limit!r}")
    mdl = model if model is not None else DeltaModel()
    path.check_workspace(mdl)
    if law == "paper":
        timing: PathTiming = paper_timing(path, limits.v_max, limits.a_max)
    elif law == "optimal":
        timing = time_optimal(path, mdl, limits, accel_limit, n=n)
        return build_trajectory(path, timing, mdl, limits, accel_limit, dt=dt, law=law, case=case)
    else:
        jt = time_optimal_jerk(path, mdl, limits, accel_limit, n=n)
        # Its limits hold at the knots of the jerk pieces; between them (and where the
        # curvature jumps) they may be exceeded a little: slow the law down uniformly until
        # every limit holds on the samples (jerk / c^3, accelerations / c^2, speeds / c).
        for _ in range(MAX_SLOWDOWNS):
            tr = build_trajectory(path, jt, mdl, limits, accel_limit, dt=dt, law=law, case=case)
            ratios = {k: v["ratio"] for k, v in tr.report().items() if v["applies"] and math.isfinite(v["ratio"])}
            name = max(ratios, key=ratios.__getitem__)
            if ratios[name] <= 1.0 + 1e-9:
                return tr
            jt = jt.slowed(math.sqrt(ratios[name]) * (1.0 + 1e-4))
        raise InfeasibleLimitsError(
            f"the optimal-jerk law still exceeds its {name} limit by {100 * (ratios[name] - 1):.3g} % on the "
            f"{dt:g} s samples after {MAX_SLOWDOWNS} uniform slow-downs")
    return build_trajectory(path, timing, mdl, limits, accel_limit, dt=dt, law=law, case=case)


def case_trajectory(case: int, law: str = "paper", accel_limit: str = "norm", *,
                    model: DeltaModel | None = None, dt: float = 1e-3, path: CompositePath | None = None) -> Trajectory:
    """The trajectory of the paper's case 1 or 2 (section 4) on the paper's path.

    Parameters
    ----------
    case : {1, 2}
        The paper's case (its limits).
    law : {"paper", "optimal", "optimal-jerk"}
        The time law: the paper's parabolic profile, time-optimal, or time-optimal with jerk limit.
    accel_limit : {"norm", "tangential", "axis"}
        How the acceleration limit a_max is read.
    model : DeltaModel, optional
        The paper's robot when omitted; its ``torque_limit`` is the torque limit.
    dt : float
        Sampling period [s] (default 1 ms).
    path : CompositePath, optional
        Another path under the case's limits (default :func:`paper_path`).

    Returns
    -------
    Trajectory
        The sampled trajectory.
    """
    spec = load_case(case_file(case))
    mdl = model if model is not None else DeltaModel()
    limits = case_limits(spec, mdl.params.torque_limit)
    return make_trajectory(path if path is not None else paper_path(), limits, law, accel_limit,
                           model=mdl, dt=dt, case=spec.name)
