"""Adjoint sensitivities of objectives linear in u (work F.u, an output displacement) against
central differences, linear and geometrically nonlinear, on the reference engine and LAMMPS."""
import numpy as np
import pytest

from deto_engines import CaseError
from deto_engines.inputs.case import parse_case
from deto_engines.optimisation.finite_difference import fd_gradient
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import combine, objective_of
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.protocol.registry import engine_class

from deto_engines.testing import beam_dict, engine_params


def lever(force, objective="displacement", **sim):
    """A 16 x 6 beam pinned at both bottom corners, pushed down at a quarter span; the output
    is the top centre's horizontal displacement (mm, N)."""
    data = beam_dict(nelx=16, nely=6, D=1.0, k0=1.0e3, force=force)
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [4.0, 4.33]}
    data["supports"][1]["fix"] = ["x", "y"]
    data["simulations"][0].update(objective=objective, **sim)
    if objective == "displacement":
        data["simulations"][0]["output"] = {"select": {"nearest": [8.0, 4.33]},
                                            "direction": [1.0, 0.0]}
    return data


@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
@pytest.mark.parametrize("objective", ["displacement", "work"])
@pytest.mark.parametrize("force", [-1e-3, -2.0], ids=["linear", "nonlinear"])
def test_adjoint_matches_central_differences(engine, objective, force):
    data = lever(force, objective)
    model = Model.from_case(parse_case(data))
    sim = model.simulations[0]
    rng = np.random.default_rng(5)
    chi = rng.uniform(0.2, 1.0, model.n)
    with engine_class(engine)() as eng, PerturbationPool("reference", {}, model) as pool:
        eng.setup(model)
        ev = eng.evaluate(chi)
        J, dJ, values = combine(model, ev)
        u = ev.results[sim.name].displacement
        fd, _ = fd_gradient(pool, model, sim, chi, ev)    # central, h = 1e-3 chi
    if force == -2.0:       # geometric nonlinearity: the response is not proportional to F
        lin = Model.from_case(parse_case(lever(-1e-3, objective)))
        with engine_class("reference")() as ref:
            ref.setup(lin)
            u_lin = ref.evaluate(chi).results[sim.name].displacement
        assert np.abs(u / 2e3 - u_lin).max() > 0.02 * np.abs(u_lin).max()
    assert J == pytest.approx(np.sum(sim.output * u)) and J == values[sim.name]
    d = model.design_mask
    err = np.linalg.norm(dJ[d] - fd[d]) / np.linalg.norm(fd[d])
    assert err < 1e-5, err
    assert np.sign(dJ[d]).tolist().count(-1) and np.sign(dJ[d]).tolist().count(1) or \
        objective == "work"                             # a mechanism's gradient has both signs


def test_maximised_displacement_flips_the_sense():
    data = lever(-1e-3, maximise=True)
    model = Model.from_case(parse_case(data))
    assert objective_of(model.simulations[0]).sense == -1


@pytest.mark.parametrize("change, key", [
    (lambda s: s.pop("output"), r"simulations\[0\].output'"),
    (lambda s: s["output"].update(direction=[0.0, 0.0]), r"output.direction'.*non-zero"),
    (lambda s: s["output"].update(direction=[1.0, 0.0, 0.0]), r"output.direction'.*2 numbers"),
    (lambda s: s.update(objective="compliance"), r"output'.*objective: displacement to go with it"),
])
def test_bad_displacement_objectives_are_refused(change, key):
    data = lever(-1e-3)
    change(data["simulations"][0])
    with pytest.raises(CaseError, match=key):
        parse_case(data)


def test_work_needs_a_force():
    data = lever(-1e-3, "work")
    sim = data["simulations"][0]
    sim["loads"] = [{"select": {"nearest": [4.0, 4.33]}, "displacement": [None, -0.01]}]
    with pytest.raises(CaseError, match="objective'.*force loads for objective work"):
        Model.from_case(parse_case(data))


def test_the_shipped_force_inverter_inverts():
    """cases/force_inverter.yaml (MMA, adjoint): 40 iterations already give a mechanism whose
    output moves against the input, with the solid ports and springs untouched."""
    from deto_engines.inputs.case import load_case
    from deto_engines.optimisation.optimiser import Optimiser
    from pathlib import Path
    case = load_case(Path(__file__).resolve().parents[1] / "cases/force_inverter.yaml",
                     {"optimiser": {"max_iterations": 40}})
    model = Model.from_case(case)
    sim = model.simulations[0]
    with engine_class("reference")() as eng:
        eng.setup(model)
        res = Optimiser(model, eng, case.optimiser).run()
    u = res.evaluation.results["push"].displacement
    u_in = u[np.flatnonzero(sim.force[:, 0])[0], 0]
    u_out = u[np.flatnonzero(sim.output[:, 0])[0], 0]
    assert res.history[0]["objective"] > 0                 # the uniform plate does not invert
    assert u_in > 0 and u_out < -0.5 * u_in, (u_in, u_out)  # this one does
    assert res.final_objective == pytest.approx(u_out)
    assert np.array_equal(res.chi[~model.design_mask], model.initial_design()[~model.design_mask])
    assert res.history[-1]["volume_fraction"] <= 0.3 + 1e-9
