"""Tracking metrics of the paper's comparison, eqs. (34)-(35), and torque measures.

- ``RMSE_k = sqrt(1/n sum_i (x_k,i - x_d,k,i)^2)`` for each axis k = x, y, z, eq. (35);
- ``RMSE = sqrt(RMSE_x^2 + RMSE_y^2 + RMSE_z^2)``, eq. (34);
- the maximum Euclidean tracking error;
- the RMS torque of each joint and of all joints;
- a chattering index, the mean |tau_k - tau_(k-1)| per sample over all joints, to test
  the paper's claim that the three controllers' torques are "similar".
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

from .config import Record, as_array

__all__ = ["Metrics", "tracking_metrics"]


@dataclass(frozen=True)
class Metrics(Record):
    """The metrics of one run (SI units: m, N m)."""

    rmse_x: float
    """RMSE of the x error [m], eq. (35)."""
    rmse_y: float
    """RMSE of the y error [m], eq. (35)."""
    rmse_z: float
    """RMSE of the z error [m], eq. (35)."""
    rmse: float
    """Total RMSE [m], eq. (34)."""
    max_error: float
    """Largest Euclidean tracking error ||x - x_d|| [m]."""
    rms_torque: tuple[float, float, float]
    """RMS torque of each joint [N m]."""
    rms_torque_all: float
    """RMS torque over all joints and samples [N m]."""
    chattering: float
    """Mean |tau_k - tau_(k-1)| per sample and joint [N m]."""
    peak_torque: float
    """Largest |tau_i| [N m]."""


#: Largest plate coordinate [m] and joint torque [N m] accepted by :func:`tracking_metrics`
#: (far beyond any robot; squares and means of such numbers stay finite).
MAX_POSITION = 1e6
MAX_TORQUE = 1e9


def tracking_metrics(x: ArrayLike, x_des: ArrayLike, tau: ArrayLike) -> Metrics:
    """Compute :class:`Metrics` from sampled series.

    Parameters
    ----------
    x, x_des : array_like, shape (n, 3)
        Actual and desired plate positions [m] at the n samples.
    tau : array_like, shape (n, 3)
        Joint torques [N m] at the same samples.

    Returns
    -------
    Metrics
        RMSE (34)-(35) [m], largest error [m], RMS and peak torque and chattering [N m].

    Raises
    ------
    ConfigError
        Naming the argument: not (n, 3) arrays of the same n >= 1, not finite, or beyond
        :data:`MAX_POSITION` / :data:`MAX_TORQUE`.
    """
    xa = as_array(x, "x", (None, 3), max_abs=MAX_POSITION, unit="m")
    n = xa.shape[0]
    xr = as_array(x_des, "x_des", (n, 3), max_abs=MAX_POSITION, unit="m")
    ta = as_array(tau, "tau", (n, 3), max_abs=MAX_TORQUE, unit="N m")
    err = xa - xr
    per_axis = np.sqrt(np.mean(err**2, axis=0))
    rms_tau = np.sqrt(np.mean(ta**2, axis=0))
    chatter = float(np.mean(np.abs(np.diff(ta, axis=0)))) if len(ta) > 1 else 0.0
    return Metrics(
        rmse_x=float(per_axis[0]),
        rmse_y=float(per_axis[1]),
        rmse_z=float(per_axis[2]),
        rmse=float(np.sqrt(np.sum(per_axis**2))),
        max_error=float(np.max(np.linalg.norm(err, axis=1))),
        rms_torque=tuple(float(v) for v in rms_tau),
        rms_torque_all=float(np.sqrt(np.mean(ta**2))),
        chattering=chatter,
        peak_torque=float(np.max(np.abs(ta))),
    )

