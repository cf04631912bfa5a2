"""The particle model of a case: what every engine builds once and what the optimiser needs.

All arrays are in particle order (0-based index i; dumps and `ids` selections use id = i + 1).
"""
import logging
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from .case import AXES, Case
from .chimap import ChiMap, MaterialChiMap, read_materials
from ..common.errors import CaseError
from ..common.geometry import find_bonds, hcp3d, hex2d, lattice_volume, read_particles, select
from ..physics.granular import bed_particles, granular_model
from ..physics.potentials import LinearWhere, make_potential
from ..common.units import Units

log = logging.getLogger(__name__)


@dataclass
class SimulationModel:
    """One simulation's boundary conditions as arrays (n, dim)."""
    name: str
    type: str
    objective: str
    weight: float
    sensitivity: str
    force: np.ndarray                 # external force per DOF
    imposed: np.ndarray               # bool: DOF with imposed displacement
    displacement: np.ndarray          # imposed displacement value (where imposed)
    velocity: np.ndarray              # initial velocity (dynamic)
    timestep: float | None = None
    steps: int | None = None
    fd_step: float | None = None
    fd_scheme: str = "central"
    record_every: int | None = None
    statistic: str = "final"
    expression: str | None = None
    maximise: bool = False
    quantities: dict = field(default_factory=dict)   # name -> (engine expression, dimension)
    damping: float = 0.0                              # dynamic: F = -damping m v
    output: np.ndarray | None = None  # objective work / displacement: C = sum(output * u)
    motion: np.ndarray | None = None  # granular: velocity the driven particles move at
    driven: np.ndarray | None = None  # granular: bool (n,), particles a motion load drives

    @property
    def load_scale(self):
        """Force scale of the loads, for unit-free convergence thresholds."""
        return float(np.abs(self.force).max())


@dataclass
class VolumeGroup:
    """Design particles that share one volume constraint: all of them, or one material's.
    start: the chi they start from (design.initial, or the material's volume fraction);
    local_radius / local_max: the material's local volume limit (None: none)."""
    name: str
    mask: np.ndarray
    fraction: float
    start: float
    local_radius: float | None = None
    local_max: float | None = None


