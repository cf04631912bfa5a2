"""Case files (YAML) read into frozen dataclasses.

schema.py declares what a case file may hold (every section and key, its type, bounds and
meaning); reader.py checks values against those declarations; sections.py reads each section
into the types of types.py; rules.py holds the rules that tie sections together; json_schema.py
turns the declarations into the JSON Schema editors use (`deto schema`). Every error names the
file, the key (dotted path) and what was expected. docs/case-format.md documents each key; the
names are a contract (extend, never rename).
"""
from pathlib import Path

from ...common.errors import CaseError
from ...common.units import parse_units
from . import rules
from .reader import Reader
from .sections import (design_section, engine_section, filter_section, geometry_section,
                       granular_section, interaction_section, optimiser_section, output_section,
                       simulations_section, supports_section)
from .schema import CASE
from .types import AXES, LINEAR_OBJECTIVES, Case, Schedule
from .yaml_text import load_yaml, read_yaml

__all__ = ["AXES", "LINEAR_OBJECTIVES", "Case", "CaseError", "Schedule", "load_case",
           "load_yaml", "parse_case", "read_yaml"]


def load_case(path, overrides=None):
    """Load and validate a case file; `overrides` is a nested dict merged over it (CLI flags)."""
    path = Path(path)
    return parse_case(read_yaml(path, "a readable YAML file (a case)"), path, overrides)


def parse_case(data, path=None, overrides=None):
    """A case from its mapping (a file's YAML, or built by a program); `path` is the file it
    came from (errors name it; input files are relative to its folder)."""
    r = Reader(path)
    data = _merge(data if isinstance(data, dict) else r.fail("(top level)", "a mapping", data),
                  overrides)
    r.section(data, "", CASE)
    base = path.parent if path else Path(".")
    name = r.read(data, CASE, "name", "")
    engine, engine_options = engine_section(r, data)
    geometry, dim = geometry_section(r, data, base)
    interaction = interaction_section(r, data, base)
    design = design_section(r, data, base, dim, interaction.k0)
    filter_radius, filter_type = filter_section(r, data)
    chosen = isinstance(overrides, dict) and "directory" in (overrides.get("output") or {})
    simulations = simulations_section(r, data, dim)
    supports = supports_section(r, data, dim)
    optimiser = optimiser_section(r, data, design.penalty)
    output = output_section(r, data, name, chosen)
    granular = granular_section(r, data, base, dim)
    units = parse_units(data.get("units"), lambda want, got: r.fail("units", want, got))
    case = Case(name, path, engine, engine_options, geometry, interaction, design, filter_radius,
                supports, simulations, optimiser, output, raw=data, warnings=r.warnings,
                filter_type=filter_type, granular=granular, units=units)
    rules.check(r, case)
    return case


def _merge(base, over):
    out = dict(base)
    for k, v in (over or {}).items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
