"""deto-engines: Discrete Element Topology Optimisation on several DEM engines.

The Python API (docs/python-api.md): one call per task (`run`, `evaluate`, `compare`), or the
pieces they are made of: load a case, open an engine, evaluate designs, optimise.
The names below are imported on first use, so that `import deto_engines` (and the `deto`
command's start) stays cheap.
"""
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("deto-engines")        # one source: pyproject.toml
except PackageNotFoundError:                     # a source tree that is not installed
    __version__ = "unknown"

_HOME = {
    "run": "api", "evaluate": "api", "compare": "api",
    "Case": "case", "load_case": "case", "parse_case": "case",
    "Capabilities": "engine", "Engine": "engine", "Evaluation": "engine",
    "SimulationResult": "engine",
    "CaseError": "errors", "ConvergenceError": "errors", "DetoError": "errors",
    "EngineError": "errors", "EngineUnavailable": "errors", "MechanismError": "errors",
    "UnsupportedCase": "errors",
    "Model": "model", "combine": "objectives",
    "OptimisationResult": "optimiser", "Optimiser": "optimiser",
    "create_engine": "registry", "engine_for_case": "registry", "engine_names": "registry",
}
__all__ = list(_HOME)


def __getattr__(name):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(import_module(f".{_HOME[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
