"""Particle sets: lattices (2D hexagonal, 3D HCP), particle files, cut-outs, selections, bonds."""
import csv

import numpy as np
from scipy.spatial import cKDTree

from .text_files import read_text

SQRT3_2 = np.sqrt(3.0) / 2.0


def hex2d(nelx, nely, diameter):
    """Hexagonal close packing of disks: rows alternate nelx and nelx-1 disks.

    Row r sits at y = r sqrt(3)/2 D; even rows start at x = D/2, odd rows at x = D,
    so the domain is (D nelx) x (sqrt(3)/2 D nely) and there are (nelx - 1/2) nely disks.
    """
    rows = []
    for r in range(nely):
        n = nelx if r % 2 == 0 else nelx - 1
        x = (np.arange(n) + (0.5 if r % 2 == 0 else 1.0)) * diameter
        rows.append(np.column_stack([x, np.full(n, r * SQRT3_2 * diameter)]))
    return np.vstack(rows)


def hcp3d(nelx, nely, nelz, diameter):
    """HCP stacking (ABAB) of hex2d layers, layer spacing sqrt(2/3) D."""
    layer = hex2d(nelx, nely, diameter)
    dz = np.sqrt(2.0 / 3.0) * diameter
    shift = np.array([0.5 * diameter, diameter / (2 * np.sqrt(3.0))])
    layers = []
    for k in range(nelz):
        xy = layer + (shift if k % 2 else 0.0)
        layers.append(np.column_stack([xy, np.full(len(xy), k * dz)]))
    return np.vstack(layers)


def lattice_volume(lattice, nelx, nely, nelz, diameter):
    """Volume of the lattice's rectangular domain (thickness 1 in 2D), for per-particle stress."""
    v = nelx * diameter * SQRT3_2 * diameter * nely
    return v * (nelz * np.sqrt(2.0 / 3.0) * diameter if lattice == "hcp3d" else 1.0)


def read_particles(path):
    """Read a particle file: CSV with columns x,y[,z][,diameter] (a header row is optional),
    gzipped if its name ends in .gz.

    Returns (positions, diameters or None, dim).
    """
    rows = [r for r in csv.reader(read_text(path).splitlines())
            if r and not r[0].lstrip().startswith("#")]
    if not rows:
        raise ValueError("no particles in file")
    header = None
    try:
        float(rows[0][0])
    except ValueError:
        header = [h.strip().lower() for h in rows[0]]
        rows = rows[1:]
    data = np.array([[float(v) for v in r] for r in rows], dtype=float)
    if data.ndim != 2:
        raise ValueError("rows of different lengths")
    bad = np.flatnonzero(~np.isfinite(data).all(axis=1))
    if len(bad):
        raise ValueError(f"particle {bad[0] + 1}: non-finite value {rows[bad[0]]}")
    if header is not None and len(set(header)) != len(header):
        raise ValueError(f"a column named twice in the header {header}")
    if header is None:
        header = ["x", "y", "z", "diameter"][: data.shape[1]] if data.shape[1] != 3 else ["x", "y", "z"]
    missing = {"x", "y"} - set(header)
    if missing:
        raise ValueError(f"columns {sorted(missing)} missing (have {header})")
    coords = [c for c in ("x", "y", "z") if c in header]
    pos = data[:, [header.index(c) for c in coords]]
    diam = data[:, header.index("diameter")] if "diameter" in header else None
    return pos, diam, len(coords)


def select(positions, selection, diameter):
    """Indices (0-based) of the particles a selection picks.

    `nearest`: the one particle closest to a point; `box`: all inside [[lo, hi], ...] (a
    tolerance of 1e-6 D on each face, so points on a face are in); `ids`: 1-based particle ids,
    as in the dumps.
    """
    kind, value = next(iter(selection.items()))
    if kind == "nearest":
        return np.array([int(np.argmin(np.linalg.norm(positions - np.asarray(value), axis=1)))])
    if kind == "box":
        tol = 1e-6 * diameter
        inside = np.ones(len(positions), dtype=bool)
        for d, (lo, hi) in enumerate(value):
            lo = -np.inf if lo is None else lo
            hi = np.inf if hi is None else hi
            inside &= (positions[:, d] >= lo - tol) & (positions[:, d] <= hi + tol)
        return np.flatnonzero(inside)
    if kind == "ids":
        return np.asarray(value, dtype=int) - 1
    raise ValueError(f"unknown selection {kind!r}")


def find_bonds(positions, diameters, cutoff):
    """First-neighbour bonds: pairs closer than cutoff * mean diameter of the pair.

    Returns (pairs (m, 2) with i < j, rest lengths (m,)) — the rest length is the initial
    distance, so the initial configuration is stress free.
    """
    tree = cKDTree(positions)
    pairs = tree.query_pairs(cutoff * float(np.max(diameters)), output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=int), np.zeros(0)
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    r0 = np.linalg.norm(positions[pairs[:, 1]] - positions[pairs[:, 0]], axis=1)
    keep = r0 <= cutoff * 0.5 * (diameters[pairs[:, 0]] + diameters[pairs[:, 1]])
    return pairs[keep], r0[keep]
