"""Does a design carry its load to a support? A bound that needs no solve.

For any set A of particles with no fixed DOF, equilibrium of A says that the forces of the
bonds leaving A sum to minus the external load on A, so the sum of their magnitudes is at
least |F_A|. Every bond law here is monotone (g'' >= 0), so a bond b whose strain stays
within e carries at most k_b max(|g'(e r0_b)|, |g'(-e r0_b)|). Where those capacities,
summed over the bonds leaving A, fall short of |F_A|, every equilibrium strains some bond
beyond e: the design has cut its load path (a 0-1 design thresholded from a grey one, a
solid island held by void bonds). The static solver refuses such a design at once instead of
spending its whole ladder of load steps on it.

The sets A tried are the connected parts of the design when bonds weaker than a fraction
(0.1, 1e-3, ... 1e-11) of the stiffest are dropped: where solid and void differ by orders of
magnitude, one of them is the solid island. The check is a sufficient condition only: a
design it passes may still fail to reach equilibrium, and the ladder then decides.
"""
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

LEVELS = 10.0 ** -np.arange(1, 13, 2)     # bonds kept: k >= level * max k
STRAIN = 1.0                              # the bound's strain: a bond at twice its length


def unreachable_load(model, sim, k, strain=STRAIN):
    """(|F_A|, capacity, particles in A) of the worst set A whose load the bonds leaving it
    cannot carry within `strain`, or None where every set tried can carry its load (and
    where a stiffness is not finite: the static solver refuses that design itself)."""
    bonds, n = model.bonds, model.n
    if len(bonds) == 0 or not np.any(sim.force) or not np.all(np.isfinite(k)):
        return None
    anchored_particle = (model.supported | sim.imposed).any(axis=1)
    law = model.bond_law(k)
    reach = strain * model.rest_length
    capacity = k * np.maximum(np.abs(law.force(reach)), np.abs(law.force(-reach)))
    worst, k_max = None, k.max()
    for level in LEVELS:
        strong = k >= level * k_max
        graph = sp.coo_matrix((np.ones(int(strong.sum())), (bonds[strong, 0],
                                                             bonds[strong, 1])), shape=(n, n))
        parts, label = connected_components(graph, directed=False)
        anchored = np.bincount(label, anchored_particle, parts) > 0
        load = np.linalg.norm(np.stack([np.bincount(label, sim.force[:, d], parts)
                                        for d in range(model.dim)], axis=1), axis=1)
        cut = label[bonds[:, 0]] != label[bonds[:, 1]]
        carried = np.bincount(label[bonds[cut, 0]], capacity[cut], parts) + \
            np.bincount(label[bonds[cut, 1]], capacity[cut], parts)
        short = np.flatnonzero(~anchored & (carried < load))
        if len(short):
            a = short[np.argmax(load[short] - carried[short])]
            if worst is None or load[a] - carried[a] > worst[0] - worst[1]:
                worst = (float(load[a]), float(carried[a]), np.flatnonzero(label == a))
    return worst
