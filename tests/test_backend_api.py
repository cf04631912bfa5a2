"""Backends see the core through one module, deto_engines.backend; the core names no backend."""
import ast
from pathlib import Path

import pytest

from deto_engines import backend
from deto_engines.protocol.engine import Engine

ROOT = Path(__file__).resolve().parents[1]
BACKENDS = sorted((ROOT / "engines").rglob("*.py")) + \
    sorted((ROOT / "examples" / "engine-plugin").rglob("*.py"))
BUILT_IN = ("reference", "lammps", "yade", "liggghts")


def _core_imports(path):
    """The deto_engines modules a file imports (`from deto_engines.X import ...`, `import
    deto_engines.X`, `from deto_engines import X`)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and \
                node.module.split(".")[0] == "deto_engines":
            out.add(node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.split(".")[0] == "deto_engines"}
    return out


@pytest.mark.parametrize("path", BACKENDS, ids=lambda p: str(p.relative_to(ROOT)))
def test_backends_import_only_the_backend_api(path):
    assert _core_imports(path) <= {"deto_engines.backend"}, path


def test_the_backend_api_names_what_it_exports():
    assert sorted(backend.__all__) == sorted(n for n in vars(backend) if not n.startswith("_")
                                             and not isinstance(getattr(backend, n),
                                                                type(backend)))


def test_the_core_names_no_backend():
    """No module of the core calls a DEM backend by name: rank groups follow the engine their
    leader announces, decks run on whichever engine runs LAMMPS input. (The reference engine,
    the case format's default and the conformance kit's oracle, is the one the core knows.)"""
    for path in sorted((ROOT / "deto_engines").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) in \
                    ("engine_class", "create_engine") and node.args and \
                    isinstance(node.args[0], ast.Constant):
                assert node.args[0].value not in BUILT_IN[1:], f"{path.name}:{node.lineno}"


def test_the_core_never_imports_a_backend_package():
    for path in sorted((ROOT / "deto_engines").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else \
                [a.name for a in node.names] if isinstance(node, ast.Import) else []
            assert not any(n.split(".")[0] == "deto_backends" for n in names), path


def test_options_are_merged_from_the_bases():
    """A backend declares only its own options; its bases' come with them, its own win."""
    class Base(Engine):
        default_options = {"a": 1, "b": "x"}
        option_choices = {"b": {"x", "y"}}
        program_options = {"b"}

    class Child(Base):
        name = "child"
        default_options = {"c": 2.0}
        option_choices = {"b": {"x"}}
        program_options = {"c"}

        def _build(self, model):
            pass

        def _run(self, sim, chi):
            pass

    assert Child.default_options == {"a": 1, "b": "x", "c": 2.0}
    assert Child.option_choices == {"b": {"x"}}
    assert Child.program_options == {"b", "c"}
    assert Base.default_options == {"a": 1, "b": "x"}
    assert Child(a=3).options == {"a": 3, "b": "x", "c": 2.0}


def test_close_runs_the_whole_teardown_chain(tmp_path):
    """Every built-in backend's close() ends in the base class's (engine folder copied to
    keep_directory, then removed), also when its own part has nothing to release."""
    from deto_engines.protocol.registry import engine_class
    for name in BUILT_IN:
        cls = engine_class(name)
        if "keep_directory" not in cls.default_options:
            continue
        keep = tmp_path / name
        engine = cls(keep_directory=str(keep))
        work = engine._make_workdir(f"deto-{name}-")
        (work / "log.txt").write_text("kept\n")
        engine.close()
        assert not work.exists(), name
        assert (keep / "log.txt").read_text() == "kept\n", name
        engine.close()                                   # twice is safe


def test_programs_come_from_the_machine_environment(monkeypatch, tmp_path):
    """DETO_<ENGINE>_<OPTION> sets a program option on this machine: availability and new
    engines use it; a case's or the command line's own value still wins."""
    from deto_engines.protocol.registry import engine_class
    cls = engine_class("liggghts")
    fake = tmp_path / "my-liggghts"
    fake.write_text("#!/bin/sh\nexit 0\n")
    fake.chmod(0o755)
    monkeypatch.setenv("DETO_LIGGGHTS_EXECUTABLE", str(fake))
    ok, version, _ = cls.availability()
    assert ok and str(fake) in version
    assert cls().options["executable"] == str(fake)
    assert cls(executable="liggghts").options["executable"] == "liggghts"
    monkeypatch.setenv("DETO_LIGGGHTS_EXECUTABLE", str(tmp_path / "missing"))
    ok, _, reason = cls.availability()
    assert not ok and "DETO_LIGGGHTS_EXECUTABLE" in reason
    monkeypatch.setenv("DETO_YADE_PYTHON", str(tmp_path / "no-python"))
    ok, _, reason = engine_class("yade").availability()
    assert not ok and "DETO_YADE_PYTHON" in reason
