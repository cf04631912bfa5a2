"""Granular beds: a bonded body (the design) moving through grains.

The model's particles are the body's (lattice or particle file, bonded, design and non-design),
then the grains, then the container's wall particles (fixed). Grains and walls carry chi = 1
and no bonds. Every particle pair closer than the sum of its radii is in Hertz-Mindlin
contact (bonded body pairs included), with each particle type's Young's modulus penalised like
the bonds,

    E_t = young * chi_t^p        (t: the chi-map level of the particle),

and pairs mixed the way LIGGGHTS and LAMMPS do natively, 1/E* = (1 - nu^2)/E_a + (1 - nu^2)/E_b,
so that void body material (chi_min) lets grains pass through while solid material pushes
them. Normal damping gives the coefficient of restitution `restitution`; tangential springs
8 G* sqrt(R* delta) with Coulomb friction `friction`; gravity acts on the grains only (the
body is carried by the particles its motion loads drive at a set velocity, rotation held).
"""
from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial import cKDTree

from ..common.errors import CaseError
from ..common.geometry import read_particles


@dataclass
class GranularModel:
    young: float
    poisson: float
    restitution: float
    friction: float
    gravity: np.ndarray          # (dim,)
    grains: np.ndarray           # bool (n,)
    walls: np.ndarray            # bool (n,)

    def type_young(self, levels, penalty):
        """Young's modulus of each particle type (chi-map level)."""
        return self.young * np.asarray(levels, dtype=float) ** penalty


def loose_packing(box, diameters, seed):
    """Grain centres inside box [[lo, hi], ...] in layers one d_max apart along the last axis,
    each layer a grid of pitch d_max shifted by d_max / 2 from the one below (hexagonal rows in
    2D, offset square layers in 3D), so that every grain can nestle in the gaps of the layer
    under it; each diameter is uniform in [d_min, d_max] (numpy generator `seed`). A loose,
    ordered start that gravity settles (`deto settle` writes the settled packing as a file)."""
    d_min, d_max = diameters
    lo, hi = np.array(box, dtype=float).T
    dim = len(lo)
    rise = d_max * np.sqrt(3) / 2 if dim == 2 else d_max
    layers = int(np.floor((hi[-1] - lo[-1] - d_max) / rise + 1e-9)) + 1
    pos = []
    for j in range(max(layers, 0)):
        shift = 0.5 * d_max * (j % 2)
        axes = [_row(a + 0.5 * d_max + shift, b - 0.5 * d_max, d_max)
                for a, b in zip(lo[:-1], hi[:-1])]
        axes.append(np.array([lo[-1] + 0.5 * d_max + j * rise]))
        pos.append(_grid(axes))
    pos = np.vstack(pos) if pos else np.zeros((0, dim))
    diam = np.random.default_rng(seed).uniform(d_min, d_max, len(pos))
    return pos, diam


def _row(first, last, pitch):
    """first, first + pitch, ... up to last, as numpy.arange spaces them, but counted from the
    span: a box moved far from the origin or given in other units holds the same points."""
    count = max(int(np.floor((last - first) / pitch + 1e-9)) + 1, 0)
    return first + ((first + pitch) - first) * np.arange(count)


def _grid(axes):
    """Every combination of the axes' coordinates, one point per row, the last axis fastest."""
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))


def container_walls(container, diameter):
    """Fixed wall particles of one diameter: the floor across the last axis (y in 2D, z in 3D)
    at its lower bound, and a side wall at both ends of every other axis up to the last axis's
    upper bound; centres at most one diameter apart and half a diameter outside the
    container."""
    lo, hi = np.array(container, dtype=float).T
    dim, r = len(lo), 0.5 * diameter
    across = [np.linspace(lo[a] - r, hi[a] + r,
                          int(np.ceil((hi[a] - lo[a]) / diameter - 1e-9)) + 2)
              for a in range(dim - 1)]
    up = _row(lo[-1] - r + diameter, hi[-1], diameter)
    parts = [_grid(across + [np.array([lo[-1] - r])])]
    for a in range(dim - 1):
        for at in (lo[a] - r, hi[a] + r):
            axes = across[:a] + [np.array([at])] + across[a + 1:] + [up]
            parts.append(_grid(axes))
    pos = np.vstack(parts)
    _, first = np.unique(pos, axis=0, return_index=True)     # 3D: edges shared by two walls
    pos = pos[np.sort(first)]
    return pos, np.full(len(pos), float(diameter))


