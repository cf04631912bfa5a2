"""What every engine with a force model shares: internal units, warm starts, and static solves
either by the core's one static solver (equilibrium.py) driving the engine's own forces to zero,
or by the engine's own minimiser.

A backend (the reference engine's numpy forces, LAMMPS, YADE, LIGGGHTS) derives from DemEngine
and implements:

  _build_engine(model)                 the engine-side model, once
  _static_state(sim, chi, newton)      a context manager: the engine holds design chi and the
                                       simulation's supports and loads inside it, and it yields
                                       a StaticState (stiffness solved with, net_force(u)); the
                                       engine stores the centred coordinates units.x0 + u / L0
  _minimise(sim, chi, start)           the engine's own static solver: (u, info), case units
  _run_dynamic(sim, chi)               dynamic runs (dynamics.py builds the result)

and may override _quantities(sim) (engine quantities, evaluated inside the static state).
Results are built by static_result from the engine's positions, so every adapter reports the
same energies for the same equilibrium.
"""
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .engine import Engine, static_result
from ..common.errors import EngineError, UnsupportedCase
from ..physics.equilibrium import SolverOptions, StaticSolver
from ..physics.scaling import InternalUnits


@dataclass
class StaticState:
    stiffness: np.ndarray                # (m,) bond stiffness the engine solves with
    net_force: Callable                  # u (n, dim) -> the engine's net force (n, dim)


class DemEngine(Engine):
    default_options = {
        "static_solver": "newton",   # newton: the engine's forces driven to zero by the core's
                                     # static solver; else the engine's own minimiser
        **SolverOptions.engine_options(),   # the static solver's settings (equilibrium.py)
        "warm_start": True,          # start from the previous design's equilibrium
    }
    option_choices = dict(SolverOptions.CHOICES)
    # relative tolerances (of the load): a loose one would pass a result far from equilibrium
    option_ranges = {"accuracy": (0.0, 1e-2), "max_error": (0.0, 1e-2), "warm_strain": (0.0, 1.0)}

    def __init__(self, **options):
        super().__init__(**options)
        try:
            self._solver_options = SolverOptions.from_engine_options(self.options)
        except UnsupportedCase as e:
            raise UnsupportedCase(f"engine '{self.name}': {e} (engine.options or "
                                  "--engine-option)") from None

    def _build(self, model):
        self.units = InternalUnits.of(model)
        self._warm = {}            # per simulation: (last equilibrium, the chi it was for)
        self.solver = StaticSolver(self.name, model, self._solver_options)
        self._build_engine(model)

    def _run(self, sim, chi):
        if sim.type == "dynamic":
            return self._run_dynamic(sim, chi)
        start, chi_before = self._warm.get(sim.name, (None, None))
        start = start if self.options["warm_start"] else None
        result = self._static(sim, chi, start, np.array_equal(chi_before, chi))
        self._warm[sim.name] = (result.displacement, np.array(chi, copy=True))
        return result

    def _continue(self, sim, chi, start):
        """Continue `start` as the same design's branch (no warm_strain limit: a finite
        difference's design differs from the one `start` is the equilibrium of by one
        particle's small step); the warm start of _run is left as it was, so runs in any
        order give the same bits."""
        return self._static(sim, chi, start, True)

    def _static(self, sim, chi, start, same_design):
        t0 = time.perf_counter()
        newton = self.options["static_solver"] == "newton"
        # the design's own stiffnesses, before the engine takes the design: one verdict
        self.solver.check_load_path(sim, self.model.bond_stiffness(chi))
        with self._static_state(sim, chi, newton) as state:
            if newton:
                # the coordinates the engine stores are the centred units.x0 (+ u): their
                # largest size sets the round-off floor
                u, info = self.solver.solve(
                    sim, state.stiffness, self._in_box(state.net_force),
                    float(np.abs(self.units.x0).max()) * self.units.L0, start,
                    same_design=same_design)
            else:
                u, info = self._minimise(sim, chi, start)
            quantities = self._quantities(sim)
        info["seconds"] = time.perf_counter() - t0
        return static_result(self.model, sim, chi, u, info, quantities)

    def _in_box(self, net_force):
        """net_force refusing displacements that would carry particles out of the engine's
        fixed box (the model's extent plus 10 D on every side, lammps_family.box), where the
        engine would lose them: the solver takes the refusal as a call for a shorter step."""
        model = self.model
        reach = float(np.ptp(model.positions, axis=0).max()) + 5.0 * model.length_scale

        def checked(u):
            largest = float(np.abs(u).max())
            if not largest <= reach:
                raise EngineError(self.name, f"a trial displacement of {largest:.3g} would "
                                  f"leave the engine's box (reach {reach:.3g})",
                                  "the design is close to a mechanism under this load")
            return net_force(u)
        return checked

    def _start(self, sim, start):
        """Start positions of a minimisation in internal units: `start` (case units) or rest,
        with the imposed displacements and supports applied."""
        model, L0 = self.model, self.units.L0
        u = np.zeros((model.n, model.dim)) if start is None else start / L0
        u[sim.imposed] = sim.displacement[sim.imposed] / L0
        u[model.supported & ~sim.imposed] = 0.0
        return u

    def _quantities(self, sim):
        return {}

    def _minimise(self, sim, chi, start):
        raise NotImplementedError(f"engine '{self.name}' has no static solver of its own")
