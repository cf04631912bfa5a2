"""Distance-weighted sensitivity filter (Eq. 3.10), weights built once as a sparse matrix."""
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree


class SensitivityFilter:
    """dc_hat_i = sum_k W_ik chi_k dc_k / (chi_i sum_k W_ik), W_ik = max(1 - r_ik / r_min, 0).

    The neighbourhood includes i itself and, with several materials (groups), only particles
    of i's material; r_min <= 0 (or no neighbour closer than r_min) leaves sensitivities
    unchanged.
    """

    def __init__(self, positions, radius, groups=None):
        n = len(positions)
        self.radius = radius
        if radius and radius > 0:
            pairs = cKDTree(positions).query_pairs(radius, output_type="ndarray")
            if groups is not None:       # several materials: each is filtered on its own
                pairs = pairs[groups[pairs[:, 0]] == groups[pairs[:, 1]]]
            dist = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
            w = np.maximum(1.0 - dist / radius, 0.0)
            rows = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(n)])
            cols = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(n)])
            vals = np.concatenate([w, w, np.ones(n)])
            self.weights = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
        else:
            self.weights = sp.identity(n, format="csr")
        self.row_sums = np.asarray(self.weights.sum(axis=1)).ravel()

    def __call__(self, chi, dc):
        return (self.weights @ (chi * dc)) / (chi * self.row_sums)
