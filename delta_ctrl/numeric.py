"""Fast numeric evaluation of CasADi Functions on numpy arrays.

Converting CasADi ``DM`` results to numpy costs more than evaluating a compiled model
function, so the batched paths hand CasADi raw numpy buffers instead.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

__all__ = ["evaluate_dense", "jit_options"]


def evaluate_dense(fn: ca.Function, arrays: list[NDArray[np.float64]]) -> list[NDArray[np.float64]]:
    """Evaluate ``fn`` through raw buffers (no DM copies).

    Parameters
    ----------
    fn : casadi.Function
        A function with dense inputs and outputs.
    arrays : list of ndarray
        Input i as an array of shape (cols_i, rows_i): CasADi stores matrices
        column-major, so a ``rows x cols`` input is the C-ordered transpose, e.g. a
        3 x N input is an (N, 3) array with one point per row.

    Returns
    -------
    list of ndarray
        Output i as a ``rows x cols`` array (a transposed view of C-ordered storage).
    """
    buf, run = fn.buffer()
    inputs = [np.ascontiguousarray(a, dtype=float) for a in arrays]
    for i, a in enumerate(inputs):
        if a.size != fn.nnz_in(i):
            raise ValueError(f"input {i} of {fn.name()} needs {fn.nnz_in(i)} numbers, got {a.size}")
        buf.set_arg(i, memoryview(a))
    outs = []
    for i in range(fn.n_out()):
        if not fn.sparsity_out(i).is_dense():
            raise ValueError(f"output {i} of {fn.name()} is sparse")
        o = np.empty((fn.size2_out(i), fn.size1_out(i)))
        buf.set_res(i, memoryview(o))
        outs.append(o)
    run()
    return [o.T for o in outs]


def _jit_dir() -> str:
    """The folder for JIT sources and objects: one per user under the system temp folder.

    CasADi removes each file it writes once the Function is gone; file names are unique.
    """
    import os
    import tempfile

    folder = os.path.join(tempfile.gettempdir(), f"delta_ctrl_jit-{os.getuid() if hasattr(os, 'getuid') else 'user'}")
    os.makedirs(folder, mode=0o700, exist_ok=True)
    return folder


def jit_options(flags: tuple[str, ...] = ("-O2",)) -> dict:
    """CasADi options that JIT-compile a Function with the system C compiler.

    Sources and objects go to a temporary folder, never the working directory.
    """
    import os

    folder = _jit_dir()
    return {
        "jit": True,
        "compiler": "shell",
        "jit_name": "delta_ctrl_jit",
        "jit_temp_suffix": True,
        "jit_options": {"flags": list(flags), "verbose": False, "directory": folder + os.sep},
    }
