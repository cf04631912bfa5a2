"""The JSON Schema editors use (docs/case.schema.json, `deto schema`): generated from the same
declarations the reader checks, so it is current, takes every case the reader takes and refuses
what a key cannot hold."""
import copy
import json
import re
from pathlib import Path

import jsonschema
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from deto_engines.apps.cli import main
from deto_engines.common.errors import CaseError
from deto_engines.inputs.case import load_yaml, parse_case, read_yaml
from deto_engines.inputs.case.json_schema import case_schema
from deto_engines.testing import beam_dict, block_dict

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "docs" / "case.schema.json"
VALIDATOR = jsonschema.Draft202012Validator(case_schema())
CASES = sorted((ROOT / "cases").glob("*.yaml"))


def errors(data):
    """The schema's complaints about a case's mapping: (path in the case, validator)."""
    return [(list(e.absolute_path), e.validator)
            for e in VALIDATOR.iter_errors(json.loads(json.dumps(data)))]


def test_the_shipped_schema_is_the_generated_one(tmp_path, capsys):
    jsonschema.Draft202012Validator.check_schema(case_schema())
    assert main(["schema", "-o", str(tmp_path / "s.json")]) == 0
    capsys.readouterr()
    assert (tmp_path / "s.json").read_text() == SHIPPED.read_text(), \
        "docs/case.schema.json is stale: run `deto schema -o docs/case.schema.json`"
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == case_schema()


@pytest.mark.parametrize("path", CASES, ids=lambda p: p.name)
def test_every_shipped_case_is_valid_under_the_schema(path):
    assert errors(read_yaml(path, "a case")) == []


def test_the_documented_example_and_the_test_builders_are_valid():
    text = (ROOT / "docs" / "case-format.md").read_text()
    example = load_yaml(re.search(r"```yaml\n(name: .*?)```", text, re.S).group(1), None,
                        "(example)", "a case")
    for data in (example, beam_dict(), block_dict()):
        assert errors(data) == []


def _set(data, path, value):
    node = data
    for k in path[:-1]:
        node = node[k]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value


DELETE = object()
# (where, what a stranger wrote there, the schema path it must name)
HOSTILE = [
    (("geometry", "lattice"), "hex3d", ["geometry", "lattice"]),
    (("geometry", "diameter"), 0.0, ["geometry", "diameter"]),
    (("geometry", "diameter"), "1 mm", ["geometry", "diameter"]),
    (("geometry", "nelx"), 2.5, ["geometry", "nelx"]),
    (("geometry", "nelx"), True, ["geometry", "nelx"]),
    (("geometry", "shape"), "beam", ["geometry"]),
    (("interaction", "potential"), "morse", ["interaction", "potential"]),
    (("interaction", "k0"), -1.0, ["interaction", "k0"]),
    (("interaction", "k0"), DELETE, ["interaction"]),
    (("interaction", "bond_cutoff"), 5.0, ["interaction", "bond_cutoff"]),
    (("design", "volume_fraction"), 1.5, ["design", "volume_fraction"]),
    (("design", "chi_map"), {"levels": 1}, ["design", "chi_map"]),
    (("design", "chi_map"), "binary", ["design", "chi_map"]),
    (("filter", "type"), "gaussian", ["filter", "type"]),
    (("supports", 0, "fix"), ["q"], ["supports", 0, "fix", 0]),
    (("supports", 0, "select"), {"nearest": [0.0, 0.0], "ids": [1]}, ["supports", 0, "select"]),
    (("supports", 0, "select"), {"ids": [0]}, ["supports", 0, "select"]),
    (("simulations",), {"name": "one"}, ["simulations"]),
    (("simulations", 0, "objective"), "stiffness", ["simulations", 0, "objective"]),
    (("simulations", 0, "loads", 0, "force"), [0.0], ["simulations", 0, "loads", 0, "force"]),
    (("simulations", 0, "loads", 0, "force"), "down", ["simulations", 0, "loads", 0, "force"]),
    (("simulations", 0, "weight"), -1.0, ["simulations", 0, "weight"]),
    (("optimiser",), {"method": "gd"}, ["optimiser", "method"]),
    (("optimiser",), {"stop": ["never"]}, ["optimiser", "stop"]),
    (("optimiser",), {"max_iterations": -1}, ["optimiser", "max_iterations"]),
    (("output",), {"dump_every": "often"}, ["output", "dump_every"]),
    (("units",), "furlongs", ["units"]),
    (("name",), "", ["name"]),
    (("engine",), {"name": "lammps", "cmd": "lmp"}, ["engine"]),
]


@pytest.mark.parametrize("where, value, named", HOSTILE,
                         ids=[".".join(map(str, h[0])) for h in HOSTILE])
def test_hostile_values_are_refused_by_the_schema_and_by_the_reader(where, value, named):
    data = beam_dict()
    _set(data, where, value)
    found = errors(data)
    assert found and any(path[:len(named)] == named for path, _ in found), found
    with pytest.raises(CaseError):
        parse_case(data)


# values a stranger might write anywhere in a case
VALUES = [None, 0, 1, 2, -1, 0.5, 2.5, 1e9, 1e-12, "x", "static", "dynamic", "harmonic", "weak",
          "continuous", True, False, [], [1.0, 2.0], [1, 2, 3], [0.0, None], [[0, 1], [0, 1]],
          {}, {"a": 1}, {"levels": 5}, {"nearest": [0, 0]}, {"ids": [1]}, "change", ["x"],
          "SI", {"beta": [1, 2]}, {"radius": 1.0, "max": 0.5}, "mma"]
NAMES = ["a", "nelz", "density", "table", "contact", "chi", "type", "initial", "select", "local",
         "stop", "projection", "continuation", "fit", "steps", "timestep", "record_every",
         "maximise", "output", "quantities", "eta", "every", "weight", "fd_step",
         "break_strain", "linear_below", "max_strain", "units", "filter", "radius"]
BASES = [beam_dict(), block_dict()]


def _places(data, prefix=()):
    """Every (mapping or list, key) of a nested case."""
    items = data.items() if isinstance(data, dict) else enumerate(data)
    for k, v in items:
        yield prefix + (k,)
        if isinstance(v, (dict, list)):
            yield from _places(v, prefix + (k,))


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.integers(0, len(BASES) - 1), st.lists(st.tuples(st.integers(0, 10 ** 6),
                                                          st.sampled_from(VALUES),
                                                          st.sampled_from(NAMES + [None])),
                                                min_size=1, max_size=2))
def test_the_schema_takes_every_case_the_reader_takes(base, edits):
    """Random edits anywhere in a case (a value replaced, or a known key added): whatever the
    reader accepts, the schema accepts too (an editor never flags a valid case)."""
    data = copy.deepcopy(BASES[base])
    for at, value, name in edits:
        places = list(_places(data))
        where = places[at % len(places)]
        node = data
        for k in where[:-1]:
            node = node[k]
        if name is not None and isinstance(node, dict):
            node[name] = copy.deepcopy(value)
        else:
            node[where[-1]] = copy.deepcopy(value)
    try:
        parse_case(copy.deepcopy(data))
    except CaseError:
        return
    assert errors(data) == [], data


def test_every_default_the_schema_states_is_a_valid_value():
    schema = case_schema()
    sections = [schema] + list(schema["$defs"].values())
    checked = 0
    for section in sections:
        for name, prop in section.get("properties", {}).items():
            if "default" in prop:
                wrapped = {**prop, "$defs": schema["$defs"]}
                assert jsonschema.Draft202012Validator(wrapped).is_valid(prop["default"]), name
                checked += 1
    assert checked > 30
