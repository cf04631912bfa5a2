"""What a case file may hold, declared once: every section, its keys, what each key takes (type,
bounds, choices, default) and what it means. The reader (reader.py) checks values against these
declarations, so the two cannot drift apart, and json_schema.py turns the same declarations
into the JSON Schema editors use. Rules that tie one key to another (a dynamic simulation
needs a density) are code, in sections.py and rules.py; the bounds here are those that hold
whatever the rest of the case says (the reader narrows some, e.g. a material's volume fraction
to [design.chi_min, 1]).
"""
from dataclasses import dataclass, field

from ...physics.potentials import POTENTIALS
from .types import LINEAR_BELOW, MAX_STRAIN, OBJECTIVES, SIMULATION_TYPES

REQUIRED = object()
MAX_PARTICLES = 10_000_000     # a lattice beyond this is a typo, not a model (memory)
MAX_INTEGER = 10 ** 15         # any count or id beyond this is a typo
LATTICES = ("hex2d", "hcp3d", "file")
STATISTICS = ("final", "max", "mean")
SENSITIVITIES = ("direct", "finite_difference")
LOAD_KINDS = ("force", "displacement", "velocity", "motion")
STOP_RULES = ("change", "window", "objective")
METHODS = ("oc", "mma")
FILTER_TYPES = ("sensitivity", "density")
# engine quantities: the dimension says how to turn engine (internal) units into the case's
QUANTITY_DIMENSIONS = {"static": ("none", "energy", "force", "length"),
                       "dynamic": ("none", "energy", "force", "length", "time", "velocity",
                                   "mass")}


@dataclass(frozen=True)
class Key:
    """One key of a section: its kind, what it means, whether it must be given, its default.

    kind: number | integer (bounds lo, hi, positive: > 0) | choice (`choices`) | flag | label
    (a one-line name) | text | path (an input file, relative to the case) | vector (numbers,
    `length` of them, 'dim' for one per axis; free_items: an item may be null, that axis free)
    | selection | box ([lo, hi] per axis) | axes | section (`of`: a Section) | list (`of`: a
    Section or a kind's Key) | mapping (names to `of`) | any (`schema`: its JSON Schema, a
    Section in it standing for that section's; read by the section's own code). nullable: null stands for the default."""
    kind: str
    doc: str
    required: bool = False
    default: object = None
    lo: float | None = None
    hi: float | None = None
    positive: bool = False
    nullable: bool = False
    free_items: bool = False
    choices: tuple = ()
    length: object = None
    of: object = None
    schema: dict | None = None


def key(kind, doc, default=REQUIRED, **spec):
    """A Key, required unless a default is given (None: absent means unset)."""
    if default is REQUIRED:
        return Key(kind, doc, required=True, **spec)
    return Key(kind, doc, default=default, **spec)


@dataclass(frozen=True)
class Section:
    """A mapping of the case file: its dotted place, what it is for, and its keys."""
    name: str
    doc: str
    keys: dict = field(default_factory=dict)

    @property
    def required(self):
        return tuple(k for k, v in self.keys.items() if v.required)

    def __getitem__(self, name):
        return self.keys[name]


SELECTION = key("selection", "particles: {nearest: [x, y(, z)]} (the closest one), {box: "
                "[[lo, hi] per axis]} (null: unbounded) or {ids: [1-based ids]}")
VECTOR = key("vector", "one number per axis", length="dim")

GEOMETRY = Section("geometry", "the particles: a lattice or a particle file, and cut-outs", {
    "lattice": key("choice", "hex2d | hcp3d (generated) | file (geometry.file)",
                   choices=LATTICES),
    "diameter": key("number", "particle diameter D; the default diameter of a particle file",
                    positive=True),
    "nelx": key("integer", "particles per long row (hex2d, hcp3d)", None, lo=2),
    "nely": key("integer", "rows (hex2d, hcp3d)", None, lo=1),
    "nelz": key("integer", "layers (hcp3d)", None, lo=1),
    "file": key("path", "lattice: file — a CSV x, y[, z][, diameter], header optional", None),
    "remove": key("list", "cut-outs: particles removed", (), nullable=True, of=SELECTION),
})

CONTACT = Section("interaction.contact", "Hertz contacts between unbonded particles "
                  "(dynamic runs)", {
                      "young": key("number", "Young's modulus", positive=True),
                      "poisson": key("number", "Poisson's ratio", 0.3, lo=-0.99, hi=0.49)})

