"""deto-engines: Discrete Element Topology Optimisation on several DEM engines.

The Python API (docs/python-api.md): load a case, open an engine, evaluate designs, optimise.
"""
from importlib.metadata import PackageNotFoundError, version

from .case import Case, load_case, parse_case
from .engine import Capabilities, Engine, Evaluation, SimulationResult
from .errors import (CaseError, ConvergenceError, DetoError, EngineError,
                     EngineUnavailable, MechanismError, UnsupportedCase)
from .model import Model
from .objectives import combine
from .optimiser import OptimisationResult, Optimiser
from .registry import create_engine, engine_for_case, engine_names

try:
    __version__ = version("deto-engines")        # one source: pyproject.toml
except PackageNotFoundError:                     # a source tree that is not installed
    __version__ = "unknown"

__all__ = ["Case", "load_case", "parse_case", "Capabilities", "Engine", "Evaluation",
           "SimulationResult", "CaseError", "ConvergenceError", "DetoError", "EngineError",
           "EngineUnavailable", "MechanismError", "UnsupportedCase", "Model", "combine",
           "OptimisationResult", "Optimiser", "create_engine", "engine_for_case",
           "engine_names"]
