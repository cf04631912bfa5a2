"""Case files (YAML): loading and validation into plain dataclasses.

Every error names the file, the key (dotted path) and what was expected. docs/case-format.md
documents each key; the names are a contract (extend, never rename).
"""
from dataclasses import dataclass, field
from pathlib import Path

import logging
import math
import re

import yaml

from ..common.errors import CaseError
from ..physics.potentials import POTENTIALS
from ..common.trust import (engine_text, folder_name, input_file, max_workers, output_folder,
                    read_input)
from ..common.units import Units, parse_units

log = logging.getLogger(__name__)

REQUIRED = object()
LATTICES = ("hex2d", "hcp3d", "file")
MAX_PARTICLES = 10_000_000     # a lattice beyond this is a typo, not a model (memory)
MAX_INTEGER = 10 ** 15         # any count or id beyond this is a typo
SIMULATION_TYPES = ("static", "dynamic")
OBJECTIVES = ("compliance", "strain_energy", "work", "displacement", "kinetic_energy",
              "fracture_energy", "flow_energy", "expression")
LINEAR_OBJECTIVES = ("work", "displacement")      # l.u of the final state: adjoint sensitivity
# engine quantities: the dimension says how to turn engine (internal) units into the case's
QUANTITY_DIMENSIONS = {"static": ("none", "energy", "force", "length"),
                       "dynamic": ("none", "energy", "force", "length", "time", "velocity",
                                   "mass")}
STATISTICS = ("final", "max", "mean")
SENSITIVITIES = ("direct", "finite_difference")
LOAD_KINDS = ("force", "displacement", "velocity", "motion")
STOP_RULES = ("change", "window", "objective")
METHODS = ("oc", "mma")
AXES = ("x", "y", "z")


@dataclass
class Geometry:
    lattice: str
    diameter: float
    nelx: int = 0
    nely: int = 0
    nelz: int = 0
    file: Path | None = None
    remove: list = field(default_factory=list)


# near-void bonds (k < LINEAR_BELOW k0: chi_i chi_j < 1e-3 at p = 2) of the saturating laws
# follow Lin by default (Model.bond_law); their energy is at most 1e-6 of a solid bond's
LINEAR_BELOW = 1e-6
MAX_STRAIN = 0.2        # bond strains beyond this are flagged: small-strain bonds no longer hold


@dataclass
class Interaction:
    potential: str
    k0: float
    a: float | None = None
    bond_cutoff: float = 1.01
    density: float | None = None        # mass per volume (particles as spheres); dynamics
    break_strain: float | None = None   # dynamic runs: bonds removed beyond this |strain|
    contact: tuple | None = None        # dynamic runs: Hertz contact (young, poisson)
    table: Path | None = None           # a DETO potential file run as given (potfile.py)
    linear_below: float = 0.0           # bonds with k < linear_below k0 follow Lin (voids;
                                        # LINEAR_BELOW for the saturating laws unless set)
    max_strain: float = MAX_STRAIN      # static results with larger bond strains are flagged


@dataclass
class Granular:
    """A granular bed around the bonded body: grains (a particle file, or a loose packing of a
    box with diameters drawn from [d_min, d_max] by a seeded generator), a container of fixed
    wall particles (a floor across the last axis, y in 2D and z in 3D, and a side wall at each
    end of the other axes), Hertz-Mindlin contacts with the modulus penalised per particle type
    (young chi^p, granular.py) and gravity on the grains."""
    young: float
    poisson: float
    restitution: float
    friction: float
    gravity: list
    container: list                     # [[lo, hi]] per axis: floor at the last axis's lo
    file: Path | None = None            # grains: CSV x, y[, z], diameter
    box: list | None = None             # or a box filled on a grid ...
    diameter: tuple | None = None       # ... with diameters uniform in (d_min, d_max)
    seed: int = 0


@dataclass
class ChiMapSpec:
    kind: str                       # continuous | levels | file
    levels: int = 0
    file: Path | None = None


@dataclass
class Material:
    """One material of a multi-material design: its particles, volume, k0 and, optionally, a
    local volume limit (mean chi within `local_radius` of every particle at most `local_max`)."""
    name: str
    select: dict | None              # None: the design particles no other material selects
    volume_fraction: float
    k0: float
    local_radius: float | None = None
    local_max: float | None = None


@dataclass
class Design:
    volume_fraction: float
    penalty: float = 2.0
    chi_min: float = 1e-3
    chi_map: ChiMapSpec = field(default_factory=lambda: ChiMapSpec("continuous"))
    fixed: list = field(default_factory=list)     # [(selection, chi, DETO type or None)]
    initial: float | None = None
    initial_file: Path | None = None  # a run's dump to start from (start_design), its fit
    initial_fit: str | None = None
    materials: list = field(default_factory=list)  # [Material]; empty: one material, k0


@dataclass
class Load:
    select: dict
    kind: str
    vector: list


@dataclass
class Simulation:
    name: str
    type: str = "static"
    loads: list = field(default_factory=list)
    objective: str = "compliance"
    weight: float = 1.0
    sensitivity: str = "direct"
    timestep: float | None = None
    steps: int | None = None
    fd_step: float | None = None        # absolute finite-difference chi step (default below)
    fd_scheme: str = "forward"          # forward (Eq. 2.7) | central (default for static)
    record_every: int | None = None     # dynamic: steps between recorded states
    statistic: str = "final"            # dynamic: final | max | mean of the objective's energy
    expression: str | None = None       # objective: expression — the formula (expression.py)
    maximise: bool = False              # expression / work / displacement: maximise instead
    output: tuple | None = None         # objective displacement: (selection, direction)
    quantities: dict = field(default_factory=dict)   # name -> (engine expression, dimension)
    damping: float = 0.0                # dynamic: viscous damping F = -damping m v (1/time)


