"""What the LAMMPS-family adapters (LAMMPS, LIGGGHTS) share: the data file they read the model
from, the commands that hold supports and apply loads, and the custom dumps they write, so
both engines read and drive the model the same way.
"""
import numpy as np

from deto_engines.backend import row_groups


def id_ranges(ids):
    """'1:4 7 9:12' style list of 1-based atom ids for group commands."""
    ids = np.sort(np.asarray(ids))
    breaks = np.flatnonzero(np.diff(ids) != 1)
    starts, ends = np.r_[ids[0], ids[breaks + 1]], np.r_[ids[breaks], ids[-1]]
    return " ".join(f"{a}" if a == b else f"{a}:{b}" for a, b in zip(starts, ends))


def box(x, dim, margin):
    """Fixed box around positions x (n, 3) with a margin; in 2D a slab of +-margin in z (as
    thick as the cutoffs, so that neighbour binning works)."""
    lo, hi = x.min(0) - margin, x.max(0) + margin
    if dim == 2:
        lo[2], hi[2] = -margin, margin
    return lo, hi


def write_data(path, x, lo, hi, atom_types, n_atom_types, bonds, bond_types, n_bond_types,
               bond_coeffs=None, masses=None, velocities=None):
    """Data file for atom_style bond / molecular: 'id mol type x y z', bonds 'id type i j'
    (atoms and bonds 0-based in, 1-based out); bond_coeffs (n_bond_types, k) rows, per-type
    masses and velocities (n, 3) if given."""
    n, m = len(x), len(bonds)
    lines = ["deto-engines model", "", f"{n} atoms", f"{m} bonds", f"{n_atom_types} atom types",
             f"{n_bond_types} bond types", ""]
    lines += [f"{a:.17g} {b:.17g} {c}lo {c}hi" for a, b, c in zip(lo, hi, "xyz")]
    masses = np.ones(n_atom_types) if masses is None else masses
    lines += ["", "Masses", ""] + [f"{t + 1} {mt:.17g}" for t, mt in enumerate(masses)]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
        if bond_coeffs is not None:
            fh.write("\nBond Coeffs\n\n")
            np.savetxt(fh, np.column_stack([np.arange(1, n_bond_types + 1), bond_coeffs]),
                       fmt=["%d"] + ["%.17g"] * np.shape(bond_coeffs)[1])
        fh.write("\nAtoms\n\n")
        np.savetxt(fh, np.column_stack([np.arange(1, n + 1), np.ones(n), atom_types + 1, x]),
                   fmt=["%d", "%d", "%d", "%.17g", "%.17g", "%.17g"])
        if velocities is not None:
            fh.write("\nVelocities\n\n")
            np.savetxt(fh, np.column_stack([np.arange(1, n + 1), velocities]),
                       fmt=["%d", "%.17g", "%.17g", "%.17g"])
        fh.write("\nBonds\n\n")
        np.savetxt(fh, np.column_stack([np.arange(1, m + 1), bond_types + 1, bonds + 1]), fmt="%d")


def support_and_load_commands(model, sim, force_unit):
    """(commands, fix ids): one group and setforce fix per support pattern (supports and
    imposed DOFs), one group and addforce fix per distinct load vector (in units of
    force_unit, energy counted in the potential), with 2D's z component padded."""
    commands, fixes = [], []
    for p, (pattern, idx) in enumerate(row_groups(model.supported | sim.imposed)):
        comps = " ".join("0.0" if h else "NULL" for h in pattern) + \
            (" NULL" if model.dim == 2 else "")
        commands += [f"group hold{p} id {id_ranges(idx + 1)}",
                     f"fix hold{p} hold{p} setforce {comps}"]
        fixes.append(f"hold{p}")
    for v, (vec, idx) in enumerate(row_groups(sim.force / force_unit)):
        comps = " ".join(f"{c:.17g}" for c in vec) + (" 0.0" if model.dim == 2 else "")
        commands += [f"group load{v} id {id_ranges(idx + 1)}",
                     f"fix load{v} load{v} addforce {comps}", f"fix_modify load{v} energy yes"]
        fixes.append(f"load{v}")
    return commands, fixes


def read_frames(path, n):
    """[(step, rows)] of a LAMMPS-style custom dump with n atoms per frame."""
    lines = path.read_text().splitlines()
    frames, i = [], 0
    while i < len(lines):
        step = int(lines[i + 1])
        rows = np.loadtxt(lines[i + 9:i + 9 + n], ndmin=2)
        frames.append((step, rows))
        i += 9 + n
    return frames
