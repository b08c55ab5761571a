"""Sampled-data closed-loop simulation: a controller at 1 kHz with zero-order hold on a plant.

One control period T (default 1 ms, the paper's sampling time) is one step:

1. the encoder reads q_m (:meth:`PlantSpec.measure`), the velocity estimate is updated
   (filtered difference of q_m, or the true velocity for ideal sensors);
2. the controller (eqs. (10)-(14), :mod:`delta_ctrl.controllers`) computes tau from
   q~ = q_d - q_m and q~dot = q_d dot - v;
3. tau is clipped to +-tau_max (if the plant saturates) and, with a one-sample
   computation delay, applied from the next sample on;
4. the plant, eq. (1) of the true robot with friction and the disturbance w (held over
   the period), is integrated over T by fixed-step RK4 with ``substeps`` sub-steps, the
   torque held constant (zero-order hold).

The step is one CasADi SX function of (state, reference, parameters). Its run-time
parameters are the gains, phi, a one-hot selection of the law, the encoder's offsets and
the plant vector (:data:`PLANT_VECTOR_NAMES`, :meth:`Simulator.plant_vector`): the true
robot's lumped masses (m_nt, I_b, m_g, which carry the payload, the mass errors and the
rotor inertia; the dynamics are the model's own M, C, G, parametric in them,
:attr:`~delta_ctrl.model.ModelFunctions.forward_dynamics_vr_theta`), the friction
coefficients b, f_c and v_s, the torque limit, the velocity filter's coefficient and the
encoder's resolution. The disturbance w(t), whatever its amplitude and frequency, is an
input of every sample. So one compiled function serves every controller, gain set and
plant realisation: tuning and sweeps evaluate thousands of them without compiling.

What stays *structural* (compiled in, one function per combination, see
:data:`~delta_ctrl.plant.STRUCTURE_FIELDS`) and why: the computation delay in samples
(it changes which torque the state carries, i.e. the shape of the recursion);
saturation on or off and the sensor chain (ideal sensors, or an encoder that rounds to
counts and a filtered difference), because turning them off at run time would need a
branch or a dummy value (a zero resolution divides by zero) in every step; the
control period dt and the RK4 sub-steps (the integrator's formula); the robot's
geometry and gravity (the kinematics are expanded symbolically); and the switching
function of each law, a different expression, selected at run time among the compiled
ones by the one-hot vector. Runs are evaluated by a ``mapaccum`` of the step
over chunks of samples, generated as C and compiled with gcc (cached on disk): no Python per step.
After the run the states are checked; NaN, inf, a configuration that leaves the
robot's workspace (unreachable or near a singularity) or a joint a quarter turn off its
reference raises :class:`~delta_ctrl.errors.SimulationError` with the time and the state. Many runs at once (:meth:`Simulator.run_many`): any mix of gain sets, laws, encoder
offsets and plant realisations sharing the structure map the chunk functions over the
runs on two threads, in one call per chunk.

The number of RK4 sub-steps, :data:`DEFAULT_SUBSTEPS`, comes from the convergence study
:func:`substep_study` on the paper's two cases: halving the 1 ms step (1 -> 2 sub-steps)
changes the RMSE of every law by at most 2e-8 (relative) on the nominal plant with each
switching function, and by at most 1e-3 on the lab plant with ``sat`` or ``tanh``. On the
lab plant with ``sign`` the RMSE moves by several per cent between *any* two settings,
1 or 8 sub-steps alike, even though the integrator itself converges at fourth order
(the state after the first step differs by 4.5e-9, 3.1e-10, 2.0e-11 rad between 1-2,
2-4, 4-8 sub-steps). The closed loop amplifies it: once a perturbation moves a joint
across an encoder count, the sign term switches at another sample and the run follows
another, equally plausible path. A constant disturbance of 1e-6 N m, a millionth of the
model mismatch, changes that RMSE by 9 % (case 1) to 24 % (case 2); 1e-9 N m, which
flips no count, by 2e-7. So that spread is a property of the quantised sign loop, not
integration error, and it is reported as such (:meth:`Simulator.ensemble`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Protocol, Sequence

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controllers import (CONTROL_LAWS, PARAMETER_NAMES, SWITCHES, ControllerSpec, control_torque, parameter_vector,
                          tracking_errors)
from .errors import ConfigError, SimulationError
from .gains import Gains
from .fileio import atomic_write
from .metrics import Metrics, tracking_metrics
from .model import DeltaModel
from .numeric import BoundedCache, compile_functions, evaluate_dense, map_threads
from .params import INERTIAL_PARAMETERS
if TYPE_CHECKING:  # pragma: no cover
    from .lyapunov import LyapunovMonitor
from .plant import STRUCTURE_FIELDS, PlantSpec, encoder_reading, filter_coefficient, friction_torque

__all__ = [
    "DEFAULT_DT",
    "DEFAULT_SUBSTEPS",
    "PLANT_VECTOR_NAMES",
    "Reference",
    "SimResult",
    "Simulator",
    "substep_study",
]

#: The paper's sampling time [s].
DEFAULT_DT = 1e-3
#: RK4 sub-steps per control period, from :func:`substep_study` (see its docstring).
DEFAULT_SUBSTEPS = 1
#: Samples per call of the compiled chunk functions: long chunks for the bulk of a run,
#: short ones for its end (so at most CHUNKS[-1] - 1 samples are computed in vain).
CHUNKS: tuple[int, int] = (256, 16)

#: A joint error |q_d - q| above this [rad] (a quarter turn) counts as divergence: the
#: kinematics are periodic in q, so a run spinning away would otherwise stay "valid".
MAX_JOINT_ERROR = np.pi / 2

#: (law, switch) pairs the compiled step can select at run time.
_COMBOS: tuple[tuple[str, str], ...] = tuple(
    (law, sw) for law in CONTROL_LAWS for sw in (SWITCHES if law != "npd" else ("sign",))
)
#: The run-time plant vector of the compiled step (:meth:`Simulator.plant_vector`), in order.
PLANT_VECTOR_NAMES: tuple[str, ...] = INERTIAL_PARAMETERS + (
    "viscous_friction", "coulomb_friction", "friction_smoothing", "torque_limit",
    "filter_coefficient", "encoder_resolution",
)
_N_STATE = 15  # q, qd, q_m(previous), v (velocity estimate), tau (computed at the previous sample)
_N_REF = 9  # q_d, qd_d, w
_N_GAINS = len(PARAMETER_NAMES)  # the gains and phi of the laws
_N_CONTROL = _N_GAINS + len(_COMBOS) + 3  # gains and phi, law selection, encoder offsets
_N_PARAM = _N_CONTROL + len(PLANT_VECTOR_NAMES)


class _TrajectoryLike(Protocol):
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    qd: NDArray[np.float64]
    x: NDArray[np.float64]


@dataclass(frozen=True)
class Reference:
    """The desired motion, sampled at the control period.

    Build it from a :class:`~delta_ctrl.trajectory.Trajectory` with
    :meth:`from_trajectory`, from arrays, or as a set-point with :meth:`hold`.
    """

    t: NDArray[np.float64]
    """(N,) sample times [s], uniform."""
    q: NDArray[np.float64]
    """(N, 3) desired joint angles q_d [rad]."""
    qd: NDArray[np.float64]
    """(N, 3) desired joint rates [rad/s]."""
    x: NDArray[np.float64]
    """(N, 3) desired plate positions x_d [m]."""

    def __post_init__(self) -> None:
        n = len(self.t)
        for name in ("q", "qd", "x"):
            a = getattr(self, name)
            if np.shape(a) != (n, 3):
                raise ConfigError(f"reference '{name}' must have shape ({n}, 3), got {np.shape(a)}")
        if n < 2:
            raise ConfigError(f"a reference needs at least 2 samples, got {n}")
        steps = np.diff(self.t)
        # np.allclose(steps, steps[0], rtol=1e-9, atol=1e-12), without its overhead
        if not np.all(np.abs(steps - steps[0]) <= 1e-12 + 1e-9 * abs(steps[0])) or steps[0] <= 0:
            raise ConfigError("reference samples must be uniform in time")

    @property
    def dt(self) -> float:
        """The sample time [s]."""
        return float(self.t[1] - self.t[0])

    @classmethod
    def from_trajectory(cls, traj: _TrajectoryLike) -> "Reference":
        """The reference of a trajectory (its t, q, qd and x).

        Parameters
        ----------
        traj : _TrajectoryLike
            Anything with ``t`` (N,) [s], ``q`` (N, 3) [rad], ``qd`` (N, 3) [rad/s] and ``x`` (N, 3) [m], e.g. a :class:`~delta_ctrl.trajectory.Trajectory`.

        Returns
        -------
        Reference
            The same samples as float arrays.
        """
        return cls(np.asarray(traj.t, float), np.asarray(traj.q, float),
                   np.asarray(traj.qd, float), np.asarray(traj.x, float))

    def with_lead_in(self, duration: float) -> "Reference":
        """This reference preceded by ``duration`` [s] of holding its first sample.

        The lead-in samples get negative times, so the original motion still starts at
        its own t[0]; see :meth:`SimResult.after` to keep only the motion.

        Parameters
        ----------
        duration : float
            Length of the hold [s], >= 0 (rounded to whole periods).

        Returns
        -------
        Reference
            The longer reference (``self`` when the lead-in rounds to no sample).
        """
        n0 = int(round(duration / self.dt))
        if duration < 0:
            raise ConfigError(f"lead-in must be >= 0 s, got {duration!r}")
        if n0 == 0:
            return self
        t0 = self.t[0] - self.dt * np.arange(n0, 0, -1)
        hold = np.ones((n0, 1))
        return Reference(
            np.concatenate([t0, self.t]), np.vstack([hold * self.q[0], self.q]),
            np.vstack([np.zeros((n0, 3)), self.qd]), np.vstack([hold * self.x[0], self.x]),
        )

    @classmethod
    def hold(cls, model: DeltaModel, x: ArrayLike, duration: float, dt: float = DEFAULT_DT) -> "Reference":
        """Hold the plate at ``x`` [m] for ``duration`` [s] (a set-point).

        Parameters
        ----------
        model : DeltaModel
            The robot's model.
        x : array_like
            Plate position [m], 3 entries (must be reachable).
        duration : float
            How long [s]; the reference has ``round(duration / dt) + 1`` samples.
        dt : float, optional
            Sample period [s] (default the control period, 1 ms).

        Returns
        -------
        Reference
            Constant q and x, zero speed, times from 0.
        """
        q = model.ik(x)
        n = int(round(duration / dt)) + 1
        return cls(np.arange(n) * dt, np.tile(q, (n, 1)), np.zeros((n, 3)), np.tile(model.fk(q), (n, 1)))


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run, sampled at the control period.

    Errors follow the paper: ``q~ = q_des - q`` and, in Cartesian space, ``x_des - x`` (the paper's q_d, x_d).
    """

    t: NDArray[np.float64]
    """(N,) [s]."""
    q: NDArray[np.float64]
    """(N, 3) true joint angles [rad]."""
    qd: NDArray[np.float64]
    """(N, 3) true joint rates [rad/s]."""
    tau: NDArray[np.float64]
    """(N, 3) torque applied to the plant over [t_k, t_k+1) [N m]."""
    x: NDArray[np.float64]
    """(N, 3) true plate position fk(q) [m]."""
    x_des: NDArray[np.float64]
    """(N, 3) desired plate position [m]."""
    q_des: NDArray[np.float64]
    """(N, 3) desired joint angles [rad]."""
    controller: ControllerSpec
    """The law and the switching function."""
    plant: str
    """The plant preset's name."""
    gains: Gains
    """The gains of the run."""
    info: dict[str, Any] = field(default_factory=dict)
    """dt, sub-steps and other settings of the run; ``"diverged"``: None, or what went wrong."""
    tau_command: NDArray[np.float64] | None = None
    """(N, 3) the controller's torque at t_k before the actuators' limit [N m] (equal to
    :attr:`tau` without saturation and delay); its peak against tau_max says whether the
    gains ask for more than the robot can give."""
    end_state: NDArray[np.float64] | None = None
    """(15,) the closed loop's whole state after the last sample: q, q dot, the previous
    encoder reading, the velocity estimate and the torque computed at the last sample (applied
    next, with a one-sample delay). A run of the next samples started from it
    (``Simulator.run_many(..., initial_states=[r.end_state])``) continues this run exactly:
    the same compiled step on the same numbers, bit for bit."""

    @property
    def errors(self) -> NDArray[np.float64]:
        """(N, 3) Cartesian tracking errors x_des - x [m]."""
        return self.x_des - self.x

    @property
    def joint_errors(self) -> NDArray[np.float64]:
        """(N, 3) joint errors q~ = q_des - q [rad]."""
        return self.q_des - self.q

    def after(self, t0: float) -> "SimResult":
        """The part of the run from time ``t0`` on (e.g. the motion after a lead-in).

        Parameters
        ----------
        t0 : float
            Start time [s] of the part kept (samples at or after it, within rounding).

        Returns
        -------
        SimResult
            The shorter run; ``info["from"]`` records ``t0``.
        """
        k = int(np.searchsorted(self.t, t0 - 1e-9 * max(1.0, abs(t0))))
        cut = {name: getattr(self, name)[k:] for name in ("t", "q", "qd", "tau", "x", "x_des", "q_des")}
        return SimResult(**cut, controller=self.controller, plant=self.plant, gains=self.gains,
                         info={**self.info, "from": float(t0)},
                         tau_command=None if self.tau_command is None else self.tau_command[k:],
                         end_state=self.end_state)

    def lyapunov(self, model: DeltaModel, qd_des: ArrayLike, qdd_des: ArrayLike, *,
                 bound_values: Mapping[str, float] | None = None) -> "LyapunovMonitor":
        """V of (18), its rate and the proof's bound (25) along this run (:mod:`delta_ctrl.lyapunov`).

        Parameters
        ----------
        model : DeltaModel
            The nominal model.
        qd_des, qdd_des : array_like, shape (N, 3)
            The reference's joint rates and accelerations at this run's samples.
        bound_values : mapping, optional
            The certificate's bounds (:meth:`Bounds.values`), for (25).

        Returns
        -------
        LyapunovMonitor
            V, its rates and the terms of (24)-(25) at each sample of the run.
        """
        from .lyapunov import lyapunov_monitor  # noqa: PLC0415

        return lyapunov_monitor(model, self.gains, self.t, self.q, self.qd, self.tau, self.q_des, qd_des, qdd_des,
                                law=self.controller.law, bound_values=bound_values,
                                label=f"{self.controller.title}, {self.plant}")

    def metrics(self) -> Metrics:
        """RMSE (34)-(35), maximum error, RMS torque and chattering index of the run.

        Returns
        -------
        Metrics
            The run's figures in SI units (m, N m).
        """
        return tracking_metrics(self.x, self.x_des, self.tau)

    def plot(self, **kwargs: Any) -> Any:
        """Tracking errors and torques; see :func:`delta_ctrl.plotting.plot_simulation`.

        Parameters
        ----------
        **kwargs : Any
            Passed on to the plotting function.

        Returns
        -------
        Any
            The matplotlib figure.
        """
        from .plotting import plot_simulation

        return plot_simulation([self], **kwargs)

    def to_npz(self, path: str | Path) -> Path:
        """Write the series to ``path`` (NPZ), atomically; return the path.

        Parameters
        ----------
        path : str | Path
            The file to write (replaced atomically if it exists).

        Returns
        -------
        Path
            ``path`` as a :class:`~pathlib.Path`.
        """
        arrays = dict(t=self.t, q=self.q, qd=self.qd, tau=self.tau, x=self.x, x_des=self.x_des,
                      q_des=self.q_des, errors=self.errors, law=self.controller.law,
                      switch=self.controller.switch, plant=self.plant)
        path = atomic_write(path, lambda fh: np.savez(fh, **arrays), binary=True)
        return path