@dataclass(frozen=True)
class Schedule:
    """A value stepped every `every` iterations (projection's beta, the penalty's
    continuation); stop rules wait for its last step."""
    values: tuple
    every: int

    def at(self, iteration):
        return self.values[min(iteration // self.every, len(self.values) - 1)]

    def settled(self, iteration):
        return iteration >= self.every * (len(self.values) - 1)


@dataclass
class Optimiser:
    method: str = "oc"
    move_limit: float = 0.2
    max_iterations: int = 200
    tolerance: float = 4e-3
    stop: list = field(default_factory=lambda: ["change"])
    window: int = 10
    objective_tolerance: float = 1e-4
    workers: int = 1                    # processes for finite-difference evaluations
    constraints: list = field(default_factory=list)   # [Constraint]: mma only
    threshold: bool = True              # evaluate the 0-1 design at the end of a run
    projection: Schedule | None = None  # of beta
    eta: float = 0.5                    # projection threshold
    continuation: Schedule | None = None    # of the pair penalty


@dataclass
class Constraint:
    """C_s <= max: a simulation's objective value bounded (method mma)."""
    simulation: str
    max: float


@dataclass
class Output:
    directory: Path
    dump_every: int = 10


@dataclass
class Case:
    name: str
    path: Path | None
    engine: str
    engine_options: dict
    geometry: Geometry
    interaction: Interaction
    design: Design
    filter_radius: float
    supports: list            # [(selection, [axes])]
    simulations: list
    optimiser: Optimiser
    output: Output
    raw: dict = field(repr=False, default_factory=dict)
    warnings: list = field(repr=False, default_factory=list)   # keys read but not used
    filter_type: str = "sensitivity"     # sensitivity (Eq. 3.10) | density (of x)
    granular: Granular | None = None     # a granular bed the body moves through
    units: Units = field(default_factory=Units)   # what the case's numbers are in (labels)


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads 1e8 / 1.0e-3 as floats (YAML 1.1 wants a sign and a dot) and
    refuses a mapping that gives a key twice (the last would win unseen)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue
            key = self.construct_object(key_node, deep=True)
            try:
                line = seen.get(key)
                seen.setdefault(key, key_node.start_mark.line + 1)
            except TypeError:            # an unhashable key: SafeLoader says so
                continue
            if line is not None:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} given twice (lines {line} and "
                    f"{key_node.start_mark.line + 1})", key_node.start_mark)
        return super().construct_mapping(node, deep)


# numbers are decimal: YAML 1.1's base-60 (1:20 = 80) and octal (010 = 8) readings surprise
_INT, _FLOAT = "tag:yaml.org,2002:int", "tag:yaml.org,2002:float"
_Loader.yaml_implicit_resolvers = {
    first: [(tag, rx) for tag, rx in resolvers if tag not in (_INT, _FLOAT)]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
_Loader.add_implicit_resolver(_INT, re.compile(r"^[-+]?(?:0|[1-9][0-9_]*)$"),
                              list("-+0123456789"))
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)?$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$
               |^[-+]?\.(?:inf|Inf|INF)$|^\.(?:nan|NaN|NAN)$""", re.X),
    list("-+0123456789."))


class _Reader:
    """Typed access to a nested mapping that reports errors with their dotted key."""

    def __init__(self, path):
        self.path = path
        self.warnings = []

    def fail(self, key, expected, got=None):
        raise CaseError(self.path, key, expected, got)

    def unused(self, data, keys, prefix, why):
        """Keys that are valid in the format but do nothing here (e.g. `a` under a harmonic
        potential): kept, so that a study may switch potentials or lattices, and reported,
        so that a typo'd intent is not silent."""
        for k in keys:
            if k in data:
                text = f"{self.path or '(case)'}: {prefix}.{k} is ignored ({why})"
                self.warnings.append(text)
                log.warning(text)

    def section(self, data, key, allowed, required=()):
        if not isinstance(data, dict):
            self.fail(key, "a mapping", data)
        unknown = sorted(set(data) - set(allowed))
        if unknown:
            self.fail(f"{key}.{unknown[0]}" if key else unknown[0],
                      f"one of the known keys {sorted(allowed)}", "unknown key")
        for r in required:
            if r not in data:
                self.fail(f"{key}.{r}" if key else r, "a value (required)", None)
        return data

    def number(self, data, key, prefix, default=REQUIRED, lo=None, hi=None, integer=False,
               positive=False, allow_none=False):
        full = f"{prefix}.{key}" if prefix else key
        if key not in data or (data[key] is None and allow_none):
            if default is REQUIRED:
                self.fail(full, "a number (required)")
            return default
        v = data[key]
        kind = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(full, kind, v)
        if isinstance(v, int) and abs(v) > MAX_INTEGER:     # 10**400: no float holds it
            self.fail(full, f"{kind} of magnitude at most {MAX_INTEGER:.0e}", v)
        if not math.isfinite(v):        # NaN fails every comparison below: refuse it here
            self.fail(full, f"a finite {kind[3 if integer else 2:]}", v)
        if integer and int(v) != v:
            self.fail(full, kind, v)
        if positive and not v > 0:
            self.fail(full, f"{kind} > 0", v)
        if lo is not None and v < lo or hi is not None and v > hi:
            self.fail(full, f"{kind} in [{lo}, {hi}]", v)
        return int(v) if integer else float(v)

    def file(self, value, key, base, expected):
        """An input file the case names (relative to its folder): resolved, a regular file of
        bounded size (trust.input_file)."""
        if not isinstance(value, str) or not value:
            self.fail(key, expected, value)
        return input_file(base / value, self.path, key, expected)

    def label(self, value, key):
        """A name (of the case, a simulation): a non-empty printable string, one line."""
        if not isinstance(value, str) or not value.strip() or len(value) > 200 or \
                any(not c.isprintable() for c in value):
            self.fail(key, "a non-empty printable string of at most 200 characters", value)
        return value

    def flag(self, data, key, prefix, default=False):
        value = data.get(key, default)
        if not isinstance(value, bool):
            self.fail(f"{prefix}.{key}", "true or false", value)
        return value

    def choice(self, data, key, prefix, choices, default=REQUIRED):
        full = f"{prefix}.{key}" if prefix else key
        if key not in data:
            if default is REQUIRED:
                self.fail(full, f"one of {list(choices)} (required)")
            return default
        if data[key] not in choices:
            self.fail(full, f"one of {list(choices)}", data[key])
        return data[key]

    def vector(self, value, key, length=None, allow_none=False):
        ok = isinstance(value, (list, tuple)) and all(
            (x is None and allow_none) or (isinstance(x, (int, float)) and not isinstance(x, bool)
                                           and math.isfinite(x))
            for x in value)
        if not ok or (length is not None and len(value) != length):
            what = f"a list of {length} numbers" if length else "a list of numbers"
            self.fail(key, what + (" (finite; null = free)" if allow_none else " (finite)"), value)
        return [None if x is None else float(x) for x in value]

    def selection(self, value, key, dim):
        self.section(value, key, ("nearest", "box", "ids"))
        if len(value) != 1:
            self.fail(key, "exactly one of nearest / box / ids", value)
        kind, v = next(iter(value.items()))
        if kind == "nearest":
            self.vector(v, f"{key}.nearest", dim)
        elif kind == "box":
            if not isinstance(v, list) or (dim and len(v) != dim) or not all(
                    isinstance(b, list) and len(b) == 2 for b in v):
                self.fail(f"{key}.box", f"[[lo, hi]] for each of the {dim or 2-3} axes", v)
            for d, b in enumerate(v):
                self.vector(b, f"{key}.box[{d}]", 2, allow_none=True)
        else:
            if not isinstance(v, list) or not v or not all(
                    isinstance(i, int) and not isinstance(i, bool) and 1 <= i <= MAX_PARTICLES
                    for i in v):
                self.fail(f"{key}.ids", "a non-empty list of 1-based particle ids", v)
        return dict(value)


def load_case(path, overrides=None):
    """Load and validate a case file; `overrides` is a nested dict merged over it (CLI flags)."""
    path = Path(path)
    return parse_case(read_yaml(path, "a readable YAML file (a case)"), path, overrides)


MAX_YAML_NODES = 1_000_000     # values in a YAML document, aliases expanded


def read_yaml(path, what):
    """A case or study file's YAML (numbers like 1e-6 read as numbers), or a CaseError that
    says why not: not a regular file, too large, not UTF-8, not YAML, a key twice, nested too
    deeply, or aliases that expand beyond MAX_YAML_NODES values."""
    path = Path(path)
    data = read_input(path, path, "(file)", what)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise CaseError(path, "(file)", f"{what} in UTF-8", f"byte {e.start}: "
                        f"{e.object[e.start:e.start + 1]!r}") from None
    return load_yaml(text, path, "(file)", what)


def load_yaml(text, path, key, what):
    """YAML text (a file's, or a command-line value) as read_yaml reads it."""
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            if node is not None and _expanded_size(node, {}, set()) > MAX_YAML_NODES:
                raise CaseError(path, key, f"{what} of at most {MAX_YAML_NODES:,} values "
                                "(aliases expanded)", "more, through aliases")
            return None if node is None else loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as e:
        raise CaseError(path, key, f"valid YAML ({what})", str(e).replace("\n", " ")) from None
    except RecursionError:
        raise CaseError(path, key, "YAML nested less deeply", "too deep to read") from None


def _expanded_size(node, sizes, open_):
    """Values in a YAML node graph with every alias expanded (billion laughs: 9 aliases of 9
    aliases ... in a few hundred bytes); a node that contains itself counts as too many."""
    if id(node) in sizes:
        return sizes[id(node)]
    if id(node) in open_:
        return MAX_YAML_NODES + 1
    open_.add(id(node))
    total = 1
    if isinstance(node, yaml.SequenceNode):
        total += sum(_expanded_size(v, sizes, open_) for v in node.value)
    elif isinstance(node, yaml.MappingNode):
        total += sum(_expanded_size(k, sizes, open_) + _expanded_size(v, sizes, open_)
                     for k, v in node.value)
    open_.discard(id(node))
    sizes[id(node)] = min(total, MAX_YAML_NODES + 1)
    return sizes[id(node)]


def _merge(base, over):
    out = dict(base)
    for k, v in (over or {}).items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _expression_objective(r, s, key, sim, dim):
    """objective: expression — its formula, sense and the engine quantities it may use."""
    from .expression import DYNAMIC_NAMES, STATIC_NAMES, check
    quantities = s.get("quantities") or {}
    if not isinstance(quantities, dict):
        r.fail(key + ".quantities", "a mapping name -> {expression: ..., dimension: ...}",
               quantities)
    builtin = DYNAMIC_NAMES if sim.type == "dynamic" else STATIC_NAMES
    for name, q in quantities.items():
        qkey = f"{key}.quantities.{name}"
        if not str(name).isidentifier() or name in builtin:
            r.fail(qkey, f"a Python identifier other than the built-in names {list(builtin)}",
                   name)
        r.section(q, qkey, ("expression", "dimension"), required=("expression", "dimension"))
        dims = QUANTITY_DIMENSIONS[sim.type]
        expression = engine_text(str(q["expression"]), r.path, qkey + ".expression", formula=True)
        sim.quantities[name] = (expression, r.choice(q, "dimension", qkey, dims, None))
    if sim.objective in LINEAR_OBJECTIVES:
        _linear_objective(r, s, key, sim, dim)
        return
    if sim.objective == "flow_energy":
        sim.maximise = r.flag(s, "maximise", key)
    if sim.objective != "expression":
        goes_with = {"expression": "expression", "output": "displacement"}
        if sim.objective != "flow_energy":
            goes_with["maximise"] = "expression, work, displacement or flow_energy"
        for k, objectives in goes_with.items():
            if k in s:
                r.fail(f"{key}.{k}", f"objective: {objectives} to go with it", sim.objective)
        return
    if "expression" not in s:
        r.fail(key + ".expression", "the objective's formula, e.g. 'max(kinetic)'")
    sim.expression = str(s["expression"])
    why = check(sim.expression, set(builtin) | set(sim.quantities))
    if why:
        r.fail(key + ".expression", why, sim.expression)
    sim.maximise = r.flag(s, "maximise", key)
    if sim.sensitivity == "direct":
        r.fail(key + ".sensitivity", "finite_difference: an expression has no direct "
               "sensitivity", "direct")


def _linear_objective(r, s, key, sim, dim):
    """objective: work (F.u, the end compliance) or displacement (the mean of u.direction over
    an output selection, e.g. a compliant mechanism's output port): minimised, or maximised."""
    if "expression" in s:
        r.fail(key + ".expression", "objective: expression to go with it", sim.objective)
    sim.maximise = r.flag(s, "maximise", key)
    if sim.type == "dynamic" and sim.statistic != "final":
        r.fail(key + ".statistic", f"final: objective {sim.objective} is of the final state",
               sim.statistic)
    if sim.objective == "work":
        if "output" in s:
            r.fail(key + ".output", "objective: displacement to go with it", "work")
        return
    out = s.get("output")
    if out is None:
        r.fail(key + ".output", "{select: ..., direction: [...]}: where and along what the "
               "displacement is measured")
    r.section(out, key + ".output", ("select", "direction"), required=("select", "direction"))
    direction = r.vector(out["direction"], key + ".output.direction", dim)
    if not any(direction):
        r.fail(key + ".output.direction", "a non-zero direction", direction)
    sim.output = (r.selection(out["select"], key + ".output.select", dim), direction)


def _engine_section(r, data):
    """engine: a name, or {name, options}."""
    engine = data.get("engine", "reference")
    engine_options = {}
    if isinstance(engine, dict):
        r.section(engine, "engine", ("name", "options"), required=("name",))
        engine_options = engine.get("options") or {}
        if not isinstance(engine_options, dict):
            r.fail("engine.options", "a mapping", engine_options)
        engine = engine["name"]
    if not isinstance(engine, str):
        r.fail("engine", "an engine name or {name: ..., options: {...}}", engine)
    return engine, engine_options


def _geometry_section(r, data, base):
    """geometry: a lattice or a particle file, cut-outs; (geometry, dim or None)."""
    g = r.section(data["geometry"], "geometry",
                  ("lattice", "nelx", "nely", "nelz", "diameter", "file", "remove"),
                  required=("lattice", "diameter"))
    lattice = r.choice(g, "lattice", "geometry", LATTICES)
    geometry = Geometry(lattice, r.number(g, "diameter", "geometry", positive=True))
    dim = {"hex2d": 2, "hcp3d": 3}.get(lattice)
    if lattice in ("hex2d", "hcp3d"):
        geometry.nelx = r.number(g, "nelx", "geometry", integer=True, lo=2)
        geometry.nely = r.number(g, "nely", "geometry", integer=True, lo=1)
        if lattice == "hcp3d":
            geometry.nelz = r.number(g, "nelz", "geometry", integer=True, lo=1)
        else:
            r.unused(g, ("nelz",), "geometry", "a hex2d lattice is 2D")
        r.unused(g, ("file",), "geometry", f"lattice {lattice} is generated, not read")
        size = geometry.nelx * geometry.nely * max(geometry.nelz, 1)
        if size > MAX_PARTICLES:
            r.fail("geometry", f"a lattice of at most {MAX_PARTICLES:,} particles (nelx x nely"
                   f"{' x nelz' if lattice == 'hcp3d' else ''})", f"{size:,}")
    else:
        r.unused(g, ("nelx", "nely", "nelz"), "geometry", "the particles come from geometry.file")
        geometry.file = r.file(g.get("file"), "geometry.file", base,
                               "an existing particle file (CSV x,y[,z][,diameter])")
    remove = g.get("remove") or []
    if not isinstance(remove, list):
        r.fail("geometry.remove", "a list of selections", remove)
    geometry.remove = [r.selection(s, f"geometry.remove[{i}]", dim) for i, s in enumerate(remove)]
    return geometry, dim


def _interaction_section(r, data, base):
    """interaction: the bond law, k0, cutoff, density, breakage, contacts, a potential table."""
    it = r.section(data["interaction"], "interaction", ("potential", "k0", "a", "bond_cutoff",
                                                        "density", "break_strain", "contact",
                                                        "table", "linear_below",
                                                        "max_strain"),
                   required=("potential", "k0"))
    pot = r.choice(it, "potential", "interaction", tuple(POTENTIALS))
    interaction = Interaction(pot, r.number(it, "k0", "interaction", positive=True),
                              bond_cutoff=r.number(it, "bond_cutoff", "interaction", 1.01, lo=1.0,
                                                   hi=3.0))
    if POTENTIALS[pot].needs_a:
        interaction.a = r.number(it, "a", "interaction", positive=True)
        interaction.linear_below = r.number(it, "linear_below", "interaction", LINEAR_BELOW,
                                            lo=0.0, hi=1.0)
    else:
        r.unused(it, ("a",), "interaction", f"the {pot} potential has no parameter a")
        r.unused(it, ("linear_below",), "interaction", f"the {pot} potential is linear")
    if it.get("table") is not None:
        interaction.table = r.file(it["table"], "interaction.table", base,
                                   "an existing DETO potential file")
        if pot != "harmonic":
            r.fail("interaction.potential", "harmonic: a potential table lists harmonic bond "
                   "coefficients", pot)
    interaction.max_strain = r.number(it, "max_strain", "interaction", MAX_STRAIN,
                                      positive=True)
    interaction.density = r.number(it, "density", "interaction", None, positive=True)
    interaction.break_strain = r.number(it, "break_strain", "interaction", None, positive=True,
                                        hi=1.0)
    if it.get("contact") is not None:
        ct = r.section(it["contact"], "interaction.contact", ("young", "poisson"),
                       required=("young",))
        interaction.contact = (r.number(ct, "young", "interaction.contact", positive=True),
                               r.number(ct, "poisson", "interaction.contact", 0.3, lo=-0.99,
                                        hi=0.49))
    return interaction


def _design_section(r, data, base, dim, k0):
    """design: volume fraction, penalty, chi_min, chi map, fixed particles, materials."""
    d = r.section(data["design"], "design",
                  ("volume_fraction", "penalty", "chi_min", "chi_map", "fixed", "initial",
                   "materials"),
                  required=("volume_fraction",))
    design = Design(r.number(d, "volume_fraction", "design", lo=0.0, hi=1.0),
                    r.number(d, "penalty", "design", 2.0, lo=1.0, hi=10.0),
                    r.number(d, "chi_min", "design", 1e-3, lo=1e-9, hi=1.0))
    if not design.chi_min < design.volume_fraction:
        r.fail("design.volume_fraction", f"a value above design.chi_min ({design.chi_min})",
               design.volume_fraction)
    start = d.get("initial")
    if isinstance(start, dict):
        r.section(start, "design.initial", ("file", "fit"), required=("file",))
        design.initial_file = r.file(start["file"], "design.initial.file", base,
                                     "an existing LAMMPS-style dump with x, y[, z] and chi "
                                     "columns (a run's final.lammpstrj)")
        design.initial_fit = start.get("fit", "box")
        if design.initial_fit not in ("box", "none"):
            r.fail("design.initial.fit", "box (the dump's particles span this case's) or none "
                   "(the same coordinates)", design.initial_fit)
        design.initial = design.volume_fraction
    else:
        design.initial = r.number(d, "initial", "design", design.volume_fraction,
                                  lo=design.chi_min, hi=1.0)
    cm = d.get("chi_map", "continuous")
    if cm == "continuous":
        design.chi_map = ChiMapSpec("continuous")
    elif isinstance(cm, dict) and set(cm) == {"levels"}:
        design.chi_map = ChiMapSpec("levels", levels=r.number(cm, "levels", "design.chi_map",
                                                              integer=True, lo=2, hi=1000))
    elif isinstance(cm, dict) and set(cm) == {"file"} and isinstance(cm["file"], str):
        design.chi_map = ChiMapSpec("file", file=r.file(cm["file"], "design.chi_map.file", base,
                                                        "an existing chimap file"))
    else:
        r.fail("design.chi_map", "continuous, {levels: N} or {file: chimap.dat}", cm)
    fixed = d.get("fixed") or []
    if not isinstance(fixed, list):
        r.fail("design.fixed", "a list of {select: ..., chi: ...}", fixed)
    for i, f in enumerate(fixed):
        key = f"design.fixed[{i}]"
        r.section(f, key, ("select", "chi", "type"), required=("select",))
        design.fixed.append((r.selection(f["select"], key + ".select", dim),
                             r.number(f, "chi", key, 1.0, lo=design.chi_min, hi=1.0),
                             r.number(f, "type", key, None, integer=True, lo=1)))
    design.materials = _materials(r, d, dim, design, k0)
    if design.materials:
        r.unused(d, ("initial",), "design", "with design.materials each material starts at its "
                 "volume fraction")
    return design


def _materials(r, d, dim, design, k0):
    """design.materials: [{name, select, volume_fraction, k0, local: {radius, max}}]; at most
    one entry without select (it takes the design particles the others leave)."""
    items = d.get("materials") or []
    if not isinstance(items, list):
        r.fail("design.materials", "a list of {name, select, volume_fraction, k0}", items)
    out = []
    for i, m in enumerate(items):
        key = f"design.materials[{i}]"
        r.section(m, key, ("name", "select", "volume_fraction", "k0", "local"),
                  required=("name",))
        if not isinstance(m["name"], str) or not m["name"] or " " in m["name"]:
            r.fail(key + ".name", "a name without spaces", m["name"])
        mat = Material(m["name"], None if m.get("select") is None else
                       r.selection(m["select"], key + ".select", dim),
                       r.number(m, "volume_fraction", key, design.volume_fraction,
                                lo=design.chi_min, hi=1.0),
                       r.number(m, "k0", key, k0, positive=True))
        if m.get("local") is not None:
            loc = r.section(m["local"], key + ".local", ("radius", "max"),
                            required=("radius", "max"))
            mat.local_radius = r.number(loc, "radius", key + ".local", positive=True)
            mat.local_max = r.number(loc, "max", key + ".local", lo=design.chi_min, hi=1.0)
        out.append(mat)
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        r.fail("design.materials", "distinct names", names)
    if sum(m.select is None for m in out) > 1:
        r.fail("design.materials", "a select for every material but at most one",
               [m.name for m in out if m.select is None])
    if len(out) == 1:
        r.fail("design.materials", "two or more materials (one material is the plain design "
               "with interaction.k0)", names)
    return out


def _supports_section(r, data, dim):
    """supports: selections and the axes they hold."""
    supports = []
    sup = data.get("supports") or []
    if not isinstance(sup, list):
        r.fail("supports", "a list of {select: ..., fix: [x, y, ...]}", sup)
    for i, s in enumerate(sup):
        key = f"supports[{i}]"
        r.section(s, key, ("select", "fix"), required=("select", "fix"))
        fix = s["fix"]
        axes = AXES[: dim or 3]
        if not isinstance(fix, list) or not fix or not all(a in axes for a in fix):
            r.fail(key + ".fix", f"a non-empty list of axes from {list(axes)}", fix)
        supports.append((r.selection(s["select"], key + ".select", dim), list(fix)))
    return supports


def _simulation(r, s, i, dim, interaction):
    """One entry of `simulations`, key simulations[i]."""
    key = f"simulations[{i}]"
    r.section(s, key, ("name", "type", "loads", "objective", "weight", "sensitivity",
                       "timestep", "steps", "fd_step", "fd_scheme", "record_every",
                       "statistic", "expression", "maximise", "quantities", "damping",
                       "output"),
              required=("name",))
    sim = Simulation(r.label(s["name"], key + ".name"), r.choice(s, "type", key, SIMULATION_TYPES, "static"),
                     objective=r.choice(s, "objective", key, OBJECTIVES, "compliance"),
                     weight=r.number(s, "weight", key, 1.0, lo=0.0),
                     sensitivity=r.choice(s, "sensitivity", key, SENSITIVITIES,
                                          "finite_difference" if s.get("type") == "dynamic"
                                          or s.get("objective") == "expression"
                                          else "direct"),
                     fd_step=r.number(s, "fd_step", key, None, positive=True, hi=0.5),
                     fd_scheme=r.choice(s, "fd_scheme", key, ("forward", "central"),
                                        "forward" if s.get("type") == "dynamic"
                                        else "central"))
    if sim.type == "dynamic":
        sim.timestep = r.number(s, "timestep", key, positive=True)
        sim.steps = r.number(s, "steps", key, integer=True, lo=1)
        sim.record_every = r.number(s, "record_every", key, max(1, sim.steps // 200),
                                    integer=True, lo=1)
        sim.statistic = r.choice(s, "statistic", key, STATISTICS, "final")
        sim.damping = r.number(s, "damping", key, 0.0, lo=0.0)
        if interaction.density is None:
            r.fail("interaction.density", "a particle density (mass per volume) for the "
                   f"dynamic simulation '{sim.name}'")
        if sim.sensitivity == "direct":
            r.fail(key + ".sensitivity", "finite_difference: a dynamic simulation has no "
                   "direct sensitivity", "direct")
    else:
        for k in ("statistic", "record_every", "damping", "timestep", "steps"):
            if k in s:
                r.fail(f"{key}.{k}", "type: dynamic to go with it (a static simulation "
                       "has no time)", s[k])
    if sim.objective in ("kinetic_energy", "fracture_energy", "flow_energy") and \
            sim.type != "dynamic":
        r.fail(key + ".objective", "compliance or strain_energy for a static simulation",
               sim.objective)
    _expression_objective(r, s, key, sim, dim)
    sim.loads = _loads(r, s, key, dim)
    if not sim.loads:
        r.fail(key + ".loads", "at least one load (force, displacement or velocity)", s.get("loads"))
    for kind in ("velocity", "motion"):
        if sim.type == "static" and any(ld.kind == kind for ld in sim.loads):
            r.fail(key + ".loads", "force or displacement loads in a static simulation", kind)
    if sim.type == "static" and sim.objective == "strain_energy" and \
            sim.sensitivity == "direct" and any(ld.kind == "force" for ld in sim.loads):
        # J = -U would rise while OC lowers U: its direct sensitivity holds for imposed
        # displacements only
        r.fail(key + ".objective", "compliance for a simulation loaded by forces "
               "(strain_energy is maximised and meant for imposed displacements; under dead "
               "loads in the linear range the complementary energy U* equals the bond "
               "energy U that DETO_3D's ebond minimises)", "strain_energy")
    return sim


def _loads(r, s, key, dim):
    """simulations[i].loads: each one selection and one of force / displacement / velocity."""
    loads = s.get("loads") or []
    out = []
    if not isinstance(loads, list):
        r.fail(key + ".loads", "a list of loads", loads)
    for j, ld in enumerate(loads):
        lkey = f"{key}.loads[{j}]"
        r.section(ld, lkey, ("select",) + LOAD_KINDS, required=("select",))
        kinds = [k for k in LOAD_KINDS if k in ld]
        if len(kinds) != 1:
            r.fail(lkey, "exactly one of force / displacement / velocity / motion", sorted(ld))
        kind = kinds[0]
        vec = r.vector(ld[kind], f"{lkey}.{kind}", dim, allow_none=(kind == "displacement"))
        out.append(Load(r.selection(ld["select"], lkey + ".select", dim), kind, vec))
    return out


def _simulations_section(r, data, dim, interaction):
    """simulations: one or more, unique names, one with weight > 0."""
    sims = data["simulations"]
    if not isinstance(sims, list) or not sims:
        r.fail("simulations", "a non-empty list of simulations", sims)
    simulations = [_simulation(r, s, i, dim, interaction) for i, s in enumerate(sims)]
    if not any(s.weight > 0 for s in simulations):
        r.fail("simulations", "at least one simulation with weight > 0 (the objective is their "
               "weighted sum)", [s.weight for s in simulations])
    names = [s.name for s in simulations]
    if len(set(names)) != len(names):
        r.fail("simulations", "unique simulation names", names)
    return simulations


def _optimiser_section(r, data, sims, design):
    """optimiser: method, move limit, stop rules."""
    o = data.get("optimiser") or {}
    r.section(o, "optimiser", ("method", "move_limit", "max_iterations", "tolerance", "stop",
                               "window", "objective_tolerance", "workers", "constraints",
                               "threshold", "projection", "continuation"))
    optimiser = Optimiser(r.choice(o, "method", "optimiser", METHODS, "oc"),
                          r.number(o, "move_limit", "optimiser", 0.2, lo=1e-6, hi=1.0),
                          r.number(o, "max_iterations", "optimiser", 200, integer=True, lo=0),
                          r.number(o, "tolerance", "optimiser", 4e-3, lo=0.0),
                          window=r.number(o, "window", "optimiser", 10, integer=True, lo=2),
                          objective_tolerance=r.number(o, "objective_tolerance", "optimiser",
                                                       1e-4, lo=0.0),
                          workers=r.number(o, "workers", "optimiser", 1, integer=True, lo=1,
                                           hi=max_workers()))
    stop = o.get("stop", ["change"])
    stop = [stop] if isinstance(stop, str) else stop
    if not isinstance(stop, list) or not stop or not all(x in STOP_RULES for x in stop):
        r.fail("optimiser.stop", f"a rule or list of rules from {list(STOP_RULES)}", stop)
    optimiser.stop = list(stop)
    optimiser.constraints = _constraints(r, o, optimiser.method, sims)
    optimiser.projection = _schedule(r, o, "projection", "beta", lo=1e-6)
    if optimiser.projection is not None:
        optimiser.eta = r.number(o["projection"], "eta", "optimiser.projection", 0.5, lo=0.01,
                                 hi=0.99)
    optimiser.continuation = _schedule(r, o, "continuation", "penalty", lo=0.1,
                                       hi=design.penalty)
    if optimiser.continuation is not None and optimiser.continuation.values[-1] != \
            design.penalty:
        r.fail("optimiser.continuation.penalty", f"values ending at design.penalty "
               f"({design.penalty:g})", list(optimiser.continuation.values))
    if optimiser.continuation is not None and design.chi_map.kind != "continuous":
        r.fail("optimiser.continuation", "a continuous chi map (continuation runs the engine "
               "at chi^(p_k / p), which levels would round)", design.chi_map.kind)
    optimiser.threshold = r.flag(o, "threshold", "optimiser", True)
    local = [m.name for m in design.materials if m.local_radius is not None]
    if local and optimiser.method != "mma":
        r.fail("optimiser.method", f"mma: the local volume limits of materials {local} are "
               "constraints OC cannot hold", optimiser.method)
    return optimiser


def _schedule(r, o, key, values_key, lo=None, hi=None):
    """optimiser.<key>: {<values_key>: [v1, v2, ...], every: N}: a value stepped every N
    iterations (continuation), or None."""
    if o.get(key) is None:
        return None
    prefix = f"optimiser.{key}"
    sec = r.section(o[key], prefix, (values_key, "every", "eta") if key == "projection"
                    else (values_key, "every"), required=(values_key,))
    values = sec[values_key]
    values = values if isinstance(values, list) else [values]
    if not values:
        r.fail(f"{prefix}.{values_key}", "a non-empty list of numbers", values)
    values = tuple(r.number({values_key: v}, values_key, prefix, lo=lo, hi=hi) for v in values)
    if list(values) != sorted(values):
        r.fail(f"{prefix}.{values_key}", "values in increasing order (a continuation)",
               list(values))
    return Schedule(values, r.number(sec, "every", prefix, 20, integer=True, lo=1))


def _constraints(r, o, method, sims):
    """optimiser.constraints: [{simulation: name, max: value}], each a simulation's objective
    value bounded from above (besides the volume); MMA handles them, OC cannot."""
    items = o.get("constraints") or []
    if not isinstance(items, list):
        r.fail("optimiser.constraints", "a list of {simulation: name, max: value}", items)
    if items and method != "mma":
        r.fail("optimiser.method", "mma: OC handles the volume constraint only, not "
               "optimiser.constraints", method)
    names = {s.name: s for s in sims}
    out = []
    for i, c in enumerate(items):
        key = f"optimiser.constraints[{i}]"
        r.section(c, key, ("simulation", "max"), required=("simulation", "max"))
        if c["simulation"] not in names:
            r.fail(key + ".simulation", f"the name of a simulation ({sorted(names)})",
                   c["simulation"])
        out.append(Constraint(c["simulation"], r.number(c, "max", key, positive=True)))
    return out


def _output_section(r, data, name, chosen):
    """output: directory and dump interval. A case file's folder stays inside the working
    directory (trust.output_folder) unless `chosen`: given by the user (--out, a study, a
    script); the default is runs/ and the case's name made a folder name."""
    out = data.get("output") or {}
    r.section(out, "output", ("directory", "dump_every"))
    directory = out.get("directory", f"runs/{folder_name(name)}")
    if not isinstance(directory, (str, Path)) or "\x00" in str(directory):
        r.fail("output.directory", "a path", directory)
    if r.path is not None and not chosen:
        output_folder(directory, r.path, "output.directory")
    output = Output(Path(directory), r.number(out, "dump_every", "output", 10, integer=True, lo=0))
    return output


def _chosen_output(overrides):
    """Whether the caller (not the file) chose the output folder."""
    return isinstance(overrides, dict) and "directory" in (overrides.get("output") or {})


def parse_case(data, path=None, overrides=None):
    r = _Reader(path)
    data = _merge(data if isinstance(data, dict) else r.fail("(top level)", "a mapping", data),
                  overrides)
    r.section(data, "", ("name", "engine", "geometry", "interaction", "design", "filter",
                         "supports", "simulations", "optimiser", "output", "granular",
                         "units"),
              required=("name", "geometry", "interaction", "design", "simulations"))
    base = path.parent if path else Path(".")
    name = r.label(data["name"], "name")

    engine, engine_options = _engine_section(r, data)
    geometry, dim = _geometry_section(r, data, base)
    interaction = _interaction_section(r, data, base)
    design = _design_section(r, data, base, dim, interaction.k0)
    flt = data.get("filter") or {}
    r.section(flt, "filter", ("radius", "type"))
    filter_radius = r.number(flt, "radius", "filter", 0.0, lo=0.0, allow_none=True)
    filter_type = r.choice(flt, "type", "filter", ("sensitivity", "density"), "sensitivity")
    simulations = _simulations_section(r, data, dim, interaction)
    if interaction.table is not None:
        for i, s in enumerate(simulations):
            if s.sensitivity == "direct":
                r.fail(f"simulations[{i}].sensitivity", "finite_difference: a potential table "
                       "is no law chi^p the direct sensitivity can differentiate", "direct")
        if design.chi_map.kind != "file":
            r.fail("design.chi_map", "{file: chimap.dat}: a potential table is indexed by the "
                   "map's particle types", design.chi_map.kind)
        if interaction.contact is not None:
            r.fail("interaction.contact", "no contacts with a potential table (contacts follow "
                   "the chi law)", "contact")
    granular = _granular_section(r, data, base, dim, interaction, design, simulations)
    return Case(name, path, engine, engine_options, geometry, interaction, design, filter_radius,
                _supports_section(r, data, dim), simulations,
                _optimiser_section(r, data, simulations, design),
                _output_section(r, data, name, _chosen_output(overrides)),
                raw=data, warnings=r.warnings, filter_type=filter_type, granular=granular,
                units=parse_units(data.get("units"), lambda want, got: r.fail("units", want, got)))


def _granular_box(r, value, key, dim, axes):
    """[[lo, hi], ...] of a granular box (container or bed), one pair per axis, lo < hi."""
    if not isinstance(value, list) or len(value) != dim:
        r.fail(key, axes, value)
    box = [r.vector(b, f"{key}[{d}]", 2) for d, b in enumerate(value)]
    if not all(lo < hi for lo, hi in box):
        r.fail(key, "lo < hi on every axis", box)
    return box


def _granular_bed(r, bed, key, base, dim, axes, out):
    """granular.bed: a CSV of grains, or a box filled with grains of diameters in a range."""
    bed = r.section(bed, key, ("file", "box", "diameter", "seed"))
    columns = "x, y, diameter" if dim == 2 else "x, y, z, diameter"
    if "file" in bed:
        out.file = r.file(bed["file"], f"{key}.file", base,
                          f"an existing CSV of the grains ({columns})")
    elif "box" in bed:
        out.box = _granular_box(r, bed["box"], f"{key}.box", dim, axes)
        d = r.vector(bed.get("diameter"), f"{key}.diameter", 2)
        if not 0 < d[0] <= d[1]:
            r.fail(f"{key}.diameter", "[d_min, d_max] with 0 < d_min <= d_max", d)
        out.diameter = tuple(d)
        out.seed = int(r.number(bed, "seed", key, 0, integer=True, lo=0))
    else:
        r.fail(key, f"file: grains.csv, or box: {axes} with diameter: [d_min, d_max]",
               sorted(bed))


def _granular_section(r, data, base, dim, interaction, design, simulations):
    """granular: the bed, its container, contact law and gravity; motion loads and the
    flow_energy objective need it, and it needs a level chi map (one particle type per level
    carries the penalised modulus)."""
    uses = [i for i, s in enumerate(simulations)
            if s.objective == "flow_energy" or any(ld.kind == "motion" for ld in s.loads)]
    if data.get("granular") is None:
        if uses:
            r.fail(f"simulations[{uses[0]}]", "a granular section (motion loads and the "
                   "flow_energy objective drive a body through a granular bed)", "none")
        return None
    key = "granular"
    g = r.section(data["granular"], key, ("bed", "container", "young", "poisson",
                                          "restitution", "friction", "gravity"),
                  required=("bed", "container", "young", "gravity"))
    if dim is None:          # a particle file, read with the model: the container says which
        given = g["container"]
        dim = len(given) if isinstance(given, list) and len(given) in (2, 3) else 2
    if design.chi_map.kind != "levels" or design.materials:
        r.fail("design.chi_map", "{levels: N} with one material: each level is a particle "
               "type with its own contact modulus", design.chi_map.kind)
    if interaction.density is None:
        r.fail("interaction.density", "a particle density for the granular bed")
    for k in ("contact", "table", "break_strain"):
        if getattr(interaction, k) is not None:
            r.fail(f"interaction.{k}", "none with a granular section (granular.young is the "
                   "contact law)", k)
    axes = "[[x0, x1], [y0, y1]]" if dim == 2 else "[[x0, x1], [y0, y1], [z0, z1]]"
    container = _granular_box(r, g["container"], f"{key}.container", dim, axes)
    out = Granular(young=r.number(g, "young", key, positive=True),
                   poisson=r.number(g, "poisson", key, 0.3, lo=-0.99, hi=0.49),
                   restitution=r.number(g, "restitution", key, 0.5, lo=1e-3, hi=1.0),
                   friction=r.number(g, "friction", key, 0.5, lo=0.0),
                   gravity=r.vector(g["gravity"], f"{key}.gravity", dim), container=container)
    _granular_bed(r, g["bed"], f"{key}.bed", base, dim, axes, out)
    for i, s in enumerate(simulations):
        key_s = f"simulations[{i}]"
        motion = any(ld.kind == "motion" for ld in s.loads)
        if s.type != "dynamic":
            r.fail(f"{key_s}.type", "dynamic: a granular bed is a dynamic run", s.type)
        if s.objective == "flow_energy" and not motion:
            r.fail(f"{key_s}.loads", "a motion load (flow_energy is the work the motion does)",
                   [ld.kind for ld in s.loads])
        if s.steps % s.record_every:
            r.fail(f"{key_s}.record_every", f"a divisor of steps ({s.steps}): the motion's work "
                   "is summed over whole recording windows", s.record_every)
    return out