INTERACTION = Section("interaction", "the bond law and the particles' material", {
    "potential": key("choice", "the bond law (harmonic: Lin; weak, weak-t, weak-c: the "
                     "saturating laws)", choices=tuple(POTENTIALS)),
    "k0": key("number", "bond stiffness of two solid particles", positive=True),
    "a": key("number", "softening parameter of the weak laws (1/length)", None, positive=True),
    "bond_cutoff": key("number", "particles closer than this x their mean diameter are "
                       "bonded", 1.01, lo=1.0, hi=3.0),
    "density": key("number", "mass per volume (dynamic runs, granular beds)", None,
                   positive=True),
    "break_strain": key("number", "dynamic runs: bonds break beyond this |strain|", None,
                        positive=True, hi=1.0),
    "contact": key("section", "Hertz contacts (dynamic runs)", None, nullable=True, of=CONTACT),
    "table": key("path", "a DETO potential file run as given (harmonic, chi map from a file)",
                 None, nullable=True),
    "linear_below": key("number", f"weak laws: bonds with k below this x k0 follow the "
                        f"linear law (default {LINEAR_BELOW:g})", None, lo=0.0, hi=1.0),
    "max_strain": key("number", "static results with larger bond strains are refused",
                      MAX_STRAIN, positive=True),
})

START_FILE = Section("design.initial", "a run's dump to start from", {
    "file": key("path", "a LAMMPS-style dump with x, y[, z] and chi columns"),
    "fit": key("choice", "box: the dump's particles span this case's; none: the same "
               "coordinates", "box", choices=("box", "none")),
})

LOCAL = Section("design.materials[i].local", "a local volume limit: the mean chi within "
                "radius of every particle at most max (method mma)", {
                    "radius": key("number", "the neighbourhood's radius", positive=True),
                    "max": key("number", "the largest local mean chi", lo=0.0, hi=1.0)})

MATERIAL = Section("design.materials[i]", "one material of a multi-material design", {
    "name": key("any", "a name without spaces",
                schema={"type": "string", "pattern": r"^\S+$"}),
    "select": key("selection", "its particles (null: the design particles no other material "
                  "selects)", None, nullable=True),
    "volume_fraction": key("number", "its volume fraction (default design.volume_fraction)",
                           None, lo=0.0, hi=1.0),
    "k0": key("number", "its bond stiffness (default interaction.k0)", None, positive=True),
    "local": key("section", "a local volume limit", None, nullable=True, of=LOCAL),
})

FIXED = Section("design.fixed[i]", "particles held at one chi (not designed)", {
    "select": SELECTION,
    "chi": key("number", "their chi", 1.0, lo=0.0, hi=1.0),
    "type": key("integer", "their particle type in a DETO chi map", None, lo=1),
})

CHI_MAP = {"oneOf": [
    {"const": "continuous", "description": "chi as it is"},
    {"type": "object", "additionalProperties": False, "required": ["levels"],
     "properties": {"levels": {"type": "integer", "minimum": 2, "maximum": 1000}},
     "description": "chi rounded to N levels, one particle type each"},
    {"type": "object", "additionalProperties": False, "required": ["file"],
     "properties": {"file": {"type": "string", "minLength": 1}},
     "description": "a DETO chimap.dat"}]}

DESIGN = Section("design", "what is designed and how chi becomes stiffness", {
    "volume_fraction": key("number", "the volume constraint: mean chi of the design particles",
                           lo=0.0, hi=1.0),
    "penalty": key("number", "p in k_ij = k0 chi_i^p chi_j^p", 2.0, lo=1.0, hi=10.0),
    "chi_min": key("number", "the smallest chi (void)", 1e-3, lo=1e-9, hi=1.0),
    "chi_map": key("any", "continuous, {levels: N} or {file: chimap.dat}", "continuous",
                   schema=CHI_MAP),
    "fixed": key("list", "particles held at one chi", (), nullable=True, of=FIXED),
    "initial": key("any", "the start design: a uniform chi (default volume_fraction) or "
                   "{file, fit}", None,
                   schema={"oneOf": [{"type": "number", "minimum": 0, "maximum": 1},
                                     START_FILE]}),
    "materials": key("list", "two or more materials, each with its own volume and k0", (), nullable=True,
                     of=MATERIAL),
})

FILTER = Section("filter", "the sensitivity or density filter (Eq. 3.10)", {
    "radius": key("number", "filter radius (0: none)", 0.0, lo=0.0, nullable=True),
    "type": key("choice", "sensitivity | density", "sensitivity", choices=FILTER_TYPES),
})

