"""Dynamic runs: what engines record, and the energies over time formed from it.

Engines integrate undamped explicit dynamics (constant loads, held DOFs, initial velocities)
and record displacements and velocities every `record_every` steps. The energies are formed
here, the same way for every engine, so engines are compared on their trajectories:
kinetic sum m v^2 / 2, strain U(t) = sum k g(s), work W(t) = F . u(t) of the constant loads,
and total = kinetic + strain - work, which is conserved without damping or fracture.
"""
from dataclasses import dataclass

import numpy as np

from .engine import SimulationResult
from .mechanics import bond_geometry


@dataclass
class Trajectory:
    steps: np.ndarray           # (R,) step numbers of the records, 0 first
    displacement: np.ndarray    # (R, n, dim)
    velocity: np.ndarray        # (R, n, dim)


def energy_series(model, sim, chi, trajectory):
    k = model.bond_stiffness(chi)
    strain, kinetic, work = [], [], []
    for u, v in zip(trajectory.displacement, trajectory.velocity):
        _, _, _, s = bond_geometry(model, u)
        strain.append(float(np.sum(k * model.potential.energy(s))))
        kinetic.append(float(0.5 * np.sum(model.masses[:, None] * v * v)))
        work.append(float(np.sum(sim.force * u)))
    strain, kinetic, work = map(np.array, (strain, kinetic, work))
    return {"step": trajectory.steps, "time": trajectory.steps * sim.timestep,
            "kinetic": kinetic, "strain": strain, "work": work,
            "total": kinetic + strain - work}


def dynamic_result(model, sim, chi, trajectory, info):
    """The SimulationResult of a dynamic run: final state plus the energies over time."""
    u = trajectory.displacement[-1]
    _, _, _, s = bond_geometry(model, u)
    energy = model.bond_stiffness(chi) * model.potential.energy(s)
    return SimulationResult(bond_energy=energy, displacement=u,
                            external_work=float(np.sum(sim.force * u)),
                            strain_energy=float(energy.sum()),
                            series=energy_series(model, sim, chi, trajectory), info=info)


def initial_state(model, sim):
    """(u0, v0) at t = 0: imposed displacements placed, held DOFs at rest."""
    held = model.supported | sim.imposed
    u = np.where(sim.imposed, sim.displacement, 0.0)
    v = np.where(held, 0.0, sim.velocity)
    return u, v
