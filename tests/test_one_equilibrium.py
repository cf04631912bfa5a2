"""One equilibrium for every engine: on hard designs (0-1 designs, DETO_3D's own decks, loads
that strain bonds far, saturated laws) every built-in engine gives the same objective to 1e-6,
the same warnings and the same stability certificate, or the same refusal."""
import copy
import dataclasses
import shutil
from pathlib import Path

import numpy as np
import pytest

import deto_engines as deto
from deto_engines.inputs.deto_deck import import_deck
from deto_engines.common.errors import ConvergenceError
from deto_engines.common.geometry import hex2d
from deto_engines.optimisation.objectives import combine
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import engine_class
from deto_engines.testing import block_dict, engine_params

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"
ENGINES = ["reference", "lammps", "yade", "liggghts"]


def verdicts(model, chi, engines=ENGINES):
    """{engine: (J, warnings, stability) or ('refused', message)} of one design."""
    out = {}
    for name in engines:
        with deto.create_engine(name, {}) as eng:
            eng.setup(model)
            try:
                ev = eng.evaluate(chi)
            except ConvergenceError as e:
                out[name] = ("refused", e.message.split(":")[0])
                continue
            J = combine(model, ev, sensitivities=False)[0]
            info = [r.info for r in ev.results.values()]
            out[name] = (J, [w for i in info for w in i.get("warnings", [])],
                         [i["stability"] for i in info])
    return out


def assert_one_verdict(found, rel=1e-6):
    first = next(iter(found.values()))
    for name, v in found.items():
        if first[0] == "refused":
            assert v == first, (name, found)
            continue
        assert v[0] != "refused", (name, found)
        assert v[0] == pytest.approx(first[0], rel=rel), (name, found)
        assert v[1:] == first[1:], (name, found)
    return first


def far_cantilever(tmp_path, force, unit=1.0, chi_map="continuous", chi_min=1e-3):
    """A 30 x 10 cantilever in a particle file 500 D from the origin, in units of `unit`,
    clamped at its left end and loaded at the middle of its right end."""
    D = 2.0 * unit
    x = hex2d(30, 10, D) + np.array([500.0, -300.0]) * D
    path = tmp_path / "particles.csv"
    np.savetxt(path, x, delimiter=",", header="x,y", comments="")
    tip = [float(x[:, 0].max()), float(np.median(x[:, 1]))]
    return deto.Model.from_case(deto.parse_case({
        "name": "far-cantilever",
        "geometry": {"lattice": "file", "file": str(path), "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 50.0 / unit},
        "design": {"volume_fraction": 0.5, "chi_map": chi_map, "chi_min": chi_min},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, float(x[:, 0].min()) + 0.6 * D],
                                         [None, None]]}, "fix": ["x", "y"]}],
        "simulations": [{"name": "tip", "loads": [{"select": {"nearest": tip},
                                                    "force": [0.0, -force]}]}]}))


def optimised_binary(model, iterations=15):
    """The 0-1 design a short reference-engine optimisation of `model` thresholds to: a hard
    design of the kind every run ends with (solid members, void around them)."""
    settings = dataclasses.replace(model.case.optimiser, threshold=True)
    with deto.create_engine("reference", {}) as eng:
        eng.setup(model)
        return Optimiser(model, eng, settings).run(iterations).thresholded["chi"]


@pytest.mark.engine(*ENGINES)
@pytest.mark.parametrize("chi_map, chi_min, force", [
    ("continuous", 1e-3, 1e-3), ({"levels": 11}, 1e-2, 1e-3), ("continuous", 1e-3, 0.1)],
    ids=["continuous-1e-3", "levels-1e-2", "continuous-strained-past-20-percent"])
def test_thresholded_designs_of_a_far_cantilever_have_one_verdict(tmp_path, chi_map, chi_min,
                                                                  force):
    """A cantilever in mm units, 500 D from the origin, optimised for 40 iterations at a small
    load and thresholded, then loaded by `force`: the same objective on every engine, and at
    0.1 N (bonds strained past 20 %) the same warning."""
    design = optimised_binary(far_cantilever(tmp_path, 1e-3, 1e-3, chi_map, chi_min), 40)
    model = far_cantilever(tmp_path, force, 1e-3, chi_map, chi_min)
    J, warnings, _ = assert_one_verdict(verdicts(model, design))
    assert J != "refused" and bool(warnings) == (force > 0.01)


@pytest.mark.engine(*ENGINES)
def test_loads_that_strain_bonds_past_twenty_percent_get_one_warning(tmp_path):
    """The same solid cantilever pulled until its bonds strain past 20 %: every engine finds
    the same equilibrium and gives the same warning (interaction.max_strain)."""
    model = far_cantilever(tmp_path, 20.0)
    J, warnings, stability = assert_one_verdict(verdicts(model, np.ones(model.n)))
    assert warnings and "beyond interaction.max_strain 20%" in warnings[0]
    assert stability == ["positive definite"]


@pytest.mark.engine(*ENGINES)
def test_a_thresholded_3d_design_has_one_verdict():
    data = block_dict(nelx=8, nely=4, nelz=4, force=-0.3)
    data["design"]["chi_min"] = 1e-3
    model = deto.Model.from_case(deto.parse_case(data))
    J, _, _ = assert_one_verdict(verdicts(model, optimised_binary(model, 40)))
    assert J != "refused"


