"""deto-engines: Discrete Element Topology Optimisation on several DEM engines.

The Python API (docs/python-api.md): one call per task (`run`, `evaluate`, `compare`), or the
pieces they are made of: load a case, open an engine, evaluate designs, optimise.
The package's layers, each a subpackage importing only those before it: common, parallel,
physics, inputs, protocol, optimisation, outputs, apps (docs/architecture.md). Backends import
deto_engines.backend; engine packages test themselves with deto_engines.testing.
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
    "run": "apps.api", "evaluate": "apps.api", "compare": "apps.api",
    "Case": "inputs.case", "load_case": "inputs.case", "parse_case": "inputs.case",
    "Capabilities": "protocol.engine", "Engine": "protocol.engine",
    "Evaluation": "protocol.engine", "SimulationResult": "protocol.engine",
    "CaseError": "common.errors", "ConvergenceError": "common.errors",
    "DetoError": "common.errors", "EngineError": "common.errors",
    "EngineUnavailable": "common.errors", "MechanismError": "common.errors",
    "UnsupportedCase": "common.errors",
    "Model": "inputs.model", "combine": "optimisation.objectives",
    "OptimisationResult": "optimisation.optimiser", "Optimiser": "optimisation.optimiser",
    "create_engine": "protocol.registry", "engine_for_case": "protocol.registry",
    "engine_names": "protocol.registry",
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
