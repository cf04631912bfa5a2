"""The density filter, Heaviside projection and penalty continuation: their chain rule, and
what they do to an optimisation (crisper designs, stop rules that wait for the schedule)."""
import numpy as np
import pytest

from deto_engines import CaseError
from deto_engines.optimisation.binary import grey_level
from deto_engines.inputs.case import parse_case
from deto_engines.inputs.case import Schedule
from deto_engines.optimisation.design_map import DesignMap
from deto_engines.optimisation.filter import SensitivityFilter
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict


def test_pullback_is_the_chain_rule_of_filter_projection_and_continuation():
    model = Model.from_case(parse_case(beam_dict(nelx=12, nely=5)))
    model.design_mask[:3] = False                       # a few non-design particles
    weights = SensitivityFilter(model.positions, 1.6e-3).weights
    dmap = DesignMap(model, weights, Schedule((1.0, 4.0), 1), Schedule((1.0, 2.0), 1))
    rng = np.random.default_rng(2)
    x, a = rng.uniform(0.05, 0.95, model.n), rng.normal(size=model.n)
    for it, through in ((0, True), (1, True), (1, False)):
        f = (lambda y: a @ dmap.chi(y, it)) if through else (lambda y: a @ dmap.material(y, it))
        g = dmap.pullback(x, a, it, through_penalty=through)
        h = 1e-6
        fd = np.array([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(model.n)])
        d = model.design_mask                # non-design x never change: their g is 0
        assert np.abs(g[d] - fd[d]).max() < 1e-7 * np.abs(fd[d]).max()
        assert np.all(g[~d] == 0)
    assert np.array_equal(dmap.chi(x, 1)[~model.design_mask], x[~model.design_mask])


def optimise(**optimiser):
    data = beam_dict(nelx=30, nely=10, optimiser={"max_iterations": 80, "stop": ["change"],
                                                  "tolerance": 0.01, **optimiser})
    data["filter"] = {"radius": 2.5e-3, "type": "density"}
    case = parse_case(data)
    model = Model.from_case(case)
    with ReferenceEngine() as eng:
        eng.setup(model)
        return model, Optimiser(model, eng, case.optimiser).run()


def test_projection_and_continuation_give_a_crisper_design_at_the_volume():
    model, plain = optimise()
    model, crisp = optimise(projection={"beta": [1, 2, 4, 8, 16], "every": 10},
                            continuation={"penalty": [1, 1.5, 2], "every": 10})
    assert crisp.iterations >= 40                       # no stop before beta 16 and p 2
    assert grey_level(model, crisp.chi) < 0.5 * grey_level(model, plain.chi)
    assert crisp.history[-1]["volume_fraction"] == pytest.approx(0.5, abs=1e-6)
    # a crisp design loses little when thresholded
    t = crisp.thresholded
    assert abs(t["objective"] / crisp.final_objective - 1) < 0.05


@pytest.mark.parametrize("change, expected", [
    (lambda d: d["optimiser"].update(continuation={"penalty": [1, 1.5]}),
     r"continuation.penalty'.*ending at design.penalty"),
    (lambda d: d["optimiser"].update(continuation={"penalty": [2, 1, 2]}),
     r"continuation.penalty'.*increasing"),
    (lambda d: d["optimiser"].update(projection={"beta": [1, 2], "every": 0}),
     r"projection.every'"),
    (lambda d: (d["optimiser"].update(continuation={"penalty": [1, 2]}),
                d["design"].update(chi_map={"levels": 10})),
     r"optimiser.continuation'.*continuous chi map"),
    (lambda d: d["filter"].update(type="median"), r"filter.type'.*one of"),
])
def test_bad_continuations_are_refused(change, expected):
    data = beam_dict()
    change(data)
    with pytest.raises(CaseError, match=expected):
        parse_case(data)