@pytest.mark.engine(*ENGINES)
def test_the_l_shape_0_1_design_agrees_on_every_engine():
    """DETO's L-shape tutorial (cases/l_shape_deto.yaml) after 20 LAMMPS iterations,
    thresholded (tests/data/l_shape_deto_01.npy): once 6.4 % apart between the reference
    engine (its own solver ladder: 68 s, 36 % bond strain) and the DEM engines."""
    model = deto.Model.from_case(deto.load_case(ROOT / "cases" / "l_shape_deto.yaml"))
    J, warnings, _ = assert_one_verdict(verdicts(model, np.load(DATA / "l_shape_deto_01.npy")))
    assert J == pytest.approx(0.03522637773, rel=1e-9) and not warnings


def imported(tmp_path, deck):
    src = tmp_path / "deck"
    shutil.copytree(DATA / "deto3d_original", src)
    import_deck(src / deck, tmp_path / "case" / (Path(deck).stem + ".yaml"),
                engine_class("lammps").run_script)
    case = deto.load_case(tmp_path / "case" / (Path(deck).stem + ".yaml"))
    return case, deto.Model.from_case(case)


@pytest.mark.slow
@pytest.mark.engine(*ENGINES)
def test_detos_sample_input_deck_has_one_verdict(tmp_path):
    """DETO_3D's test/sample_input.dat as it is (1 N per atom on chi 0.3, K = 100 N/m): the
    beam deflects by metres; every engine reaches the same stable equilibrium (once: 36.61 J
    of compliance on the reference engine, refused by the DEM engines) and warns of the same
    strains. Its objective pe is U - F.u (the load's energy counted), minus the compliance."""
    _, model = imported(tmp_path, "sample_input.dat")
    J, warnings, stability = assert_one_verdict(verdicts(model, model.initial_design()))
    assert J == pytest.approx(-32.44439098, rel=1e-8)
    assert "bond strains up to 72%" in warnings[0] and stability == ["positive definite"]


@pytest.mark.engine("lammps")           # the deck is imported by LAMMPS
@pytest.mark.parametrize("engine", engine_params(*ENGINES))
def test_detos_sparse_input_deck_runs_to_the_same_refusal(tmp_path, engine):
    """DETO_3D's test/sparse_input.dat: its objective -(y[138]+y[137]+y[259]) (the deflection
    of three particles, maximised) evaluates alike everywhere on its initial design
    (5.687530773e-3 m); optimised, its two-level chi map drops the particles around the load
    to void at iteration 3, where no equilibrium holds the load (void bonds 2e-4 N/m under
    0.05 N): every engine refuses that iteration, and says which it is."""
    case, model = imported(tmp_path, "sparse_input.dat")
    with deto.create_engine(engine, {}) as eng:
        eng.setup(model)
        J0 = combine(model, eng.evaluate(model.initial_design()), sensitivities=False)[0]
        assert J0 == pytest.approx(5.687530773e-3, rel=1e-8)
        with pytest.raises(ConvergenceError, match=r"iteration 3 of the optimisation: "
                           r"simulation 'Sim1' of case 'sparse_input': no stable equilibrium"):
            Optimiser(model, eng, case.optimiser).run(max_iterations=10)


@pytest.mark.slow
@pytest.mark.engine("lammps")
def test_a_saturated_weak_design_agrees_on_the_reference_engine_and_lammps():
    """The three-support beam's Weak law pressed 0.2 mm, on a thresholded design (10 OC
    iterations on the reference engine, tests/data/three_supports_weak_01.npy): bonds
    saturate, plain Newton fails, and the damped rungs of the one ladder reach the same stable
    equilibrium on both engines that carry the Weak law."""
    case = deto.load_case(ROOT / "cases" / "three_supports_30x15.yaml")
    raw = copy.deepcopy(case.raw)
    raw["interaction"]["potential"] = "weak"
    raw["design"]["chi_map"] = {"levels": 20}      # LAMMPS tabulates the law per level
    model = deto.Model.from_case(deto.parse_case(raw, ROOT / "cases" / "three_supports_30x15.yaml"))
    chi = np.load(DATA / "three_supports_weak_01.npy")
    assert chi.shape == (model.n,) and set(np.unique(chi)) == {model.chi_min, 1.0}
    found = verdicts(model, chi, ["reference", "lammps"])
    J, _, stability = assert_one_verdict(found)
    assert stability == ["positive definite"]


def test_the_large_3d_stability_check_agrees_with_the_inertia_count(monkeypatch):
    """Large 3D tangents (AMG-CG, no factor in memory) are certified by LOBPCG's lowest
    eigenpairs: on a block squeezed uniformly (2 % and 5 %: soft members buckle) it finds
    what the inertia of a symmetric factorisation counts; unsqueezed there is nothing to
    check."""
    import deto_engines.physics.tangent as tangent
    from deto_engines.physics.tangent import Tangent, stability
    model = deto.Model.from_case(deto.parse_case(block_dict(nelx=14, nely=7, nelz=5)))
    sim, k = model.simulations[0], model.bond_stiffness(
        np.random.default_rng(1).uniform(0.05, 1.0, model.n))
    free_map = Tangent.free_map((model.supported | sim.imposed).ravel())
    found = {}
    for squeeze in (0.0, 2e-2, 5e-2):
        u = -squeeze * (model.positions - model.positions.min(0))
        exact = stability(Tangent(model), k, u, free_map)
        monkeypatch.setattr(tangent, "ITERATIVE_FROM", 1000)
        found[squeeze] = (exact, stability(Tangent(model), k, u, free_map))
        monkeypatch.setattr(tangent, "ITERATIVE_FROM", 30_000)
    assert found[0.0] == ("linear range", "linear range")
    assert found[2e-2] == found[5e-2] == ("saddle", "saddle")
