"""The reference engine: the bond network's forces computed in numpy, in the deformed
configuration (geometrically exact, mechanics.internal_force), driven to equilibrium by the core's
static solver like every other engine's forces. It is the fast path for static lattice cases
and, with the conformance kit's independent solve (testing.independent_equilibrium), the
oracle the DEM engines are checked against.
"""
from contextlib import contextmanager

from deto_engines.backend import POTENTIALS, Capabilities, DemEngine, StaticState, internal_force


class ReferenceEngine(DemEngine):
    name = "reference"
    capabilities = Capabilities(simulation_types=frozenset({"static"}),
                                potentials=frozenset(POTENTIALS),
                                load_kinds=frozenset({"force", "displacement"}),
                                chi_maps=frozenset({"continuous", "levels"}))
    option_choices = {"static_solver": {"newton"}}

    @classmethod
    def availability(cls):
        import scipy
        return True, f"scipy {scipy.__version__}", ""

    def _build_engine(self, model):
        pass            # the model's arrays are the engine

    @contextmanager
    def _static_state(self, sim, chi, newton):
        model = self.model
        k = model.bond_stiffness(chi)
        yield StaticState(stiffness=k,
                          net_force=lambda u: sim.force - internal_force(model, k, u)[0])
