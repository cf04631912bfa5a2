"""The shipped validation cases and studies: they load, and the fast ones reproduce the
thesis's qualitative findings."""
import copy
import re
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from deto_engines.inputs.case import load_case, parse_case, read_yaml
from deto_engines.physics.mechanics import internal_force
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import engine_class
from deto_engines.apps.study import load_study, run_study, set_key

from deto_engines.testing import same_topology, engine_params

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("path", sorted((ROOT / "studies").glob("*.yaml")), ids=lambda p: p.stem)
def test_studies_load(path):
    """Every shipped study's variants are cases whose set keys took effect."""
    data, base_path, base, variants = load_study(path)
    assert variants and len({v["label"] for v in variants}) == len(variants)
    for v in variants:
        d = copy.deepcopy(base)
        for k, val in v["set"].items():
            set_key(d, k, val, path)
        case = parse_case(d, base_path)
        assert Model.from_case(case).n > 0
        for k, val in v["set"].items():
            node = case.raw
            for part in re.findall(r"[^.\[\]]+", k):
                node = node[int(part)] if isinstance(node, list) else node[part]
            assert node == val, (v["label"], k)


def central_axis_beam(nelx=41, nely=17, force=-3000.0):
    """The geometric-nonlinearity case (Fig. 4.10) on a smaller lattice. As in the shipped case,
    the middle row is a full row (odd nelx, nely = 4k + 1): the supports and the load sit on it
    and the lattice is mirror-symmetric about it and about the centre line."""
    data = read_yaml(ROOT / "cases/geometric_nonlinearity.yaml", "a case")
    D = 1e-3
    w, h = nelx * D, (nely - 1) * np.sqrt(3) / 2 * D
    data["geometry"].update(nelx=nelx, nely=nely)
    data["supports"] = [{"select": {"nearest": [0.0, h / 2]}, "fix": ["y"]},
                        {"select": {"nearest": [w, h / 2]}, "fix": ["y"]},
                        {"select": {"nearest": [w / 2, h / 2]}, "fix": ["x"]}]
    data["simulations"][0]["loads"] = [{"select": {"nearest": [w / 2, h / 2]},
                                        "force": [0.0, force]}]
    data["optimiser"] = {"max_iterations": 30, "stop": ["change"]}
    return data


def optimise(data, engine):
    case = parse_case(copy.deepcopy(data))
    model = Model.from_case(case)
    with engine_class(engine)() as eng:
        eng.setup(model)
        return Optimiser(model, eng, case.optimiser).run().chi


@pytest.mark.engine("linear")
def test_geometric_nonlinearity_rollers_vs_pins():
    """Fig. 4.10: with a linear solve rollers and pins give the same design; the geometrically
    exact engine gives visibly different ones (catenary action of the pins)."""
    rollers = central_axis_beam()
    pins = copy.deepcopy(rollers)
    pins["supports"][0]["fix"] = pins["supports"][1]["fix"] = ["x", "y"]
    lin_r, lin_p = optimise(rollers, "linear"), optimise(pins, "linear")
    assert np.abs(lin_r - lin_p).max() < 1e-6
    ref_r, ref_p = optimise(rollers, "reference"), optimise(pins, "reference")
    assert same_topology(ref_r, ref_p, 0.6) < 0.9


