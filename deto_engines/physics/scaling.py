"""Internal units shared by the DEM adapters, so engines' absolute thresholds mean the same in
any unit system.

Force unit F0 (the largest load, or the bond force at the largest imposed displacement), length
unit L0 = F0 / k0, energy unit F0 L0; a bond's stiffness becomes chi_i^p chi_j^p. Positions are
centred: forces come from differences of absolute positions, whose round-off grows with |x|
(relative force floor ~ eps k0 |x| / F0).
"""
from dataclasses import dataclass

import numpy as np

from ..common.errors import UnsupportedCase


@dataclass(frozen=True)
class InternalUnits:
    F0: float
    L0: float
    x0: np.ndarray           # (n, dim) centred initial positions in units of L0
    force_floor: float       # relative force residual that round-off of |x| allows

    @classmethod
    def of(cls, model):
        F0 = max(s.load_scale for s in model.simulations)
        if F0 == 0:
            F0 = model.k0 * max(float(np.abs(s.displacement[s.imposed]).max(initial=0.0))
                                for s in model.simulations)
        if F0 == 0:          # dynamic cases driven by velocities only: unit length = D
            F0 = model.k0 * model.length_scale
        L0 = F0 / model.k0
        centre = 0.5 * (model.positions.min(0) + model.positions.max(0))
        x0 = (model.positions - centre) / L0
        return cls(F0, L0, x0, float(np.finfo(float).eps * np.abs(x0).max()))

    def time_and_mass(self, sim):
        """(T0, M0) for a dynamic simulation: time unit = its timestep (dt = 1 internally), mass
        unit F0 T0^2 / L0, velocity unit L0 / T0."""
        T0 = sim.timestep
        return T0, self.F0 * T0 ** 2 / self.L0

    def unit_of(self, dimension, sim):
        """The case-unit value of one internal unit of `dimension` (engine quantities)."""
        T0, M0 = self.time_and_mass(sim) if sim.type == "dynamic" else (None, None)
        return {"none": 1.0, "energy": self.F0 * self.L0, "force": self.F0, "length": self.L0,
                "time": T0, "velocity": None if T0 is None else self.L0 / T0,
                "mass": M0}[dimension]

    def viscous_coefficient(self, model, sim):
        """gamma of `fix viscous` (F = -gamma v, internal units) for damping F = -c m v; one
        gamma for all particles, so it needs equal masses."""
        if np.ptp(model.masses) > 1e-12 * model.masses.mean() or \
                "mass" in model.chi_map.properties:
            raise UnsupportedCase(f"simulation '{sim.name}': viscous damping here needs equal "
                                  "particle masses (one fix viscous coefficient)")
        T0, M0 = self.time_and_mass(sim)
        return sim.damping * T0 * model.masses[0] / M0

    def load_scale(self, sim):
        """Force scale of one simulation in internal units (1 when it is displacement-driven)."""
        return sim.load_scale / self.F0 if sim.force.any() else 1.0


def jacobi_masses(model, k_rel):
    """Each particle's diagonal stiffness sum_j k_ij (internal units), used as its mass in damped
    relaxation so that a 1e12 stiffness contrast does not set the pace."""
    return np.bincount(model.bonds.ravel(), np.repeat(k_rel, 2), model.n)


def row_groups(values):
    """[(row, indices)] for each distinct non-zero row of an (n, dim) array: particles that share
    one load vector or one support pattern, so engines need one command per group."""
    rows, which = np.unique(values, axis=0, return_inverse=True)
    which = which.ravel()
    return [(row, np.flatnonzero(which == g)) for g, row in enumerate(rows) if row.any()]