@dataclass
class Model:
    name: str
    dim: int
    positions: np.ndarray            # (n, dim) initial
    diameters: np.ndarray            # (n,)
    bonds: np.ndarray                # (m, 2), i < j
    rest_length: np.ndarray          # (m,)
    potential: object
    k0: float
    penalty: float
    chi_min: float
    chi_map: ChiMap
    design_mask: np.ndarray          # bool: particle carries a design variable
    fixed_chi: np.ndarray            # chi of non-design particles (nan for design ones)
    supported: np.ndarray            # bool (n, dim): DOF held at zero displacement
    simulations: list
    volume: float                    # domain volume (thickness 1 in 2D) for per-particle stress
    masses: np.ndarray | None        # (n,) particle masses (spheres of the density), dynamics
    break_strain: float | None       # dynamic runs: bonds break beyond this |strain|
    contact: tuple | None            # dynamic runs: Hertz contact (young, poisson)
    filter_radius: float
    filter_type: str = "sensitivity"      # filter.type: of the sensitivities or of the design
    units: Units = field(default_factory=Units)   # units: what the numbers are in (labels)
    source: Path | None = None            # the case file it was built from (errors name it)
    case: Case = field(repr=False, default=None)   # the case as read: the run's provenance
    groups: list = field(default_factory=list)   # [VolumeGroup]; one unless several materials
    table: object = None             # potfile.BondTable: a DETO potential file run as given
    granular: object = None          # granular.GranularModel: grains and walls after the body
    start_chi: np.ndarray | None = None   # design.initial.file's design at these particles
    linear_below: float = 0.0        # interaction.linear_below: k / k0 below which bonds are Lin
    max_strain: float = 0.2          # interaction.max_strain: larger bond strains are flagged

    @property
    def n(self):
        return len(self.positions)

    def bond_law(self, k):
        """The bond law at bond stiffnesses k: the case's potential, with Lin for the bonds
        below interaction.linear_below k0. Near-void bonds of a saturating law carry a constant
        force and no stiffness, so void particles drift without bound: on the doubly fixed
        beam's 8th Weak design, hundreds of them moved 5-7 mm at half the settlement, and some
        went on to strains of 92,000 %, while the solid part moved 4 um (measured). Finite-strain
        topology optimisation keeps void elements linear for the same reason (Wang, Lazarov and
        Sigmund 2014). Each bond's energy stays k g(s), so sensitivities are unchanged."""
        if self.linear_below and self.potential.name != "harmonic":
            return LinearWhere(self.potential, k < self.linear_below * self.k0)
        return self.potential

    @cached_property
    def bond_vectors(self):
        """Initial bond vectors x_j - x_i, (m, dim); their norms are the rest lengths."""
        return self.positions[self.bonds[:, 1]] - self.positions[self.bonds[:, 0]]

    @cached_property
    def tangent(self):
        """The model's tangent assembler (its sparse patterns kept), for adjoint solves."""
        from ..physics.tangent import Tangent
        return Tangent(self)

    @property
    def length_scale(self):
        return float(np.median(self.diameters))

    @property
    def body(self):
        """The bonded body's particles: all of them, or all but a granular bed's grains and
        walls."""
        if self.granular is None:
            return np.ones(self.n, dtype=bool)
        return ~(self.granular.grains | self.granular.walls)

    @property
    def filter_groups(self):
        """Particles filtered together: each material's, and the body apart from a granular
        bed (grains are no neighbours of the design), or None: all together."""
        if self.granular is None:
            return self.material
        return (~self.body).astype(int)

    @property
    def material(self):
        """Material index of every particle, or None with one material."""
        return getattr(self.chi_map, "material", None)

    def initial_design(self):
        """The start: each material's design particles at its volume fraction (design.initial
        with one material), or the level above it where that is no level; or the design of
        design.initial.file (start_design)."""
        chi = np.full(self.n, np.nan)
        maps = getattr(self.chi_map, "maps", [self.chi_map])
        for g, cm in zip(self.groups, maps):
            chi[g.mask] = cm.start(g.start)
        if self.start_chi is not None:
            chi[self.design_mask] = self.start_chi[self.design_mask]
        chi[~self.design_mask] = self.fixed_chi[~self.design_mask]
        return chi

    @property
    def level_columns(self):
        """The chi map's per-level property columns (DETO_3D applies them with LAMMPS `set`)."""
        return sorted(c for c in self.chi_map.properties if c != "type")

    def particle_masses(self, chi):
        """Masses of a dynamic run: the chi map's `mass` column at each particle's level where
        it has one (DETO_3D's per-type masses), else the spheres of interaction.density."""
        if "mass" not in self.chi_map.properties:
            return self.masses
        return self.chi_map.properties["mass"][self.chi_map.level_index(chi)]

    @cached_property
    def bond_k0(self):
        """k0 of every bond: the case's, or the pair of materials' (Eq. 3.6 per material)."""
        return self.k0 * self.chi_map.bond_ratio(self.bonds) * np.ones(len(self.bonds))

    def bond_stiffness(self, chi):
        """k_ij = k0 chi_i^p chi_j^p for every bond (Eq. 3.6), with the chi the engine uses."""
        if self.table is not None:
            return self.table.stiffness(self.bonds, self.table.types(self.chi_map, chi))
        c = self.chi_map.quantise(chi) ** self.penalty
        return self.bond_k0 * c[self.bonds[:, 0]] * c[self.bonds[:, 1]]

    @classmethod
    def from_case(cls, case: Case):
        path, it, design = case.path, case.interaction, case.design
        pos, diam, dim, volume = _particles(case)
        pick = _Picker(path, pos, dim, case.geometry.diameter)
        if case.geometry.remove:
            keep = np.ones(len(pos), dtype=bool)
            for i, sel in enumerate(case.geometry.remove):
                keep[pick(sel, f"geometry.remove[{i}]")] = False
            if keep.sum() < 2:
                raise CaseError(path, "geometry.remove", "cut-outs that leave at least two "
                                f"particles of {len(keep)}", f"{int(keep.sum())} left")
            pos, diam = pos[keep], diam[keep]
            pick = _Picker(path, pos, dim, case.geometry.diameter)
        n = len(pos)
        bonds, r0 = find_bonds(pos, diam, it.bond_cutoff)
        if len(bonds) == 0:
            raise CaseError(path, "interaction.bond_cutoff", "a cutoff that creates bonds", 0)
        design_mask, fixed_chi = _design_arrays(case, n, pick)
        chi_map, groups = _materials(case, design_mask, pick)
        if chi_map.levels is not None:
            for i, s in enumerate(case.simulations):
                if s.fd_step is not None:
                    _warn(case, f"simulations[{i}].fd_step is not used: with a level chi map "
                                "every finite-difference step is one level")
        supported = np.zeros((n, dim), dtype=bool)
        for i, (sel, axes) in enumerate(case.supports):
            idx = pick(sel, f"supports[{i}].select")
            if any(AXES.index(a) >= dim for a in axes):
                raise CaseError(case.path, f"supports[{i}].fix", f"axes of a {dim}D model "
                                f"{list(AXES[:dim])}", axes)
            for a in axes:
                supported[idx, AXES.index(a)] = True
        sims = [_simulation_arrays(case, i, s, n, dim, supported, pick)
                for i, s in enumerate(case.simulations)]
        granular = None
        if case.granular is not None:
            extra, extra_diam, n_grains = bed_particles(case, pos, diam)
            granular = granular_model(case, n, n_grains, len(extra) - n_grains)
            pos, diam = np.vstack([pos, extra]), np.concatenate([diam, extra_diam])
            design_mask = np.concatenate([design_mask, np.zeros(len(extra), dtype=bool)])
            fixed_chi = np.concatenate([fixed_chi, np.ones(len(extra))])
            supported = np.vstack([supported, np.repeat(granular.walls[n:, None], dim, 1)])
            sims = [_padded(s, len(extra)) for s in sims]
            groups = [VolumeGroup(g.name, np.concatenate([g.mask, np.zeros(len(extra), bool)]),
                                  g.fraction, g.start, g.local_radius, g.local_max)
                      for g in groups]
        model = cls(name=case.name, dim=dim, positions=pos, diameters=diam, bonds=bonds,
                   rest_length=r0, potential=make_potential(it.potential, it.a), k0=it.k0,
                   penalty=design.penalty, chi_min=design.chi_min, chi_map=chi_map,
                   design_mask=design_mask, fixed_chi=fixed_chi, supported=supported,
                   simulations=sims, volume=volume,
                   masses=None if it.density is None else it.density * np.pi / 6 * diam ** 3,
                   break_strain=it.break_strain, contact=it.contact,
                   filter_radius=case.filter_radius, filter_type=case.filter_type,
                   units=case.units, source=case.path, case=case, groups=groups,
                   table=_bond_table(case, chi_map, bonds, design_mask, fixed_chi, pick),
                   granular=granular, start_chi=_start_chi(case, pos, n, design.chi_min),
                   linear_below=it.linear_below, max_strain=it.max_strain)
        _check_start_volume(model)
        return model


