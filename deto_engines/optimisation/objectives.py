"""Objectives and their direct sensitivities, from what an engine returns.

Every objective is minimised as J = sum_s w_s * sense_s * C_s (Eq. 5.1), sense +1 for
quantities to minimise and -1 for those to maximise.

- compliance: complementary energy U* = F.u - U_tot (Eq. 3.3). At equilibrium under dead
  loads and imposed displacements, dU*/dchi = -dU_tot/dchi at fixed positions, exactly, for any
  potential and with geometric nonlinearity.
- strain_energy: U_tot, maximised (imposed-displacement cases, Ch. 4.4). Its direct sensitivity
  dU_tot/dchi at fixed positions is exact when only displacements are imposed.
- work (F.u, the end compliance) and displacement (an output selection's mean u.direction,
  compliant mechanisms): linear in u; their direct sensitivity is the adjoint one (adjoint.py),
  exact with geometric nonlinearity.
- flow_energy: the work a granular run's motion loads do on the body and bed (the flow energy
  a powder rheometer measures, granular.py), minimised or maximised; finite differences only.
- expression: a user formula over a run's quantities (`expression.py`), e.g.
  `max(kinetic) + 0.1 * broken` or a LAMMPS variable declared in `quantities`; finite
  differences only.
Partial derivative (Eq. 3.9 / 3.13): dU_tot/dchi_i = (p / chi_i) sum over i's bonds of U_ij.
"""
from dataclasses import dataclass, field

import numpy as np

from .adjoint import linear_sensitivity
from ..inputs.case import LINEAR_OBJECTIVES
from ..common.errors import DetoError, UnsupportedCase
from ..inputs.expression import evaluate, run_quantities


@dataclass(frozen=True)
class Objective:
    name: str
    sense: int                    # +1 minimised, -1 maximised

    def value(self, result, statistic="final"):
        """The objective of a result; for dynamic runs `statistic` (final, max, mean) of its
        energy over time."""
        if result.series is None or statistic == "final":
            if self.name == "compliance":
                return result.external_work - result.strain_energy
            if self.name in SERIES:
                return float(result.series[SERIES[self.name]][-1])
            return result.strain_energy
        s = result.series
        series = s["work"] - s["strain"] if self.name == "compliance" else \
            s[SERIES.get(self.name, "strain")]
        return float(series.max() if statistic == "max" else series.mean())


@dataclass(frozen=True)
class ExpressionObjective:
    """C = a formula over the run's quantities; arrays over time reduce by the statistic."""
    expression: str
    sense: int = +1
    name: str = "expression"

    def value(self, result, statistic="final"):
        v = np.asarray(evaluate(self.expression, run_quantities(result)), dtype=float)
        if v.ndim == 0:
            value = float(v)
        elif v.ndim != 1 or result.series is None or len(v) != len(result.series["step"]):
            raise DetoError(f"objective expression '{self.expression[:200]}' gives an array of "
                            f"shape {v.shape}, not a scalar or one value per recorded step")
        else:
            value = float({"final": v[-1], "max": v.max(), "mean": v.mean()}[statistic])
        if not np.isfinite(value):
            raise DetoError(f"objective expression '{self.expression[:200]}' gives {value} on "
                            "this run")
        return value


@dataclass(frozen=True)
class LinearObjective:
    """C = sum(output * u) of the final displacements: the work F.u, or an output
    displacement (sim.output). Its direct sensitivity is the adjoint one."""
    name: str
    output: np.ndarray = field(repr=False)
    sense: int = +1

    def value(self, result, statistic="final"):
        return float(np.sum(self.output * result.displacement))


# dynamic objectives read from one energy series of the run (dynamics.py)
SERIES = {"kinetic_energy": "kinetic", "fracture_energy": "fracture", "flow_energy": "flow"}


def objective_of(sim):
    """The objective of a simulation (built-in, linear in u, or its expression)."""
    if sim.objective == "flow_energy":
        return Objective("flow_energy", -1 if sim.maximise else +1)
    if sim.objective == "expression":
        return ExpressionObjective(sim.expression, -1 if sim.maximise else +1)
    if sim.objective in LINEAR_OBJECTIVES:
        return LinearObjective(sim.objective, sim.output, -1 if sim.maximise else +1)
    return OBJECTIVES[sim.objective]


OBJECTIVES = {
    "compliance": Objective("compliance", +1),
    "strain_energy": Objective("strain_energy", -1),
    "kinetic_energy": Objective("kinetic_energy", +1),
    "fracture_energy": Objective("fracture_energy", +1),
}


def energy_sensitivity(model, chi, bond_energy):
    """dU_tot/dchi_i at fixed positions: (p / chi_i) * sum of the energies of i's bonds."""
    per_particle = (np.bincount(model.bonds[:, 0], bond_energy, model.n)
                    + np.bincount(model.bonds[:, 1], bond_energy, model.n))
    return model.penalty / chi * per_particle


def simulation_sensitivity(model, sim, evaluation, gradients=None):
    """dC_s/dchi of one simulation's objective value: direct from its bond energies, or the
    finite-difference gradient in `gradients[name]`."""
    if sim.sensitivity == "direct" and sim.objective in LINEAR_OBJECTIVES:
        return linear_sensitivity(model, sim, evaluation.chi,
                                  evaluation.results[sim.name].displacement)
    if sim.sensitivity == "direct":
        # energy objectives: sense * dC/dchi = -dU_tot/dchi
        res = evaluation.results[sim.name]
        return -objective_of(sim).sense * energy_sensitivity(model, evaluation.chi,
                                                             res.bond_energy)
    if gradients is None or sim.name not in gradients:
        raise UnsupportedCase(f"simulation '{sim.name}' asks for finite-difference "
                              "sensitivities: pass its gradient (deto_engines."
                              "finite_difference.fd_gradient) or run it through the Optimiser")
    return gradients[sim.name]


def simulations_run(model, constraints=()):
    """The simulations an optimisation runs: those in J (weight > 0) and those a constraint
    bounds (weight 0 allowed); the others are not run (a design they cannot carry must not stop
    the optimisation)."""
    bounded = {c.simulation for c in constraints}
    return [s.name for s in model.simulations if s.weight > 0 or s.name in bounded]


def combine(model, evaluation, gradients=None, sensitivities=True):
    """(J, dJ/dchi, {simulation: C_s}) for an engine evaluation.

    Direct sensitivities come from the bond energies; a simulation with sensitivity
    'finite_difference' takes dC_s/dchi from `gradients[name]`. Methods mix by weighted
    addition of sensitivities (Eq. 5.2). sensitivities=False: objectives only (dJ is None)."""
    total, grad, values = 0.0, np.zeros(model.n), {}
    for sim in model.simulations:
        if sim.name not in evaluation.results:      # not run: a weight-0 simulation
            continue
        obj = objective_of(sim)
        values[sim.name] = obj.value(evaluation.results[sim.name], sim.statistic)
        if sim.weight == 0:                         # run for a constraint: not in J
            continue
        total += sim.weight * obj.sense * values[sim.name]
        if sensitivities:
            grad += sim.weight * obj.sense * simulation_sensitivity(model, sim, evaluation,
                                                                    gradients)
    return total, grad if sensitivities else None, values