SUPPORT = Section("supports[i]", "particles held along some axes", {
    "select": SELECTION,
    "fix": key("axes", "the axes held, e.g. [x, y]"),
})

LOAD = Section("simulations[i].loads[j]", "one load: a selection and exactly one of force, "
               "displacement, velocity, motion", {
                   "select": SELECTION,
                   "force": key("vector", "a force shared by the selection's particles", None,
                                length="dim"),
                   "displacement": key("vector", "an imposed displacement (null: that axis "
                                       "free)", None, length="dim", free_items=True),
                   "velocity": key("vector", "dynamic: an initial velocity", None,
                                   length="dim"),
                   "motion": key("vector", "granular: the body driven at this velocity", None,
                                 length="dim")})

OUTPUT_PORT = Section("simulations[i].output", "where and along what the displacement "
                      "objective is measured", {
                          "select": SELECTION,
                          "direction": key("vector", "the direction (non-zero)",
                                           length="dim")})

QUANTITY = Section("simulations[i].quantities.name", "an engine quantity an expression may use",
                   {"expression": key("text", "the engine's own expression (e.g. a LAMMPS "
                                      "variable's formula)"),
                    "dimension": key("choice", "its dimension (for the case's units)",
                                     choices=QUANTITY_DIMENSIONS["dynamic"])})

SIMULATION = Section("simulations[i]", "one load case; the objective is the weighted sum of "
                     "the simulations' objectives", {
                         "name": key("label", "a unique name"),
                         "type": key("choice", "static (equilibrium) | dynamic (a run in time)",
                                     "static", choices=SIMULATION_TYPES),
                         "loads": key("list", "its loads", (), of=LOAD),
                         "objective": key("choice", "what this simulation measures",
                                          "compliance", choices=OBJECTIVES),
                         "weight": key("number", "its weight in the objective", 1.0, lo=0.0),
                         "sensitivity": key("choice", "direct (analytic/adjoint) | "
                                            "finite_difference (default for dynamic runs and "
                                            "expressions)", None, choices=SENSITIVITIES),
                         "timestep": key("number", "dynamic: the timestep", None,
                                         positive=True),
                         "steps": key("integer", "dynamic: the number of steps", None, lo=1),
                         "fd_step": key("number", "finite differences: the chi step", None,
                                        positive=True, hi=0.5),
                         "fd_scheme": key("choice", "finite differences: forward (default "
                                          "for dynamic runs) | central", None,
                                          choices=("forward", "central")),
                         "record_every": key("integer", "dynamic: steps between recorded "
                                             "states (default steps / 200)", None, lo=1),
                         "statistic": key("choice", "dynamic: the objective's energy at the "
                                          "end, its max or its mean", "final",
                                          choices=STATISTICS),
                         "expression": key("text", "objective: expression — its formula",
                                           None),
                         "maximise": key("flag", "expression, work, displacement, "
                                         "flow_energy: maximise instead", False),
                         "output": key("section", "objective: displacement — where and along "
                                       "what", None, of=OUTPUT_PORT),
                         "quantities": key("mapping", "engine quantities an expression may "
                                           "use", None, nullable=True, of=QUANTITY),
                         "damping": key("number", "dynamic: viscous damping (1/time)", 0.0,
                                        lo=0.0),
                     })

SCHEDULE_EVERY = key("integer", "iterations between steps", 20, lo=1)
PROJECTION = Section("optimiser.projection", "Heaviside projection of the filtered design", {
    "beta": key("any", "its sharpness: a number or increasing numbers stepped every `every`",
                schema={"oneOf": [{"type": "number", "exclusiveMinimum": 0},
                                  {"type": "array", "minItems": 1,
                                   "items": {"type": "number", "exclusiveMinimum": 0}}]}),
    "every": SCHEDULE_EVERY,
    "eta": key("number", "its threshold", 0.5, lo=0.01, hi=0.99),
})
CONTINUATION = Section("optimiser.continuation", "the pair penalty stepped up to "
                       "design.penalty", {
                           "penalty": key("any", "increasing penalties ending at "
                                          "design.penalty",
                                          schema={"oneOf": [
                                              {"type": "number", "minimum": 0.1},
                                              {"type": "array", "minItems": 1,
                                               "items": {"type": "number", "minimum": 0.1}}]}),
                           "every": SCHEDULE_EVERY})

