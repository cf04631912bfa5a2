"""The mechanism check every engine runs before a static solve: each bonded cluster must be held
against every rigid-body motion by its supports and imposed displacements.

A count of held DOFs is not enough: a single pin holds two DOFs and leaves a rotation, a pin and a
roller whose direction points at the pin leave one too. The check is exact for rigid-body modes:
the cluster's rigid motions (translations, and rotations about its centroid) evaluated on its
held DOFs must have the rank they have on all of its DOFs. Internal mechanisms (a particle with
fewer bonds than dimensions, a hinge) are not rigid-body modes; a static solver meets them as a
singular tangent. Dynamic runs are not checked: free and broken-off parts may move there.
"""
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from ..common.errors import MechanismError


def rigid_body_modes(x):
    """(n * dim, modes): translations and infinitesimal rotations of points x (n, dim)."""
    n, dim = x.shape
    c = x - x.mean(0)
    cols = [np.tile(np.eye(dim)[a], n) for a in range(dim)]
    planes = [(0, 1)] if dim == 2 else [(1, 2), (2, 0), (0, 1)]      # about z, or x, y, z
    for a, b in planes:
        rot = np.zeros((n, dim))
        rot[:, a], rot[:, b] = -c[:, b], c[:, a]
        cols.append(rot.ravel())
    return np.column_stack(cols)


def _null_space(a, cols):
    """Orthonormal basis (cols, k) of the null space of a (rows, cols)."""
    if a.size == 0:
        return np.eye(cols)
    _, s, vt = np.linalg.svd(a, full_matrices=a.shape[0] < cols)
    rank = int(np.sum(s > 1e-9 * max(1.0, s.max(initial=0.0))))
    return vt[rank:].T


def _vector(v):
    """A direction in words, normalised with its first non-zero component positive."""
    v = np.where(np.abs(v) < 1e-9 * np.abs(v).max(), 0.0, v / np.linalg.norm(v))
    v = v * np.sign(v[np.flatnonzero(v)[0]]) + 0.0                          # no -0
    return "(" + ", ".join(f"{a:.3g}" for a in v) + ")"


def _free_motions(x, modes, held, length):
    """The rigid motions that a cluster's held DOFs leave free (none: it is held), in words; a
    2D rotation with its centre (x in units of `length`, the centre in case units). Combinations that move no point (a 3D line's spin about its own
    axis) are not motions."""
    dim = x.shape[1]
    null = _null_space(modes[held], modes.shape[1])
    if null.shape[1] == 0:
        return []
    _, s, vt = np.linalg.svd(modes @ null, full_matrices=False)
    moving = null @ vt[s > 1e-9 * max(1.0, np.abs(modes).max())].T
    centre = x.mean(0)
    out = []
    for v in moving.T:
        t, w = v[:dim], v[dim:]
        if np.abs(w).max() > 1e-6 * np.abs(v).max():
            if dim == 2:
                c = (centre + np.array([-t[1], t[0]]) / w[0]) * length
                out.append(f"rotation about z around ({c[0]:.4g}, {c[1]:.4g})")
            else:
                out.append(f"rotation about axis {_vector(w)}")
        else:
            out.append(f"translation along {_vector(t)}")
    return out


def unheld_clusters(model, held):
    """[(members, held DOF count, free rigid motions)] of bonded clusters that `held` (n, dim)
    does not hold against every rigid-body motion."""
    n = model.n
    adj = sp.coo_matrix((np.ones(len(model.bonds)), (model.bonds[:, 0], model.bonds[:, 1])),
                        shape=(n, n))
    ncomp, labels = connected_components(adj, directed=False)
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(ncomp + 1))
    out = []
    for c in range(ncomp):
        members = order[bounds[c]:bounds[c + 1]]
        x = model.positions[members] / model.length_scale
        h = held[members].ravel()
        motions = _free_motions(x, rigid_body_modes(x), h, model.length_scale)
        if motions:
            out.append((members, int(h.sum()), motions))
    return out


def check_supported(model, engine):
    """MechanismError (the same message from every engine) if a static simulation of `model`
    leaves a bonded cluster free to move as a rigid body."""
    for s in model.simulations:
        if s.type != "static":
            continue
        bad = unheld_clusters(model, model.supported | s.imposed)
        if not bad:
            continue
        parts = []
        for members, n_held, motions in bad:
            ids = (members[:10] + 1).tolist()
            kind = "floating" if n_held == 0 else "under-supported"
            parts.append(f"{kind} cluster of {len(members)} particle(s) (ids {ids}"
                         f"{'...' if len(members) > 10 else ''}) with {n_held} held DOF(s), "
                         f"free to move by {', '.join(motions)}")
        raise MechanismError(engine, f"case '{model.name}', simulation '{s.name}': parts can "
                             "move as rigid bodies: " + "; ".join(parts),
                             "connect them (interaction.bond_cutoff, geometry) or add supports "
                             "or imposed displacements that hold these motions")
