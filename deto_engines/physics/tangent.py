"""The tangent stiffness of a bond network and the solves with it, shared by the static
solver (equilibrium.py) of every engine.

Geometrically exact: each bond contributes k g''(s) n n^T along its deformed direction and the
geometric stiffness k g'(s) / r (I - n n^T) across it. The sparse pattern of a support pattern
is found once; each assembly then only sums the bond blocks into it.

Solvers: SuperLU (2D, small 3D), PARDISO when asked for, and for 3D tangents from
ITERATIVE_FROM free DOFs conjugate gradients preconditioned by smoothed-aggregation AMG, whose
memory grows like the matrix's (a direct factor of an 84k-particle HCP lattice took 24 GB).
"""
import warnings

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import lobpcg, splu, spsolve_triangular

from ..common.errors import ConvergenceError, MechanismError
from .mechanics import bond_geometry

ITERATIVE_FROM = 30_000   # free DOFs from which 3D tangents are solved by AMG-CG (auto)
AMG_TOLERANCE = 1e-3      # relative residual of an iterative solve unless the caller asks for
                          # another (an inexact Newton step)
AMG_MAX_ITERATIONS = 2000


class LinearSolveFailed(ConvergenceError):
    """An iterative tangent solve stopped short (an indefinite tangent, e.g. at a warm start
    far from the new design's equilibrium, or too many iterations): the Newton attempt that
    asked for it fails, and the next attempt (from rest, more load steps) runs."""


def forcing(wanted, now):
    """The relative residual to ask of the next iterative solve when the linear solve, not
    the nonlinearity, limits a Newton step: what brings the quantity at `now` to a tenth of
    `wanted`, a tenth of itself (a check) once it is there, never below 1e-10 (round-off)."""
    return float(np.clip(0.1 * wanted / max(now, np.finfo(float).tiny), 1e-10, 0.1))


