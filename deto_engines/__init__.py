"""deto-engines: Discrete Element Topology Optimisation on several DEM engines."""

from .case import Case, load_case
from .engine import Capabilities, Engine, Evaluation, SimulationResult
from .errors import (CaseError, ConvergenceError, DetoError, EngineError,
                     EngineUnavailable, MechanismError, UnsupportedCase)
from .model import Model

__version__ = "0.1.0"
__all__ = ["Case", "load_case", "Capabilities", "Engine", "Evaluation", "SimulationResult",
           "CaseError", "ConvergenceError", "DetoError", "EngineError", "EngineUnavailable",
           "MechanismError", "UnsupportedCase", "Model"]
