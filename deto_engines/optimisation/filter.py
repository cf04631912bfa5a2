"""Distance-weighted sensitivity filter (Eq. 3.10), weights built once as a sparse matrix."""
import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from ..common.errors import CaseError

MAX_PAIRS = 25_000_000     # filter neighbour pairs (~1.5 GB of arrays while they are built)
BYTES_PER_PAIR = 64


class SensitivityFilter:
    """dc_hat_i = sum_k W_ik chi_k dc_k / (chi_i sum_k W_ik), W_ik = max(1 - r_ik / r_min, 0).

    The neighbourhood includes i itself and, with several materials (groups), only particles
    of i's material; r_min <= 0 (or no neighbour closer than r_min) leaves sensitivities
    unchanged.
    """

    def __init__(self, positions, radius, groups=None, source=None):
        n = len(positions)
        self.radius = radius
        if radius and radius > 0:
            tree = cKDTree(positions)
            _check_size(tree, positions, radius, source)
            pairs = tree.query_pairs(radius, output_type="ndarray")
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


def _check_size(tree, positions, radius, source):
    """Refuse a radius whose neighbour list would not fit in memory, estimated from the
    neighbours of up to 200 particles spread over the model, before it is built."""
    n = len(positions)
    sample = positions[np.linspace(0, n - 1, min(n, 200)).astype(int)]
    pairs = n * (tree.query_ball_point(sample, radius, return_length=True).mean() - 1) / 2
    if pairs > MAX_PAIRS:
        raise CaseError(source, "filter.radius", f"a radius with at most {MAX_PAIRS:,} "
                        f"neighbour pairs; this one gives about {pairs:.3g} "
                        f"(~{pairs * BYTES_PER_PAIR / 2 ** 30:.1f} GiB)", radius)
