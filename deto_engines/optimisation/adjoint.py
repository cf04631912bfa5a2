"""Adjoint sensitivities of objectives linear in the displacements, C = l.u: the work F.u (end
compliance) and the displacement of an output selection along a direction (compliant
mechanisms), on any engine that returns a static equilibrium.

At equilibrium R(u, chi) = f_int(u, chi) - F = 0 on the free DOFs, so du/dchi = -K^-1 dR/dchi
and dC/dchi = -lam . d f_int / dchi with K lam = l. K is the core's geometrically exact tangent
at the engine's equilibrium (the same one that drives the DEM engines there), so the result is
exact under geometric nonlinearity too. Each bond's stiffness k0 chi_a^p chi_b^p gives
d f_int / d chi_i = (p / chi_i) times the internal force of i's bonds, so one solve gives the
whole gradient: dC/dchi_i = -(p / chi_i) sum over i's bonds of lam . f_bond.
(The compliance U* = F.u - U needs none of this: it is stationary at equilibrium, so its
derivative is the bond-energy one, exact with geometric nonlinearity as well.)
"""
import numpy as np

from ..physics.mechanics import bond_geometry
from ..physics.tangent import Tangent

ADJOINT_TOLERANCE = 1e-8   # an iterative adjoint solve's relative residual: the gradient's
                           # accuracy (no Newton iteration follows to correct it)


def linear_sensitivity(model, sim, chi, u):
    """dC/dchi (n,) of C = sum(sim.output * u) at the equilibrium u of design chi."""
    k = model.bond_stiffness(chi)
    fixed = (model.supported | sim.imposed).ravel()
    free_map = Tangent.free_map(fixed)
    K = model.tangent.matrix(k, u, free_map)
    solver = model.tangent.solver("adjoint", sim.name, "auto", free_map).factor(K)
    lam = np.zeros(model.n * model.dim)
    lam[~fixed] = solver.solve(sim.output.ravel()[~fixed], ADJOINT_TOLERANCE)
    lam = lam.reshape(model.n, model.dim)
    _, _, n, s = bond_geometry(model, u)
    a, b = model.bonds[:, 0], model.bonds[:, 1]
    # bond force t n acts +t n on b and -t n on a: lam . f_bond = t n . (lam_b - lam_a)
    work = k * model.bond_law(k).force(s) * np.einsum("ij,ij->i", n, lam[b] - lam[a])
    per_particle = np.bincount(a, work, model.n) + np.bincount(b, work, model.n)
    return -model.penalty / np.asarray(chi, dtype=float) * per_particle
