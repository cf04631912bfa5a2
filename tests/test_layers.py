"""The core's subpackages are layers: each imports only those below it (docs/architecture.md)."""
import ast
import importlib
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "deto_engines"
LAYERS = ["common", "parallel", "physics", "inputs", "protocol", "optimisation", "outputs",
          "apps"]
MODULES = sorted(p for p in PACKAGE.rglob("*.py"))


def _layer(path):
    """The layer a module is in: the subpackage of deto_engines it lies under, at any depth."""
    return path.relative_to(PACKAGE).parts[0]


def _imported_layers(path):
    """The layers a module of the package imports (relative imports, at any depth)."""
    layer = _layer(path)
    depth = len(path.relative_to(PACKAGE).parts) - 1      # 1 in a layer, 2 in inputs/case/
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ImportFrom) or node.level == 0:
            continue
        parts = (node.module or "").split(".")
        if node.level < depth or (node.level == depth and parts[0] not in LAYERS):
            out.add(layer)                  # within the layer
        elif parts[0] in LAYERS:
            out.add(parts[0])
        elif not node.module:                         # from .. import a, b
            out |= {a.name for a in node.names if a.name in LAYERS}
    return out


def test_every_module_is_in_a_layer_or_one_of_the_public_entry_points():
    top = {p.name for p in PACKAGE.glob("*.py")}
    assert top == {"__init__.py", "__main__.py", "backend.py", "testing.py"}
    assert {p.name for p in PACKAGE.iterdir() if p.is_dir() and p.name != "__pycache__"} == \
        set(LAYERS)


@pytest.mark.parametrize("path", [p for p in MODULES if p.parent != PACKAGE],
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_layer_imports_only_the_layers_below_it(path):
    mine = LAYERS.index(_layer(path))
    above = {name for name in _imported_layers(path) if LAYERS.index(name) > mine}
    assert not above, f"{path.relative_to(PACKAGE)} imports {sorted(above)}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_every_module_imports(path):
    name = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    importlib.import_module(name.removesuffix(".__init__"))


def test_no_function_is_longer_than_sixty_lines():
    long = []
    for path in MODULES + sorted((PACKAGE.parent / "engines").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and \
                    node.end_lineno - node.lineno + 1 > 60:
                long.append(f"{path.name}:{node.name} ({node.end_lineno - node.lineno + 1})")
    assert not long
