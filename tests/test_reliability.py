"""Bad input and impossible results end in clear errors: non-finite numbers, loads that do no
work, mistyped engine options, spurious equilibria."""
import copy
import dataclasses

import numpy as np
import pytest

from conftest import beam_dict, model_of
from deto_engines.case import parse_case
from deto_engines.cli import main
from deto_engines.errors import CaseError, EngineError, UnsupportedCase
from deto_engines.registry import create_engine, engine_class


def mutate(path, value):
    data = beam_dict()
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, key", [
    (("filter", "radius"), float("nan"), "filter.radius"),
    (("optimiser", "tolerance"), float("nan"), "optimiser.tolerance"),
    (("interaction", "k0"), float("inf"), "interaction.k0"),
    (("design", "penalty"), float("nan"), "design.penalty"),
    (("geometry", "nelx"), float("inf"), "geometry.nelx"),
    (("geometry", "nelx"), float("nan"), "geometry.nelx"),
    (("geometry", "nelx"), 10 ** 12, "geometry"),
])
def test_non_finite_and_absurd_numbers_are_refused(path, value, key):
    with pytest.raises(CaseError, match=f"key '{key}'"):
        parse_case(mutate(path, value))


def test_non_finite_vectors_and_boolean_ids_are_refused():
    data = beam_dict()
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [float("nan"), float("nan")]}
    with pytest.raises(CaseError, match=r"loads\[0\].select.nearest'.*finite"):
        parse_case(data)
    data = beam_dict()
    data["simulations"][0]["loads"][0]["force"] = [0.0, float("inf")]
    with pytest.raises(CaseError, match=r"loads\[0\].force'"):
        parse_case(data)
    data = beam_dict()
    data["simulations"][0]["loads"][0]["select"] = {"ids": [True]}
    with pytest.raises(CaseError, match=r"select.ids'"):
        parse_case(data)


def test_loads_that_do_no_work_are_refused():
    data = beam_dict()
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [0.0, 0.0]}    # on the pin
    with pytest.raises(CaseError, match=r"simulations\[0\].loads\[0\]'.*does no work"):
        model_of(data)
    data = beam_dict()
    data["simulations"][0]["weight"] = 0.0
    with pytest.raises(CaseError, match="weight > 0"):
        parse_case(data)


def test_strain_energy_under_forces_points_to_compliance():
    data = beam_dict()
    data["simulations"][0]["objective"] = "strain_energy"
    with pytest.raises(CaseError, match=r"objective'.*compliance for a simulation loaded by"):
        parse_case(data)


@pytest.mark.parametrize("engine, options, expected", [
    ("reference", {"force_tolerance": "tight"}, "a finite number"),
    ("reference", {"linear_solver": "magic"}, "one of"),
    ("reference", {"warm_start": "yes"}, "true or false"),
    ("lammps", {"max_iterations": 2.5}, "a whole number"),
    ("lammps", {"static_solver": "fire"}, "one of"),
    ("yade", {"damping": float("nan")}, "a finite number"),
    ("liggghts", {"commands": "run 0"}, "a list of strings"),
])
def test_engine_options_are_checked_against_their_declaration(engine, options, expected):
    with pytest.raises(UnsupportedCase, match=f"option {next(iter(options))}.*{expected}"):
        create_engine(engine, options)


def test_command_line_engine_options_read_numbers_as_cases_do(tmp_path, capsys):
    import yaml
    path = tmp_path / "beam.yaml"
    data = beam_dict(nelx=10, nely=4)
    path.write_text(yaml.safe_dump(data))
    assert main(["evaluate", str(path), "--engine-option", "force_tolerance=1e-9"]) == 0
    assert main(["evaluate", str(path), "--engine-option", "force_tolerance=tight"]) == 2
    assert "option force_tolerance" in capsys.readouterr().err


def test_a_result_above_the_undeformed_potential_is_refused():
    """An engine that returns a saddle (here: the equilibrium mirrored, U the same, F.u < 0)
    gets an error, not a negative compliance."""
    base = engine_class("reference")

    class Mirrored(base):
        name = "mirrored"

        def _run(self, sim, chi):
            r = super()._run(sim, chi)
            return dataclasses.replace(r, displacement=-r.displacement,
                                       external_work=-r.external_work)
    model = model_of(beam_dict(nelx=10, nely=4))
    with Mirrored() as eng:
        eng.setup(model)
        with pytest.raises(EngineError, match=r"total potential U - F.u = .* above the "
                                              r"undeformed state"):
            eng.evaluate(np.ones(model.n))


def test_absurd_loads_are_flagged():
    model = model_of(beam_dict(nelx=20, nely=6, force=-1e6))
    with create_engine("reference") as eng:
        eng.setup(model)
        info = eng.evaluate(np.ones(model.n)).results["load"].info
    assert info["max_bond_strain"] > 0.5
    assert any("beyond 50%" in w for w in info["warnings"])
    model = model_of(copy.deepcopy(beam_dict(nelx=20, nely=6)))
    with create_engine("reference") as eng:
        eng.setup(model)
        assert "warnings" not in eng.evaluate(np.ones(model.n)).results["load"].info