@pytest.mark.slow
def test_penalty_study_orders_the_objective(tmp_path):
    """Table 4.2: final c grows with the penalty (here on a 40 x 14 version of the 75 x 25 case)."""
    study = tmp_path / "penalty.yaml"
    case = read_yaml(ROOT / "cases/penalty_75x25.yaml", "a case")
    case["geometry"].update(nelx=40, nely=14)
    case["supports"][1]["select"]["nearest"] = [0.04, 0.0]
    case["simulations"][0]["loads"][0]["select"]["nearest"] = [0.02, 0.0113]
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(case))
    study.write_text(yaml.safe_dump({"name": "penalty", "case": "case.yaml",
                                     "parameter": "design.penalty", "values": [1, 2, 3],
                                     "fit": "exponential"}))
    rows, out = run_study(study, tmp_path / "out")
    c = [r["final_objective"] for r in rows]
    assert c[0] < c[1] < c[2]
    assert all(r["k3"] > 0 for r in rows)
    for name in ("summary.csv", "summary.md", "designs.png", "convergence.png"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())   # what a result is traced to
    assert summary["study_file"] == str(study) and summary["deto_version"]
    assert [r["final_objective"] for r in summary["rows"]] == c
    assert all(r["engine_version"].startswith("scipy") for r in summary["rows"])


@pytest.mark.slow
def test_an_interrupted_study_resumes_where_its_variants_stopped(tmp_path):
    """A study stopped after 3 iterations and resumed to 6 gives each variant the history of
    a study run straight to 6 (the checkpoints carry chi, history and the optimiser state)."""
    case = read_yaml(ROOT / "cases/penalty_75x25.yaml", "a case")
    case["geometry"].update(nelx=30, nely=10)
    case["supports"][1]["select"]["nearest"] = [0.03, 0.0]
    case["simulations"][0]["loads"][0]["select"]["nearest"] = [0.015, 0.0078]
    case["optimiser"]["stop"] = ["change"]
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(case))
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"name": "p", "case": "case.yaml",
                                     "parameter": "design.penalty", "values": [1, 3]}))
    run_study(study, tmp_path / "interrupted", max_iterations=3)
    labels = ("design.penalty=1", "design.penalty=3")
    before = [(tmp_path / "interrupted" / label / "history.csv").read_text().splitlines()
              for label in labels]
    resumed, _ = run_study(study, tmp_path / "interrupted", max_iterations=6, resume=True)
    straight, _ = run_study(study, tmp_path / "straight", max_iterations=6)
    for a, b in zip(resumed, straight):
        assert a["iterations"] == b["iterations"] == 6
        assert a["final_objective"] == pytest.approx(b["final_objective"], rel=1e-9)
    for label, first in zip(labels, before):
        rows = [(tmp_path / d / label / "history.csv").read_text().splitlines()
                for d in ("interrupted", "straight")]
        assert len(rows[0]) == len(rows[1]) == 8      # header and iterations 0..6
        assert rows[0][:4] == first[:4]               # kept, timings too: not run again