MAX_EXTENT = 1e7      # diameters across: beyond, bond lengths lose their digits in double


def _particles(case):
    """(positions, diameters, dim, domain volume) of the case's lattice or particle file."""
    g = case.geometry
    diam = None
    if g.lattice == "hex2d":
        pos, dim = hex2d(g.nelx, g.nely, g.diameter), 2
    elif g.lattice == "hcp3d":
        pos, dim = hcp3d(g.nelx, g.nely, g.nelz, g.diameter), 3
    else:
        try:
            pos, diam, dim = read_particles(g.file)
        except (OSError, ValueError) as e:
            raise CaseError(case.path, "geometry.file",
                            "a CSV of x,y[,z][,diameter] (gzipped if .gz)", str(e))
    if diam is None:
        diam = np.full(len(pos), g.diameter)
    with np.errstate(over="ignore", invalid="ignore"):
        span = np.ptp(pos, axis=0) + float(np.max(diam))
    if not (np.isfinite(span).all() and span.max() < MAX_EXTENT * float(np.max(diam))):
        raise CaseError(case.path, "geometry.file" if g.lattice == "file" else
                        "geometry.diameter", f"a body within {MAX_EXTENT:.0e} particle "
                        "diameters on every axis (finite coordinates and diameter)",
                        f"extent {span.tolist()}")
    if g.lattice == "file":
        _check_particles(case.path, pos, diam, g.diameter)
        volume = float(np.prod(pos.max(0) - pos.min(0) + diam.max()))
    else:
        volume = lattice_volume(g.lattice, g.nelx, g.nely, g.nelz, g.diameter)
    return pos, diam, dim, volume