def bed_particles(case, body_positions, body_diameters):
    """(positions, diameters, number of grains) of the grains, then the wall particles, added
    to the body: grains overlapping the body are left out, grains outside the container
    refused."""
    g, path = case.granular, case.path
    dim = body_positions.shape[1]
    if len(g.container) != dim:
        raise CaseError(path, "granular.container", f"{dim} [lo, hi] pairs (the body is {dim}D)",
                        g.container)
    columns = "x, y, diameter" if dim == 2 else "x, y, z, diameter"
    if g.file is not None:
        try:
            pos, diam, file_dim = read_particles(g.file)
        except (OSError, ValueError) as e:
            raise CaseError(path, "granular.bed.file", f"a CSV of {columns}", str(e))
        if file_dim != dim or diam is None:
            raise CaseError(path, "granular.bed.file", f"columns {columns} (grains of the "
                            f"{dim}D body)", f"{file_dim}D, diameters "
                            f"{'missing' if diam is None else 'given'}")
    else:
        pos, diam = loose_packing(g.box, g.diameter, g.seed)
    lo, hi = np.array(g.container, dtype=float).T
    # centres: a settled grain nestles between the wall particles, below their tops
    across = pos[:, :-1]
    outside = (across < lo[:-1]).any(1) | (across > hi[:-1]).any(1) | (pos[:, -1] < lo[-1])
    if outside.any():
        raise CaseError(path, "granular.bed", "grain centres inside the container (above its "
                        "floor, between its walls)", f"{int(outside.sum())} outside, e.g. "
                        f"{pos[outside][0].tolist()}")
    tree = cKDTree(body_positions)
    reach = 0.5 * (diam.max() + body_diameters.max())
    pairs = cKDTree(pos).sparse_distance_matrix(tree, reach, output_type="ndarray")
    overlap = pairs["v"] < 0.5 * (diam[pairs["i"]] + body_diameters[pairs["j"]])
    keep = np.ones(len(pos), dtype=bool)
    keep[pairs["i"][overlap]] = False
    if not keep.any():
        raise CaseError(path, "granular.bed", "grains outside the body", "all overlap it")
    wall_pos, wall_diam = container_walls(g.container, float(np.median(body_diameters)))
    positions = np.vstack([pos[keep], wall_pos])
    diameters = np.concatenate([diam[keep], wall_diam])
    ng = int(keep.sum())
    return positions, diameters, ng


def granular_model(case, n_body, n_grains, n_walls):
    """The GranularModel of a model whose particles are n_body, then n_grains, then n_walls."""
    g = case.granular
    n = n_body + n_grains + n_walls
    grains, walls = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    grains[n_body:n_body + n_grains] = True
    walls[n_body + n_grains:] = True
    return GranularModel(g.young, g.poisson, g.restitution, g.friction,
                         np.asarray(g.gravity, dtype=float), grains, walls)


def tangential_damping_ratio(poisson):
    """eta_t / eta_n of Hertz-Mindlin with restitution damping (LIGGGHTS's model): the root of
    the tangential over the normal contact stiffness, 8 G* / (2 E*) = 2 (1 - nu) / (2 - nu) for
    equal Poisson's ratios (LAMMPS's pair granular asks for it)."""
    return float(np.sqrt(2.0 * (1.0 - poisson) / (2.0 - poisson)))


def settle(engine, model, steps):
    """The grains of `model` settled under gravity for `steps` steps of its first granular
    simulation, the body solid (chi = 1) and held where it is: (positions, diameters, the
    grains' root-mean-square speed at the end). Every design then starts from the same
    packing."""
    sim = next(s for s in model.simulations if s.driven is not None)
    held = replace(sim, name="settle", steps=steps, record_every=steps,
                   motion=np.zeros_like(sim.motion), driven=model.body, objective="flow_energy",
                   weight=1.0, statistic="final")
    engine.setup(replace(model, simulations=[held]))
    result = engine.evaluate(np.ones(model.n)).results["settle"]
    grains = model.granular.grains
    x = model.positions[grains] + result.displacement[grains]
    speed = float(np.sqrt(2 * result.series["kinetic"][-1] / model.masses[grains].sum()))
    return x, model.diameters[grains], speed


def write_bed(path, positions, diameters):
    """A bed file (granular.bed.file): x, y[, z], diameter, one grain per row."""
    header = ",".join("xyz"[:positions.shape[1]]) + ",diameter"
    np.savetxt(path, np.column_stack([positions, diameters]), delimiter=",", fmt="%.17g",
               header=header, comments="")