def test_a_failed_variant_is_reported_and_the_others_run(tmp_path):
    """A variant whose engine cannot solve (one Newton iteration, one load step, no
    relaxation) is an error row in the summary and a warning on stderr; the other variant
    still runs and the study ends normally."""
    import subprocess
    import sys
    case = read_yaml(ROOT / "cases/penalty_75x25.yaml", "a case")
    case["geometry"].update(nelx=20, nely=8)
    case["supports"][1]["select"]["nearest"] = [0.02, 0.0]
    case["simulations"][0]["loads"][0]["select"]["nearest"] = [0.01, 0.006]
    case["optimiser"]["max_iterations"] = 2
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(case))
    study = tmp_path / "study.yaml"
    starved = {"engine": {"name": "reference", "options": {
        "newton_iterations": 1, "max_load_steps": 1, "relax_iterations": 0}}}
    study.write_text(yaml.safe_dump({"name": "s", "case": "case.yaml", "variants": [
        {"label": "starved", "set": starved}, {"label": "plain", "set": {}}]}))
    proc = subprocess.run([sys.executable, "-m", "deto_engines", "study", str(study), "--quiet",
                           "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "warning: variant 'starved' failed: [reference]" in proc.stderr
    rows = json.loads((tmp_path / "out/summary.json").read_text())["rows"]
    assert "error" in rows[0] and rows[1]["iterations"] == 2


STATIC_CASES = sorted(p for p in (ROOT / "cases").glob("*.yaml")
                      if load_case(p).engine == "reference")


@pytest.mark.slow
@pytest.mark.parametrize("path", STATIC_CASES, ids=lambda p: p.stem)
def test_shipped_cases_run_on_the_reference_engine(path):
    """Every case written for the reference engine runs an iteration on it (the impact case
    names LAMMPS and has its own test below)."""
    case = load_case(path, {"optimiser": {"threshold": False}})   # one iteration's 0-1 design
                                                                    # is not the point here
    model = Model.from_case(case)
    with engine_class("reference")() as eng:
        eng.setup(model)
        assert np.isfinite(Optimiser(model, eng, case.optimiser).run(1).final_objective)


def test_cases_for_other_engines_are_refused_by_the_reference_engine_clearly():
    from deto_engines.common.errors import UnsupportedCase
    case = load_case(ROOT / "cases/impact_fracture.yaml")
    with engine_class("reference")() as eng, pytest.raises(UnsupportedCase,
                                                           match="breakable bonds.*dynamic"):
        eng.setup(Model.from_case(case))


def test_two_load_cantilever_is_symmetric():
    """Fig. 5.4: C = 0.5 C_up + 0.5 C_down on one design gives a design mirror-symmetric about
    the mid-height (the single-load designs are not)."""
    from scipy.spatial import cKDTree
    case = load_case(ROOT / "cases/two_load_cantilever.yaml")
    model = Model.from_case(case)
    with engine_class("reference")() as eng:
        eng.setup(model)
        chi = Optimiser(model, eng, case.optimiser).run(30).chi
    p = model.positions
    mirrored = p.copy()
    mirrored[:, 1] = p[:, 1].max() + p[:, 1].min() - p[:, 1]
    dist, partner = cKDTree(p).query(mirrored)
    assert dist.max() < 1e-9
    assert np.abs(chi - chi[partner]).max() < 1e-6
    assert np.ptp(chi) > 0.9                                   # a real 0-1 design


@pytest.mark.slow
@pytest.mark.engine("lammps")
def test_impact_fracture_case_runs_end_to_end():
    """Ch. 5.5 on LAMMPS: breakable bonds, Hertz contact, finite differences for the impact and
    direct sensitivities for the static load, two OC iterations."""
    case = load_case(ROOT / "cases/impact_fracture.yaml")
    model = Model.from_case(case)
    with engine_class("lammps")(**case.engine_options) as eng:
        eng.setup(model)
        res = Optimiser(model, eng, case.optimiser).run(2)
        impact = res.evaluation.results["impact"]
    # two steps on a discontinuous objective need not lower it (the 20-iteration study does):
    # check that both simulations ran and fed a finite, volume-preserving update
    assert len(res.history) == 3 and all(np.isfinite(r["objective"]) for r in res.history)
    assert impact.info["broken"] > 0 and impact.series["fracture"][-1] > 0
    assert res.evaluation.results["static"].external_work > 0
    assert abs(res.history[-1]["volume_fraction"] - case.design.volume_fraction) < 1e-6
    assert np.ptp(res.chi) > 0.1


@pytest.mark.engine("lammps")
def test_impact_fracture_45x15_weights_normalise_the_uniform_design():
    """The thesis-scale impact case (too long for a test to optimise: ~670 impact runs per
    iteration) runs both simulations, breaks bonds, and its weights are 0.5 / C_s of the
    uniform design, as its comments say."""
    case = load_case(ROOT / "cases/impact_fracture_45x15.yaml")
    model = Model.from_case(case)
    with engine_class("lammps")(**case.engine_options) as eng:
        eng.setup(model)
        ev = eng.evaluate(model.initial_design())
    from deto_engines.optimisation.objectives import combine
    J, _, values = combine(model, ev, sensitivities=False)
    assert ev.results["impact"].info["broken"] > 0
    for sim in model.simulations:
        assert sim.weight * values[sim.name] == pytest.approx(0.5, rel=1e-2)
    assert J == pytest.approx(1.0, rel=1e-2)


@pytest.mark.slow
def test_doubly_fixed_beam_follows_its_loading_path():
    """The case solves each design in 8 load steps from rest: the equilibrium it reaches is
    the one of a finer path (32 steps). A single step from rest reaches it too, because
    each load step starts from the tangent's predictor: without it, one Newton step from
    rest landed on a spurious state holding 8.56 J at this settlement (measured)."""
    case = load_case(ROOT / "cases/doubly_fixed_beam.yaml")
    model = Model.from_case(case)
    energies = []
    for steps in (1, 8, 32):
        options = {**case.engine_options, "min_load_steps": steps}
        with engine_class("reference")(**options) as eng:
            eng.setup(model)
            energies.append(eng.evaluate(model.initial_design()).results["settle"].strain_energy)
    assert energies[0] == pytest.approx(energies[2], rel=1e-8)
    assert energies[1] == pytest.approx(energies[2], rel=1e-8)
    assert energies[2] < 0.1                 # J; the spurious single-step state held 8.56 J


@pytest.mark.slow
def test_doubly_fixed_beams_weak_design_with_near_void_bonds_solves():
    """The study's Weak variant on its run's 8th design (tests/data), where near-void
    particles sit in compressed regions. With the Weak law on every bond (linear_below 0) the
    solve had not reached equilibrium after 10 minutes: the void particles drifted by 5 to
    7 mm at half the settlement (measured).
    With the default interaction.linear_below the study's 16 damped load steps converge, with
    no bond past 50 % strain, and J moves by 2e-5 between thresholds 1e-7 and 1e-6."""
    data, base_path, base, variants = load_study(ROOT / "studies/doubly_fixed_beam.yaml")
    weak = next(v for v in variants if v["label"] == "Weak")
    energies = {}
    for threshold in (1e-7, None):
        d = copy.deepcopy(base)
        for key, value in weak["set"].items():
            set_key(d, key, value, ROOT / "studies/doubly_fixed_beam.yaml")
        if threshold is not None:
            d["interaction"]["linear_below"] = threshold
        case = parse_case(d, base_path)
        model = Model.from_case(case)
        assert model.linear_below == (threshold or 1e-6)
        with engine_class("reference")(**case.engine_options) as eng:
            eng.setup(model)
            result = eng.evaluate(np.load(ROOT / "tests/data/doubly_fixed_weak_it7.npy")
                                  ).results["settle"]
        assert result.info["displacement_error"] <= 1e-6
        assert result.info["load_steps"] == 16 and result.info["max_bond_strain"] < 0.5
        energies[threshold] = result.strain_energy
    assert energies[1e-7] == pytest.approx(energies[None], rel=1e-4)


@pytest.mark.slow
def test_a_stalled_damped_load_step_is_relaxed_to_equilibrium():
    """The study's Weak variant on its run's 9th design (tests/data): grey particles (chi
    0.05) along the compressed top edge saturate (a s = -52) and damped Newton stalls at
    7.4e-7 at load step 11 of 16, on every path. L-BFGS on the total potential (_relax)
    takes it on, and Newton converges from there (measured: 49 s in all)."""
    data, base_path, base, variants = load_study(ROOT / "studies/doubly_fixed_beam.yaml")
    d = copy.deepcopy(base)
    for key, value in next(v for v in variants if v["label"] == "Weak")["set"].items():
        set_key(d, key, value, ROOT / "studies/doubly_fixed_beam.yaml")
    case = parse_case(d, base_path)
    model = Model.from_case(case)
    with engine_class("reference")(**case.engine_options) as eng:
        eng.setup(model)
        result = eng.evaluate(np.load(ROOT / "tests/data/doubly_fixed_weak_it8.npy")
                              ).results["settle"]
    assert result.info["relaxed"] > 0 and result.info["load_steps"] == 16
    assert result.info["displacement_error"] <= 1e-6
    f_int, _ = internal_force(model, model.bond_stiffness(
        np.load(ROOT / "tests/data/doubly_fixed_weak_it8.npy")), result.displacement)
    free = ~(model.supported | model.simulations[0].imposed)
    assert np.abs(f_int[free]).max() <= 1e-7 * np.abs(f_int).max()


@pytest.mark.slow
@pytest.mark.parametrize("engine", engine_params("lammps", "yade", "liggghts"))
def test_deto_l_shape_runs_to_the_end_on_every_engine(engine):
    """DETO_3D's documented L-shape (1892 particles from a file, DETO's chi map): the DEM
    engines follow the reference engine's whole optimisation, iteration for iteration."""
    case = load_case(ROOT / "cases/l_shape_deto.yaml")
    model = Model.from_case(case)
    assert model.n == 1892
    results = {}
    for name in ("reference", engine):
        with engine_class(name)() as eng:
            eng.setup(model)
            results[name] = Optimiser(model, eng, case.optimiser).run()
    ref, dem = results["reference"], results[engine]
    assert dem.converged and dem.iterations == ref.iterations
    assert abs(dem.final_objective - ref.final_objective) <= 1e-6 * ref.final_objective
    J01 = ref.thresholded["objective"]                  # the 0-1 design, on both engines
    assert abs(dem.thresholded["objective"] - J01) <= 1e-6 * J01
    assert np.array_equal(dem.chi > 0.5, ref.chi > 0.5)


def test_a_bifurcation_on_the_loading_path_is_left_along_its_unstable_direction():
    """The settlement study's Weak design (tests/data, optimised at 0.1 mm) settled by
    0.2 mm, past its maximum force: solved from rest, every path ends on a saddle (plain
    Newton at 1-256 load steps, damped steps at 4 and 64), its symmetric equilibrium. The
    engine steps off the last saddle along its unstable direction and descends to a stable
    equilibrium: forces balance, the tangent's lowest eigenvalue is not negative, the
    displacement is not symmetric (a shear band on one side), and it is the state that
    following the loading path in 8 warm-started steps reaches (measured: the same U to
    1e-15)."""
    from scipy.spatial import cKDTree

    from deto_engines.apps.curve import load_path
    from deto_engines.physics.tangent import Tangent
    d = read_yaml(ROOT / "cases/settlement.yaml", "a case")
    d["interaction"]["potential"] = "weak"
    d["simulations"][0]["loads"][0]["displacement"] = [None, -2e-4]
    model = Model.from_case(parse_case(d, ROOT / "cases/settlement.yaml"))
    chi = np.load(ROOT / "tests/data/settlement_weak.npy")
    with engine_class("reference")(warm_start=False) as eng:
        eng.setup(model)
        result = eng.evaluate(chi).results["settle"]
    assert result.info["saddles_left"] >= 1
    sim, k = model.simulations[0], model.bond_stiffness(chi)
    fixed = (model.supported | sim.imposed).ravel()
    u = result.displacement
    f_int, _ = internal_force(model, k, u)
    assert np.abs(f_int.ravel()[~fixed]).max() <= 1e-7 * np.abs(f_int).max()
    K = Tangent(model).matrix(k, u, Tangent.free_map(fixed))
    lowest = np.linalg.eigvalsh(K.toarray())[0]     # 3,600 DOFs: dense is exact enough
    assert lowest > -1e-9 * abs(K.diagonal()).max()
    p = model.positions
    mirrored = p * [-1, 1] + [p[:, 0].min() + p[:, 0].max(), 0]
    partner = cKDTree(p).query(mirrored)[1]
    assert np.abs(u[partner, 1] - u[:, 1]).max() > 0.1 * np.abs(u).max()
    with engine_class("reference")(warm_start=True) as eng:
        eng.setup(model)
        path = load_path(eng, model, "settle", chi, steps=8)
    assert path["strain_energy"] == pytest.approx(result.strain_energy, rel=1e-8)
