"""Dynamic runs: what engines record, and the energies over time formed from it.

Engines integrate undamped explicit dynamics (constant loads, held DOFs, initial velocities)
and record displacements and velocities every `record_every` steps. The energies are formed
here, the same way for every engine, so engines are compared on their trajectories:
kinetic sum m v^2 / 2, strain U(t) = sum k g(s), Hertz contact energy where the case has
contacts, work W(t) = F . u(t) of the constant loads, with viscous damping (F = -c m v) the
energy it dissipated, int c m v^2 dt by the trapezoidal rule over the records (exact as
record_every -> 1), and total = kinetic + strain + contact - work + damped, which is conserved
without fracture; with
breakable bonds, broken bonds hold no energy and fracture = total(0) - total(t) is the energy
the breaks took out (U_frac = E_in - E_final, Ch. 5.5). Granular runs (granular.py) add
flow, the work their motion loads did, which the engine sums at every step.
"""
from dataclasses import dataclass

import numpy as np

from .engine import SimulationResult
from ..physics.mechanics import bond_energy, bond_geometry, contact_energy


@dataclass
class Trajectory:
    steps: np.ndarray           # (R,) step numbers of the records, 0 first
    displacement: np.ndarray    # (R, n, dim)
    velocity: np.ndarray        # (R, n, dim)
    intact: np.ndarray | None = None   # (R, m) bool: bonds not yet broken (None: all intact)
    flow: np.ndarray | None = None     # (R,) granular runs: work the motion loads did so far


def energy_series(model, sim, chi, trajectory):
    k, m = model.bond_stiffness(chi), model.particle_masses(chi)
    strain, kinetic, work, contact = [], [], [], []
    intact = trajectory.intact
    if intact is None:
        intact = np.ones((len(trajectory.steps), len(model.bonds)), dtype=bool)
    for u, v, alive in zip(trajectory.displacement, trajectory.velocity, intact):
        strain.append(float(np.sum(bond_energy(model, k, u)[alive])))
        kinetic.append(float(0.5 * np.sum(m[:, None] * v * v)))
        work.append(float(np.sum(sim.force * u)))
        contact.append(contact_energy(model, chi, u) if model.contact else 0.0)
    strain, kinetic, work, contact = map(np.array, (strain, kinetic, work, contact))
    time = trajectory.steps * sim.timestep
    power = 2.0 * sim.damping * kinetic                      # c sum m v^2
    damped = np.concatenate([[0.0], np.cumsum(0.5 * (power[1:] + power[:-1]) * np.diff(time))])
    total = kinetic + strain + contact - work + damped
    series = {"step": trajectory.steps, "time": time,
              "kinetic": kinetic, "strain": strain, "contact": contact, "work": work,
              "damped": damped, "total": total,
              "fracture": total[0] - total, "broken": (~intact).sum(1)}
    if trajectory.flow is not None:
        series["flow"] = np.asarray(trajectory.flow, dtype=float)
    return series


def dynamic_result(model, sim, chi, trajectory, info):
    """The SimulationResult of a dynamic run: final state plus the energies over time."""
    u = trajectory.displacement[-1]
    energy = bond_energy(model, model.bond_stiffness(chi), u)
    if trajectory.intact is not None:
        energy = np.where(trajectory.intact[-1], energy, 0.0)
    return SimulationResult(bond_energy=energy, displacement=u,
                            external_work=float(np.sum(sim.force * u)),
                            strain_energy=float(energy.sum()),
                            series=energy_series(model, sim, chi, trajectory), info=info)


def bonds_to_break(model, u, intact):
    """Intact bonds whose |strain| (stretch / rest length) exceeds model.break_strain."""
    _, _, _, s = bond_geometry(model, u)
    return intact & (np.abs(s) > model.break_strain * model.rest_length)


def initial_state(model, sim):
    """(u0, v0) at t = 0: imposed displacements placed, held DOFs at rest."""
    held = model.supported | sim.imposed
    u = np.where(sim.imposed, sim.displacement, 0.0)
    v = np.where(held, 0.0, sim.velocity)
    if sim.driven is not None:
        v[sim.driven] = sim.motion[sim.driven]
    return u, v
