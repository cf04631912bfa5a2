"""The validated case: frozen dataclasses, one per section of the file (schema.py says what the
file may hold; sections.py builds these from it). Nothing changes a case once it is read (its
warnings log aside): a study, the command line or the API derive a new one (overrides to
`load_case`, or `dataclasses.replace`)."""
from dataclasses import dataclass, field
from pathlib import Path

from ...common.units import Units

SIMULATION_TYPES = ("static", "dynamic")
OBJECTIVES = ("compliance", "strain_energy", "work", "displacement", "kinetic_energy",
              "fracture_energy", "flow_energy", "expression")
LINEAR_OBJECTIVES = ("work", "displacement")      # l.u of the final state: adjoint sensitivity
AXES = ("x", "y", "z")

# near-void bonds (k < LINEAR_BELOW k0: chi_i chi_j < 1e-3 at p = 2) of the saturating laws
# follow Lin by default (Model.bond_law); their energy is at most 1e-6 of a solid bond's
LINEAR_BELOW = 1e-6
MAX_STRAIN = 0.2        # bond strains beyond this are flagged: small-strain bonds no longer hold


@dataclass(frozen=True)
class Geometry:
    lattice: str
    diameter: float
    nelx: int = 0
    nely: int = 0
    nelz: int = 0
    file: Path | None = None
    remove: tuple = ()


@dataclass(frozen=True)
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


@dataclass(frozen=True)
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
    gravity: tuple
    container: tuple                    # ((lo, hi),) per axis: floor at the last axis's lo
    file: Path | None = None            # grains: CSV x, y[, z], diameter
    box: tuple | None = None            # or a box filled on a grid ...
    diameter: tuple | None = None       # ... with diameters uniform in (d_min, d_max)
    seed: int = 0


@dataclass(frozen=True)
class ChiMapSpec:
    kind: str                       # continuous | levels | file
    levels: int = 0
    file: Path | None = None


@dataclass(frozen=True)
class Material:
    """One material of a multi-material design: its particles, volume, k0 and, optionally, a
    local volume limit (mean chi within `local_radius` of every particle at most `local_max`)."""
    name: str
    select: dict | None              # None: the design particles no other material selects
    volume_fraction: float
    k0: float
    local_radius: float | None = None
    local_max: float | None = None


@dataclass(frozen=True)
class Design:
    volume_fraction: float
    penalty: float = 2.0
    chi_min: float = 1e-3
    chi_map: ChiMapSpec = ChiMapSpec("continuous")
    fixed: tuple = ()                 # ((selection, chi, DETO type or None),)
    initial: float | None = None
    initial_file: Path | None = None  # a run's dump to start from (start_design), its fit
    initial_fit: str | None = None
    materials: tuple = ()             # (Material,); empty: one material, k0


@dataclass(frozen=True)
class Load:
    select: dict
    kind: str
    vector: tuple


@dataclass(frozen=True)
class Simulation:
    name: str
    type: str = "static"
    loads: tuple = ()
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


@dataclass(frozen=True)
class Constraint:
    """C_s <= max: a simulation's objective value bounded (method mma)."""
    simulation: str
    max: float


@dataclass(frozen=True)
class Optimiser:
    method: str = "oc"
    move_limit: float = 0.2
    max_iterations: int = 200
    tolerance: float = 4e-3
    stop: tuple = ("change",)
    window: int = 10
    objective_tolerance: float = 1e-4
    workers: int = 1                    # processes for finite-difference evaluations
    constraints: tuple = ()             # (Constraint,): mma only
    threshold: bool = True              # evaluate the 0-1 design at the end of a run
    projection: Schedule | None = None  # of beta
    eta: float = 0.5                    # projection threshold
    continuation: Schedule | None = None    # of the pair penalty


@dataclass(frozen=True)
class Output:
    directory: Path
    dump_every: int = 10


@dataclass(frozen=True)
class Case:
    name: str
    path: Path | None
    engine: str
    engine_options: dict
    geometry: Geometry
    interaction: Interaction
    design: Design
    filter_radius: float
    supports: tuple           # ((selection, (axes,)),)
    simulations: tuple
    optimiser: Optimiser
    output: Output
    raw: dict = field(repr=False, default_factory=dict)
    # what reading the case reported (keys read but not used; the Model built from it adds
    # what its files and particles make of it): a log, the one list a case's readers append to
    warnings: list = field(repr=False, default_factory=list, compare=False)
    filter_type: str = "sensitivity"     # sensitivity (Eq. 3.10) | density (of x)
    granular: Granular | None = None     # a granular bed the body moves through
    units: Units = field(default_factory=Units)   # what the case's numbers are in (labels)
