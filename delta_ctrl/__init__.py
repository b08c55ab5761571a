"""delta_ctrl: a control-design workbench for parallel Delta robots.

Exact CasADi model (:mod:`delta_ctrl.model`), robot parameters
(:mod:`delta_ctrl.params`), and the errors every module raises on bad input
(:mod:`delta_ctrl.errors`).
"""

from .errors import ConfigError, DeltaCtrlError, SimulationError, WorkspaceError
from .model import HOME_POSITION, DeltaModel, ModelFunctions
from .params import DeltaParams, load_params

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "DeltaCtrlError",
    "DeltaModel",
    "DeltaParams",
    "HOME_POSITION",
    "ModelFunctions",
    "SimulationError",
    "WorkspaceError",
    "load_params",
]
