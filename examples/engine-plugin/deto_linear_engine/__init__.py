"""A minimal deto-engines backend: linear (small-displacement) harmonic spring networks.

It assembles K = sum_b k_b n_b n_b^T once per design and solves K u = F with imposed
displacements. Static, harmonic bonds only: it declares exactly that.
"""
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from deto_engines.backend import Capabilities, Engine, SimulationResult


class LinearEngine(Engine):
    name = "linear"
    capabilities = Capabilities(simulation_types=frozenset({"static"}),
                                potentials=frozenset({"harmonic"}),
                                load_kinds=frozenset({"force", "displacement"}))

    def _build(self, model):
        dim, b = model.dim, model.bonds
        n = model.bond_vectors / model.rest_length[:, None]
        self._nn = n[:, :, None] * n[:, None, :]                     # (m, dim, dim)
        dofs = (b[:, :, None] * dim + np.arange(dim)).reshape(len(b), 2 * dim)
        self._rows = np.repeat(dofs, 2 * dim, axis=1).ravel()
        self._cols = np.tile(dofs, (1, 2 * dim)).ravel()
        self._n = n

    def _run(self, sim, chi):
        model = self.model
        k = model.bond_stiffness(chi)
        kb = k[:, None, None] * self._nn
        block = np.concatenate([np.concatenate([kb, -kb], 2), np.concatenate([-kb, kb], 2)], 1)
        size = model.n * model.dim
        K = sp.csr_matrix((block.ravel(), (self._rows, self._cols)), shape=(size, size))
        fixed = (model.supported | sim.imposed).ravel()
        u = np.where(sim.imposed, sim.displacement, 0.0).ravel()
        rhs = sim.force.ravel() - K @ u
        free = ~fixed
        u[free] = spsolve(K[free][:, free].tocsc(), rhs[free])
        u = u.reshape(-1, model.dim)
        stretch = np.einsum("ij,ij->i", u[model.bonds[:, 1]] - u[model.bonds[:, 0]], self._n)
        energy = 0.5 * k * stretch ** 2
        return SimulationResult(bond_energy=energy, displacement=u,
                                external_work=float(np.sum(sim.force * u)),
                                strain_energy=float(energy.sum()))
