"""A start design read from another run's particle dump, at this case's particles.

Topology optimisation of a fine lattice from rest spends most of its iterations on what a
coarser lattice finds cheaply (the layout of members); started from the coarse optimum, the
fine run only refines it. On the thesis's 3D cantilever (83,825 particles) a uniform start
was still reorganising after 150 iterations (J 0.03495); started from the optimum of a lattice
of half the resolution (38 x 23 x 13) it passed that J at its fourth iteration and converged
at 0.03223 J after 140.

The dump is any LAMMPS-style text dump with x, y[, z] and chi columns (what `deto run` writes,
final.lammpstrj; gzipped or not); its last frame is used. Each particle takes the chi of the
nearest dumped particle, after mapping the dumped particles' bounding box onto this case's
bonded body's (fit: box, the same domain at another resolution) or as they are (fit: none, the
same coordinates).
"""
import numpy as np
from scipy.spatial import cKDTree

from ..common.text_files import read_text


def read_dump_design(path):
    """(positions (n, 3), chi (n,)) of the last frame of a LAMMPS-style text dump; ValueError
    naming what is missing. A .gz file is read through gzip."""
    text = read_text(path)
    lines = text.splitlines()
    heads = [i for i, line in enumerate(lines) if line.startswith("ITEM: ATOMS")]
    counts = [i for i, line in enumerate(lines) if line.startswith("ITEM: NUMBER OF ATOMS")]
    if not heads or not counts:
        raise ValueError("no 'ITEM: NUMBER OF ATOMS' / 'ITEM: ATOMS' section: not a LAMMPS "
                         "text dump")
    try:
        head, n = heads[-1], int(lines[counts[-1] + 1])
    except (IndexError, ValueError):
        raise ValueError("'ITEM: NUMBER OF ATOMS' is not followed by a count") from None
    names = lines[head].split()[2:]
    if len(set(names)) != len(names):
        raise ValueError(f"its ATOMS columns {names} name a column twice")
    missing = [c for c in ("x", "y", "chi") if c not in names]
    if missing:
        raise ValueError(f"its ATOMS columns {names} lack {missing}")
    table = np.loadtxt(lines[head + 1:head + 1 + n], ndmin=2)
    if table.shape != (n, len(names)):
        raise ValueError(f"expected {n} rows of {len(names)} columns after 'ITEM: ATOMS', got "
                         f"{table.shape}")
    if not np.isfinite(table).all():
        raise ValueError(f"row {int(np.flatnonzero(~np.isfinite(table).all(axis=1))[0]) + 1} "
                         "after 'ITEM: ATOMS' holds a non-finite value")
    pos = np.zeros((n, 3))
    for axis, name in enumerate("xyz"):
        if name in names:
            pos[:, axis] = table[:, names.index(name)]
    chi = table[:, names.index("chi")]
    bad = np.flatnonzero((chi < 0) | (chi > 1))
    if bad.size:
        raise ValueError(f"row {bad[0] + 1} after 'ITEM: ATOMS' has chi {chi[bad[0]]:g}: "
                         "chi lies in [0, 1]")
    _refuse_coincident(pos)
    return pos, chi


def _refuse_coincident(pos):
    """Two dumped particles at one place would leave the nearest-particle chi to chance."""
    scale = float(np.ptp(pos, axis=0).max()) if len(pos) > 1 else 0.0
    pairs = cKDTree(pos).query_pairs(1e-9 * scale if scale > 0 else 0.0, output_type="ndarray")
    if len(pairs):
        i, j = sorted(pairs[0])
        raise ValueError(f"rows {i + 1} and {j + 1} after 'ITEM: ATOMS' are at the same "
                         "position: one particle each")


def interpolate_design(source_positions, source_chi, positions, fit):
    """chi at `positions` (k, dim): the nearest source particle's, the source's bounding box
    mapped onto that of `positions` when fit == 'box'."""
    dim = positions.shape[1]
    src = source_positions[:, :dim]
    if fit == "box":
        lo, hi = src.min(0), src.max(0)
        to_lo, to_hi = positions.min(0), positions.max(0)
        span = np.where(hi > lo, hi - lo, 1.0)
        src = to_lo + (src - lo) / span * (to_hi - to_lo)
    _, nearest = cKDTree(src).query(positions)
    return source_chi[nearest]
