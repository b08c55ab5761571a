"""The constants of properties P1-P2, assumptions 1-3 and the theorem, computed from the model.

The paper's theorem (section 3.2, conditions (15)-(17)) treats these as "known constants";
here they are computed over a :class:`~delta_ctrl.workspace.Workspace`:

- ``beta1 = min lambda_min(M(q))`` and ``beta2 = max lambda_max(M(q))``, property P1, eq. (4).
  The paper writes ``beta1 <= ||M_n(q)|| <= beta2``; the proof uses them as spectral bounds
  (``||M_n v|| <= beta2 ||v||`` in (25), and ``v^T M_n v >= beta1 ||v||^2`` for V to be
  positive definite), so the extreme eigenvalues are what we compute.
- ``K_c = max ||C(q, qd)||_2 / ||qd||``, property P2, eq. (5) (C is linear in qd, so this is
  the maximum over unit qd).
- ``K_G = max ||G(q)||``, eq. (5).
- ``mu = max ||C(q, qd)||_2`` over the workspace and ``||qd|| <= V_m`` (the theorem's mu).
  It is computed on its own; since C is linear in qd it equals ``K_c V_m`` exactly, which
  the two computations confirm to within their sampling and refinement tolerances.
- ``V_m``, Assumption 1, eq. (7): given, or the trajectory's peak ``||qd_d||`` times a stated
  safety factor (:meth:`Workspace.speed_bound`).
- ``alpha = max_t ||qdd_d + lambda qd_d||``, Assumption 3, eq. (9), along trajectory samples.
- ``l_d = max ||d||``, Assumption 2, eq. (8), with d of eq. (3)::

      d = Delta M(q) qdd + Delta C(q, qd) qd + Delta G(q) + w,   Delta X = X_true - X_nominal,
      w = b qd + c + w_ext,   |c_i| <= f_c,   ||w_ext|| <= w_max,

  over the workspace, ``||qd|| <= V_m``, the mass and payload ranges of the
  :class:`~delta_ctrl.mismatch.Mismatch`, and the real accelerations: either
  ``||qdd|| <= acceleration_bound`` when the mismatch states one, or (default) every
  ``qdd = M_true^-1 (tau - C_true qd - G_true - w)`` with ``|tau_i| <= torque_limit``. The
  Coulomb term is relaxed to the box ``|c_i| <= f_c`` (it covers sgn(qd) and stiction).
  The true M, C, G are the model's own, parametric in the lumped masses
  (``ModelFunctions.*_theta``, linear in them) at those of the true masses
  (:func:`~delta_ctrl.params.lumped_masses`), never a second copy of the equations.

Method (each bound): a scrambled Sobol sequence over the workspace and the auxiliary
variables (sampled where their extreme lies: unit speed directions on the sphere; for mu
and l_d speeds on the sphere ``||qd|| = V_m``, as ``||C(q, s v)|| = s ||C(q, v)||``; since d
is affine in tau, the Coulomb term and w_ext, those at the vertices of their boxes and on
the sphere of their ball, where the maximum of the norm of an affine map lies; the masses
anywhere in their box), the refinement then searching the whole sets, evaluated in batches through the model's CasADi Functions (``Function.map``,
JIT-compiled when a C compiler is present), with the running extreme recorded at 10^4,
10^5 and 10^6 samples; then local optimisation (IPOPT through ``casadi.nlpsol``, exact
Hessians) from a few of the best, well separated samples. Norms and extreme eigenvalues
become smooth objectives through unit vectors: ``lambda_max(M) = max_{|w|<=1} w^T M w``,
``||A||_2^2 = max_{|w|<=1} |A w|^2``, ``lambda_min(M) = min_{|w|=1} w^T M w``. Each optimum
is projected into the feasible set and evaluated again exactly; it replaces the best
sample only if it is better. The reported point reproduces the reported value.

Code layout (as toppra's constraint classes): each sampled bound is a small stateless
class, a :class:`SampledBound` (:class:`Beta1`, :class:`Beta2`, :class:`CoriolisGain` for
K_c, :class:`GravityBound` for K_G, :class:`CoriolisSpeedBound` for mu,
:class:`DisturbanceBound` for l_d, in :data:`SAMPLED_BOUNDS`), holding what is particular
to it: its state blocks and unit-cube columns, the decoding of samples, the exact batched
evaluation, the refinement objective (built on a :class:`RefinementNLP`), the auxiliary
start and the projection. :class:`BoundsEngine` runs the same sampling and refinement for
all and holds the caches. A new bound is one more class and one more entry there.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from .config import as_array, check_count, check_range
from .gains import RANGES as GAIN_RANGES
from .errors import ConfigError, WorkspaceError
from .mismatch import Mismatch
from .model import DeltaModel, _unstack
from .params import lumped_masses
from .numeric import compile_functions, keyed_library, merge_subexpressions, evaluate_blocks, evaluate_dense, map_points, map_threads, run_solver
from .tables import Cell, Column, Table, count_text
from .workspace import SpeedBound, Workspace, sobol_chunks

__all__ = [
    "Bound",
    "Bounds",
    "BoundsEngine",
    "SampledBound",
    "Beta1",
    "Beta2",
    "CoriolisGain",
    "GravityBound",
    "CoriolisSpeedBound",
    "DisturbanceBound",
    "MassEigenvalueBound",
    "CoriolisBound",
    "RefinementNLP",
    "SAMPLED_BOUNDS",
    "sampled_bound",
    "compute_bounds",
    "alpha_bound",
    "speed_bound",
    "CHECKPOINTS",
    "BOUND_NAMES",
    "describe_point",
]

#: Sample counts at which the running extreme of each bound is recorded.
CHECKPOINTS: tuple[int, ...] = (10**4, 10**5, 10**6)

#: The bounds of the certificate, in the order of the JSON and the tables.
BOUND_NAMES: tuple[str, ...] = ("beta1", "beta2", "K_c", "K_G", "mu", "V_m", "alpha", "l_d")

_UNITS = {
    "beta1": "kg m^2", "beta2": "kg m^2", "K_c": "kg m^2", "K_G": "N m", "mu": "N m s/rad",
    "V_m": "rad/s", "alpha": "rad/s^2", "l_d": "N m",
}
_DESCRIPTIONS = {
    "beta1": "min lambda_min(M(q))",
    "beta2": "max lambda_max(M(q))",
    "K_c": "max ||C(q,qd)||_2 / ||qd||",
    "K_G": "max ||G(q)||",
    "mu": "max ||C(q,qd)||_2, ||qd|| <= V_m",
    "V_m": "joint speed bound (A1)",
    "alpha": "max ||qdd_d + lambda qd_d|| (A3)",
    "l_d": "max ||d|| of eq. (3) (A2)",
}

#: Sobol points per sampling chunk: its (chunk, 21) arrays stay below numpy's 4 MiB threshold for
#: transparent huge pages, whose first touch costs 15 times that of small pages on the target
#: machine (a fresh process touches every page once); a multiple of :data:`_BLOCK`.
_CHUNK = 20_000
#: Points per mapped call within a chunk (creating a map costs time in proportion to its size).
_BLOCK = 10_000
_POOL = 64
_STARTS = 3
#: l_d has many local maxima (vertices of the torque and mass boxes): more starts.
_STARTS_L_D = 6
_IPOPT = {
    "ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 200,
    "ipopt.tol": 1e-10, "ipopt.acceptable_tol": 1e-8, "error_on_fail": False,
    "show_eval_warnings": False,
}


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Bound:
    """One computed bound: its value, where it is attained, and how it converged.

    Attributes
    ----------
    name : str
        One of :data:`BOUND_NAMES`.
    value : float
        The bound (the best of the samples and the refinement).
    argmax : dict
        The point where ``value`` is attained (for beta1, the minimiser): ``q`` [rad],
        ``x`` [m] for Cartesian workspaces, and ``qd``, ``params`` ... where relevant.
    convergence : tuple of (str, float)
        ``("10000", v), ("100000", v), ..., ("refined", v)``: the running extreme after
        that many samples, then after local refinement.
    unit : str
        SI unit of the value.
    """

    name: str
    value: float
    argmax: dict[str, Any]
    convergence: tuple[tuple[str, float], ...] = ()
    unit: str = ""

    @property
    def description(self) -> str:
        """What the bound is, in one line."""
        return _DESCRIPTIONS.get(self.name, self.name)

    def as_dict(self) -> dict[str, Any]:
        """``{"value", "argmax", "convergence", "unit", "description"}`` for JSON.

        Returns
        -------
        dict[str, Any]
            The value, argmax, convergence record (``{checkpoint: value}``), unit and description.
        """
        return {
            "value": self.value,
            "argmax": self.argmax,
            "convergence": {k: v for k, v in self.convergence},
            "unit": self.unit,
            "description": self.description,
        }


@dataclass(frozen=True)
class Bounds:
    """All bounds of the certificate (those that could be computed; others are None)."""

    beta1: Bound
    beta2: Bound
    K_c: Bound
    K_G: Bound
    mu: Bound | None = None
    V_m: Bound | None = None
    alpha: Bound | None = None
    l_d: Bound | None = None
    workspace: Workspace = field(default_factory=Workspace)
    mismatch: Mismatch | None = None
    samples: int = 0
    lam: float | None = None
    """The lambda alpha was computed with."""
    seconds: float = 0.0
    """Wall time of the computation [s]."""

    def get(self, name: str) -> Bound | None:
        """The bound called ``name`` (None when it was not computed).

        Parameters
        ----------
        name : str
            One of :data:`BOUND_NAMES`.

        Returns
        -------
        Bound | None
            The bound, or None when the inputs did not allow it (mu, V_m, alpha, l_d).
        """
        return getattr(self, name)

    def values(self) -> dict[str, float]:
        """``{name: value}`` of the computed bounds.

        Returns
        -------
        dict[str, float]
            Value of each computed bound in its SI unit, in the order of :data:`BOUND_NAMES`.
        """
        return {n: b.value for n in BOUND_NAMES if (b := self.get(n)) is not None}

    def as_dict(self) -> dict[str, Any]:
        """``{name: {"value", "argmax", ...}}`` of the computed bounds, for JSON.

        Returns
        -------
        dict[str, Any]
            :meth:`Bound.as_dict` of each computed bound, keyed by name.
        """
        return {n: b.as_dict() for n in BOUND_NAMES if (b := self.get(n)) is not None}

    def checkpoints(self) -> list[int]:
        """The sample counts of the convergence record (10^4, 10^5, ... up to :attr:`samples`).

        Returns
        -------
        list[int]
            Increasing sample counts, the last one :attr:`samples`.
        """
        return list(dict.fromkeys([c for c in CHECKPOINTS if c < self.samples] + [self.samples]))

    def table(self) -> Table:
        """The bounds as rows: the running extreme at each checkpoint (6 significant digits, so
        that the convergence shows), the value after refinement, unit, where it is attained.

        V_m and alpha come from the trajectory's samples exactly (no Sobol sampling): their
        checkpoint cells read "exact".

        Returns
        -------
        Table
            One row per computed bound, with notes on the exact bounds and on mu / (K_c V_m).
        """
        marks = self.checkpoints()
        cols = (Column("bound"), Column("definition"), *[Column(f"n = {count_text(m)}", fmt=".6g") for m in marks],
                Column("value", fmt=".6g"), Column("unit"), Column("attained at"))
        rows = []
        for name in BOUND_NAMES:
            bd = self.get(name)
            if bd is None:
                continue
            conv = dict(bd.convergence)
            sampled = any(str(m) in conv for m in marks)
            cells = [conv.get(str(m), Cell("not reached")) if sampled else Cell("exact") for m in marks]
            rows.append((name, bd.description, *cells, bd.value, bd.unit, describe_point(bd.argmax)))
        notes = []
        if any(r[2] == Cell("exact") for r in rows):
            notes.append("exact: V_m and alpha are the maxima over the trajectory's samples (no sampling).")
        if self.mu is not None and self.K_c is not None and self.V_m is not None and self.K_c.value * self.V_m.value > 0:
            notes.append(f"mu / (K_c V_m) = {self.mu.value / (self.K_c.value * self.V_m.value):.9f} "
                         "(1 in exact arithmetic: C is linear in qd).")
        return Table(cols, tuple(rows), title=f"Bounds over {self.workspace.region.describe()} "
                                               f"({count_text(self.samples)} Sobol samples per bound, then IPOPT)",
                     notes=tuple(notes))

    def text(self) -> str:
        """The bounds as text (the rows of :meth:`table`).

        Returns
        -------
        str
            The table as aligned plain text, one line per bound.
        """
        return self.table().text()

    def __str__(self) -> str:
        return self.text()


def _vec(v: Sequence[float], scale: float = 1.0, fmt: str = ".4g") -> str:
    return "(" + ", ".join(format(scale * float(x), fmt) for x in v) + ")"


def describe_point(arg: Mapping[str, Any]) -> str:
    """Where a bound is attained, in one short line (plate position in mm, speeds, the time).

    The perturbation parameters of l_d's maximiser are counted, not listed (they are in
    the JSON output, ``argmax.params``).

    Parameters
    ----------
    arg : Mapping[str, Any]
        A :attr:`Bound.argmax`.

    Returns
    -------
    str
        E.g. ``"x = (12.3, -4.5, -400.0) mm, qd direction (0.10, 0.70, -0.71)"``; ``"n/a"`` when empty.
    """
    if "source" in arg:  # V_m
        return str(arg["source"]) + (f", t = {arg['t']:.4g} s" if arg.get("t") is not None else "")
    parts = []
    if "index" in arg:  # alpha
        parts.append(f"t = {arg['t']:.4g} s" if "t" in arg else f"sample {arg['index']}")
    elif "x" in arg:
        parts.append("x = " + _vec(arg["x"], 1e3, ".1f") + " mm")
    elif "q" in arg:
        parts.append("q = " + _vec(arg["q"], 180.0 / math.pi, ".1f") + " deg")
    if "qd_direction" in arg:
        parts.append("qd direction " + _vec(arg["qd_direction"], 1.0, ".2f"))
    elif "qd" in arg and "index" not in arg:
        parts.append("qd = " + _vec(arg["qd"], 1.0, ".3g") + " rad/s")
    if "params" in arg:
        parts.append(f"{len(arg['params'])} mismatch parameters (JSON: argmax.params)")
    return ", ".join(parts) if parts else "n/a"


# ---------------------------------------------------------------------------- helpers
def _sphere(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Area-uniform unit vectors from two unit-cube columns."""
    z = 2.0 * u[:, 0] - 1.0
    phi = 2.0 * math.pi * u[:, 1]
    s = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def _vertex(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vertices of the cube [-1, 1]^k from k unit-cube columns (the sign of 2u - 1)."""
    return np.where(u < 0.5, -1.0, 1.0)


def _sym3_extreme_eigenvalues(S: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(lambda_min, lambda_max) of a stack (N, 3, 3) of symmetric matrices, in closed form.

    The trigonometric solution of the characteristic cubic (Smith, Comm. ACM 4(4), 1961),
    vectorised: ``S = q 1 + p B`` with ``q = tr S / 3``, ``p = sqrt(tr (S - q 1)^2 / 6)``,
    ``r = det B / 2``, ``phi = acos(r) / 3``; ``lambda_max = q + 2 p cos(phi)``,
    ``lambda_min = q + 2 p cos(phi + 2 pi / 3)``: accurate to a few ulps of ``max |lambda|``
    away from repeated eigenvalues; the rows near one go to LAPACK (the tests compare).
    """
    return _sym3_extremes(S[:, 0, 0], S[:, 1, 1], S[:, 2, 2], S[:, 0, 1], S[:, 0, 2], S[:, 1, 2], lambda rows: S[rows])


def _sym3_extremes(a00: NDArray[np.float64], a11: NDArray[np.float64], a22: NDArray[np.float64],
                   a01: NDArray[np.float64], a02: NDArray[np.float64], a12: NDArray[np.float64],
                   matrices: Callable[[NDArray[np.bool_]], NDArray[np.float64]]
                   ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`_sym3_extreme_eigenvalues` from the diagonal and the upper entries; ``matrices(rows)``
    gives the (k, 3, 3) matrices of the rows that go to LAPACK."""
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    p = np.sqrt(p2)
    with np.errstate(divide="ignore", invalid="ignore"):
        det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
        r = np.where(p > 0, det / (2.0 * p2 * p), 0.0)
    phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
    lo, hi = q + 2.0 * p * np.cos(phi + 2.0 * math.pi / 3.0), q + 2.0 * p * np.cos(phi)
    # Near a repeated eigenvalue (|r| -> 1) acos amplifies the rounding of r to sqrt(eps):
    # there LAPACK (a few rows: e.g. the robot's axis of symmetry, where M has a double eigenvalue).
    near = ~(np.abs(r) < 1.0 - 1e-6)
    if near.any():
        ev = np.linalg.eigvalsh(matrices(near))
        lo[near], hi[near] = ev[:, 0], ev[:, -1]
    return lo, hi


def _spectral_norm(A: NDArray[np.float64]) -> NDArray[np.float64]:
    """||A_k||_2 of a stack (N, 3, 3): the square root of the largest eigenvalue of A^T A.

    The six distinct entries of A^T A are the dot products of A's columns, summed over the
    rows in order (as ``einsum("nji,njk->nik")``, whose values they equal), without the
    (N, 3, 3) product.
    """
    col = [[A[:, j, i] for j in range(3)] for i in range(3)]
    g = {(i, k): col[i][0] * col[k][0] + col[i][1] * col[k][1] + col[i][2] * col[k][2]
         for i in range(3) for k in range(i, 3)}

    def matrices(rows: NDArray[np.bool_]) -> NDArray[np.float64]:
        return np.stack([np.stack([g[min(i, k), max(i, k)][rows] for k in range(3)], axis=-1)
                         for i in range(3)], axis=-2)

    hi = _sym3_extremes(g[0, 0], g[1, 1], g[2, 2], g[0, 1], g[0, 2], g[1, 2], matrices)[1]
    return np.sqrt(np.clip(hi, 0.0, None))


def _clip_ball(v: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    n = float(np.linalg.norm(v))
    return v * (radius / n) if n > radius else v


def _progress(enabled: bool) -> Callable[[str], None]:
    if not enabled:
        return lambda msg: None

    def show(msg: str) -> None:
        sys.stderr.write("\r" + msg.ljust(60))
        sys.stderr.flush()

    return show


def _compile(fn: ca.Function, jit: bool) -> ca.Function:
    """``fn`` (SX) with its common subexpressions merged, compiled to C when ``jit`` (as the model's batched path,
    cached on disk: a process that finds it merges nothing, :func:`~delta_ctrl.numeric.compile_functions`)."""
    if jit:
        return compile_functions([fn], f"delta_ctrl_bounds_{fn.name()}", ("-O1",), merge=True)[0]
    return merge_subexpressions(fn)


# ---------------------------------------------------------------------------- the bound classes
State = dict[str, NDArray[np.float64]]


class RefinementNLP:
    """The refinement NLP of one bound while it is built: decision blocks, their boxes, constraints.

    The workspace point ``p`` comes first (its box and constraints from the workspace region);
    a bound adds its own blocks with :meth:`add` and its ball or sphere constraints with
    :meth:`norm_le`, then returns its objective from :meth:`SampledBound.objective`.

    Parameters
    ----------
    engine : BoundsEngine
        Supplies the model (joint angles ``q`` of ``p`` as an expression, the model's
        CasADi functions) and the workspace region.

    Attributes
    ----------
    p, q : casadi.SX
        The workspace point (3,) and its joint angles (3,) [rad], an expression of ``p``.
    V : casadi.SX
        The joint speed bound V_m [rad/s], a parameter of the NLP.
    functions : ModelFunctions
        The nominal model's CasADi functions (mass_matrix, coriolis_matrix, gravity).
    blocks : dict of casadi.SX
        The decision blocks in the order of the decision vector, ``p`` first.
    lbx, ubx : list of float
        Lower and upper box bounds of the decision vector.
    g, lbg, ubg : list
        The constraint expressions and their lower and upper bounds.
    """

    def __init__(self, engine: BoundsEngine) -> None:
        reg = engine.workspace.region
        self.p = ca.SX.sym("p", 3)
        self.q = engine.workspace.q_expr(engine.model, self.p)
        self.functions = engine.model.functions
        self.V = ca.SX.sym("V")
        self.blocks: dict[str, ca.SX] = {"p": self.p}
        self.lbx, self.ubx = [list(b) for b in reg.variable_bounds()]
        self.g, self.lbg, self.ubg = (list(x) for x in reg.constraints(self.p))

    def add(self, key: str, size: int, lo: float | Sequence[float], hi: float | Sequence[float]) -> ca.SX:
        """A new decision block ``key`` of ``size`` entries within the box ``[lo, hi]``.

        Parameters
        ----------
        key : str
            Name of the block; the same key as in the sampled states (``v``, ``qd``, ...) or
            ``u`` for the auxiliary unit vector of a norm or an eigenvalue.
        size : int
            Number of entries.
        lo, hi : float or sequence of float
            Box bounds of the entries (one for all, or one per entry); ``-inf``/``inf`` for none.

        Returns
        -------
        casadi.SX
            The block's symbol, a column of ``size`` entries.
        """
        s = ca.SX.sym(key, size)
        self.blocks[key] = s
        self.lbx.extend(np.broadcast_to(lo, (size,)).tolist())
        self.ubx.extend(np.broadcast_to(hi, (size,)).tolist())
        return s

    def norm_le(self, s: ca.SX, r2: ca.SX | float, equal: bool = False) -> None:
        """Constrain ``||s||^2 <= r2``, or ``= r2`` with ``equal``.

        The equality serves objectives homogeneous in ``s``: their maximum is on the sphere,
        and the equality keeps IPOPT away from the saddle at ``s = 0``.

        Parameters
        ----------
        s : casadi.SX
            A decision block.
        r2 : casadi.SX or float
            The squared radius (a number or an expression of the parameter ``V``).
        equal : bool
            The sphere instead of the ball.
        """
        self.g.append(ca.sumsqr(s) - r2)
        self.lbg.append(0.0 if equal else -ca.inf)
        self.ubg.append(0.0)


class SampledBound:
    """One bound computed by sampling and local refinement: how to sample, evaluate and refine it.

    As toppra's constraint classes, each bound is a small class that knows its own
    variables; the :class:`BoundsEngine` runs the same sampling and refinement for all.
    Instances hold no state: the engine passes itself (model, workspace, mismatch and the
    caches of the disturbance function) to every method.

    Attributes
    ----------
    name : str
        The bound's name in :data:`BOUND_NAMES`.
    sense : str
        ``"max"`` or ``"min"`` (beta1 is a minimum).
    blocks : tuple of str
        The state blocks besides the workspace point ``p`` (``v`` unit speed direction,
        ``qd`` joint speed, ``theta``, ``a``, ``c``, ``w`` for l_d); reported in the argmax.
    dims : int
        The unit-cube columns of the Sobol sequence the bound uses (a prefix of each row).
    starts : int
        Default number of well separated best samples the refinement starts from.
    """

    name: ClassVar[str] = ""
    sense: ClassVar[str] = "max"
    blocks: ClassVar[tuple[str, ...]] = ()
    dims: ClassVar[int] = 3
    starts: ClassVar[int] = _STARTS
    #: The model quantities :meth:`evaluate` reads, each ``(function, blocks)``: a field of
    #: :class:`~delta_ctrl.model.ModelFunctions`, or ``"disturbance"`` (d of eq. (3)), at the
    #: joint angles and the state blocks named (as :meth:`term_args` gives them). A sampling
    #: pass evaluates those of all its bounds in one compiled call (:meth:`BoundsEngine.sample`).
    terms: ClassVar[tuple[tuple[str, tuple[str, ...]], ...]] = ()
    #: Bounds of one family refine on one NLP (built once per engine): the same objective,
    #: sense and constraints of the decision variables and of the NLP's parameter ``V``
    #: (:meth:`nlp_speed`). None: the bound's own NLP.
    nlp_family: ClassVar[str | None] = None

    def nlp_speed(self, V_m: float) -> float:
        """The value of the NLP's parameter ``V`` when this bound is refined at the joint speed bound ``V_m``.

        Parameters
        ----------
        V_m : float
            The joint speed bound [rad/s].

        Returns
        -------
        float
            ``V_m`` (K_c: 1, its speeds are unit directions on the same sphere constraint as mu's).
        """
        return V_m

    @property
    def needs_speed(self) -> bool:
        """True when the bound is taken over joint speeds ``||qd|| <= V_m`` (V_m is required)."""
        return "qd" in self.blocks

    def term_args(self, state: State) -> State:
        """The state blocks as the :attr:`terms` take them (default: as decoded).

        Parameters
        ----------
        state : dict of ndarray
            ``p`` and the bound's blocks, one row per point.

        Returns
        -------
        dict of ndarray
            The blocks the terms name, one row per point.
        """
        return state

    def quantities(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                   shared: dict[str, Any] | None) -> list[NDArray[np.float64]]:
        """The :attr:`terms` at each state: from ``shared`` when a sampling pass put them there, else evaluated.

        Parameters
        ----------
        engine : BoundsEngine
            The engine (model, disturbance function).
        state : dict of ndarray
            ``p`` and the bound's blocks, one row per point.
        Q : ndarray, shape (N, 3)
            The joint angles [rad] of ``p``.
        shared : dict, optional
            Results shared between the bounds of one batch (``("terms", name)``: this bound's).

        Returns
        -------
        list of ndarray
            Each term, (N, 3) or (N, 3, 3).
        """
        got = None if shared is None else shared.get(("terms", self.name))
        if got is not None:
            return got
        args = self.term_args(state)
        return [engine.term(fn, Q, *[args[b] for b in blocks]) for fn, blocks in self.terms]

    def decode(self, engine: BoundsEngine, U: NDArray[np.float64], V_m: float, *,
               points: NDArray[np.float64] | None = None) -> State:
        """Unit-cube rows to the states of this bound.

        Parameters
        ----------
        engine : BoundsEngine
            The engine (its workspace maps the first three columns to points).
        U : ndarray, shape (N, >= dims)
            Rows of the Sobol sequence in the unit cube.
        V_m : float
            The joint speed bound [rad/s] (unused by bounds without speeds).
        points : ndarray, shape (N, 3), optional
            ``engine.workspace.from_unit(U[:, :3])`` when already computed (a sampling pass
            decodes the same rows for every bound).

        Returns
        -------
        dict of ndarray
            ``p`` (N, 3) workspace points (Cartesian [m] or joint [rad]) and the bound's blocks.
        """
        return {"p": engine.workspace.from_unit(U[:, :3]) if points is None else points}

    def evaluate(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                 shared: dict[str, Any] | None) -> NDArray[np.float64]:
        """The exact value of the bound at each state.

        Parameters
        ----------
        engine : BoundsEngine
            The engine (model, mismatch, disturbance function).
        state : dict of ndarray
            ``p`` and the bound's blocks, one row per point.
        Q : ndarray, shape (N, 3)
            The joint angles [rad] of ``p``.
        shared : dict, optional
            Results shared between the bounds of one batch (same ``p``).

        Returns
        -------
        ndarray, shape (N,)
            The bound's quantity at each point, in its unit (:attr:`Bound.unit`).
        """
        raise NotImplementedError(f"{type(self).__name__} does not define evaluate")

    def objective(self, engine: BoundsEngine, nlp: RefinementNLP) -> ca.SX:
        """Add the bound's blocks and constraints to ``nlp`` and return the objective.

        Parameters
        ----------
        engine : BoundsEngine
            The engine (model, mismatch, disturbance expression).
        nlp : RefinementNLP
            The NLP under construction, with the workspace point already in it.

        Returns
        -------
        casadi.SX
            A smooth objective whose extreme (in :attr:`sense`) is the bound, or its square
            (norms enter squared); see :meth:`objective_scale`.
        """
        raise NotImplementedError(f"{type(self).__name__} does not define objective")

    def objective_scale(self, start_value: float) -> float:
        """The objective at a start whose bound value is ``start_value`` (IPOPT's scaling).

        Parameters
        ----------
        start_value : float
            The bound's value at the start.

        Returns
        -------
        float
            ``start_value ** 2``: the norms enter the objective squared.
        """
        return start_value**2

    def aux_start(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        """The initial auxiliary unit vector ``u`` of the NLP at one start.

        Parameters
        ----------
        engine : BoundsEngine
            The engine (model).
        state : dict of ndarray
            The start, one row per block.
        Q : ndarray, shape (1, 3)
            Its joint angles [rad].

        Returns
        -------
        ndarray, shape (3,)
            The extreme eigen- or singular vector at the start.
        """
        raise NotImplementedError(f"{type(self).__name__} has no auxiliary vector")

    def project(self, engine: BoundsEngine, st: State, V: float) -> State:
        """Pull an optimum back into the feasible set (IPOPT may overshoot by its tolerance).

        Parameters
        ----------
        engine : BoundsEngine
            The engine (workspace region, mismatch boxes).
        st : dict of ndarray
            One point: ``p`` (3,) and the bound's blocks, 1-d.
        V : float
            The joint speed bound [rad/s].

        Returns
        -------
        dict of ndarray
            The same blocks, projected: ``p`` into the workspace region, the rest into their
            balls, spheres or boxes.
        """
        out = dict(st)
        out["p"] = engine.workspace.region.project(st["p"])
        return out


class MassEigenvalueBound(SampledBound):
    """beta1 / beta2 of property P1, eq. (4): the extreme eigenvalues of M(q) [kg m^2].

    The methods documented on :class:`SampledBound`, for this bound: no blocks besides
    ``p``; :meth:`evaluate` gives lambda_min or lambda_max of M(q) [kg m^2], one evaluation
    of M's eigenvalues per batch serving both (``shared["M_eig"]``); the objective is the
    Rayleigh quotient ``u^T M(q) u`` over the unit sphere of ``u`` (not squared: its
    :meth:`objective_scale` is the value itself), started from M's extreme eigenvector.
    """

    #: 0 for lambda_min (beta1), 1 for lambda_max (beta2).
    which: ClassVar[int] = 0
    terms = (("mass_matrix", ()),)

    def evaluate(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                 shared: dict[str, Any] | None) -> NDArray[np.float64]:
        eig = None if shared is None else shared.get("M_eig")
        if eig is None:
            eig = _sym3_extreme_eigenvalues(self.quantities(engine, state, Q, shared)[0])
            if shared is not None:
                shared["M_eig"] = eig
        return eig[self.which]

    def objective(self, engine: BoundsEngine, nlp: RefinementNLP) -> ca.SX:
        u = nlp.add("u", 3, -1.0, 1.0)
        nlp.norm_le(u, 1.0, equal=True)
        return ca.dot(u, nlp.functions.mass_matrix(nlp.q) @ u)

    def objective_scale(self, start_value: float) -> float:
        return start_value

    def aux_start(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        _, vec = np.linalg.eigh(engine.model.batch("mass_matrix", Q, check=False)[0])
        return vec[:, 0 if self.which == 0 else -1]


class Beta1(MassEigenvalueBound):
    """beta1 = min_q lambda_min(M(q)) [kg m^2], property P1, eq. (4)."""

    name = "beta1"
    sense = "min"
    which = 0


class Beta2(MassEigenvalueBound):
    """beta2 = max_q lambda_max(M(q)) [kg m^2], property P1, eq. (4)."""

    name = "beta2"
    which = 1


class GravityBound(SampledBound):
    """K_G = max_q ||G(q)|| [N m], eq. (5).

    No blocks besides ``p``; :meth:`evaluate` gives ``||G(q)||`` [N m]; the objective is
    ``||G(q)||^2``.
    """

    name = "K_G"
    terms = (("gravity", ()),)

    def evaluate(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                 shared: dict[str, Any] | None) -> NDArray[np.float64]:
        return np.linalg.norm(self.quantities(engine, state, Q, shared)[0], axis=1)

    def objective(self, engine: BoundsEngine, nlp: RefinementNLP) -> ca.SX:
        return ca.sumsqr(nlp.functions.gravity(nlp.q))


class CoriolisBound(SampledBound):
    """``max ||C(q, v)||_2`` over a sphere of speeds v: K_c (unit v) and mu (||v|| = V_m).

    One speed block (``v`` or ``qd``), decoded on the bound's sphere; the objective is
    ``|C(q, v) u|^2`` with v on its sphere and ``u`` on the unit sphere, started from the
    leading right singular vector of C(q, v).
    """

    def _speeds(self, U: NDArray[np.float64], V_m: float) -> NDArray[np.float64]:
        raise NotImplementedError

    def decode(self, engine: BoundsEngine, U: NDArray[np.float64], V_m: float, *,
               points: NDArray[np.float64] | None = None) -> State:
        st = super().decode(engine, U, V_m, points=points)
        st[self.blocks[0]] = self._speeds(U, V_m)
        return st

    nlp_family = "coriolis"

    def objective(self, engine: BoundsEngine, nlp: RefinementNLP) -> ca.SX:
        vel = nlp.add(self.blocks[0], 3, -ca.inf, ca.inf)
        u = nlp.add("u", 3, -1.0, 1.0)
        nlp.norm_le(vel, nlp.V**2, equal=True)
        nlp.norm_le(u, 1.0, equal=True)
        return ca.sumsqr(nlp.functions.coriolis_matrix(nlp.q, vel) @ u)

    def aux_start(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64]) -> NDArray[np.float64]:
        C = engine.model.batch("coriolis_matrix", Q, state[self.blocks[0]], check=False)[0]
        return np.linalg.svd(C)[2][0]


class CoriolisGain(CoriolisBound):
    """K_c = max ||C(q, qd)||_2 / ||qd|| [kg m^2], property P2, eq. (5): unit speed directions.

    Block ``v`` (unit speed directions, normalised again by :meth:`evaluate` and
    :meth:`project`); :meth:`evaluate` gives ``||C(q, v)||_2`` [kg m^2].
    """

    name = "K_c"
    blocks = ("v",)
    dims = 5
    terms = (("coriolis_matrix", ("v",)),)

    def _speeds(self, U: NDArray[np.float64], V_m: float) -> NDArray[np.float64]:
        return _sphere(U[:, 3:5])

    def nlp_speed(self, V_m: float) -> float:
        return 1.0

    def term_args(self, state: State) -> State:
        return {"v": state["v"] / np.linalg.norm(state["v"], axis=1, keepdims=True)}

    def evaluate(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                 shared: dict[str, Any] | None) -> NDArray[np.float64]:
        return _spectral_norm(self.quantities(engine, state, Q, shared)[0])

    def project(self, engine: BoundsEngine, st: State, V: float) -> State:
        out = super().project(engine, st, V)
        n = np.linalg.norm(st["v"])
        out["v"] = st["v"] / n if n > 0 else np.array([1.0, 0.0, 0.0])
        return out


class CoriolisSpeedBound(CoriolisBound):
    """mu = max ||C(q, qd)||_2 over ||qd|| <= V_m [N m], the theorem's mu: speeds on ||qd|| = V_m.

    ``||C(q, s v)|| = s ||C(q, v)||``, so the maximum lies on the sphere. Block ``qd``
    [rad/s]; :meth:`evaluate` gives ``||C(q, qd)||_2`` [N m]; :meth:`project` clips qd into
    the ball ``||qd|| <= V_m``.
    """

    name = "mu"
    blocks = ("qd",)
    dims = 6
    terms = (("coriolis_matrix", ("qd",)),)

    def _speeds(self, U: NDArray[np.float64], V_m: float) -> NDArray[np.float64]:
        return V_m * _sphere(U[:, 4:6])

    def evaluate(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                 shared: dict[str, Any] | None) -> NDArray[np.float64]:
        return _spectral_norm(self.quantities(engine, state, Q, shared)[0])

    def project(self, engine: BoundsEngine, st: State, V: float) -> State:
        out = super().project(engine, st, V)
        out["qd"] = _clip_ball(st["qd"], V)
        return out


class DisturbanceBound(SampledBound):
    """l_d = max ||d|| of eq. (3) [N m], Assumption 2, eq. (8) (see the module docstring).

    The state: ``qd`` in the ball ``||qd|| <= V_m`` (d is not homogeneous in qd, its
    maximum may lie inside); the mismatch parameters ``theta`` at the vertices of their box
    for sampling (anywhere in it for the refinement); ``a`` the torque (at the vertices of
    the torque box) or the acceleration (on the sphere of its bound); the Coulomb term ``c``
    at the vertices of its box; ``w`` the external disturbance on the sphere of its bound.
    :meth:`evaluate` gives ``||d||`` [N m] through the engine's compiled disturbance
    function; the objective is ``||d||^2`` over the speed ball, the mismatch box, the torque
    box (or the acceleration sphere), the Coulomb box and the disturbance ball, into which
    :meth:`project` clips each block.
    """

    name = "l_d"
    blocks = ("qd", "theta", "a", "c", "w")
    dims = 21
    starts = _STARTS_L_D
    terms = (("disturbance", ("qd", "theta", "a", "c", "w")),)

    def decode(self, engine: BoundsEngine, U: NDArray[np.float64], V_m: float, *,
               points: NDArray[np.float64] | None = None) -> State:
        mm = engine.mismatch
        st = super().decode(engine, U, V_m, points=points)
        st["qd"] = (V_m * np.cbrt(U[:, 3]))[:, None] * _sphere(U[:, 4:6])
        lo, hi = engine._box
        st["theta"] = np.where(U[:, 6:12] < 0.5, lo, hi)
        if engine.torque_mode:
            st["a"] = engine.model.params.torque_limit * _vertex(U[:, 12:15])
        else:
            st["a"] = float(mm.acceleration_bound) * _sphere(U[:, 12:14])
        st["c"] = mm.coulomb_friction * _vertex(U[:, 15:18])
        st["w"] = mm.disturbance_bound * _sphere(U[:, 18:20])
        return st

    def evaluate(self, engine: BoundsEngine, state: State, Q: NDArray[np.float64],
                 shared: dict[str, Any] | None) -> NDArray[np.float64]:
        return np.linalg.norm(self.quantities(engine, state, Q, shared)[0], axis=1)

    def objective(self, engine: BoundsEngine, nlp: RefinementNLP) -> ca.SX:
        mm = engine.mismatch
        qd = nlp.add("qd", 3, -ca.inf, ca.inf)
        nlp.norm_le(qd, nlp.V**2)
        lo, hi = engine._box
        th = nlp.add("theta", 6, lo, hi)
        if engine.torque_mode:
            tl = engine.model.params.torque_limit
            a = nlp.add("a", 3, -tl, tl)
        else:
            a = nlp.add("a", 3, -ca.inf, ca.inf)
            nlp.norm_le(a, float(mm.acceleration_bound) ** 2, equal=True)  # d is affine in a
        c = nlp.add("c", 3, -mm.coulomb_friction, mm.coulomb_friction)
        w = nlp.add("w", 3, -ca.inf, ca.inf)
        nlp.norm_le(w, mm.disturbance_bound**2, equal=mm.disturbance_bound > 0)  # and in w
        return ca.sumsqr(engine._d_expr(nlp.q, qd, th, a, c, w))

    def project(self, engine: BoundsEngine, st: State, V: float) -> State:
        mm = engine.mismatch
        out = super().project(engine, st, V)
        out["qd"] = _clip_ball(st["qd"], V)
        out["theta"] = np.clip(st["theta"], *engine._box)
        if engine.torque_mode:
            tl = engine.model.params.torque_limit
            out["a"] = np.clip(st["a"], -tl, tl)
        else:
            out["a"] = _clip_ball(st["a"], float(mm.acceleration_bound))
        out["c"] = np.clip(st["c"], -mm.coulomb_friction, mm.coulomb_friction)
        out["w"] = _clip_ball(st["w"], mm.disturbance_bound)
        return out


#: The sampled bounds by name, in the order of :data:`BOUND_NAMES` (V_m and alpha come from the
#: trajectory: :func:`speed_bound`, :func:`alpha_bound`).
SAMPLED_BOUNDS: dict[str, SampledBound] = {
    b.name: b for b in (Beta1(), Beta2(), CoriolisGain(), GravityBound(), CoriolisSpeedBound(), DisturbanceBound())}


def sampled_bound(name: str) -> SampledBound:
    """The sampled bound called ``name``.

    Parameters
    ----------
    name : str
        One of beta1, beta2, K_c, K_G, mu, l_d.

    Returns
    -------
    SampledBound
        The stateless bound object of :data:`SAMPLED_BOUNDS`.

    Raises
    ------
    ConfigError
        For any other name.
    """
    try:
        return SAMPLED_BOUNDS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown bound {name!r} (known: {', '.join(SAMPLED_BOUNDS)})") from None


# ---------------------------------------------------------------------------- the engine
#: The argmax keys of the state blocks (``theta`` is reported as ``params``, ``a`` as ``tau`` or
#: ``qdd``, by :meth:`BoundsEngine.state_of` read back).
_ARGMAX_KEYS = {"v": "qd_direction", "qd": "qd", "c": "coulomb", "w": "w_ext"}


class BoundsEngine:
    """Evaluates and maximises the bounds for one model, workspace and mismatch.

    Built once, it caches the batched functions and the IPOPT solvers, so that repeated
    computations (e.g. l_d at several V_m for the envelope of the certificate) are cheap.
    What is particular to each bound (its variables, sampling, objective, projection) is
    in its :class:`SampledBound` class (:data:`SAMPLED_BOUNDS`); the engine runs the same
    sampling and refinement for all.

    Parameters
    ----------
    model : DeltaModel
        The nominal model.
    workspace : Workspace, optional
        Default :meth:`Workspace.default`.
    mismatch : Mismatch, optional
        Default :meth:`Mismatch.default`.
    compiled_refinement : bool, optional
        Run IPOPT on C code generated for each refinement NLP (objective, constraints and
        their exact derivatives, compiled with gcc -O0 and cached on disk under the SHA-256
        of the NLP's oracle: :func:`_compiled_solver`) instead of CasADi's interpreter.
        Default: when the model's functions are compiled (``model.jit``: a C compiler is
        present and ``DELTA_CTRL_JIT`` is not off). The same NLPs from the same starts, the
        same IEEE operations in the same order: the bounds are the interpreter's to the
        last bit (the tests hold them equal within 1e-9 relative). A solve takes 0.4 to 0.6
        times the interpreter's, and a certify that finds the libraries in the cache builds
        no symbolic derivatives; the first use of a configuration (robot, workspace,
        mismatch) compiles its five NLPs once per machine: 0.2 to 2.6 MB of C, about 6 s
        of gcc in all for the default one.
    refine_threads : int, optional
        Threads of the refinement (:meth:`refine_many`: each bound's solves on one of
        them); default :func:`~delta_ctrl.numeric.map_threads` (the machine's two cores,
        unless limited by :func:`~delta_ctrl.numeric.thread_limit`).
        The results do not depend on it.
    """

    def __init__(self, model: DeltaModel, workspace: Workspace | None = None,
                 mismatch: Mismatch | None = None, *, compiled_refinement: bool | None = None,
                 refine_threads: int | None = None) -> None:
        self.model = model
        self.refine_threads = map_threads() if refine_threads is None else max(1, int(refine_threads))
        self.compiled_refinement = bool(model.jit if compiled_refinement is None else compiled_refinement)
        self.workspace = workspace if workspace is not None else Workspace.default()
        self.mismatch = mismatch if mismatch is not None else Mismatch.default()
        self._box = self.mismatch.parameter_box(model.params)
        self._nlps: dict[str, tuple[ca.Function, dict[str, Any]]] = {}
        self._solvers: dict[tuple[str, int], ca.Function] = {}
        self._oracles: dict[str, ca.Function] = {}
        self._libraries: dict[str, Path] = {}
        self._memo: dict[tuple[Any, ...], Bound] = {}
        self._d_fun: ca.Function | None = None
        self._d_mapped: dict[int, ca.Function] = {}
        self._terms_fns: dict[tuple[str, ...], tuple[ca.Function, list[tuple[str, str]], dict[str, list[int]]]] = {}
        self._terms_mapped: dict[tuple[tuple[str, ...], int], ca.Function] = {}

    # ------------------------------------------------------------ the disturbance of eq. (3)
    @property
    def torque_mode(self) -> bool:
        """True when qdd is bounded through the torque limit (no acceleration_bound given)."""
        return self.mismatch.acceleration_bound is None

    def _d_expr(self, q: ca.SX, qd: ca.SX, theta: ca.SX, a: ca.SX, c: ca.SX, w: ca.SX) -> ca.SX:
        """d of eq. (3) as an expression (see the module docstring).

        The true M, C, G are the model's mass-parametric ones (``*_theta``) at the lumped
        masses (:func:`~delta_ctrl.params.lumped_masses`) of the true masses ``theta``.
        """
        p0 = self.model.params
        f0 = self.model.functions
        true = dict(zip(self.mismatch.parameter_names, ca.vertsplit(theta)))
        lumped = ca.vertcat(*lumped_masses(
            true["plate_mass"], true["payload_mass"], true["upper_arm_mass"], true["forearm_mass"],
            true["elbow_mass"], true["motor_inertia"], upper_arm_length=p0.upper_arm_length,
            gear_ratio=p0.gear_ratio, share=p0.forearm_elbow_share))
        M0, C0, G0 = f0.mass_matrix(q), f0.coriolis_matrix(q, qd), f0.gravity(q)
        M, C, G = f0.mass_matrix_theta(q, lumped), f0.coriolis_matrix_theta(q, qd, lumped), f0.gravity_theta(q, lumped)
        w_total = self.mismatch.viscous_friction * qd + c + w
        qdd = ca.solve(M, a - C @ qd - G - w_total) if self.torque_mode else a
        return (M - M0) @ qdd + (C - C0) @ qd + (G - G0) + w_total

    def _disturbance(self, Q, QD, TH, A, Cc, W) -> NDArray[np.float64]:
        if self._d_fun is None:
            s = [ca.SX.sym(n, k) for n, k in (("q", 3), ("qd", 3), ("theta", 6), ("a", 3), ("c", 3), ("w", 3))]
            self._d_fun = _compile(ca.Function("disturbance", s, [self._d_expr(*s)]), self.model.jit)
        return evaluate_blocks(self._d_map, [Q, QD, TH, A, Cc, W], _BLOCK)[0].T

    def _d_map(self, n: int) -> ca.Function:
        """The disturbance function mapped over n points (cached; :func:`~delta_ctrl.numeric.map_points`)."""
        fn = self._d_mapped.get(n)
        if fn is None:
            fn = self._d_mapped[n] = map_points(self._d_fun, n)
        return fn

    # ------------------------------------------------------------ the model quantities of the bounds
    def term(self, fn: str, Q: NDArray[np.float64], *args: NDArray[np.float64]) -> NDArray[np.float64]:
        """One model quantity of the bounds (:attr:`SampledBound.terms`) at many points.

        Parameters
        ----------
        fn : str
            A field of :class:`~delta_ctrl.model.ModelFunctions`, or ``"disturbance"`` (d of eq. (3)).
        Q : ndarray, shape (N, 3)
            Joint angles [rad] (validated by the caller).
        *args : ndarray
            The function's other inputs, one row per point.

        Returns
        -------
        ndarray
            (N, 3) or (N, 3, 3).
        """
        if fn == "disturbance":
            return self._disturbance(Q, *args)
        return self.model.batch(fn, Q, *args, check=False)

    def _term_expr(self, fn: str, q: ca.SX, *args: ca.SX) -> ca.SX:
        """The expression of :meth:`term` ``fn`` at symbols."""
        if fn == "disturbance":
            return self._d_expr(q, *args)
        return getattr(self.model.functions, fn)(q, *args)

    def _terms_function(self, names: tuple[str, ...], args: Mapping[str, State]
                        ) -> tuple[ca.Function, list[tuple[str, str]], dict[str, list[int]], str, int]:
        """One Function of a sampling pass over bounds ``names`` (built and compiled once per engine).

        Its inputs are the workspace point p and the blocks of each bound's terms (``(name,
        block)``, in order). Its outputs are first those of the workspace's validation of p
        (:meth:`DeltaModel.checked_outputs` of ``ik`` for plate positions, with the joint
        angles first, or of ``conditioning`` for joint angles), then each distinct term of
        the joint angles (a term of q alone, M or G, once for all bounds). Common
        subexpressions are computed once (the kinematics of q serve the validation, M, C, G
        and d). Each output is the same computation as that of its own Function (the
        validation's, the term's), so the values are too.
        """
        cached = self._terms_fns.get(names)
        if cached is not None:
            return cached
        checker = "ik" if self.workspace.space == "cartesian" else "conditioning"
        p = ca.SX.sym("p", 3)
        outs = self.model.checked_outputs(checker, [p])
        n_check = len(outs)
        q = outs[0] if checker == "ik" else p
        syms, keys = [p], []
        layout: dict[str, list[int]] = {}
        of_q: dict[str, int] = {}
        for k in names:
            layout[k] = []
            for fn, blocks in sampled_bound(k).terms:
                if not blocks and fn in of_q:
                    layout[k].append(of_q[fn])
                    continue
                block_syms = [ca.SX.sym(f"{k}_{b}", args[k][b].shape[1]) for b in blocks]
                syms += block_syms
                keys += [(k, b) for b in blocks]
                outs.append(self._term_expr(fn, q, *block_syms))
                layout[k].append(len(outs) - 1 - n_check)
                if not blocks:
                    of_q[fn] = len(outs) - 1 - n_check
        fn = ca.Function("bound_terms_" + "_".join(names), syms, outs)
        entry = (_compile(fn, self.model.jit), keys, layout, checker, n_check)
        self._terms_fns[names] = entry
        return entry

    def _terms_map(self, names: tuple[str, ...], n: int) -> ca.Function:
        """:meth:`_terms_function` mapped over n points (cached; :func:`~delta_ctrl.numeric.map_points`)."""
        fn = self._terms_mapped.get((names, n))
        if fn is None:
            fn = self._terms_mapped[(names, n)] = map_points(self._terms_fns[names][0], n)
        return fn

    def _sample_terms(self, names: tuple[str, ...], states: Mapping[str, State], P: NDArray[np.float64],
                      shared: dict[Any, Any]) -> NDArray[np.float64]:
        """Validate the points ``P`` and evaluate the terms of all bounds ``names`` there, in one call.

        Each bound's terms go into ``shared``; the joint angles of ``P`` are returned (as
        :meth:`Workspace.joint_angles`, which raises the same errors on the same points).
        """
        args = {k: sampled_bound(k).term_args(states[k]) for k in names}
        fn, keys, layout, checker, n_check = self._terms_function(names, args)
        points = self.model.batch_inputs(checker, [P])
        res = evaluate_blocks(lambda m: self._terms_map(names, m), points + [args[k][b] for k, b in keys], _BLOCK)
        Q = self.model.batch_result(checker, points, res[:n_check])
        if checker != "ik":
            Q = points[0].copy()
        outs = [_unstack(r, len(P)) for r in res[n_check:]]
        for k in names:
            shared[("terms", k)] = [outs[i] for i in layout[k]]
        return Q

    # ------------------------------------------------------------ states
    def evaluate(self, name: str, state: dict[str, NDArray[np.float64]],
                 Q: NDArray[np.float64] | None = None,
                 shared: dict[str, Any] | None = None) -> NDArray[np.float64]:
        """The value of bound ``name`` at a batch of states (rows), exactly.

        Parameters
        ----------
        name : str
            One of beta1, beta2, K_c, K_G, mu, l_d.
        state : dict of ndarray
            ``p`` (N, 3) workspace points (Cartesian [m] or joint [rad]) and the blocks the
            bound needs (``v`` unit speed directions for K_c; ``qd`` [rad/s]; ``theta``,
            ``a``, ``c``, ``w`` for l_d).
        Q : ndarray, optional
            The joint angles [rad] of ``p`` when already known (validated).
        shared : dict, optional
            Results shared between the bounds of one batch (same ``p``): M's extreme
            eigenvalues serve beta1 and beta2 from one evaluation.

        Returns
        -------
        ndarray, shape (N,)
            The bound's quantity at each state, in the bound's unit.

        Raises
        ------
        ConfigError
            For an unknown bound name.
        WorkspaceError
            If a point is unreachable or near a singularity.
        """
        bound = sampled_bound(name)
        if Q is None:
            Q = self.workspace.joint_angles(self.model, state["p"])
        return bound.evaluate(self, state, Q, shared)

    # ------------------------------------------------------------ sampling
    def sample(self, names: Sequence[str], n: int, *, V_m: float | None = None, seed: int = 0,
               checkpoints: Sequence[int] = CHECKPOINTS, show_progress: bool | None = None,
               dim: int | None = None
               ) -> dict[str, tuple[list[tuple[str, float]], list[tuple[float, NDArray[np.float64]]]]]:
        """Sample bounds ``names`` at the first ``n`` points of one Sobol sequence.

        Parameters
        ----------
        names : Sequence[str]
            Bounds to sample, among beta1, beta2, K_c, K_G, mu, l_d (one sequence serves all).
        n : int
            Number of Sobol points, >= 1.
        V_m : float, optional
            The joint speed bound [rad/s]; required for mu and l_d.
        seed : int, optional
            Seed of the random (or scrambled Sobol) draws.
        checkpoints : Sequence[int], optional
            Sample counts at which the running extreme is recorded (default :data:`CHECKPOINTS`).
        show_progress : bool, optional
            Progress on stderr; default when stderr is a terminal.
        dim : int, optional
            Columns of the Sobol sequence (default, and at least: the most any of the bounds
            uses). The points, and so each bound's samples, depend on it.

        Returns
        -------
        dict
            For each name: the record ``[(str(k), extreme after k samples), ...]`` at the
            checkpoints below ``n`` and at ``n``, and a pool of the best
            ``(value, unit-cube row)`` for refinement.
        """
        if n < 1:
            raise ConfigError(f"the number of samples must be >= 1, got {n}")
        bounds = {k: sampled_bound(k) for k in names}
        if any(b.needs_speed for b in bounds.values()) and V_m is None:
            raise ConfigError("mu and l_d need the joint speed bound V_m")
        dim = max([b.dims for b in bounds.values()] + [dim or 0])
        marks = sorted({c for c in checkpoints if c < n} | {n})
        sign = {k: (1.0 if b.sense == "max" else -1.0) for k, b in bounds.items()}
        best = {k: -math.inf for k in names}
        record: dict[str, list[tuple[str, float]]] = {k: [] for k in names}
        pool: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {
            k: (np.empty(0), np.empty((0, dim))) for k in names}
        show = _progress(sys.stderr.isatty() if show_progress is None else show_progress)
        done = 0
        fused = tuple(k for k, b in bounds.items() if b.terms)
        for U in sobol_chunks(dim, n, _CHUNK, seed=seed):
            P = self.workspace.from_unit(U[:, :3])
            shared: dict[Any, Any] = {}
            states = {k: bound.decode(self, U, V_m if V_m is not None else 1.0, points=P) for k, bound in bounds.items()}
            if fused:  # the points validated and the bounds' terms evaluated in one call
                Q = self._sample_terms(fused, states, P, shared)
            else:
                Q = self.workspace.joint_angles(self.model, P)
            for k, bound in bounds.items():
                st = states[k]
                vals = sign[k] * bound.evaluate(self, st, Q, shared)
                if not np.all(np.isfinite(vals)):
                    i = int(np.argmax(~np.isfinite(vals)))
                    raise WorkspaceError(f"{k}: not finite at sample {done + i} (p = {st['p'][i]})", index=done + i)
                for c in marks:
                    if done < c <= done + len(vals):
                        record[k].append((str(c), sign[k] * max(best[k], float(vals[: c - done].max()))))
                best[k] = max(best[k], float(vals.max()))
                top = _top(vals, _POOL)
                pv, pu = pool[k]
                pv, pu = np.concatenate([pv, vals[top]]), np.vstack([pu, U[top]])
                keep = np.argsort(pv)[-_POOL:]
                pool[k] = (pv[keep], pu[keep])
            done += len(U)
            show(f"bounds: {done}/{n} samples")
        show("")
        if sys.stderr.isatty() if show_progress is None else show_progress:
            sys.stderr.write("\r")
        out = {}
        for k in names:
            pv, pu = pool[k]
            order = np.argsort(pv)[::-1]
            out[k] = (record[k], [(sign[k] * float(pv[i]), pu[i]) for i in order])
        return out

    # ------------------------------------------------------------ refinement
    def _nlp(self, name: str) -> tuple[ca.Function, dict[str, Any]]:
        """The refinement solver of bound ``name`` (lane 0) and its boxes (built once per engine and NLP family).

        The objective is ``sense * objective / scale`` (+1 minimise, -1 maximise; the scale,
        the objective at the start, is the NLP's parameter after ``V``: IPOPT works on O(1)
        numbers); the bounds of one :attr:`SampledBound.nlp_family` share the solver (K_c
        and mu: the same sphere constraint of the speeds, K_c's radius ``V = 1``).
        """
        cached = self._nlps.get(name)
        if cached is not None:
            return cached
        bound = sampled_bound(name)
        nlp = RefinementNLP(self)
        obj = bound.objective(self, nlp)
        solver = self._family_solver(bound, 0, (nlp, obj))
        sizes = {k: int(v.numel()) for k, v in nlp.blocks.items()}
        meta = {"sizes": sizes, "lbx": nlp.lbx, "ubx": nlp.ubx, "lbg": nlp.lbg, "ubg": nlp.ubg,
                "family": bound.nlp_family or name}
        self._nlps[name] = (solver, meta)
        return solver, meta

    def _family_solver(self, bound: SampledBound, lane: int, built: tuple[RefinementNLP, ca.SX] | None = None
                       ) -> ca.Function:
        """The IPOPT solver of ``bound``'s NLP family for refinement lane ``lane`` (one per engine, family and
        lane: a solver never runs on two threads at once).

        The NLP's oracle (objective and constraints, :func:`_oracle`) is built once per
        family; each lane's solver is loaded from the oracle's compiled library
        (:attr:`compiled_refinement`, :func:`_compiled_solver`) or built on it in CasADi's
        interpreter. ``built``: the family's :class:`RefinementNLP` and objective, when the
        caller has them.
        """
        family = bound.nlp_family or bound.name
        solver = self._solvers.get((family, lane))
        if solver is None:
            oracle = self._oracles.get(family)
            if oracle is None:
                nlp, obj = built if built is not None else self._build_objective(bound)
                oracle = self._oracles[family] = _oracle(bound, nlp, obj)
            name = f"refine_{family}"
            solver = None
            if self.compiled_refinement:
                lib = self._libraries.get(family)
                if lib is not None:  # verified and loaded for another lane: the same library
                    solver = ca.nlpsol(name, "ipopt", str(lib), _IPOPT)
                elif (found := _compiled_solver(oracle, name)) is not None:
                    solver, self._libraries[family] = found
            if solver is None:
                solver = ca.nlpsol(name, "ipopt", _merged_oracle(oracle), _IPOPT)
            self._solvers[(family, lane)] = solver
        return solver

    def _build_objective(self, bound: SampledBound) -> tuple[RefinementNLP, ca.SX]:
        nlp = RefinementNLP(self)
        return nlp, bound.objective(self, nlp)

    def refine(self, name: str, starts: Sequence[dict[str, NDArray[np.float64]]], *,
               V_m: float | None = None) -> list[tuple[float, dict[str, NDArray[np.float64]]]]:
        """Local optimisation of bound ``name`` from the states ``starts`` (one point each).

        Parameters
        ----------
        name : str
            One of beta1, beta2, K_c, K_G, mu, l_d.
        starts : Sequence[dict[str, ndarray]]
            Starting states (``p`` and the bound's blocks, one row each), e.g. decoded best samples.
        V_m : float, optional
            The joint speed bound [rad/s] (a parameter of the NLP); required for mu and l_d.

        Returns
        -------
        list of (value, state)
            For each start, the exact value at the projected optimum and that state.
        """
        return self.refine_many({name: starts}, V_m=V_m)[name]

    def refine_many(self, starts: Mapping[str, Sequence[dict[str, NDArray[np.float64]]]], *,
                    V_m: float | None = None) -> dict[str, list[tuple[float, dict[str, NDArray[np.float64]]]]]:
        """:meth:`refine` of several bounds, their IPOPT solves on :attr:`refine_threads` threads.

        Each solver runs on one thread (its lane; the bounds of an NLP family share their
        solver and lane; the bound with the most starts, l_d, spreads its starts over the
        lanes, on a copy of its solver each); the other bounds spread over the lanes by
        their work (starts times the size of the NLP's Hessian); building the NLPs,
        preparing the starts and evaluating the optima stay on the calling thread, so that
        only finished numeric CasADi Functions run concurrently. The bounds with the most
        starts are built first, so that the longest lane starts early. Each solve is the
        same as on one thread: the results are identical (the tests compare).

        Parameters
        ----------
        starts : Mapping[str, Sequence[dict[str, ndarray]]]
            The starting states of each bound to refine.
        V_m : float, optional
            The joint speed bound [rad/s] (a parameter of the NLPs).

        Returns
        -------
        dict
            For each bound of ``starts``: :meth:`refine`'s list of (value, state).
        """
        V = float(V_m) if V_m is not None else 1.0
        order = sorted((k for k in starts if starts[k]), key=lambda k: -len(starts[k]))
        # the bound with more starts than any other (l_d) spreads them over the lanes, each lane
        # solving on its own copy of the solver (:meth:`_family_solver`): otherwise its lane is the
        # critical path (the envelope's l_d from two starts; certify's six l_d starts)
        split = bool(order) and len(starts[order[0]]) >= 2 and all(
            len(starts[order[0]]) > len(starts[k]) for k in order[1:])
        lanes = max(1, min(self.refine_threads, max(len(order), len(starts[order[0]]) if split else 0)))
        pools = [ThreadPoolExecutor(1, thread_name_prefix=f"refine{i}") for i in range(lanes)] if lanes > 1 else []
        load = [0.0] * lanes
        pending: dict[str, list[Any]] = {k: [] for k in starts}
        try:
            lane_of: dict[str, int] = {}  # one lane per solver: the bounds of a family share theirs
            for k in order:
                solver, meta = self._nlp(k)
                spread = split and k == order[0] and lanes > 1
                lane = 0 if spread else lane_of.setdefault(meta["family"], int(np.argmin(load)))
                for j, start in enumerate(starts[k]):
                    if spread:
                        lane = j % lanes
                    lane_solver = self._family_solver(sampled_bound(k), lane) if spread and lane > 0 else solver
                    load[lane] += self._oracles[meta["family"]].n_instructions()
                    args = self._solver_args(k, start, V, meta)
                    call = functools.partial(run_solver, functools.partial(lane_solver, **args), lane_solver.stats)
                    pending[k].append(pools[lane].submit(call) if pools else _Done(call()))
                if spread:
                    lane_of[meta["family"]] = 0
            return {k: [r for sol in pending[k] if (r := self._optimum(k, sol.result(), V)) is not None]
                    for k in starts}
        finally:
            for pool in pools:
                pool.shutdown(wait=False, cancel_futures=True)

    def _solver_args(self, name: str, start: dict[str, NDArray[np.float64]], V: float,
                     meta: dict[str, Any]) -> dict[str, Any]:
        """The arguments of the refinement solve of ``name`` from ``start``: x0, p and the boxes."""
        bound = sampled_bound(name)
        st = {k: np.atleast_2d(v)[:1] for k, v in bound.project(
            self, {k: np.atleast_2d(v)[0] for k, v in start.items()}, V).items()}
        Q = self.workspace.joint_angles(self.model, st["p"])
        parts = []
        for key in meta["sizes"]:
            if key == "u":
                parts.append(bound.aux_start(self, st, Q))
            else:
                parts.append(st[key][0])
        start_value = float(bound.evaluate(self, st, Q, None)[0])
        obj_scale = bound.objective_scale(start_value)
        return {"x0": np.concatenate(parts), "p": [bound.nlp_speed(V), max(obj_scale, 1e-300)], "lbx": meta["lbx"],
                "ubx": meta["ubx"], "lbg": meta["lbg"], "ubg": meta["ubg"]}

    def _optimum(self, name: str, sol: Mapping[str, Any], V: float) -> tuple[float, dict[str, NDArray[np.float64]]] | None:
        """The exact value at the projected optimum of a solve and that state (None: no usable optimum)."""
        meta = self._nlps[name][1]
        z = np.asarray(sol["x"], dtype=float).ravel()
        if not np.all(np.isfinite(z)):
            return None
        new: dict[str, NDArray[np.float64]] = {}
        i = 0
        for key, size in meta["sizes"].items():
            new[key] = z[i:i + size]
            i += size
        new.pop("u", None)
        new = sampled_bound(name).project(self, new, V)
        try:
            val = float(self.evaluate(name, {k: v[None, :] for k, v in new.items()})[0])
        except WorkspaceError:
            if self.workspace.contains(new["p"]):
                raise
            return None
        return (val, new) if math.isfinite(val) else None

    # ------------------------------------------------------------ one bound, start to end
    def compute(self, names: Sequence[str], samples: int = 10**6, *, V_m: float | None = None,
                refine: bool = True, seed: int = 0, show_progress: bool | None = None,
                starts: int | None = None, extra_starts: Mapping[str, Sequence[dict[str, Any]]] | None = None
                ) -> dict[str, Bound]:
        """Sample, refine and package bounds ``names``.

        Parameters
        ----------
        names : sequence of str
            Among beta1, beta2, K_c, K_G, mu, l_d.
        samples : int
            Number of Sobol samples (running extremes are recorded at 10^4, 10^5, 10^6
            below it, and at it).
        V_m : float, optional
            The joint speed bound [rad/s]; required for mu and l_d.
        refine : bool
            Run the local optimisation from the best samples (default).
        seed : int
            Seed of the scrambling.
        show_progress : bool, optional
            Progress on stderr; default when stderr is a terminal.
        starts : int, optional
            Number of well separated best samples the refinement starts from (default
            :attr:`SampledBound.starts`: 3; 6 for l_d).
        extra_starts : mapping, optional
            More starting points per bound, as reported argmax dicts (e.g. the optimum
            found for another V_m, whose speeds are then scaled to ``V_m``).

        Returns
        -------
        dict[str, Bound]
            Each requested bound: the best of samples and refinement, its argmax and convergence record.
        """
        check_samples(samples)
        bounds = {k: sampled_bound(k) for k in names}
        dim = max(b.dims for b in bounds.values()) if bounds else 0
        # A bound that does not depend on V_m, computed before with the same samples (the same
        # Sobol points: same count, seed and dimension), refinement and starts, is the same
        # bound: it is taken from the memo (e.g. beta1, beta2, K_c, K_G of the second case).
        memo_key = {k: (k, int(samples), int(seed), bool(refine), starts, dim) for k, b in bounds.items()
                    if not b.needs_speed and not (extra_starts or {}).get(k)}
        todo = [k for k in names if k not in memo_key or memo_key[k] not in self._memo]
        out = {k: dataclasses.replace(b, argmax=copy.deepcopy(b.argmax))
               for k in names if k not in todo for b in (self._memo[memo_key[k]],)}
        if not todo:
            return {k: out[k] for k in names}
        names = todo
        sampled = self.sample(names, samples, V_m=V_m, seed=seed, show_progress=show_progress, dim=dim)
        refined: dict[str, list[tuple[float, dict[str, NDArray[np.float64]]]]] = {}
        if refine:
            begin = {}
            for k in names:
                bound = sampled_bound(k)
                k_starts = starts if starts is not None else bound.starts
                rows = [u[: bound.dims] for _, u in sampled[k][1]]
                begin[k] = [bound.decode(self, u[None, :], V_m or 1.0) for u in _separated(rows, k_starts)]
                begin[k] += [self.state_of(a, V_m) for a in (extra_starts or {}).get(k, ())]
            refined = self.refine_many(begin, V_m=V_m)
        for k in names:
            bound = sampled_bound(k)
            record, pool = sampled[k]
            sign = 1.0 if bound.sense == "max" else -1.0
            best_val, best_u = pool[0]
            best_state = {key: v[0] for key, v in bound.decode(self, best_u[None, :], V_m or 1.0).items()}
            conv = list(record)
            if refine:
                for val, st in refined[k]:
                    if sign * val > sign * best_val:
                        best_val, best_state = val, st
                conv.append(("refined", best_val))
            out[k] = Bound(k, float(best_val), self._argmax(bound, best_state), tuple(conv), _UNITS[k])
            if k in memo_key:
                self._memo[memo_key[k]] = dataclasses.replace(out[k], argmax=copy.deepcopy(out[k].argmax))
        return {k: out[k] for k in bounds}

    def _argmax(self, bound: SampledBound, st: dict[str, NDArray[np.float64]]) -> dict[str, Any]:
        p = np.asarray(st["p"], dtype=float)
        q = self.workspace.joint_angles(self.model, p[None, :])[0]
        out: dict[str, Any] = {"q": q.tolist()}
        if self.workspace.space == "cartesian":
            out["x"] = p.tolist()
        for key in bound.blocks:
            v = np.asarray(st[key], dtype=float)
            if key == "theta":
                out["params"] = dict(zip(self.mismatch.parameter_names, v.tolist()))
            elif key == "a":
                out["tau" if self.torque_mode else "qdd"] = v.tolist()
            else:
                out[_ARGMAX_KEYS[key]] = v.tolist()
        return out

    def state_of(self, argmax: Mapping[str, Any], V_m: float | None = None) -> dict[str, NDArray[np.float64]]:
        """The state (rows of one point) of a reported ``argmax``; speeds scaled to ``V_m`` if given.

        Parameters
        ----------
        argmax : Mapping[str, Any]
            A :attr:`Bound.argmax` (``q``, ``x``, ``qd_direction``, ``qd``, ``params``, ...).
        V_m : float, optional
            Rescale the joint speed ``qd`` to this norm [rad/s] (a start for another V_m).

        Returns
        -------
        dict[str, ndarray]
            ``p`` (1, 3) and the blocks found in ``argmax`` (``v``, ``qd``, ``theta``, ``a``, ``c``, ``w``), one row each.
        """
        p = np.asarray(argmax.get("x", argmax["q"]), dtype=float)
        st: dict[str, NDArray[np.float64]] = {"p": p[None, :]}
        keys = {**{v: k for k, v in _ARGMAX_KEYS.items()}, "tau": "a", "qdd": "a"}
        for src, dst in keys.items():
            if src in argmax:
                st[dst] = np.asarray(argmax[src], dtype=float)[None, :]
        if "params" in argmax:
            st["theta"] = np.array([argmax["params"][n] for n in self.mismatch.parameter_names])[None, :]
        if V_m is not None and "qd" in st:
            n = float(np.linalg.norm(st["qd"]))
            if n > 0:
                st["qd"] = st["qd"] * (V_m / n)
        return st

    def value_at(self, name: str, argmax: Mapping[str, Any]) -> float:
        """Evaluate bound ``name`` again at a reported ``argmax`` (a check that it reproduces).

        Parameters
        ----------
        name : str
            One of beta1, beta2, K_c, K_G, mu, l_d.
        argmax : Mapping[str, Any]
            The bound's reported :attr:`Bound.argmax`.

        Returns
        -------
        float
            The bound's quantity at that point, in its unit (equals :attr:`Bound.value` when it reproduces).
        """
        return float(self.evaluate(name, self.state_of(argmax))[0])


class _Done:
    """A result already computed, read like a ``Future`` (the refinement on one thread)."""

    def __init__(self, value: Any) -> None:
        self._value = value

    def result(self) -> Any:
        return self._value


def _oracle(bound: SampledBound, nlp: RefinementNLP, obj: ca.SX) -> ca.Function:
    """The oracle of a refinement NLP: ``(x, p) -> (f, g)`` (see :meth:`BoundsEngine._nlp`), as ``nlpsol`` takes it
    once the common subexpressions of its objective are merged (:func:`_merged_oracle`)."""
    z = ca.vertcat(*nlp.blocks.values())
    sense = -1.0 if bound.sense == "max" else 1.0
    scale = ca.SX.sym("scale")  # the objective at the start: IPOPT works on O(1) numbers
    g = ca.vertcat(*nlp.g) if nlp.g else ca.SX(0, 1)
    return ca.Function("nlp", [z, ca.vertcat(nlp.V, scale)], [sense * obj / scale, g], ["x", "p"], ["f", "g"])


def _merged_oracle(oracle: ca.Function) -> ca.Function:
    """:func:`_oracle` with the common subexpressions of its objective merged (``casadi.cse``), as ``nlpsol``
    takes it (the constraints as they are: merging them with the objective would change the order in
    which the derivatives add up, so their last bits)."""
    return merge_subexpressions(oracle, outputs=(0,))


#: What, besides the oracle and the options, makes the C of a compiled refinement NLP (part of its cache key).
_NLP_CODE = ("_merged_oracle; nlpsol ipopt; C of the oracle and of every get_function(); "
             "CodeGenerator with_header=False")


def _compiled_solver(oracle: ca.Function, name: str) -> tuple[ca.Function, Path] | None:
    """An IPOPT solver of ``oracle`` on C code generated for it (objective, constraints and their exact
    derivatives) and its library, or None when it cannot be compiled or loaded.

    The library is cached on disk (:func:`~delta_ctrl.numeric.keyed_library`) under the
    SHA-256 of the oracle's serialisation, the IPOPT options and :data:`_NLP_CODE` (with
    CasADi's version, the compiler, the flags and the CPU): the merged oracle and the
    derivatives ``nlpsol`` derives from it are functions of exactly those, so a library
    found under that key is the one the oracle gives, and a certify that finds it merges
    no subexpressions and builds no symbolic derivatives. On a miss the source is
    generated from the deserialised key (merged, the solver built in CasADi's
    interpreter, then its functions generated as C) and compiled without optimisation
    (``-O0``): the functions are long straight-line code, which gcc optimises slowly for
    a small gain.
    """
    text = oracle.serialize()

    def source() -> str:
        solver = ca.nlpsol(name, "ipopt", _merged_oracle(ca.Function.deserialize(text)), _IPOPT)
        gen = ca.CodeGenerator(f"{name}_nlp.c", {"with_header": False})
        gen.add(solver.oracle())
        for fn in solver.get_function():
            gen.add(solver.get_function(fn))
        return gen.dump()

    key = "\0".join([text, repr(sorted(_IPOPT.items())), _NLP_CODE])
    return keyed_library(key, source, f"delta_ctrl_{name}",
                         lambda lib: (ca.nlpsol(name, "ipopt", str(lib), _IPOPT), lib), ("-O0",))


def _top(vals: NDArray[np.float64], k: int) -> NDArray[np.float64]:
    """The indices ``np.argsort(vals)[-k:]`` (the ``k`` largest, ascending), in O(n) when unambiguous.

    ``argpartition`` finds the ``k`` largest; when they are distinct and strictly above
    the rest, their ascending order is the one of the full sort, and so are the indices.
    With ties among them or at the boundary, the full sort decides (as before).
    """
    n = len(vals)
    if n <= k:
        return np.argsort(vals)
    top = np.argpartition(vals, n - k)[n - k:]
    tv = vals[top]
    order = np.argsort(tv)
    tv = tv[order]
    if np.all(np.diff(tv) > 0) and np.count_nonzero(vals >= tv[0]) == k:
        return top[order]
    return np.argsort(vals)[-k:]


def _separated(rows: Sequence[NDArray[np.float64]], k: int = _STARTS, min_dist: float = 0.1) -> list[NDArray[np.float64]]:
    """Up to ``k`` of the unit-cube ``rows`` (best first), each at least ``min_dist`` from those chosen."""
    chosen: list[NDArray[np.float64]] = []
    for u in rows:
        if all(np.linalg.norm(u - c) >= min_dist for c in chosen):
            chosen.append(u)
        if len(chosen) == k:
            break
    return chosen


# ---------------------------------------------------------------------------- trajectory bounds
def alpha_bound(qd: ArrayLike, qdd: ArrayLike, lam: float, t: ArrayLike | None = None) -> Bound:
    """alpha of Assumption 3, eq. (9): ``max_t ||qdd_d(t) + lambda qd_d(t)||`` over samples.

    Parameters
    ----------
    qd, qdd : array_like, shape (N, 3)
        Desired joint speeds [rad/s] and accelerations [rad/s^2] along the trajectory.
    lam : float
        lambda [1/s] of the sliding variable.
    t : array_like, shape (N,), optional
        Sample times [s], reported with the argmax.

    Returns
    -------
    Bound
        ``name = "alpha"`` [rad/s^2]; argmax: the sample index, its qd, qdd, lambda and time.

    Raises
    ------
    ConfigError
        On arrays of the wrong shape or non-finite values.
    """
    Qd = _samples(qd, "qd")
    Qdd = _samples(qdd, "qdd")
    if Qd.shape != Qdd.shape:
        raise ConfigError(f"qd and qdd must have the same shape, got {Qd.shape} and {Qdd.shape}")
    lo, hi, unit = GAIN_RANGES["lam"]
    check_range("lam", lam, lo, hi, unit=unit, lo_open=True)
    vals = np.linalg.norm(Qdd + lam * Qd, axis=1)
    i = int(np.argmax(vals))
    arg: dict[str, Any] = {"index": i, "qd": Qd[i].tolist(), "qdd": Qdd[i].tolist(), "lam": float(lam)}
    if t is not None:
        arg["t"] = float(as_array(t, "t", (len(vals),))[i])
    return Bound("alpha", float(vals[i]), arg, ((f"trajectory ({len(vals)} samples)", float(vals[i])),),
                 _UNITS["alpha"])


def speed_bound(workspace: Workspace, qd: ArrayLike | None = None, t: ArrayLike | None = None) -> Bound:
    """V_m of Assumption 1 as a :class:`Bound` (see :meth:`Workspace.speed_bound`).

    Parameters
    ----------
    workspace : Workspace
        Gives V_m itself (``joint_speed_bound``) or its safety factor over the trajectory's peak.
    qd : array_like, optional
        Desired joint speeds [rad/s], shape (N, 3), when V_m comes from the trajectory.
    t : array_like, optional
        Sample times [s] of ``qd``, to report when the peak speed is reached.

    Returns
    -------
    Bound
        ``name = "V_m"`` [rad/s]; argmax: its source, the peak sample and its time.
    """
    sb: SpeedBound = workspace.speed_bound(None if qd is None else _samples(qd, "qd"))
    arg = sb.as_dict()
    if sb.index is not None and t is not None:
        arg["t"] = float(as_array(t, "t", (None,), min_rows=sb.index + 1)[sb.index])
    return Bound("V_m", sb.value, arg, ((sb.source, sb.value),), _UNITS["V_m"])


#: Largest joint speed [rad/s] and acceleration [rad/s^2] of trajectory samples (far beyond any robot).
_MAX_SAMPLE = {"qd": 1e6, "qdd": 1e9}


def _samples(a: ArrayLike, name: str) -> NDArray[np.float64]:
    return as_array(a, name, (None, 3), max_abs=_MAX_SAMPLE.get(name, math.inf),
                    unit="rad/s" if name == "qd" else "rad/s^2")


def check_samples(samples: int) -> int:
    """Check a number of Sobol samples per bound: an integer >= 1 within the limit of work.

    Parameters
    ----------
    samples : int
        Sobol samples per bound.

    Returns
    -------
    int
        ``samples`` as a Python int.

    Raises
    ------
    ConfigError
        If ``samples`` is not an integer >= 1.
    LimitError
        If it exceeds :attr:`~delta_ctrl.config.WorkLimits.samples` (``--max-samples``).
    """
    return check_count(samples, "samples", invalid="the number of samples must be an integer >= 1",
                       what="{:.3g} Sobol samples per bound")


# ---------------------------------------------------------------------------- everything
def compute_bounds(
    model: DeltaModel,
    workspace: Workspace | None = None,
    *,
    mismatch: Mismatch | None = None,
    qd_d: ArrayLike | None = None,
    qdd_d: ArrayLike | None = None,
    t: ArrayLike | None = None,
    lam: float | None = None,
    samples: int = 10**6,
    refine: bool = True,
    seed: int = 0,
    show_progress: bool | None = None,
    engine: BoundsEngine | None = None,
) -> Bounds:
    """Every bound of the certificate that the inputs allow.

    beta1, beta2, K_c and K_G always; V_m when the workspace gives it or a trajectory
    (``qd_d``) is passed; mu and l_d when V_m is known; alpha when ``qd_d``, ``qdd_d`` and
    ``lam`` are passed.

    Parameters
    ----------
    model : DeltaModel
        The nominal model.
    workspace : Workspace, optional
        Default: the cylinder of docs/conventions.md (the default workspace).
    mismatch : Mismatch, optional
        The mismatch model for l_d; default :meth:`Mismatch.default`.
    qd_d, qdd_d : array_like, shape (N, 3), optional
        Desired joint speeds and accelerations along the trajectory.
    t : array_like, shape (N,), optional
        Their times [s].
    lam : float, optional
        lambda of the gains, for alpha.
    samples : int
        Sobol samples per bound (default 10^6).
    refine : bool
        Local optimisation after the sampling (default True).
    seed : int
        Scrambling seed.
    show_progress : bool, optional
        Progress on stderr; default: when stderr is a terminal.
    engine : BoundsEngine, optional
        A prepared engine for the same model, workspace and mismatch (reuses its caches).

    Returns
    -------
    Bounds
        The computed bounds (None for those the inputs do not allow), the workspace, mismatch and wall time.

    Raises
    ------
    WorkspaceError
        If a workspace point is unreachable or near a singularity.
    ConfigError
        On malformed trajectory samples or sample counts.
    """
    t0 = time.perf_counter()
    check_samples(samples)
    eng = engine if engine is not None else BoundsEngine(model, workspace, mismatch)
    ws = eng.workspace
    V_bound = None
    if ws.joint_speed_bound is not None or qd_d is not None:
        V_bound = speed_bound(ws, qd_d, t)
    names = ["beta1", "beta2", "K_c", "K_G"] + (["mu", "l_d"] if V_bound is not None else [])
    got = eng.compute(names, samples, V_m=V_bound.value if V_bound else None, refine=refine,
                      seed=seed, show_progress=show_progress)
    alpha = None
    if qd_d is not None and qdd_d is not None and lam is not None:
        alpha = alpha_bound(qd_d, qdd_d, lam, t)
    return Bounds(
        got["beta1"], got["beta2"], got["K_c"], got["K_G"], got.get("mu"), V_bound, alpha, got.get("l_d"),
        workspace=ws, mismatch=eng.mismatch, samples=int(samples), lam=lam,
        seconds=time.perf_counter() - t0,
    )