def _check_particles(path, pos, diam, diameter):
    """A particle file's diameters lie within a factor of 10 of geometry.diameter (the bond
    cutoff and the internal units are set by it) and no two particles overlap by more than
    half the smaller one: a typo or a duplicated row, not a structure."""
    from scipy.spatial import cKDTree
    odd = np.flatnonzero(~((diam > 0.1 * diameter) & (diam < 10.0 * diameter)))
    if len(odd):
        raise CaseError(path, "geometry.file", f"particle diameters within a factor of 10 of "
                        f"geometry.diameter {diameter:g}", f"particle {odd[0] + 1}: diameter "
                        f"{diam[odd[0]]:g}")
    pairs = cKDTree(pos).query_pairs(0.5 * float(diam.min()), output_type="ndarray")
    if len(pairs):
        i, j = pairs[0]
        raise CaseError(path, "geometry.file", "particles that do not overlap by more than "
                        "half a diameter", f"particles {i + 1} and {j + 1} "
                        f"{float(np.linalg.norm(pos[i] - pos[j])):.3g} apart")


class _Picker:
    """The particles a selection picks, or a CaseError naming its key."""

    def __init__(self, path, positions, dim, diameter):
        self.path, self.pos, self.dim, self.diameter = path, positions, dim, diameter

    def __call__(self, sel, key):
        kind = next(iter(sel))
        if kind != "ids" and len(next(iter(sel.values()))) != self.dim:
            raise CaseError(self.path, key, f"{self.dim} coordinates per point or box", sel)
        idx = select(self.pos, sel, self.diameter)
        if len(idx) and (idx.min() < 0 or idx.max() >= len(self.pos)):
            raise CaseError(self.path, key, f"ids between 1 and {len(self.pos)}", sel)
        if len(idx) == 0:
            lo, hi = self.pos.min(0), self.pos.max(0)
            span = ", ".join(f"{a} in [{lo[k]:.6g}, {hi[k]:.6g}]"
                             for k, a in enumerate("xyz"[:self.dim]))
            raise CaseError(self.path, key, "a selection that picks at least one particle (the "
                            f"particle centres lie at {span})", sel)
        return idx


def _read_maps(case):
    """{material name or None: ChiMap} of design.chi_map (None: every material shares it)."""
    path, design = case.path, case.design
    spec = design.chi_map
    try:
        if spec.kind == "file":
            return read_materials(spec.file)
        return {None: ChiMap() if spec.kind == "continuous" else
                ChiMap.uniform(spec.levels, design.chi_min)}
    except (OSError, ValueError, IndexError) as e:
        raise CaseError(path, "design.chi_map", "a readable chi map (DETO chimap.dat: "
                        "'PROPERTIES: chi material type', one row per level)", str(e))


def _raised(case, chi_map, what):
    """chi_map with a level below chi_min (DETO's 0.0) raised to chi_min, said once."""
    try:
        chi_map, low = chi_map.raised_to(case.design.chi_min)
    except ValueError as e:
        raise CaseError(case.path, "design.chi_map", "levels above design.chi_min but the lowest",
                        f"{what}: {e}")
    if low:
        _warn(case, f"design.chi_map: {what} level {low[0]:g} is read as design.chi_min "
                    f"{case.design.chi_min:g} (void; DETO floors void bonds in its potential "
                    "file, here every engine solves void at chi_min)")
    return chi_map


def _warn(case, text):
    text = f"{case.path or '(case)'}: {text}"
    case.warnings.append(text)
    log.warning(text)


