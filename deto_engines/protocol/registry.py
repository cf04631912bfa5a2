"""Engine discovery through the `deto_engines.engines` entry-point group.

Built-in backends register exactly as third-party packages do (see docs/adding-an-engine.md).
"""
import os
from importlib.metadata import entry_points

from ..common.errors import CaseError, EngineUnavailable, UnsupportedCase
from ..common.trust import folder_in

GROUP = "deto_engines.engines"
ALLOW_PROGRAMS = "DETO_ALLOW_ENGINE_PROGRAMS"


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


def script_runner(language):
    """run_script of the first registered, available engine that runs input scripts in
    `language` (Capabilities.scripts): DETO_3D decks are LAMMPS input."""
    why = []
    for name in engine_names():
        try:
            cls = engine_class(name)
        except EngineUnavailable as e:
            why.append(str(e))
            continue
        if cls.capabilities.scripts != language:
            continue
        ok, _, reason = cls.availability()
        if ok:
            return cls.run_script
        why.append(f"engine '{name}': {reason}")
    raise EngineUnavailable(f"no available engine runs {language} scripts"
                            + (f" ({'; '.join(why)})" if why else "")
                            + "; install one, e.g. pip install 'deto-engines[lammps]'")


def create_engine(name, options=None):
    """Instantiate a registered, available engine (not yet set up)."""
    cls = engine_class(name)
    ok, version, reason = cls.availability()
    if not ok:
        raise EngineUnavailable(f"engine '{name}' is not available: {reason}")
    return cls(**(options or {}))


def engine_for_case(case, name=None, overrides=None):
    """The engine a case runs on: `name` (default the case's own), with the case's engine
    options when it is the case's engine, then `overrides` (the command line's).

    Options that start programs or hand an engine raw commands (an engine class's
    `program_options`: LAMMPS and LIGGGHTS `commands`, which reach their `shell` command,
    LIGGGHTS `executable`, YADE `python` and `yade_path`) make a case file code. From a case
    file they need the user's consent: DETO_ALLOW_ENGINE_PROGRAMS=1 in the environment, or
    `deto --allow-engine-programs`. So does a keep_directory outside the case's output folder
    (engine.options.keep_directory, a folder the engine's files are copied to). Given in
    Python or on the command line they are the user's own choice."""
    name = name or case.engine
    from_case = dict(case.engine_options) if name == case.engine else {}
    risky = sorted(set(from_case) & engine_class(name).program_options)
    if risky and os.environ.get(ALLOW_PROGRAMS) != "1":
        raise CaseError(case.path, f"engine.options.{risky[0]}",
                        "no programs or raw engine commands in a case file unless you allow "
                        "them: read the case, then run with deto --allow-engine-programs or "
                        f"{ALLOW_PROGRAMS}=1", from_case[risky[0]])
    if from_case.get("keep_directory") is not None and os.environ.get(ALLOW_PROGRAMS) != "1":
        folder_in(from_case["keep_directory"], case.output.directory, case.path,
                  "engine.options.keep_directory")
    try:
        return create_engine(name, {**from_case, **(overrides or {})})
    except UnsupportedCase as e:            # an option's value: say which file gave it
        raise UnsupportedCase(f"{case.path}: {e}" if from_case and case.path else str(e)) \
            from None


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