CONSTRAINT = Section("optimiser.constraints[i]", "a simulation's objective bounded from above "
                     "(method mma)", {
                         "simulation": key("text", "the simulation's name"),
                         "max": key("number", "the bound", positive=True)})

OPTIMISER = Section("optimiser", "the update rule and when to stop", {
    "method": key("choice", "oc | mma", "oc", choices=METHODS),
    "move_limit": key("number", "the largest change of chi per iteration", 0.2, lo=1e-6,
                      hi=1.0),
    "max_iterations": key("integer", "iteration limit", 200, lo=0),
    "tolerance": key("number", "stop rule change: the largest change of chi", 4e-3, lo=0.0),
    "stop": key("any", "a rule or a list of rules (the first that holds stops the run)",
                ("change",),
                schema={"oneOf": [{"enum": list(STOP_RULES)},
                                  {"type": "array", "minItems": 1,
                                   "items": {"enum": list(STOP_RULES)}}]}),
    "window": key("integer", "stop rule window: iterations compared", 10, lo=2),
    "objective_tolerance": key("number", "stop rules window, objective: relative change of "
                               "the objective", 1e-4, lo=0.0),
    "workers": key("integer", "processes for finite-difference runs", 1, lo=1),
    "constraints": key("list", "simulations' objectives bounded (mma)", (), nullable=True, of=CONSTRAINT),
    "threshold": key("flag", "evaluate the 0-1 design at the end", True),
    "projection": key("section", "Heaviside projection", None, nullable=True, of=PROJECTION),
    "continuation": key("section", "penalty continuation", None, nullable=True, of=CONTINUATION),
})

OUTPUT = Section("output", "where the run's files go", {
    "directory": key("text", "a folder inside the working directory (default runs/<name>)",
                     None),
    "dump_every": key("integer", "iterations between design dumps (0: the last only)", 10,
                      lo=0),
})

BED = Section("granular.bed", "the grains: a CSV file, or a box filled with grains", {
    "file": key("path", "a CSV of the grains: x, y[, z], diameter", None),
    "box": key("box", "a box filled with grains on a grid", None),
    "diameter": key("vector", "[d_min, d_max]: grain diameters drawn uniformly", None,
                    length=2),
    "seed": key("integer", "the generator's seed", 0, lo=0),
})

GRANULAR = Section("granular", "a bed of grains the body moves through (dynamic runs)", {
    "bed": key("section", "the grains", of=BED),
    "container": key("box", "fixed walls: a floor at the last axis's lo, a wall at each end of "
                     "the others"),
    "young": key("number", "contact modulus of solid particles (young chi^p)", positive=True),
    "poisson": key("number", "Poisson's ratio", 0.3, lo=-0.99, hi=0.49),
    "restitution": key("number", "coefficient of restitution", 0.5, lo=1e-3, hi=1.0),
    "friction": key("number", "friction coefficient", 0.5, lo=0.0),
    "gravity": key("vector", "gravity on the grains", length="dim"),
})

ENGINE = {"oneOf": [
    {"type": "string", "minLength": 1},
    {"type": "object", "additionalProperties": False, "required": ["name"],
     "properties": {"name": {"type": "string", "minLength": 1},
                    "options": {"type": ["object", "null"]}}}]}

UNITS = {"oneOf": [
    {"enum": ["SI", "mm-N-s"]},
    {"type": "object", "additionalProperties": False, "required": ["length", "force", "time"],
     "properties": {u: {"type": "string", "minLength": 1, "maxLength": 12}
                    for u in ("length", "force", "time")}}]}

CASE = Section("", "a deto-engines case: one optimisation problem", {
    "name": key("label", "the case's name"),
    "units": key("any", "SI | mm-N-s | {length, force, time}: the labels of every number",
                 None, nullable=True, schema=UNITS),
    "engine": key("any", "an engine name, or {name, options}", "reference", schema=ENGINE),
    "geometry": key("section", "the particles", of=GEOMETRY),
    "interaction": key("section", "the bond law", of=INTERACTION),
    "design": key("section", "the design variables", of=DESIGN),
    "filter": key("section", "the filter", None, nullable=True, of=FILTER),
    "supports": key("list", "supports", (), nullable=True, of=SUPPORT),
    "simulations": key("list", "one or more load cases", of=SIMULATION),
    "optimiser": key("section", "the optimiser", None, nullable=True, of=OPTIMISER),
    "output": key("section", "the run's files", None, nullable=True, of=OUTPUT),
    "granular": key("section", "a granular bed", None, nullable=True, of=GRANULAR),
})

