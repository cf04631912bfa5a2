"""Geometrically nonlinear static equilibrium of a bond network by Newton-Raphson.

The oracle the DEM engines are checked against, and the fast path for static lattice cases:
forces in the deformed configuration, sparse direct solves (SuperLU) of the tangent, a line
search on the total potential energy, the factorisation reused while it still contracts, load
stepping when a full step fails, and warm starts from the previous design's equilibrium.
"""
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

from deto_engines.engine import Capabilities, Engine, SimulationResult
from deto_engines.errors import ConvergenceError, MechanismError
from deto_engines.mechanics import bond_geometry, internal_force
from deto_engines.potentials import POTENTIALS


class ReferenceEngine(Engine):
    name = "reference"
    capabilities = Capabilities(simulation_types=frozenset({"static"}),
                                potentials=frozenset(POTENTIALS),
                                load_kinds=frozenset({"force", "displacement"}),
                                chi_maps=frozenset({"continuous", "levels"}))
    default_options = {
        "force_tolerance": 1e-10,     # |R|_inf / force scale on free DOFs
        "step_tolerance": 1e-10,      # |du|_inf / |u|_inf of the last Newton correction
        "max_iterations": 60,         # Newton iterations per load step
        "max_load_steps": 256,
        "min_load_steps": 1,          # load steps from the undeformed state when not warm
                                      # starting: > 1 follows the loading path (bistable cases)
        "warm_start": True,
        "linear_solver": "auto",      # auto (PARDISO above 30k DOFs when installed) | superlu | pardiso
    }

    @classmethod
    def availability(cls):
        import scipy
        return True, f"scipy {scipy.__version__}", ""

    def _build(self, model):
        dim, b = model.dim, model.bonds
        # DOF pattern of the 2dim x 2dim bond blocks, built once.
        dofs = (b[:, :, None] * dim + np.arange(dim)).reshape(len(b), 2 * dim)
        self._rows = np.repeat(dofs, 2 * dim, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 2 * dim)).ravel()
        self._warm = {}
        self._check_supported(model)

    def _check_supported(self, model):
        """Each bonded cluster needs supports against every rigid-body motion."""
        adj = sp.coo_matrix((np.ones(len(model.bonds)), (model.bonds[:, 0], model.bonds[:, 1])),
                            shape=(model.n, model.n))
        ncomp, labels = connected_components(adj, directed=False)
        need = model.dim * (model.dim + 1) // 2
        for s in model.simulations:
            held = model.supported | s.imposed
            bad = []
            for c in range(ncomp):
                members = np.flatnonzero(labels == c)
                h = held[members]
                if h.sum() < need or not h.any(axis=0).all():
                    free_axes = [a for a, ok in zip("xyz", h.any(axis=0)) if not ok]
                    bad.append(f"{'floating' if not h.any() else 'under-supported'} cluster of "
                               f"{len(members)} particle(s) (ids {(members[:10] + 1).tolist()}"
                               f"{'...' if len(members) > 10 else ''}): {h.sum()} held DOFs, "
                               f"need {need}" + (f", nothing holds it along {free_axes}"
                                                 if free_axes else ""))
            if bad:
                raise MechanismError(self.name, f"simulation '{s.name}': parts can move as rigid "
                                     "bodies: " + "; ".join(sorted(bad)),
                                     "connect them (bond_cutoff, geometry) or add supports")

    # ---------------------------------------------------------------------------------------
    def _tangent(self, k, u, free_map, n_free):
        model, dim = self.model, self.model.dim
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

    def _factor(self, K, sim):
        try:
            return self._pardiso(K) if self._use_pardiso(K) else splu(K, permc_spec="MMD_AT_PLUS_A")
        except RuntimeError as e:
            weak = np.flatnonzero(np.bincount(self.model.bonds.ravel(), minlength=self.model.n)
                                  < self.model.dim) + 1
            raise MechanismError(
                self.name, f"simulation '{sim.name}': the stiffness matrix is singular ({e}); the "
                "structure is a mechanism" + (f" (particles with fewer than {self.model.dim} "
                                              f"bonds: ids {weak[:10].tolist()})" if len(weak) else ""),
                "add supports against rigid-body motion or remove loosely bonded particles") from None

    def _use_pardiso(self, K):
        choice = self.options["linear_solver"]
        if choice == "superlu":
            return False
        try:
            import pypardiso  # noqa: F401  (optional: MKL PARDISO, nested-dissection ordering)
        except ImportError:
            if choice == "pardiso":
                raise ConvergenceError(self.name, "linear_solver 'pardiso' asked for but pypardiso "
                                       "is not installed", "pip install 'deto-engines[fast]'")
            return False
        return choice == "pardiso" or K.shape[0] >= 30_000

    @staticmethod
    def _pardiso(K):
        """A factorisation with .solve(b): SuperLU's fill explodes on 3D lattices, PARDISO's not."""
        import pypardiso
        K = K.tocsr()
        solver = pypardiso.PyPardisoSolver()
        solver.set_matrix_type(11)
        solver.factorize(K)

        class Factor:
            def solve(self, b):
                return solver.solve(K, b)
        return Factor()

    def _run(self, sim, chi):
        model, opt = self.model, self.options
        t0 = time.perf_counter()
        k = model.bond_stiffness(chi)
        fixed = (model.supported | sim.imposed).ravel()
        free_map = np.full(fixed.size, -1)
        free_map[~fixed] = np.arange((~fixed).sum())
        target = np.where(sim.imposed, sim.displacement, 0.0)

        start = self._warm.get(sim.name) if opt["warm_start"] else None
        attempts = [(start, 1)] if start is not None else []
        first = opt["min_load_steps"]
        attempts += [(None, n) for n in dict.fromkeys((first, 4 * first, 16 * first, 64 * first,
                                                       opt["max_load_steps"]))
                     if n <= opt["max_load_steps"]]
        last_error = None
        for u0, n_steps in attempts:
            u = np.zeros_like(sim.force) if u0 is None else u0.copy()
            total_iters, ok = 0, True
            for step in range(1, n_steps + 1):
                lam = step / n_steps
                u.ravel()[fixed] = (lam * target).ravel()[fixed]
                ok, iters, residual = self._newton(sim, k, u, lam * sim.force, fixed, free_map)
                total_iters += iters
                if not ok:
                    last_error = (n_steps, step, residual)
                    break
            if ok:
                break
        else:
            n_steps, step, residual = last_error
            raise ConvergenceError(
                self.name, f"simulation '{sim.name}' of case '{model.name}': Newton-Raphson did "
                f"not reach equilibrium (relative force residual {residual:.2e} at load step "
                f"{step}/{n_steps})",
                "the design may be close to a mechanism or the load too large for the potential; "
                "reduce the load or raise engine option max_load_steps")
        self._warm[sim.name] = u.copy()
        f_int, energy = internal_force(model, k, u)
        return SimulationResult(
            bond_energy=energy, displacement=u,
            external_work=float(np.sum(sim.force * u)), strain_energy=float(energy.sum()),
            reaction=np.where(fixed.reshape(u.shape), f_int, 0.0),
            info={"iterations": total_iters, "load_steps": n_steps, "residual": residual,
                  "warm_start": u0 is not None, "seconds": time.perf_counter() - t0})

    def _newton(self, sim, k, u, force, fixed, free_map):
        """Solve R(u) = f_int(u) - force = 0 on the free DOFs in place; returns (ok, iters, res)."""
        model, opt = self.model, self.options
        free = ~fixed
        n_free = int(free.sum())
        tiny = np.finfo(float).tiny

        def residual(uu):
            f_int, energy = internal_force(model, k, uu)
            scale = max(np.abs(force).max(), np.abs(f_int).max(), tiny)
            return (f_int - force).ravel()[free], scale, energy.sum() - np.sum(force * uu)

        R, scale, Pi = residual(u)
        lu, res_rel, step = None, np.abs(R).max() / scale, np.inf
        for it in range(1, opt["max_iterations"] + 1):
            if lu is None:
                lu = self._factor(self._tangent(k, u, free_map, n_free), sim)
            du = -lu.solve(R)
            if not np.all(np.isfinite(du)):
                return False, it, np.inf
            norm0, alpha = np.abs(R).max(), 1.0
            for _ in range(30):
                trial = u.copy()
                trial.ravel()[free] += alpha * du
                with np.errstate(over="ignore", invalid="ignore"):   # a too-long trial step
                    R1, scale1, Pi1 = residual(trial)                # is rejected below
                norm1 = np.abs(R1).max()
                if np.isfinite(norm1) and (norm1 < norm0 or Pi1 < Pi - 1e-4 * alpha * abs(R @ du)):
                    break
                alpha *= 0.5
            else:   # no step improves: converged only if already at the round-off floor
                return res_rel <= opt["force_tolerance"], it, res_rel
            contraction = norm1 / max(norm0, tiny)
            u[...] = trial
            R, scale, Pi = R1, scale1, Pi1
            res_rel = norm1 / scale
            step = alpha * np.abs(du).max() / max(np.abs(u).max(), tiny)
            if res_rel <= opt["force_tolerance"] and step <= opt["step_tolerance"]:
                return True, it, res_rel
            if alpha < 1.0 or contraction > 0.1:
                lu = None      # the old tangent no longer contracts fast: refactor
        # the step criterion guards against stopping early; where round-off keeps the
        # corrections above it (exponentially stiffening bonds: Weak-T, Weak-C) for every
        # iteration, the force criterion alone decides
        return res_rel <= opt["force_tolerance"], opt["max_iterations"], res_rel