def _materials(case, design_mask, pick):
    """(chi map, volume groups): one material, or design.materials each with its particles,
    levels (by name from a chimap file of several materials, or the shared map) and k0."""
    design, path = case.design, case.path
    maps = _read_maps(case)
    if not design.materials:
        if len(maps) > 1:
            raise CaseError(path, "design.materials", f"one entry per material of the chi map "
                            f"{sorted(maps)}, each with the particles it holds", "none")
        chi_map = _raised(case, next(iter(maps.values())), "its")
        _check_level_properties(case, chi_map)
        return chi_map, [VolumeGroup("design", design_mask, design.volume_fraction,
                                     design.initial)]
    names = [m.name for m in design.materials]
    if None not in maps and set(maps) != set(names):
        raise CaseError(path, "design.materials", f"the materials of the chi map "
                        f"{sorted(maps)}", sorted(names))
    n = len(design_mask)
    material = np.full(n, -1)
    for k, m in enumerate(design.materials):
        if m.select is None:
            continue
        idx = pick(m.select, f"design.materials[{k}].select")
        taken = material[idx] >= 0
        if taken.any():
            raise CaseError(path, f"design.materials[{k}].select", "particles no other "
                            "material selects", f"{int(taken.sum())} also in "
                            f"{names[material[idx][taken][0]]}")
        material[idx] = k
    rest = [k for k, m in enumerate(design.materials) if m.select is None]
    if rest:
        material[material < 0] = rest[0]
    elif (material[design_mask] < 0).any():
        raise CaseError(path, "design.materials", "a material for every design particle",
                        f"{int((material[design_mask] < 0).sum())} design particles in none")
    material[material < 0] = 0         # non-design particles outside every selection
    k0 = np.array([m.k0 for m in design.materials]) / case.interaction.k0
    # a bond of two materials: two half-bonds in series, 2 k_a k_b / (k_a + k_b)
    ratio = 2 * np.outer(k0, k0) / np.add.outer(k0, k0)
    try:
        chi_map = MaterialChiMap([_raised(case, maps.get(m.name, maps.get(None)),
                                          f"material {m.name}'s") for m in design.materials],
                                 material, ratio)
    except ValueError as e:
        raise CaseError(path, "design.chi_map", "level maps for every material, or continuous "
                        "for every material", str(e))
    _check_level_properties(case, chi_map)
    groups = [VolumeGroup(m.name, design_mask & (material == k), m.volume_fraction,
                          m.volume_fraction, m.local_radius, m.local_max)
              for k, m in enumerate(design.materials)]
    empty = [g.name for g in groups if not g.mask.any()]
    if empty:
        raise CaseError(path, "design.materials", "design particles in every material", empty)
    return chi_map, groups


def _bond_table(case, chi_map, bonds, design_mask, fixed_chi, pick):
    """The BondTable of interaction.table, or None; every bond a design can give a type pair
    must have a coefficient."""
    from .potfile import BondTable, read_potfile
    path = case.interaction.table
    if path is None:
        return None
    try:
        pot = read_potfile(path)
    except (OSError, ValueError) as e:
        raise CaseError(case.path, "interaction.table", "a DETO potential file", str(e))
    level_types = chi_map.properties["type"].astype(int)
    # non-design particles: their design.fixed type, else the type of their chi's level
    fixed = np.where(design_mask, -1,
                     level_types[chi_map.level_index(np.where(design_mask, 1.0, fixed_chi))])
    for i, (sel, _, t) in enumerate(case.design.fixed):
        if t is not None:
            fixed[pick(sel, f"design.fixed[{i}].select")] = t
    table = BondTable(pot, level_types, fixed)
    missing = table.missing(bonds, design_mask)
    if missing:
        raise CaseError(case.path, "interaction.table", "a bond coefficient for every pair of "
                        "types the lattice's bonds can join", f"none for {missing[:6]}")
    return table


def _check_level_properties(case, chi_map):
    """DETO's chimap.dat may give each level properties (mass, diameter, ...) that DETO_3D
    applies with LAMMPS `set`. A static solve depends on the bond stiffness only: such columns
    are reported unused. Dynamic runs need an engine that applies them (Capabilities
    level_columns: LAMMPS applies `mass`); others refuse the case."""
    extra = sorted(c for c in chi_map.properties if c != "type")
    if extra and not any(s.type == "dynamic" for s in case.simulations):
        _warn(case, f"design.chi_map: per-level columns {extra} are not used (static solves "
                    "depend on the bond stiffness only)")


def _design_arrays(case, n, pick):
    """(design mask, chi of the non-design particles, nan elsewhere)."""
    design_mask = np.ones(n, dtype=bool)
    fixed_chi = np.full(n, np.nan)
    for i, (sel, chi, _) in enumerate(case.design.fixed):
        idx = pick(sel, f"design.fixed[{i}].select")
        clash = idx[~np.isnan(fixed_chi[idx]) & (fixed_chi[idx] != chi)]
        if len(clash):
            raise CaseError(case.path, f"design.fixed[{i}]", "entries that give a particle one "
                            "chi", f"particle {clash[0] + 1}: chi {fixed_chi[clash[0]]:g} and "
                            f"{chi:g}")
        design_mask[idx] = False
        fixed_chi[idx] = chi
    if not design_mask.any():
        raise CaseError(case.path, "design.fixed", "at least one design particle left", "none")
    return design_mask, fixed_chi


