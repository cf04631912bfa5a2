"""The tangent stiffness of a bond network and its factorisation, shared by the reference
engine's Newton-Raphson and the Newton corrector that drives DEM engines' forces to zero.

Geometrically exact: each bond contributes k g''(s) n n^T along its deformed direction and the
geometric stiffness k g'(s) / r (I - n n^T) across it.
"""
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from .errors import ConvergenceError, MechanismError
from .mechanics import bond_geometry

PARDISO_FROM = 30_000     # free DOFs from which PARDISO (when installed) factorises


class Tangent:
    """Assembles K(u) on the free DOFs of one support pattern; the sparsity pattern of the
    2 dim x 2 dim bond blocks is built once per model."""

    def __init__(self, model):
        self.model = model
        dim, b = model.dim, model.bonds
        dofs = (b[:, :, None] * dim + np.arange(dim)).reshape(len(b), 2 * dim)
        self._rows = np.repeat(dofs, 2 * dim, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 2 * dim)).ravel()

    @staticmethod
    def free_map(fixed):
        """Index of each DOF among the free ones (-1 where fixed), fixed a flat bool array."""
        m = np.full(fixed.size, -1)
        m[~fixed] = np.arange((~fixed).sum())
        return m

    def matrix(self, k, u, free_map):
        model, dim = self.model, self.model.dim
        n_free = int((free_map >= 0).sum())
        _, r, n, s = bond_geometry(model, u)
        pot = model.potential
        kn = k * pot.stiffness(s)
        kt = k * pot.force(s) / r
        nn = n[:, :, None] * n[:, None, :]
        kb = kn[:, None, None] * nn + kt[:, None, None] * (np.eye(dim) - nn)
        block = np.concatenate([np.concatenate([kb, -kb], axis=2),
                                np.concatenate([-kb, kb], axis=2)], axis=1)
        rows, cols = free_map[self._rows], free_map[self._cols]
        keep = (rows >= 0) & (cols >= 0)
        return sp.csc_matrix((block.ravel()[keep], (rows[keep], cols[keep])),
                             shape=(n_free, n_free))


def factorise(K, engine, sim_name, model, linear_solver="auto"):
    """A factorisation of K with .solve(b); MechanismError where K is singular."""
    try:
        if _use_pardiso(K, engine, linear_solver):
            return _Pardiso(K)
        return splu(K, permc_spec="MMD_AT_PLUS_A")
    except RuntimeError as e:
        weak = np.flatnonzero(np.bincount(model.bonds.ravel(), minlength=model.n) < model.dim) + 1
        raise MechanismError(
            engine, f"simulation '{sim_name}': the stiffness matrix is singular ({e}); the "
            "structure is a mechanism" + (f" (particles with fewer than {model.dim} "
                                          f"bonds: ids {weak[:10].tolist()})" if len(weak) else ""),
            "add supports against rigid-body motion or remove loosely bonded particles") from None


def _use_pardiso(K, engine, choice):
    if choice == "superlu":
        return False
    try:
        import pypardiso  # noqa: F401  (optional: MKL PARDISO, nested-dissection ordering)
    except ImportError:
        if choice == "pardiso":
            raise ConvergenceError(engine, "linear_solver 'pardiso' asked for but pypardiso "
                                   "is not installed", "pip install 'deto-engines[fast]'")
        return False
    return choice == "pardiso" or K.shape[0] >= PARDISO_FROM


class _Pardiso:
    """SuperLU's fill explodes on 3D lattices, PARDISO's not."""

    def __init__(self, K):
        import pypardiso
        self.K = K.tocsr()
        self.solver = pypardiso.PyPardisoSolver()
        self.solver.set_matrix_type(11)
        self.solver.factorize(self.K)

    def solve(self, b):
        return self.solver.solve(self.K, b)
