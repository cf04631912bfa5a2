"""MMA: the update against problems with known optima, and the optimiser with the volume and
further constraints on simulations, resumable like OC."""
import copy

import numpy as np
import pytest
from scipy.optimize import brentq, minimize

from deto_engines import CaseError
from deto_engines.inputs.case import parse_case
from deto_engines.optimisation.mma import MmaState, mma_update
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict


def iterate(c, bounds_fn, x0, iterations=80, move=0.2):
    """MMA on min sum c / x subject to the constraints bounds_fn(x) -> (f, df)."""
    n = len(c)
    x, state = x0.copy(), MmaState()
    for _ in range(iterations):
        fc, dfc = bounds_fn(x)
        x = mma_update(state, x, -c / x**2 / (c / x0).sum(), fc, dfc, np.full(n, 1e-3),
                       np.ones(n), move)
    return x


def test_mma_reaches_the_closed_form_optimum_of_a_volume_constrained_problem():
    rng = np.random.default_rng(0)
    n, c = 50, rng.uniform(0.1, 2.0, 50)
    V = 0.4 * n
    x = iterate(c, lambda x: (np.array([x.sum() / V - 1]), np.ones((1, n)) / V),
                np.full(n, 0.4))
    s = brentq(lambda s: np.clip(s * np.sqrt(c), 1e-3, 1).sum() - V, 1e-6, 100)
    assert np.abs(x - np.clip(s * np.sqrt(c), 1e-3, 1)).max() < 1e-8


def test_mma_holds_two_constraints_at_the_optimum_of_scipy():
    rng = np.random.default_rng(1)
    n, c = 30, rng.uniform(0.1, 2.0, 30)
    A = np.vstack([np.ones(n) / (0.5 * n), np.r_[np.ones(10), np.zeros(20)] / 2.0])

    def bounds(x):                       # sum x <= n / 2 and sum of the first 10 <= 2
        return A @ x - 1.0, A
    x = iterate(c, bounds, np.full(n, 0.2), iterations=150)
    ref = minimize(lambda x: (c / x).sum(), np.full(n, 0.2), jac=lambda x: -c / x**2,
                   bounds=[(1e-3, 1)] * n, method="SLSQP", options={"ftol": 1e-14,
                                                                     "maxiter": 500},
                   constraints=[{"type": "ineq", "fun": lambda x: 1.0 - A @ x,
                                 "jac": lambda x: -A}])
    assert np.all(A @ x - 1.0 < 1e-8) and np.abs(A @ x - 1.0).max() < 1e-6    # both active
    assert (c / x).sum() == pytest.approx(ref.fun, rel=1e-8)
    assert np.abs(x - ref.x).max() < 1e-5


def optimise(data, checkpoint=None, resume=False, observers=()):
    case = parse_case(data)
    model = Model.from_case(case)
    with ReferenceEngine() as eng:
        eng.setup(model)
        return Optimiser(model, eng, case.optimiser, checkpoint, observers).run(resume=resume)


def test_mma_optimises_the_beam_like_oc():
    results = {}
    for method in ("oc", "mma"):
        data = beam_dict(nelx=30, nely=10, optimiser={"method": method, "max_iterations": 60})
        results[method] = optimise(data)
    oc, mma = results["oc"], results["mma"]
    J = [r["objective"] for r in mma.history]
    assert J[-1] < 0.2 * J[0]
    assert mma.final_objective == pytest.approx(oc.final_objective, rel=0.03)
    assert all(r["volume_fraction"] <= 0.5 + 1e-9 for r in mma.history)
    assert mma.history[-1]["volume_fraction"] > 0.5 - 1e-3        # the volume is active


def two_load_beam(constraint_max=None):
    data = beam_dict(nelx=30, nely=10, optimiser={"method": "mma", "max_iterations": 60})
    side = copy.deepcopy(data["simulations"][0])
    side.update(name="side", weight=0.0)
    side["loads"][0]["force"] = [1.0, 0.0]
    data["simulations"].append(side)
    if constraint_max is not None:
        data["optimiser"]["constraints"] = [{"simulation": "side", "max": constraint_max}]
    return data


def test_a_simulation_constraint_is_held():
    free = optimise(two_load_beam())
    model = Model.from_case(parse_case(two_load_beam()))
    with ReferenceEngine() as eng:                          # weight 0: not run by the optimiser
        eng.setup(model)
        r = eng.evaluate(free.chi).results["side"]
    # 0.5 of it is out of reach at this volume (MMA's elastic variables then settle on the
    # least violation); 0.8 is reachable
    bound = 0.8 * (r.external_work - r.strain_energy)
    data = two_load_beam(bound)
    data["optimiser"].update(max_iterations=150, stop=["change"], tolerance=4e-3)
    held = optimise(data)
    assert held.stopped_by == "change"
    last = held.history[-1]["simulations"]
    assert abs(last["side"] / bound - 1) < 1e-3               # active: the price is paid
    assert last["load"] > free.history[-1]["simulations"]["load"]
    assert abs(held.history[-1]["volume_fraction"] / 0.5 - 1) < 1e-4


def test_mma_resumes_with_its_asymptotes(tmp_path):
    data = beam_dict(nelx=20, nely=6, optimiser={"method": "mma", "max_iterations": 12,
                                                 "stop": ["change"], "tolerance": 0.0})
    full = optimise(data)

    class Interrupt:
        def on_iteration(self, it, *a):
            if it == 6:
                raise KeyboardInterrupt
    ck = tmp_path / "checkpoint.npz"
    with pytest.raises(KeyboardInterrupt):
        optimise(data, ck, observers=[Interrupt()])
    resumed = optimise(data, ck, resume=True)
    assert [r["objective"] for r in resumed.history] == pytest.approx(
        [r["objective"] for r in full.history], rel=1e-10)
    assert np.allclose(resumed.chi, full.chi, atol=1e-10)


@pytest.mark.parametrize("change, expected", [
    (lambda o: o.update(method="oc"), r"optimiser.method'.*mma: OC handles the volume"),
    (lambda o: o["constraints"][0].update(simulation="nope"),
     r"constraints\[0\].simulation'.*the name of a simulation"),
    (lambda o: o["constraints"][0].update(max=-1.0), r"constraints\[0\].max'"),
    (lambda o: o["constraints"][0].update(min=1.0), r"constraints\[0\].min'.*known keys"),
])
def test_bad_constraints_are_refused(change, expected):
    data = two_load_beam(1.0)
    change(data["optimiser"])
    with pytest.raises(CaseError, match=expected):
        parse_case(data)
