"""Engine discovery through the `deto_engines.engines` entry-point group.

Built-in backends register exactly as third-party packages do (see docs/adding-an-engine.md).
"""
from importlib.metadata import entry_points

from .errors import EngineUnavailable

GROUP = "deto_engines.engines"


def _entry_points():
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def engine_names():
    return sorted(_entry_points())


def engine_class(name):
    eps = _entry_points()
    if name not in eps:
        raise EngineUnavailable(f"no engine named '{name}'; registered engines: {sorted(eps)} "
                                f"(packages add engines through the '{GROUP}' entry-point group)")
    try:
        return eps[name].load()
    except Exception as e:   # a broken plugin must not hide the others
        raise EngineUnavailable(f"engine '{name}' failed to load ({eps[name].value}): "
                                f"{type(e).__name__}: {e}") from e


def create_engine(name, options=None):
    """Instantiate a registered, available engine (not yet set up)."""
    cls = engine_class(name)
    ok, version, reason = cls.availability()
    if not ok:
        raise EngineUnavailable(f"engine '{name}' is not available: {reason}")
    return cls(**(options or {}))


def describe_engines():
    """One dict per registered engine: name, available, version, reason, capabilities."""
    rows = []
    for name in engine_names():
        try:
            cls = engine_class(name)
            ok, version, reason = cls.availability()
            caps = {k: sorted(v) if isinstance(v, frozenset) else v
                    for k, v in vars(cls.capabilities).items()}
        except EngineUnavailable as e:
            ok, version, reason, caps = False, None, str(e), {}
        rows.append({"name": name, "available": ok, "version": version, "reason": reason,
                     "capabilities": caps})
    return rows