#: Compiled closed loops kept in the process, keyed by (robot, structure, dt, sub-steps,
#: jit): the most recently used few (each structure of a sweep is one entry).
MAX_COMPILED_LOOPS = 16
_CHUNK_CACHE: BoundedCache[tuple[Any, ...], list[ca.Function]] = BoundedCache(MAX_COMPILED_LOOPS)

#: How run_many maps a batch, per simulator structure: "thread" or "serial", measured (see
#: :meth:`Simulator.parallel_mode`).
_PARALLEL_MODE: dict[tuple, str] = {}


class Simulator:
    """The closed loop of one plant structure, compiled once and run for any controller,
    gains and plant realisation of that structure.

    Parameters
    ----------
    model : DeltaModel
        The nominal model; the plant's true robot is derived from its parameters.
    plant : PlantSpec
        Mismatch, friction and sensor chain (:func:`delta_ctrl.plant.load_plant`): the
        default realisation of every run, and the structure
        (:data:`~delta_ctrl.plant.STRUCTURE_FIELDS`) every realisation given to
        :meth:`run_many` must share.
    dt : float, optional
        Control period T [s] (default 1 ms).
    substeps : int, optional
        RK4 sub-steps per period (default :data:`DEFAULT_SUBSTEPS`).
    jit : bool, optional
        Generate C code and compile it with gcc (default: as the model, i.e. when a C
        compiler is found). The library is cached on disk
        (:func:`delta_ctrl.numeric.compile_functions`): compiled once per machine.
    """

    def __init__(
        self,
        model: DeltaModel,
        plant: PlantSpec,
        *,
        dt: float = DEFAULT_DT,
        substeps: int = DEFAULT_SUBSTEPS,
        jit: bool | None = None,
    ) -> None:
        if not (np.isfinite(dt) and dt > 0):
            raise ConfigError(f"control period dt must be > 0, got {dt!r} s")
        if int(substeps) < 1:
            raise ConfigError(f"substeps must be >= 1, got {substeps!r}")
        self.model = model
        self.plant = plant
        self.dt = float(dt)
        self.substeps = int(substeps)
        self.jit = model.jit if jit is None else bool(jit)
        self.structure = plant.structure()
        key = self._key = (model.params, tuple(self.structure.values()), self.dt, self.substeps, self.jit)
        self._encoder, self.step_function, *chunks = _CHUNK_CACHE.get_or_build(key, self._build)
        self.chunk_functions: dict[int, ca.Function] = dict(zip(CHUNKS, chunks))
        self._many: dict[tuple[int, int, int], ca.Function] = {}
        self._plant_vectors: dict[PlantSpec, NDArray[np.float64]] = {}
        #: Threads of :meth:`run_many`'s mapped call (:func:`~delta_ctrl.numeric.map_threads`:
        #: the machine's two cores, or fewer under :func:`~delta_ctrl.numeric.thread_limit`;
        #: a sweep's worker processes use 1 each, so that K processes use K cores). With more
        #: than one, a batch runs on them or serially, whichever measured faster (:attr:`parallel_mode`).
        self.threads = map_threads()

    # ------------------------------------------------------------------ building
    def _build(self) -> list[ca.Function]:
        structure, dt = self.structure, self.dt
        fd = self.model.functions.forward_dynamics_vr_theta

        z = ca.SX.sym("z", _N_STATE)
        r = ca.SX.sym("r", _N_REF)
        p = ca.SX.sym("p", _N_PARAM)
        q, qd, qm_prev, v_prev, tau_prev = (z[3 * i: 3 * i + 3] for i in range(5))
        q_d, qd_d, w = r[0:3], r[3:6], r[6:9]
        gains_p, select, offset = p[:_N_GAINS], p[_N_GAINS:_N_GAINS + len(_COMBOS)], p[_N_GAINS + len(_COMBOS):_N_CONTROL]
        plant_p = dict(zip(PLANT_VECTOR_NAMES, ca.vertsplit(p[_N_CONTROL:])))
        theta = ca.vertcat(*[plant_p[name] for name in INERTIAL_PARAMETERS])

        def measure(qq: ca.SX, off: ca.SX, resolution: ca.SX) -> ca.SX:
            return encoder_reading(qq, off, resolution) if structure["quantised"] else qq

        qm = measure(q, offset, plant_p["encoder_resolution"])
        if structure["ideal_sensors"]:
            v = qd
        else:
            a = plant_p["filter_coefficient"]
            v = a * v_prev + (1.0 - a) * (qm - qm_prev) / dt
        e, ed = tracking_errors(q_d, qm, qd_d, v)
        tau_c = 0
        for k, (law, sw) in enumerate(_COMBOS):
            tau_c = tau_c + select[k] * control_torque(ControllerSpec(law, sw), e, ed, gains_p)
        tau_cmd = tau_c  # the controller's torque before the actuators' limit
        if structure["saturate"]:
            tau_max = plant_p["torque_limit"]
            tau_c = ca.fmin(ca.fmax(tau_c, -tau_max), tau_max)
        tau_applied = tau_prev if structure["delay_samples"] == 1 else tau_c

        def rhs(qq: ca.SX, vv: ca.SX) -> tuple[ca.SX, ca.SX]:
            friction = friction_torque(vv, plant_p["viscous_friction"], plant_p["coulomb_friction"],
                                       plant_p["friction_smoothing"])
            return vv, fd(qq, vv, tau_applied - friction - w, theta)

        h = dt / self.substeps
        qn, vn = q, qd
        for _ in range(self.substeps):
            k1 = rhs(qn, vn)
            k2 = rhs(qn + h / 2 * k1[0], vn + h / 2 * k1[1])
            k3 = rhs(qn + h / 2 * k2[0], vn + h / 2 * k2[1])
            k4 = rhs(qn + h * k3[0], vn + h * k3[1])
            qn, vn = (qn + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
                      vn + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]))
        # Outputs of sample k besides the next state: the torque applied over the period,
        # the plate position fk(q_k) and the conditioning of q_k (for the divergence check).
        nominal = self.model.functions
        disc, kappa_a, kappa_b = nominal.conditioning(q)
        outs = ca.cse([ca.vertcat(qn, vn, qm, v, tau_c), tau_applied, nominal.fk(q),
                       ca.vertcat(disc, kappa_a, kappa_b), tau_cmd])
        step = ca.Function("closed_loop_step", [z, r, p], outs, ["z", "r", "p"],
                           ["z_next", "tau", "x", "cond", "tau_cmd"])

        q_s, o_s, d_s = ca.SX.sym("q", 3), ca.SX.sym("offset", 3), ca.SX.sym("resolution")
        functions = [ca.Function("encoder", [q_s, o_s, d_s], [measure(q_s, o_s, d_s)]), step]
        for size in CHUNKS:
            zs = ca.MX.sym("z0", _N_STATE)
            rs = ca.MX.sym("R", _N_REF, size)
            ps = ca.MX.sym("p", p.numel())
            out = step.mapaccum(f"closed_loop_{size}", size)(zs, rs, ca.repmat(ps, 1, size))
            functions.append(ca.Function(f"closed_loop_chunk_{size}", [zs, rs, ps], out,
                                         ["z0", "R", "p"], ["Z", "tau", "x", "cond", "tau_cmd"]))
        if self.jit:
            functions = compile_functions(functions, "delta_ctrl_closed_loop")
        return functions

    # ------------------------------------------------------------------ running
    def plant_vector(self, plant: PlantSpec | None = None) -> NDArray[np.float64]:
        """The run-time vector of a plant realisation, in :data:`PLANT_VECTOR_NAMES` order.

        Parameters
        ----------
        plant : PlantSpec, optional
            A realisation with this simulator's structure (default: the simulator's plant).

        Returns
        -------
        ndarray
            The true robot's lumped masses (m_nt, I_b, m_g) with the plant's payload and
            mass errors, friction b, f_c, v_s, the robot's torque limit, the velocity
            filter's coefficient exp(-2 pi f_c dt) and the encoder's resolution [rad]
            (0 for an exact sensor).

        Raises
        ------
        ConfigError
            If ``plant`` differs from the simulator's structure, naming the field.
        """
        plant = self.plant if plant is None else plant
        cached = self._plant_vectors.get(plant)
        if cached is not None:
            return cached.copy()
        self._check_structure(plant)
        true = plant.true_params(self.model.params)
        values = dict(zip(INERTIAL_PARAMETERS, true.inertial_vector()))
        values.update(
            viscous_friction=plant.viscous_friction, coulomb_friction=plant.coulomb_friction,
            friction_smoothing=plant.friction_smoothing, torque_limit=self.model.params.torque_limit,
            filter_coefficient=filter_coefficient(plant.velocity_filter_hz, self.dt),
            encoder_resolution=plant.encoder_resolution,
        )
        vector = np.array([values[name] for name in PLANT_VECTOR_NAMES], dtype=float)
        if len(self._plant_vectors) < 4096:  # PlantSpec is frozen: its vector never changes
            self._plant_vectors[plant] = vector.copy()
        return vector

    def _check_structure(self, plant: PlantSpec) -> None:
        if not isinstance(plant, PlantSpec):
            raise ConfigError(f"plants must be PlantSpec realisations, got {type(plant).__name__}")
        theirs = plant.structure()
        for name in STRUCTURE_FIELDS:
            if theirs[name] != self.structure[name]:
                raise ConfigError(
                    f"plant '{plant.name}': '{name}' = {theirs[name]!r} differs from the simulator's "
                    f"{self.structure[name]!r} (plant '{self.plant.name}'); a structural field needs its own Simulator"
                )

    def parameters(
        self, gains: Gains, spec: ControllerSpec, encoder_offset: ArrayLike | None = None,
        plant: PlantSpec | None = None,
    ) -> NDArray[np.float64]:
        """The run-time parameter vector of one run.

        Gains and phi, the one-hot law selection, the encoder offsets, and the plant
        vector of ``plant`` (:meth:`plant_vector`; default the simulator's plant).

        Parameters
        ----------
        gains : Gains
            The gains of the laws (10)-(14).
        spec : ControllerSpec
            The law and its switching function.
        encoder_offset : array_like, optional
            Where the encoder's counts lie [rad], 3 entries (default zeros).
        plant : PlantSpec, optional
            A realisation of the simulator's plant structure (default the simulator's plant).

        Returns
        -------
        ndarray
            1-d: gains and phi (13), the law selection, the offsets (3), then the plant vector.
        """
        return np.concatenate([self._control_vector(gains, spec, encoder_offset), self.plant_vector(plant)])

    @staticmethod
    def _control_vector(gains: Gains, spec: ControllerSpec, encoder_offset: ArrayLike | None) -> NDArray[np.float64]:
        """Gains and phi, the one-hot law selection and the encoder offsets."""
        select = np.zeros(len(_COMBOS))
        combo = (spec.law, "sign" if spec.law == "npd" else spec.switch)
        select[_COMBOS.index(combo)] = 1.0
        offset = np.zeros(3) if encoder_offset is None else np.asarray(encoder_offset, dtype=float)
        if offset.shape != (3,):
            raise ConfigError(f"encoder offset must have 3 entries, got shape {offset.shape}")
        return np.concatenate([parameter_vector(gains, spec.boundary_layer), select, offset])

    def initial_state(self, reference: Reference, encoder_offset: ArrayLike | None = None,
                      plant: PlantSpec | None = None) -> NDArray[np.float64]:
        """Start on the reference (at rest, or moving as it does), the motors off before t = 0.

        Parameters
        ----------
        reference : Reference
            The run's reference; the state starts at its first sample.
        encoder_offset : array_like, optional
            Where the encoder's counts lie [rad], 3 entries (default zeros).
        plant : PlantSpec, optional
            Its encoder resolution (default the simulator's plant).

        Returns
        -------
        ndarray
            Shape (15,): q [rad], qd [rad/s], the encoder reading q_m [rad], the velocity estimate [rad/s], the held torque (zeros) [N m].
        """
        q0, qd0 = reference.q[0], reference.qd[0]
        offset = np.zeros(3) if encoder_offset is None else np.asarray(encoder_offset, dtype=float)
        resolution = np.array([(plant or self.plant).encoder_resolution])
        qm0 = evaluate_dense(self._encoder, [q0, offset, resolution])[0].ravel()
        return np.concatenate([q0, qd0, qm0, qd0, np.zeros(3)])

    def encoder_offsets(self, n: int, seed: int = 0) -> NDArray[np.float64]:
        """``n`` random encoder offsets, uniform in [0, Delta) per joint (zeros for an exact sensor).

        Parameters
        ----------
        n : int
            Number of offsets.
        seed : int, optional
            Seed of the random (or scrambled Sobol) draws.

        Returns
        -------
        ndarray
            Shape (n, 3) [rad].
        """
        rng = np.random.default_rng(seed)
        return rng.uniform(0.0, 1.0, (n, 3)) * self.plant.encoder_resolution

    def _inputs(self, reference: Reference, disturbance: ArrayLike | None,
                plant: PlantSpec | None = None) -> NDArray[np.float64]:
        if abs(reference.dt - self.dt) > 1e-12 * max(1.0, self.dt):
            raise ConfigError(f"reference sampled every {reference.dt:g} s, the controller runs every {self.dt:g} s")
        n = len(reference.t)
        plant = plant or self.plant
        if plant.disturbance_amplitude > 0:
            w = np.asarray(ca.DM(plant.disturbance(ca.DM(reference.t).T)).full()).T
        else:
            w = np.zeros((n, 3))
        if disturbance is not None:
            extra = np.asarray(disturbance, dtype=float)
            if extra.shape != (n, 3):
                raise ConfigError(f"disturbance must have shape ({n}, 3), got {extra.shape}")
            w = w + extra
        R = np.hstack([reference.q, reference.qd, w])
        pad = _segments(n)[-1][1] - n
        if pad:
            R = np.vstack([R, np.repeat(R[-1:], pad, axis=0)])
        return R

    def run(
        self,
        reference: Reference | _TrajectoryLike,
        gains: Gains,
        spec: ControllerSpec | None = None,
        *,
        disturbance: ArrayLike | None = None,
    ) -> SimResult:
        """Simulate one closed-loop run.

        Parameters
        ----------
        reference : Reference or Trajectory
            The desired motion, sampled at ``dt``.
        gains : Gains
            The gains of the laws (10)-(14).
        spec : ControllerSpec, optional
            Law and switching function (default NPD-SMC with sign).
        disturbance : array_like, shape (N, 3), optional
            An extra w(t) [N m] added to the plant's own, held over each period.

        Returns
        -------
        SimResult
            The run sampled at the control period: q, qd, tau, x and the reference.

        Raises
        ------
        SimulationError
            On NaN, inf, or a state outside the robot's workspace, with its time.
        """
        return self.run_many(reference, [gains], [spec or ControllerSpec()],
                             disturbances=None if disturbance is None else [disturbance])[0]

    def ensemble(
        self,
        reference: Reference | _TrajectoryLike,
        gains: Gains,
        specs: Sequence[ControllerSpec],
        n: int = 16,
        *,
        seed: int = 0,
        check: bool = True,
    ) -> list[list[SimResult]]:
        """``n`` runs of each controller, differing only in the encoder's offset.

        With a quantising encoder and sign switching the sampled closed loop is
        discontinuous: a perturbation that moves a joint across one encoder count changes
        the RMSE by several per cent (see the module docstring). Its RMSE is then a random
        variable, and what can be compared is its distribution over realisations that a
        real robot would equally produce (the encoder's count boundaries lie anywhere
        relative to the joint's zero). With an exact sensor all realisations are the same
        and one run is made.

        Parameters
        ----------
        reference : Reference or Trajectory
            The desired motion, sampled at ``dt``.
        gains : Gains
            The gains of the laws (10)-(14), the same for every run.
        specs : sequence of ControllerSpec
            The controllers (law, switching function, phi) to run.
        n : int
            Realisations per controller (1 with an exact sensor).
        seed : int
            Seed of the encoder offsets.
        check : bool
            Raise on a diverging run (default); else mark it (:meth:`run_many`).

        Returns
        -------
        list of list of SimResult
            ``result[k][j]``: controller ``specs[k]``, realisation j; all realisations of all
            controllers run in one batched call.
        """
        if n < 1:
            raise ConfigError(f"an ensemble needs n >= 1 runs, got {n}")
        n = n if self.plant.encoder_counts else 1
        offsets = self.encoder_offsets(n, seed)
        runs = self.run_many(reference, [gains], [s for s in specs for _ in range(n)],
                             encoder_offsets=[o for _ in specs for o in offsets], check=check)
        return [runs[k * n:(k + 1) * n] for k in range(len(specs))]

    def run_many(
        self,
        reference: Reference | _TrajectoryLike,
        gains: Sequence[Gains],
        specs: Sequence[ControllerSpec],
        *,
        disturbances: Sequence[ArrayLike | None] | None = None,
        encoder_offsets: Sequence[ArrayLike | None] | None = None,
        plants: Sequence[PlantSpec] | None = None,
        initial_states: Sequence[ArrayLike | None] | None = None,
        check: bool = True,
    ) -> list[SimResult]:
        """Simulate several runs on the same reference at once, in one mapped call.

        The runs are mapped either serially or on two threads, whichever was faster on this
        machine: the first batch of at least two runs of a simulator structure is evaluated
        both ways (the same results) and timed, and the faster mapping serves every later
        batch of that structure (:attr:`parallel_mode` tells which). On this 2-core machine
        under the other helpers' load threads won by 1.0-1.6x when measured (issue 16), but
        the measurement decides, not that figure. A single run is one call of the compiled
        chunks chained (no mapping), and so is each run with :attr:`threads` = 1 (a sweep's
        worker process, which is one core): the same numbers as a serial map, without
        building one per batch size.

        Every argument is per run; a sequence of length 1 is used for every run, so
        (gain set x realisation) batches are the outer product laid out by the caller.

        Parameters
        ----------
        reference : Reference or Trajectory
            The desired motion, sampled at ``dt``.
        gains : sequence of Gains
            The gains of each run (10)-(14).
        specs : sequence of ControllerSpec
            The controller of each run (law, switching function, phi).
        disturbances : sequence of array_like (N, 3) or None, optional
            An extra w(t) [N m] per run, added to its plant's own.
        encoder_offsets : sequence of array_like (3,) or None, optional
            Where each run's encoder counts lie [rad] (:meth:`encoder_offsets`).
        plants : sequence of PlantSpec, optional
            Plant realisations (default: the simulator's plant); each must share the
            simulator's structure. Their continuous values enter at run time: no compile.
        initial_states : sequence of array_like (15,) or None, optional
            Start each run from this whole loop state (the :attr:`SimResult.end_state` of
            a run of the preceding samples, with the same gains, law, offsets and plant)
            instead of at rest on the reference's first sample: a run split in two is
            the unsplit run exactly. None (default, or per run): :meth:`initial_state`.
        check : bool, optional
            Raise on the first diverging run (default). With False no run raises: each
            result's ``info["diverged"]`` holds the message, or None (e.g. for a tuner,
            to which a diverging candidate is infeasible, not an error).

        Returns
        -------
        list of SimResult
            One per run, in order.

        Raises
        ------
        ConfigError
            On sequences of unequal length (other than 1), a plant of another structure
            (naming the field), or a reference sampled at another period.
        SimulationError
            If a run diverges, naming the run, its controller and the time.
        """
        ref = reference if isinstance(reference, Reference) else Reference.from_trajectory(reference)
        m = max(len(gains), len(specs), len(disturbances or [None]), len(encoder_offsets or [None]),
                len(plants or [None]))
        gains = _per_run(gains, m, "gains")
        specs = _per_run(specs, m, "specs")
        dists = _per_run(list(disturbances) if disturbances is not None else [None], m, "disturbances")
        offs = _per_run(list(encoder_offsets) if encoder_offsets is not None else [None], m, "encoder_offsets")
        plant_list = _per_run(list(plants) if plants is not None else [self.plant], m, "plants")
        starts = _per_run(list(initial_states) if initial_states is not None else [None], m, "initial_states")
        n = len(ref.t)
        inputs: dict[int, NDArray[np.float64]] = {}  # runs without their own disturbance share their plant's
        Rs = []
        for d, pl in zip(dists, plant_list):
            if d is None:
                if id(pl) not in inputs:
                    inputs[id(pl)] = self._inputs(ref, None, pl)
                Rs.append(inputs[id(pl)])
            else:
                Rs.append(self._inputs(ref, d, pl))
        vectors: dict[int, NDArray[np.float64]] = {}
        for pl in plant_list:
            if id(pl) not in vectors:
                vectors[id(pl)] = self.plant_vector(pl)
        P = np.stack([np.concatenate([self._control_vector(g, s, o), vectors[id(pl)]])
                      for g, s, o, pl in zip(gains, specs, offs, plant_list)])
        Z0 = np.stack([self.initial_state(ref, o, pl) if z is None else _loop_state(z)
                       for o, pl, z in zip(offs, plant_list, starts)])
        total = Rs[0].shape[0]
        states = np.empty((m, total + 1, _N_STATE))
        torques = np.empty((m, total, 3))
        xs = np.empty((m, total, 3))
        cond = np.empty((m, total, 5))
        commanded = np.empty((m, total, 3))
        states[:, 0] = Z0
        # one thread (a sweep's worker): one call of the single-run function per run, its
        # outputs written in place; what a serial map computes, without building a
        # Function.map per batch size (~0.13 s each, paid again by every worker process)
        blocks = _run_blocks(m) if self.threads > 1 else [(k, k + 1) for k in range(m)]
        for a, b in blocks:  # power-of-two blocks: a few mapped functions serve any batch size
            mb = b - a
            R = Rs[a] if mb == 1 else np.concatenate(Rs[a:b])
            Z, T, X, D, U = self._evaluate_batch(total, mb, [Z0[a:b], R, P[a:b]])
            states[a:b, 1:] = Z.T.reshape(mb, total, _N_STATE)
            torques[a:b] = T.T.reshape(mb, total, 3)
            xs[a:b] = X.T.reshape(mb, total, 3)
            cond[a:b] = D.T.reshape(mb, total, 5)
            commanded[a:b] = U.T.reshape(mb, total, 3)
        # one check of the whole run: a diverging run computes NaN to the end, harmlessly
        problems = self._problems(states, cond[:, :n], ref, specs)
        if check:
            for problem in problems:
                if problem:
                    raise SimulationError(problem)
        return [
            SimResult(
                t=ref.t.copy(), q=states[k, :n, 0:3].copy(), qd=states[k, :n, 3:6].copy(),
                tau=torques[k, :n].copy(), x=xs[k, :n].copy(), x_des=ref.x.copy(), q_des=ref.q.copy(),
                controller=specs[k], plant=plant_list[k].name, gains=gains[k],
                info={"dt": self.dt, "substeps": self.substeps, "diverged": problems[k]},
                tau_command=commanded[k, :n].copy(), end_state=states[k, n].copy(),
            )
            for k in range(m)
        ]

    def _run_function(self, total: int) -> ca.Function:
        """One run of ``total`` samples (a whole number of chunks): the compiled chunks, chained.

        An MX Function calling the compiled chunk functions one after the other, so that a
        run is one call from Python (arguments packed and results unpacked once).
        """
        key = (total, 1, 0)
        fn = self._many.get(key)
        if fn is None:
            pieces = [stop - start for start, stop in _segments(total)]
            if len(pieces) == 1:
                fn = self.chunk_functions[pieces[0]]
            else:
                z0 = ca.MX.sym("z0", _N_STATE)
                R = ca.MX.sym("R", _N_REF, total)
                p = ca.MX.sym("p", _N_PARAM)
                outs: list[list[ca.MX]] = [[], [], [], [], []]
                z, start = z0, 0
                for K in pieces:
                    res = self.chunk_functions[K](z, R[:, start:start + K], p)
                    for acc, o in zip(outs, res):
                        acc.append(o)
                    z = res[0][:, -1]
                    start += K
                fn = ca.Function(f"closed_loop_run_{total}", [z0, R, p], [ca.horzcat(*o) for o in outs],
                                 ["z0", "R", "p"], ["Z", "tau", "x", "cond", "tau_cmd"])
            self._many[key] = fn
        return fn

    def _mapped(self, total: int, m: int, mode: str) -> ca.Function:
        """A run of ``total`` samples mapped over ``m`` runs, ``"serial"`` or on :attr:`threads` threads."""
        threads = self.threads if mode == "thread" else 1
        key = (total, m, threads)
        fn = self._many.get(key)
        if fn is None:
            base = self._run_function(total)
            fn = base.map(m, "thread", threads) if threads > 1 else base.map(m, "serial")
            self._many[key] = fn
        return fn

    @property
    def parallel_mode(self) -> str | None:
        """How :meth:`run_many` maps a batch here: ``"thread"`` (on :attr:`threads` threads) or
        ``"serial"``, measured on the first batch of this structure (None before it; always
        serial with ``threads = 1``)."""
        return "serial" if self.threads <= 1 else _PARALLEL_MODE.get((self._key, self.threads))

    def _evaluate_batch(self, total: int, m: int, args: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
        """Evaluate ``m`` runs in one call, mapped on threads or serially, whichever measured faster."""
        if m == 1:
            return evaluate_dense(self._run_function(total), args)
        key = (self._key, self.threads)
        mode = _PARALLEL_MODE.get(key)
        if mode is not None:
            return evaluate_dense(self._mapped(total, m, mode), args)
        times = {}
        for name in ("serial", "thread"):  # the same batch both ways (identical results), once
            fn = self._mapped(total, m, name)
            t0 = time.perf_counter()
            out = evaluate_dense(fn, args)
            times[name] = time.perf_counter() - t0
        _PARALLEL_MODE[key] = min(times, key=lambda k: times[k])
        return out

    def _problems(self, states: NDArray[np.float64], cond: NDArray[np.float64], ref: Reference,
                  specs: Sequence[ControllerSpec]) -> list[str | None]:
        """Per run, the message of its first bad state in ``states[:, :n]`` (runs x samples x state), or None.

        ``cond`` (runs x n x 5) holds the conditioning (disc, kappa_A, kappa_B) of those
        states' q, computed inside the compiled step. The message names the run, its
        controller, the time, what is wrong and the last finite state before it.
        """
        n = cond.shape[1]
        out: list[str | None] = []
        tol = self.model.singularity_tolerance
        with np.errstate(invalid="ignore"):  # all runs at once; the detailed search only on a problem
            if (np.isfinite(states[:, :n, 0:6]).all()
                    and np.abs(ref.q - states[:, :n, 0:3]).max() <= MAX_JOINT_ERROR
                    and cond[:, :, 0].min() > 0 and cond[:, :, 1:].min() >= tol):
                return [None] * states.shape[0]
        for k in range(states.shape[0]):
            block = states[k, :n]
            finite = np.all(np.isfinite(block[:, 0:6]), axis=1)
            with np.errstate(invalid="ignore"):
                off = finite & (np.abs(ref.q - block[:, 0:3]).max(axis=1) > MAX_JOINT_ERROR)
            problems = []  # (index, reason); the earliest is reported, the first listed on a tie
            if not finite.all():
                problems.append((int(np.argmin(finite)), "the state is not finite"))
            if off.any():
                problems.append((int(np.argmax(off)), f"a joint is more than {MAX_JOINT_ERROR:.4g} rad off its reference"))
            c = cond[k]
            found = self.model.conditioning_problem(block[:, 0:3], c[:, 0], c[:, 1], c[:, 2:].T)
            if found:
                problems.append(found)
            if problems:
                i, why = min(problems, key=lambda p: p[0])
                j = i if finite[i] or i == 0 else i - 1  # the last finite state
                s = states[k, j]
                which = f" at t = {ref.t[j]:.4f} s" if j != i else ""
                run = f" (run {k}, {specs[k].title})" if states.shape[0] > 1 else f" ({specs[k].title})"
                out.append(
                    f"simulation diverged{run} at t = {ref.t[i]:.4f} s: {why}; state{which}: "
                    f"q = ({', '.join(f'{v:.4g}' for v in s[0:3])}) rad, "
                    f"qd = ({', '.join(f'{v:.4g}' for v in s[3:6])}) rad/s"
                )
            else:
                out.append(None)
        return out

    # ------------------------------------------------------------------ baseline
    def run_python_loop(self, reference: Reference | _TrajectoryLike, gains: Gains,
                        spec: ControllerSpec | None = None) -> NDArray[np.float64]:
        """The same run as a Python loop calling :attr:`step_function` per step (for benchmarks).

        Returns the (N, 3) joint angles, without checks.

        Parameters
        ----------
        reference : Reference | _TrajectoryLike
            The desired motion, sampled at ``dt``.
        gains : Gains
            The gains of the laws (10)-(14).
        spec : ControllerSpec, optional
            Law and switching function (default NPD-SMC with sign).

        Returns
        -------
        ndarray
            Shape (N, 3): the true joint angles [rad] at the samples.
        """
        ref = reference if isinstance(reference, Reference) else Reference.from_trajectory(reference)
        R = self._inputs(ref, None)
        p = ca.DM(self.parameters(gains, spec or ControllerSpec()))
        # the same initial state and inputs as :meth:`run`
        z = ca.DM(self.initial_state(ref))
        out = np.empty((len(ref.t), 3))
        for k in range(len(ref.t)):
            out[k] = np.asarray(z[0:3]).ravel()
            z = self.step_function(z, R[k], p)[0]
        return out


#: Runs per mapped call are powers of two up to this (a batch of m runs is its binary
#: decomposition), so that one or two mapped functions serve batches of any size (a
#: tuner's generations vary in size). Small on purpose: building a ``Function.map`` grows
#: faster than its size (2 runs of 9040 samples 22 ms, 8 runs 0.23 s, 32 runs 1.1 s,
#: measured in issue 16), and a simulator builds one per run length, while evaluating 48
#: runs as 24 calls of two was no slower than one call of 32 and one of 16 (the case-1
#: comparison, creation included: 0.5-0.8 s against 1.1-2.2 s). Every run is the same
#: compiled computation whatever the block, so the results do not depend on it.
MAX_RUN_BLOCK = 2


def _run_blocks(m: int) -> list[tuple[int, int]]:
    """Run ranges [a, b) covering m runs, each of a power-of-two length <= MAX_RUN_BLOCK."""
    out, a = [], 0
    size = MAX_RUN_BLOCK
    while a < m:
        while size > m - a:
            size //= 2
        out.append((a, a + size))
        a += size
    return out


def _segments(n: int) -> list[tuple[int, int]]:
    """Sample ranges [start, stop) covering n samples: long chunks, then short ones."""
    big, small = CHUNKS
    out = [(k, k + big) for k in range(0, (n // big) * big, big)]
    start = out[-1][1] if out else 0
    while start < n:
        out.append((start, start + small))
        start += small
    return out


def _loop_state(z: ArrayLike) -> NDArray[np.float64]:
    """A given initial loop state (:attr:`SimResult.end_state`), checked for its shape.

    Not for finiteness: a state that is not finite is a divergence at the run's first
    sample, reported as such by the run's check like any other."""
    a = np.asarray(z, dtype=float)
    if a.shape != (_N_STATE,):
        raise ConfigError(f"an initial state must have {_N_STATE} entries (SimResult.end_state), got shape {a.shape}")
    return a


def _per_run(items: Sequence[Any], m: int, name: str) -> list[Any]:
    items = list(items)
    if len(items) == 1:
        return items * m
    if len(items) != m:
        raise ConfigError(f"{name}: expected 1 or {m} entries, got {len(items)}")
    return items


def substep_study(
    model: DeltaModel,
    plant: PlantSpec,
    reference: Reference | _TrajectoryLike,
    gains: Gains,
    specs: Sequence[ControllerSpec],
    substeps: Sequence[int] = (1, 2, 4, 8),
    *,
    dt: float = DEFAULT_DT,
    jit: bool | None = None,
) -> list[dict[str, Any]]:
    """How the RMSE of each controller changes as the RK4 sub-step is halved.

    Returns, for each number of sub-steps n, the RMSE of each law and the largest
    relative change of any RMSE against the run with n/2 sub-steps (None for the
    first). :data:`DEFAULT_SUBSTEPS` is the smallest n whose change is below 0.1 %
    on the paper's case 1 and 2 trajectories for every law, on the nominal plant with
    each switching function and on the lab plant with ``sat`` (``tests/test_compare.py``
    repeats that check); see the module docstring for the lab plant with ``sign``.

    Parameters
    ----------
    model : DeltaModel
        The robot's model.
    plant : PlantSpec
        The simulated plant (a preset or a realisation).
    reference : Reference | _TrajectoryLike
        The desired motion, sampled at ``dt``.
    gains : Gains
        The gains of the laws (10)-(14).
    specs : Sequence[ControllerSpec]
        The controllers compared (one RMSE each, keyed by law).
    substeps : Sequence[int], optional
        RK4 sub-steps per control period, increasing (default 1, 2, 4, 8).
    dt : float, optional
        Control period [s].
    jit : bool, optional
        Compile the step (default: when a C compiler is present).

    Returns
    -------
    list[dict[str, Any]]
        One row per n: ``substeps``, ``rmse`` (law to RMSE [m]) and ``max_rel_change`` against n/2 (None first).
    """
    rows: list[dict[str, Any]] = []
    previous: list[float] | None = None
    for n in substeps:
        sim = Simulator(model, plant, dt=dt, substeps=n, jit=jit)
        res = sim.run_many(reference, [gains], list(specs))
        rmse = [r.metrics().rmse for r in res]
        change = None if previous is None else max(abs(a - b) / b for a, b in zip(rmse, previous))
        rows.append({"substeps": n, "rmse": dict(zip([s.law for s in specs], rmse)), "max_rel_change": change})
        previous = rmse
    return rows