def _start_chi(case, positions, n_body, chi_min):
    """design.initial.file's design at `positions` (start_design), clipped to [chi_min, 1],
    fitted to the bonded body's first n_body particles (a granular bed's are not designed)."""
    design = case.design
    if design.initial_file is None:
        return None
    from .start_design import interpolate_design, read_dump_design
    try:
        src, chi = read_dump_design(design.initial_file)
    except (OSError, ValueError) as e:
        raise CaseError(case.path, "design.initial.file", "a LAMMPS-style text dump with x, "
                        "y[, z] and chi columns", f"{design.initial_file}: {e}") from None
    out = np.full(len(positions), np.nan)
    start = interpolate_design(src, chi, positions[:n_body], design.initial_fit)
    out[:n_body] = np.clip(start, chi_min, 1.0)
    return out


def _check_start_volume(model):
    """A level chi map whose levels miss the start (e.g. 0.5 with DETO_3D's {0.001, 1}) starts
    from the level above it: said once, with the volume the engines start from."""
    if model.chi_map.continuous or model.start_chi is not None:
        return
    d = model.design_mask
    got = float(model.chi_map.quantise(model.initial_design())[d].mean())
    want = np.zeros(model.n)
    for g in model.groups:
        want[g.mask] = g.start
    wanted = float(want[d].mean())
    if abs(got - wanted) > 0.01 * wanted:
        _warn(model.case, f"design.chi_map: the start {wanted:g} is no level: the design starts "
              f"from the level above it, volume {got:.4g} (the optimiser brings it to the volume "
              "fraction within its move limit; give design.initial a level to choose)")


def _simulation_arrays(case, i, s, n, dim, supported, pick):
    """SimulationModel of case simulation i: its loads as (n, dim) arrays, everything else
    copied by field name."""
    path = case.path
    force = np.zeros((n, dim))
    imposed = np.zeros((n, dim), dtype=bool)
    disp = np.zeros((n, dim))
    vel = np.zeros((n, dim))
    motion, driven = np.zeros((n, dim)), np.zeros(n, dtype=bool)
    for j, ld in enumerate(s.loads):
        idx = pick(ld.select, f"simulations[{i}].loads[{j}].select")
        vec = ld.vector
        acting = [d for d in range(dim) if vec[d] is not None and vec[d] != 0]
        if ld.kind == "force" and acting and supported[np.ix_(idx, acting)].all():
            raise CaseError(path, f"simulations[{i}].loads[{j}]", "a force on at least one DOF "
                            "that supports do not hold (this one does no work)",
                            [AXES[d] for d in acting])
        for d in range(dim):
            if vec[d] is None:
                continue
            if ld.kind == "force":
                force[idx, d] += vec[d] / len(idx)   # total shared equally
            elif ld.kind == "displacement":
                imposed[idx, d] = True
                disp[idx, d] = vec[d]
            elif ld.kind == "motion":
                driven[idx] = True
                motion[idx, d] = vec[d]
            else:
                vel[idx, d] = vec[d]
    if s.type == "static" and not (force.any() or (imposed & (disp != 0)).any()):
        raise CaseError(path, f"simulations[{i}].loads", "a non-zero force or displacement")
    output = None
    if s.objective == "work":
        if not force.any():
            raise CaseError(path, f"simulations[{i}].objective", "a simulation with force "
                            "loads for objective work (F.u)", "work")
        output = force.copy()
    elif s.objective == "displacement":
        idx = pick(s.output[0], f"simulations[{i}].output.select")
        output = np.zeros((n, dim))
        output[idx] = np.asarray(s.output[1]) / len(idx)      # the mean over the selection
    shared = {f.name for f in fields(SimulationModel)} & {f.name for f in fields(s)}
    return SimulationModel(**{k: getattr(s, k) for k in shared
                              if k not in ("quantities", "output")},
                           quantities=dict(s.quantities), force=force, imposed=imposed,
                           displacement=disp, velocity=vel, output=output,
                           motion=motion if driven.any() else None,
                           driven=driven if driven.any() else None)


def _padded(sim, extra):
    """A simulation's arrays with `extra` unloaded particles (grains, walls) appended."""
    def pad(a):
        if a is None:
            return None
        return np.concatenate([a, np.zeros((extra,) + a.shape[1:], dtype=a.dtype)])
    return replace(sim, force=pad(sim.force), imposed=pad(sim.imposed),
                   displacement=pad(sim.displacement), velocity=pad(sim.velocity),
                   output=pad(sim.output), motion=pad(sim.motion), driven=pad(sim.driven))
