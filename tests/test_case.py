"""Case files: documented errors, and unit-system independence."""
import copy
from dataclasses import replace

import numpy as np
import pytest
import yaml

from deto_engines import CaseError, load_case, parse_case
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict


def write(tmp_path, data, name="case.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if isinstance(data, dict) else data)
    return p


def test_shipped_cases_load():
    from pathlib import Path
    for path in sorted(Path(__file__).parent.parent.glob("cases/*.yaml")):
        case = load_case(path)
        assert Model.from_case(case).n > 0


def test_scientific_notation_without_dot(tmp_path):
    p = write(tmp_path, "name: t\ngeometry: {lattice: hex2d, nelx: 6, nely: 4, diameter: 1e-3}\n"
                        "interaction: {potential: harmonic, k0: 1e8}\ndesign: {volume_fraction: 0.5}\n"
                        "simulations: [{name: s, loads: [{select: {ids: [1]}, force: [1, 0]}]}]\n")
    case = load_case(p)
    assert case.interaction.k0 == 1e8 and case.geometry.diameter == 1e-3


@pytest.mark.parametrize("mutate, key, expected", [
    (lambda d: d.pop("geometry"), "geometry", "required"),
    (lambda d: d["interaction"].update(k0="stiff"), "interaction.k0", "a number"),
    (lambda d: d["interaction"].update(k0=-1.0), "interaction.k0", "> 0"),
    (lambda d: d["interaction"].update(potential="morse"), "interaction.potential", "one of"),
    (lambda d: d["interaction"].update(potential="weak"), "interaction.a", "required"),
    (lambda d: d["interaction"].update(potential="weak", a=4e5, linear_below=2.0),
     "interaction.linear_below", "in [0.0, 1.0]"),
    (lambda d: d["geometry"].update(lattice="cubic"), "geometry.lattice", "one of"),
    (lambda d: d["geometry"].update(nelx=2.5), "geometry.nelx", "an integer"),
    (lambda d: d["design"].update(volume_fraction=1.5), "design.volume_fraction", "in [0.0, 1.0]"),
    (lambda d: d["design"].update(chi_map={"levels": 1}), "design.chi_map.levels", "in [2"),
    (lambda d: d["design"].update(chi_map="quantised"), "design.chi_map", "continuous"),
    (lambda d: d.update(filtr={"radius": 1}), "filtr", "known keys"),
    (lambda d: d["supports"][0].update(fix=["w"]), "supports[0].fix", "axes"),
    (lambda d: d["supports"][0].update(select={"nearest": [0.0]}),
     "supports[0].select.nearest", "a list of 2 numbers"),
    (lambda d: d["simulations"][0].update(type="quasi"), "simulations[0].type", "one of"),
    (lambda d: d["simulations"][0]["loads"][0].update(displacement=[0, 1]),
     "simulations[0].loads[0]", "exactly one of"),
    (lambda d: d["simulations"][0].update(loads=[]), "simulations[0].loads", "at least one"),
    (lambda d: d["simulations"][0].update(objective="stress"), "simulations[0].objective", "one of"),
    (lambda d: d["optimiser"].update(stop=["never"]), "optimiser.stop", "rule"),
    (lambda d: d["simulations"][0].update(objective="expression"),
     "simulations[0].expression", "formula"),
    (lambda d: d["simulations"][0].update(objective="expression", expression="max(kinetic)"),
     "simulations[0].expression", "unknown name 'kinetic'"),
    (lambda d: d["simulations"][0].update(objective="expression", expression="__import__('os')"),
     "simulations[0].expression", "only the functions"),
    (lambda d: d["simulations"][0].update(objective="expression", expression="work.real"),
     "simulations[0].expression", "'Attribute' is not allowed"),
    (lambda d: d["simulations"][0].update(objective="expression", expression="work",
                                          sensitivity="direct"),
     "simulations[0].sensitivity", "finite_difference"),
    (lambda d: d["simulations"][0].update(expression="work"), "simulations[0].expression",
     "objective: expression"),
    (lambda d: d["simulations"][0].update(
        objective="expression", expression="e",
        quantities={"e": {"expression": "c_x", "dimension": "velocity"}}),
     "simulations[0].quantities.e.dimension", "one of"),
    (lambda d: d["simulations"][0].update(
        objective="expression", expression="work",
        quantities={"work": {"expression": "c_x", "dimension": "energy"}}),
     "simulations[0].quantities.work", "identifier other than the built-in"),
    (lambda d: d["simulations"][0]["loads"][0].update(select={"box": [[1, 2], [3, 4]]}),
     "simulations[0].loads[0].select", "at least one particle"),
])
def test_bad_case_errors_name_file_key_and_expectation(tmp_path, mutate, key, expected):
    data = beam_dict()
    mutate(data)
    p = write(tmp_path, data)
    with pytest.raises(CaseError) as err:
        Model.from_case(load_case(p))
    msg = str(err.value)
    assert str(p) in msg and f"'{key}'" in msg and expected in msg, msg


def test_invalid_yaml_and_missing_file(tmp_path):
    with pytest.raises(CaseError, match="valid YAML"):
        load_case(write(tmp_path, "name: [unclosed"))
    with pytest.raises(CaseError, match="readable YAML file"):
        load_case(tmp_path / "nope.yaml")


def scaled(data, length, force):
    """The same case in another unit system: lengths x length, forces x force."""
    d = copy.deepcopy(data)
    d["geometry"]["diameter"] *= length
    d["interaction"]["k0"] *= force / length
    d["filter"]["radius"] *= length
    for s in d["supports"]:
        s["select"]["nearest"] = [c * length for c in s["select"]["nearest"]]
    for ld in d["simulations"][0]["loads"]:
        ld["select"]["nearest"] = [c * length for c in ld["select"]["nearest"]]
        ld["force"] = [c * force for c in ld["force"]]
    return d


@pytest.mark.parametrize("length, force", [(1e3, 1e-3), (1e3, 1.0), (1.0, 1e-6), (1e-2, 1e6)])
def test_unit_systems_give_the_same_design(length, force):
    """SI vs mm/kN (and others): same design, objectives differ by the energy unit only."""
    base = beam_dict(nelx=20, nely=6, force=-1000.0)
    runs = []
    for data in (base, scaled(base, length, force)):
        case = parse_case(data)
        model = Model.from_case(case)
        with ReferenceEngine() as eng:
            eng.setup(model)
            runs.append(Optimiser(model, eng, replace(case.optimiser, max_iterations=8)).run())
    a, b = runs
    assert np.allclose(a.chi, b.chi, rtol=0, atol=1e-9)
    J_a = np.array([r["objective"] for r in a.history])
    J_b = np.array([r["objective"] for r in b.history])
    assert np.allclose(J_b, J_a * force * length, rtol=1e-9)


@pytest.mark.parametrize("units, energy, stress2, stress3", [
    ("SI", "J", "N/m", "Pa"), ("mm-N-s", "mJ", "N/mm", "MPa"),
    ({"length": "mm", "force": "kN", "time": "ms"}, "kN·mm", "kN/mm", "kN/mm²")])
def test_units_name_every_derived_quantity(units, energy, stress2, stress3):
    case = parse_case({**beam_dict(), "units": units})
    assert case.units.of("energy") == energy
    assert case.units.of("stress", 2) == stress2 and case.units.of("stress", 3) == stress3
    assert case.units.label("objective", "energy") == f"objective [{energy}]"


def test_a_case_without_units_is_labelled_in_words():
    units = parse_case(beam_dict()).units
    assert not units.stated and units.label("objective", "energy") == \
        "objective, energy (case units)"


@pytest.mark.parametrize("units", ["cgs", {"length": "m"}, {"length": "m", "force": "N",
                                                           "time": "s\n"}, 3])
def test_units_that_are_no_system_are_refused(units):
    with pytest.raises(CaseError, match="units"):
        parse_case({**beam_dict(), "units": units})
