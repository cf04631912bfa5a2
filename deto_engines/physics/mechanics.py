"""Bond kinematics and forces in the deformed configuration, shared by every consumer.

Geometrically exact: the bond vector, length and stretch are taken from the deformed
positions, so forces follow rotations (as in a DEM engine).
"""
import numpy as np


def bond_geometry(model, u):
    """(d, r, n, s): deformed bond vectors, lengths, unit vectors (i -> j) and stretches.

    The stretch is formed as (2 d0.du + du.du) / (r + r0) from the displacements, not as
    r - r0 from positions, so stretches far below the particle size keep full precision.
    """
    d0 = model.bond_vectors
    du = u[model.bonds[:, 1]] - u[model.bonds[:, 0]]
    d = d0 + du
    r = np.linalg.norm(d, axis=1)
    s = (2.0 * np.einsum("ij,ij->i", d0, du) + np.einsum("ij,ij->i", du, du)) / (r + model.rest_length)
    return d, r, d / r[:, None], s


def max_bond_strain(model, u):
    """The largest |stretch| / rest length over the bonds at displacements u."""
    _, _, _, s = bond_geometry(model, u)
    return float(np.abs(s / model.rest_length).max(initial=0.0))


def bond_energy(model, k, u):
    """Energy of each bond, k g(s), at displacements u."""
    _, _, _, s = bond_geometry(model, u)
    return k * model.bond_law(k).energy(s)


def internal_force(model, k, u):
    """Gradient of U_tot with respect to the positions, (n, dim), and the bond energies."""
    _, _, n, s = bond_geometry(model, u)
    law = model.bond_law(k)
    t = (k * law.force(s))[:, None] * n
    f = np.zeros_like(u)
    np.add.at(f, model.bonds[:, 0], -t)
    np.add.at(f, model.bonds[:, 1], t)
    return f, k * law.energy(s)


def particle_stress(model, k, u):
    """Per-particle virial stress (Eq. 3.14), tension positive, tributary volume V_tot / N.

    Returns (stress (n, dim, dim), hydrostatic (Eq. 3.15), von Mises (Eq. 3.16)).
    """
    d, r, n, s = bond_geometry(model, u)
    t = k * model.bond_law(k).force(s)
    w = 0.5 * (t[:, None, None] * d[:, :, None] * n[:, None, :])   # half of r_ij (x) f_ij
    sigma = np.zeros((model.n, model.dim, model.dim))
    np.add.at(sigma, model.bonds[:, 0], w)
    np.add.at(sigma, model.bonds[:, 1], w)
    sigma /= model.volume / model.n
    tr = np.trace(sigma, axis1=1, axis2=2)
    hyd = tr / 3.0
    dev = sigma - (tr / 3.0)[:, None, None] * np.eye(model.dim)
    if model.dim == 2:   # plane stress: sigma_zz = 0 contributes to the deviator
        vm2 = 1.5 * (np.einsum("nij,nij->n", dev, dev) + (tr / 3.0) ** 2)
    else:
        vm2 = 1.5 * np.einsum("nij,nij->n", dev, dev)
    return sigma, hyd, np.sqrt(vm2)


def hertz_scale(model, chi_a, chi_b):
    """4/3 E* sqrt(R*) of Hertz contacts between equal spheres (R* = D/4), with the modulus
    penalised like the bonds, chi_a^p chi_b^p (Eq. 3.18): force = scale * overlap^1.5."""
    young, poisson = model.contact
    e_star = young / (2.0 * (1.0 - poisson ** 2))
    return 4.0 / 3.0 * e_star * np.sqrt(model.length_scale / 4.0) * \
        (chi_a * chi_b) ** model.penalty


def contact_energy(model, chi, u):
    """Total Hertz energy (2/5) scale overlap^2.5 of all particle pairs closer than D."""
    from scipy.spatial import cKDTree
    x = model.positions + u
    D = model.length_scale
    pairs = cKDTree(x).query_pairs(D, output_type="ndarray")
    if len(pairs) == 0:
        return 0.0
    overlap = np.maximum(D - np.linalg.norm(x[pairs[:, 1]] - x[pairs[:, 0]], axis=1), 0.0)
    scale = hertz_scale(model, chi[pairs[:, 0]], chi[pairs[:, 1]])
    return float(np.sum(0.4 * scale * overlap ** 2.5))


def above_rest(sim, strain_energy, external_work):
    """Under dead loads only, the total potential U - F.u when it is above the undeformed
    state's 0 (a stable equilibrium minimises it: above is a saddle or a spurious state), else
    None. With imposed displacements the undeformed state is not admissible: None."""
    if (sim.imposed & (sim.displacement != 0)).any():
        return None
    potential = strain_energy - external_work
    return potential if potential > 1e-8 * (strain_energy + abs(external_work)) else None


def saddle(model, sim, k, u):
    """Whether the equilibrium u with bond stiffness k sits above the undeformed state's
    potential under dead loads (above_rest): what a warm start from another design's
    equilibrium can land on, and a solve from rest then has to replace."""
    return above_rest(sim, float(bond_energy(model, k, u).sum()),
                      float(np.sum(sim.force * u))) is not None