class Tangent:
    """Assembles K(u) on the free DOFs of a support pattern."""

    def __init__(self, model):
        self.model = model
        dim, b = model.dim, model.bonds
        dofs = (b[:, :, None] * dim + np.arange(dim)).reshape(len(b), 2 * dim)
        self._rows = np.repeat(dofs, 2 * dim, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 2 * dim)).ravel()
        self._patterns, self._solvers = {}, {}

    def solver(self, engine, sim_name, linear_solver, free_map):
        """The TangentSolver of one simulation, made once (its linear-solver choice with it)."""
        if sim_name not in self._solvers:
            self._solvers[sim_name] = TangentSolver(engine, sim_name, self.model, linear_solver,
                                                    free_map)
        return self._solvers[sim_name]

    @staticmethod
    def free_map(fixed):
        """Index of each DOF among the free ones (-1 where fixed), fixed a flat bool array."""
        m = np.full(fixed.size, -1)
        m[~fixed] = np.arange((~fixed).sum())
        return m

    def _pattern(self, free_map):
        """(kept block entries, their slot in the CSC data, indptr, indices, n_free)."""
        key = free_map.tobytes()
        if key not in self._patterns:
            n_free = int((free_map >= 0).sum())
            rows, cols = free_map[self._rows], free_map[self._cols]
            keep = np.flatnonzero((rows >= 0) & (cols >= 0))
            # column-major keys: sorted unique keys are the CSC order
            flat, slot = np.unique(cols[keep].astype(np.int64) * n_free + rows[keep],
                                   return_inverse=True)
            indptr = np.searchsorted(flat // n_free, np.arange(n_free + 1))
            if len(self._patterns) >= 4:            # a case has a few support patterns
                self._patterns.pop(next(iter(self._patterns)))
            self._patterns[key] = (keep, slot.ravel(), indptr,
                                   (flat % n_free).astype(np.int32), n_free)
        return self._patterns[key]

    def _bond_blocks(self, k, u):
        """Each bond's (dim, dim) stiffness block at displacements u."""
        _, r, n, s = bond_geometry(self.model, u)
        pot = self.model.bond_law(k)
        kn = k * pot.stiffness(s)
        kt = k * pot.force(s) / r
        nn = n[:, :, None] * n[:, None, :]
        return kn[:, None, None] * nn + kt[:, None, None] * (np.eye(self.model.dim) - nn)

    def apply(self, k, u, v):
        """K(u) v over all DOFs, (n, dim), without assembling K: how the internal forces
        change to first order when the particles move by v."""
        b = self.model.bonds
        t = np.einsum("bij,bj->bi", self._bond_blocks(k, u), v[b[:, 0]] - v[b[:, 1]])
        out = np.zeros_like(v)
        np.add.at(out, b[:, 0], t)
        np.add.at(out, b[:, 1], -t)
        return out

    def matrix(self, k, u, free_map):
        kb = self._bond_blocks(k, u)
        block = np.concatenate([np.concatenate([kb, -kb], axis=2),
                                np.concatenate([-kb, kb], axis=2)], axis=1)
        keep, slot, indptr, indices, n_free = self._pattern(free_map)
        data = np.bincount(slot, block.ravel()[keep], minlength=len(indices))
        return sp.csc_matrix((data, indices, indptr), shape=(n_free, n_free))


def predict(tangent, solver, k, u, imposed, fixed, free_map):
    """Moves the fixed DOFs of u (n, dim) to `imposed` and the free ones, in place, by the
    tangent's first-order response to that move: the predictor of path following. Without
    it a load step starts where only the imposed particles moved: the bonds at them take the
    whole increment, a Weak-law lattice saturates there and Newton crawls (the doubly fixed
    beam's uniform Weak-T design: a first load step of 8 failed after 60 Newton iterations,
    32 steps took 514, 155 s; with the predictor 8 steps take 50, 5.6 s, to the same energy),
    or a geometrically exact lattice lands on another equilibrium (the same beam under the
    linear law from rest in one step: 8.56 J instead of the loading path's 0.0488 J; one
    predicted step reaches 0.0488 J). `solver` is a TangentSolver."""
    delta = np.zeros_like(u)
    delta.ravel()[fixed] = imposed.ravel()[fixed] - u.ravel()[fixed]
    if np.any(delta):
        free = ~fixed
        try:
            du = -solver.factor(tangent.matrix(k, u, free_map)).solve(
                tangent.apply(k, u, delta).ravel()[free], AMG_TOLERANCE)
        except LinearSolveFailed:
            du = None                                   # no prediction: Newton starts here
        # capped like a Newton step: a near-void cluster's linear response can be huge
        cap = max(tangent.model.length_scale, 2.0 * np.abs(imposed).max())
        if du is not None and np.all(np.isfinite(du)):
            u.ravel()[free] += du * min(1.0, cap / max(np.abs(du).max(), np.finfo(float).tiny))
    u.ravel()[fixed] = imposed.ravel()[fixed]


def stability(tangent, k, u, free_map):
    """The stability certificate of the equilibrium u: 'saddle' where the tangent on the free
    DOFs has a negative eigenvalue (plain Newton converges to any equilibrium: a Weak-law
    block pressed past saturation reached one along 16 predicted load steps, measured),
    'positive definite' where it has none, 'linear range' where no check is needed.

    Checked where a load-carrying bond has softened below half its rest stiffness or a
    compressed one's geometric stiffness exceeds 1 % of its axial one; elsewhere each bond
    block is positive definite to within that ('linear range': global buckling of slender
    members at smaller strains is not screened; 'unchecked' where a large 3D tangent's check
    does not converge). The count comes from Sylvester's law of
    inertia: a symmetric LU without pivoting of the Jacobi-scaled tangent has as many negative
    pivots as the tangent has negative eigenvalues (0.3 s on the 109 x 45 pinned beam;
    shift-invert Lanczos took 55 s there). 3D tangents large enough for AMG-CG, whose factor
    would not fit in memory, are judged by their lowest eigenvalue (LOBPCG preconditioned by
    the same aggregation AMG)."""
    carries, kn, kt = _bond_stiffnesses(tangent.model, k, u)
    if not np.any(carries & ((kn < 0.5) | (-kt > 1e-2 * np.abs(kn)))):
        return "linear range"
    if _large_3d(tangent.model, free_map):
        return _lowest_eigenvalues_verdict(tangent, k, u, free_map)
    return "saddle" if _negative_pivot(tangent, k, u, free_map) is not None \
        else "positive definite"


def _large_3d(model, free_map):
    return model.dim == 3 and int((free_map >= 0).sum()) >= ITERATIVE_FROM


def _lowest_eigenvalues_verdict(tangent, k, u, free_map, vectors=6):
    """'saddle', 'positive definite' or 'unchecked' from the lowest eigenpairs of the
    Jacobi-scaled tangent by LOBPCG, preconditioned by the aggregation AMG of the tangent
    solves: a Ritz vector of negative curvature in the tangent's own units (below -1e-9 of its
    largest diagonal entry, the threshold of the inertia count) is a saddle; converged Ritz
    values all positive are a positive definite tangent; no convergence proves nothing."""
    K = tangent.matrix(k, u, free_map)
    try:
        amg = TangentSolver("", "the stability check", tangent.model, "amg",
                            free_map).factor(K)
    except MechanismError:
        return "unchecked"
    x = np.random.default_rng(0).standard_normal((K.shape[0], vectors))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        values, y, residuals = lobpcg(amg.S, x, M=amg.ml.aspreconditioner(), largest=False,
                                      tol=1e-5, maxiter=100, retResidualNormsHistory=True)
    v = amg.scale[:, None] * y
    curvature = np.einsum("ij,ij->j", v, K @ v) / np.einsum("ij,ij->j", v, v)
    if np.any(curvature < -1e-9 * np.abs(K.diagonal()).max()):
        return "saddle"
    converged = np.asarray(residuals[-1]) <= 1e-5 * np.maximum(np.abs(values), 1.0)
    return "positive definite" if np.all(converged) else "unchecked"


def descent_direction(tangent, k, u, free_map):
    """A direction of negative curvature at the saddle u, on the free DOFs (v^T K v < 0,
    |v|_inf = 1), or None where the inertia count finds none. From the symmetric factor
    P D K D P^T = L diag(p) L^T of the Jacobi-scaled tangent (D) behind the inertia count:
    for its most negative pivot p_j, w = L^-T e_j has w^T L diag(p) L^T w = p_j < 0, and
    v = D P^T w (P the factor's ordering). What a DEM run's noise does at a bifurcation (a
    symmetric Weak-law design pressed past saturation, whose stable equilibria are its
    asymmetric shear bands), a step along v does on purpose; its sign is fixed (largest
    entry positive) so runs repeat."""
    found = None if _large_3d(tangent.model, free_map) else \
        _negative_pivot(tangent, k, u, free_map)
    if found is None:
        return None
    lu, d, j = found
    e = np.zeros(lu.shape[0])
    e[j] = 1.0
    w = spsolve_triangular(lu.L.T.tocsr(), e, lower=False, unit_diagonal=True)
    v = w[lu.perm_c] * d        # the factor's row perm_c[i] is DOF i
    v /= v[np.argmax(np.abs(v))]
    return v


def saturated(model, k, u):
    """Whether a load-carrying bond at u has softened below half its stiffness at rest (a
    saturating law past its knee): from there a lattice has several equilibria (shear bands
    and metastable ones), and which one a solve reaches depends on its path."""
    carries, kn, _ = _bond_stiffnesses(model, k, u)
    return bool(np.any(carries & (kn < 0.5)))


def _bond_stiffnesses(model, k, u):
    """(load-carrying bonds, axial stiffness over k, geometric stiffness over k) at u; every
    law's axial stiffness at rest is 1, and void bonds (below 1e-6 of the stiffest) do not
    decide a structure's stability."""
    _, r, _, s = bond_geometry(model, u)
    pot = model.bond_law(k)
    return k >= 1e-6 * k.max(), pot.stiffness(s), pot.force(s) / r


def _negative_pivot(tangent, k, u, free_map):
    """(factor, Jacobi scaling, index of its most negative pivot) where the tangent at u has a
    negative eigenvalue, else None."""
    K = tangent.matrix(k, u, free_map)
    d = _jacobi(K)
    try:
        lu = splu((sp.diags(d) @ K @ sp.diags(d)).tocsc(), permc_spec="MMD_AT_PLUS_A",
                  diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    except RuntimeError:        # a zero pivot: singular, which Newton's own solves report
        return None
    if not np.array_equal(lu.perm_r, lu.perm_c):     # pivoted after all: no inertia
        return None
    # a pivot in the tangent's own units is the scaled one times its DOF's diagonal: void
    # clusters in compression (bonds 1e-12 k0) have negative pivots too, far below this
    diagonal = np.empty(K.shape[0])
    diagonal[lu.perm_c] = np.abs(K.diagonal())
    pivots = lu.U.diagonal() * diagonal
    j = int(np.argmin(pivots))
    return (lu, d, j) if pivots[j] < -1e-9 * diagonal.max() else None


class TangentSolver:
    """Solves with the tangents of one simulation: SuperLU, PARDISO, or AMG-CG (a hierarchy
    per design: the hierarchy of a design two optimisation iterations earlier needed 2.5 times
    the CG iterations on the 3D cantilever, measured)."""

    def __init__(self, engine, sim_name, model, linear_solver, free_map):
        self.engine, self.sim_name, self.model = engine, sim_name, model
        self.free_map = free_map
        self.choice = linear_solver
        if linear_solver == "auto" and int((free_map >= 0).sum()) >= ITERATIVE_FROM:
            self.choice = "amg" if model.dim == 3 else ("pardiso" if _has_pardiso() else
                                                       "superlu")
        if self.choice == "pardiso" and not _has_pardiso():
            raise ConvergenceError(engine, "linear_solver 'pardiso' asked for but pypardiso is "
                                   "not installed", "pip install 'deto-engines[fast]'")

    def factor(self, K):
        """An object with .solve(b, tol=None) for K (tol: the relative residual an iterative
        solve stops at, default AMG_TOLERANCE; direct solves are exact); MechanismError where
        K is singular."""
        try:
            if self.choice == "amg":
                return _AmgCg(K, self)
            if self.choice == "pardiso":
                return _Pardiso(K)
            return _SuperLU(K)
        except RuntimeError as e:
            model = self.model
            weak = np.flatnonzero(np.bincount(model.bonds.ravel(), minlength=model.n)
                                  < model.dim) + 1
            raise MechanismError(
                self.engine, f"simulation '{self.sim_name}': the stiffness matrix is singular "
                f"({e}); the structure is a mechanism" +
                (f" (particles with fewer than {model.dim} bonds: ids {weak[:10].tolist()})"
                 if len(weak) else ""),
                "add supports against rigid-body motion or remove loosely bonded particles"
            ) from None


def _has_pardiso():
    try:
        import pypardiso  # noqa: F401  (optional: MKL PARDISO, nested-dissection ordering)
    except ImportError:
        return False
    return True


class _SuperLU:
    def __init__(self, K):
        self.lu = splu(K, permc_spec="MMD_AT_PLUS_A")

    def solve(self, b, tol=None):
        return self.lu.solve(b)


class _Pardiso:
    """MKL PARDISO through pypardiso. Its factor lives in MKL's memory, not Python's: it is
    released when the solver is dropped (measured: without, each factorisation of a 40k-DOF
    2D tangent kept 33 MB, so a long run or a static solver's ladder ran out of memory)."""

    def __init__(self, K):
        import pypardiso
        self.K = K.tocsr()
        self.solver = pypardiso.PyPardisoSolver()
        self.solver.set_matrix_type(11)
        self.solver.factorize(self.K)

    def solve(self, b, tol=None):
        return self.solver.solve(self.K, b)

    def __del__(self):
        solver = getattr(self, "solver", None)
        if solver is not None:
            try:
                solver.free_memory(everything=True)
            except ImportError:     # at interpreter exit scipy may be gone: MKL frees it all
                pass


def _jacobi(K):
    """1 / sqrt|diag K|: the scaling that makes the diagonal one (compressed bonds' geometric
    terms can make an entry negative)."""
    d = np.sqrt(np.abs(K.diagonal()))
    if not np.all(d > 0):
        raise RuntimeError("a free DOF without stiffness")
    return 1.0 / d


class _AmgCg:
    """CG on the Jacobi-scaled tangent, preconditioned by aggregation AMG (pyamg) with the
    rigid-body modes on the free DOFs as near-nullspace, so that a 1e12 stiffness contrast
    between solid and void does not set the pace. Each solve reaches `tol` relative to its
    right-hand side: an inexact Newton step, whose error the next Newton iteration removes
    (the Newton loops judge the true residual).

    The aggregates' prolongator is not smoothed, and one forward Gauss-Seidel sweep before
    and one backward after make the cycle symmetric: on the 83,825-particle cantilever
    (a design of iteration 28) that hierarchy takes 1.7 s to build against 7-8 s smoothed,
    and 12-13 s to 1e-6 against 12-14 s, so a new hierarchy for every design costs little.
    The coarsest level is factorised (SuperLU): its pseudo-inverse took 4 s."""

    def __init__(self, K, owner):
        import pyamg
        from .supports import rigid_body_modes
        self.owner = owner
        self.scale = _jacobi(K)
        self.S = (sp.diags(self.scale) @ K @ sp.diags(self.scale)).tocsr()
        model = owner.model
        modes = rigid_body_modes(model.positions / model.length_scale)
        B = modes[np.flatnonzero(owner.free_map >= 0)] / self.scale[:, None]
        self.ml = pyamg.smoothed_aggregation_solver(
            self.S, B=B, strength=("symmetric", {"theta": 0.0}), max_coarse=500,
            smooth=None, coarse_solver="splu",
            presmoother=("block_gauss_seidel", {"sweep": "forward"}),
            postsmoother=("block_gauss_seidel", {"sweep": "backward"}))

    def with_matrix(self, K):
        """This hierarchy as the preconditioner of CG on another tangent K (a later Newton
        iterate's): Newton's own steps again, without building a hierarchy."""
        other = object.__new__(_AmgCg)
        other.owner, other.scale, other.ml = self.owner, self.scale, self.ml
        other.S = (sp.diags(self.scale) @ K @ sp.diags(self.scale)).tocsr()
        return other

    def solve(self, b, tol=None):
        import pyamg
        tol = AMG_TOLERANCE if tol is None else tol
        rhs, residuals = self.scale * b, []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if self.S is self.ml.levels[0].A:
                y = self.ml.solve(rhs, tol=tol, accel="cg", maxiter=AMG_MAX_ITERATIONS,
                                  residuals=residuals)
            else:
                y, _ = pyamg.krylov.cg(self.S, rhs, M=self.ml.aspreconditioner(), tol=tol,
                                       maxiter=AMG_MAX_ITERATIONS, residuals=residuals)
        indefinite = any("ndefinite" in str(w.message) for w in caught)
        if indefinite or residuals[-1] > 10 * tol * residuals[0]:
            # CG cannot solve an indefinite tangent (compressed, buckling members; a warm
            # start far from this design's equilibrium): this Newton attempt fails
            raise LinearSolveFailed(
                self.owner.engine, f"simulation '{self.owner.sim_name}': AMG-preconditioned CG "
                + ("found the tangent indefinite" if indefinite else "stalled")
                + f" at a relative residual of {residuals[-1] / residuals[0]:.1e} (asked "
                f"{tol:.0e}) after {len(residuals) - 1} iterations",
                "engine option linear_solver: pardiso or superlu (direct, more memory)")
        return self.scale * y
