"""Local volume limits (DETO_3D's `local_avgchi`; Wu, Aage, Westermann and Sigmund 2018,
"Infill optimization for additive manufacturing"): the mean chi of a material's particles within
a radius of each of them stays at most alpha, so the material spreads as an infill instead of
gathering into solid members.

The many local limits are aggregated into one constraint MMA holds,
    G = c (mean_i (xbar_i / alpha)^P)^(1/P) - 1 <= 0,    xbar = A chi,
with A the row-normalised neighbourhood (uniform weights, the particle itself included),
P = 16 as Wu et al., and c the ratio of the largest xbar_i / alpha to the p-mean (Le et al.
2010's adaptive normalisation, held constant in the gradient), damped as theirs: c_k =
(ratio_k + c_{k-1}) / 2, so that G tracks the true largest local excess while its gradient is
the smooth p-mean's. Without c the p-mean lies far below the maximum (measured: 0.02 over the
limit while the largest local mean was 30 % over) and the limit hardly binds; undamped, the jumps
of the arg-max kept the two-material case oscillating (J 0.0391 -> 0.0385 -> 0.0370 over its last
40 iterations, 3 % over the limit at the end; damped: J decreasing, the limit held to 1e-4).
`scale` is the state carried between iterations (checkpointed by the optimiser).
"""
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

POWER = 16


class LocalVolume:
    def __init__(self, positions, mask, radius, limit, power=POWER):
        self.index = np.flatnonzero(mask)
        self.limit, self.power, self.n = limit, power, len(positions)
        self.scale = None
        k = len(self.index)
        pairs = cKDTree(positions[self.index]).query_pairs(radius, output_type="ndarray")
        rows = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(k)])
        cols = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(k)])
        A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(k, k))
        self.A = sp.diags(1.0 / np.asarray(A.sum(axis=1)).ravel()) @ A

    def local_means(self, chi):
        return self.A @ np.asarray(chi)[self.index]

    def largest(self, chi):
        """Largest local mean chi over the limit (1: at the limit)."""
        return float(self.local_means(chi).max() / self.limit)

    def constraint(self, chi):
        """(G, dG/dchi over all particles, zero outside the material); updates `scale`."""
        r = self.local_means(chi) / self.limit
        P = self.power
        m = np.mean(r ** P)
        ratio = r.max() / m ** (1.0 / P)
        self.scale = ratio if self.scale is None else 0.5 * (ratio + self.scale)
        dr = self.scale * m ** (1.0 / P - 1.0) * r ** (P - 1) / (len(r) * self.limit)
        grad = np.zeros(self.n)
        grad[self.index] = self.A.T @ dr
        return self.scale * m ** (1.0 / P) - 1.0, grad
