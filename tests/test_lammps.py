"""The LAMMPS engine against the reference engine (real LAMMPS runs)."""
import copy

import numpy as np
import pytest

from deto_engines.common.errors import ConvergenceError, EngineError, UnsupportedCase
from deto_engines.optimisation.objectives import combine
from deto_backends.lammps import LammpsEngine
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import optimisation_agreement, agree, beam_dict, block_dict, evaluate, model_of, random_design, rel

pytestmark = pytest.mark.engine("lammps")


@pytest.mark.parametrize("seed", [0, 1])
def test_random_design_2d_beam_linear_load(seed):
    e_obj, e_sens, umax = agree(LammpsEngine(), beam_dict(nelx=30, nely=10, force=-1.0), seed)
    assert umax < 1e-2 * 1e-3          # linear response: u << D
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_random_design_3d_block_linear_load():
    e_obj, e_sens, _ = agree(LammpsEngine(), block_dict(force=-1.0))
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_random_design_2d_beam_geometric_nonlinearity():
    data = beam_dict(nelx=30, nely=10, force=-1.0)
    m = model_of(data)
    chi = random_design(m, 0)
    # scale the load so that u_max is ~2 % of the span
    _, _ = evaluate(ReferenceEngine(), m, chi)
    probe, _ = evaluate(ReferenceEngine(), m, chi)
    factor = 0.02 * 0.03 / np.abs(probe.results["load"].displacement).max()
    data["simulations"][0]["loads"][0]["force"] = [0.0, -factor]
    m = model_of(data)
    ev_r, (Jr, dr, _) = evaluate(ReferenceEngine(), m, chi)
    ev_l, (Jl, dl, _) = evaluate(LammpsEngine(), m, chi)
    u = ev_r.results["load"].displacement
    assert np.abs(u).max() > 0.01 * 0.03
    assert abs(Jl - Jr) / abs(Jr) < 1e-3 and rel(dl, dr) < 1e-3


def test_imposed_displacement_and_weak_potential():
    data = beam_dict(nelx=20, nely=6)
    data["interaction"] = {"potential": "weak", "k0": 1e8, "a": 4e5}
    data["design"]["chi_map"] = {"levels": 11}     # tabulated laws: one table per level pair
    data["simulations"][0]["loads"] = [{"select": {"nearest": [0.01, 0.00433]},
                                        "displacement": [None, -2e-6]}]
    data["simulations"][0]["objective"] = "strain_energy"
    e_obj, e_sens, _ = agree(LammpsEngine(), data)
    assert e_obj < 1e-4 and e_sens < 1e-3


def test_weak_force_law_single_bond(tmp_path):
    a, k0 = 4.0e5, 1.0e8
    f = tmp_path / "pair.csv"
    f.write_text("x,y\n0,0\n0.001,0\n")
    for F in (0.1 * k0 / a, 0.5 * k0 / a, 0.9 * k0 / a):
        data = {"name": "bond", "geometry": {"lattice": "file", "file": str(f), "diameter": 1e-3},
                "interaction": {"potential": "weak", "k0": k0, "a": a},
                "design": {"volume_fraction": 0.5, "chi_map": {"levels": 2}},
                "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                             {"select": {"ids": [2]}, "fix": ["y"]}],
                "simulations": [{"name": "load", "loads": [{"select": {"ids": [2]},
                                                            "force": [F, 0.0]}]}]}
        m = model_of(data)
        ev, _ = evaluate(LammpsEngine(force_tolerance=1e-12), m, np.ones(2))
        s = ev.results["load"].displacement[1, 0]
        assert abs(s - np.arctanh(a * F / k0) / a) <= 1e-6 * abs(s)
        assert np.isclose(ev.results["load"].strain_energy,
                          k0 / a**2 * np.log(np.cosh(a * s)), rtol=1e-6)


@pytest.mark.parametrize("linear_below", [None, 0.0])
def test_near_void_bond_follows_lin_below_linear_below(tmp_path, linear_below):
    # interaction.linear_below (default 1e-6 for the saturating laws): a bond between two
    # particles at chi 0.02 (k = 1.6e-7 k0) stretches linearly on both engines; with 0 it
    # keeps the Weak law. 0.9 of its saturation force tells the two apart by a factor 1.6.
    a, k0, chi = 4.0e5, 1.0e8, 0.02
    f = tmp_path / "pair.csv"
    f.write_text("x,y\n0,0\n0.001,0\n")
    k = chi ** 4 * k0
    F = 0.9 * k / a
    interaction = {"potential": "weak", "k0": k0, "a": a}
    if linear_below is not None:
        interaction["linear_below"] = linear_below
    data = {"name": "bond", "geometry": {"lattice": "file", "file": str(f), "diameter": 1e-3},
            "interaction": interaction,
            "design": {"volume_fraction": 0.5, "chi_min": chi, "chi_map": {"levels": 2}},
            "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                         {"select": {"ids": [2]}, "fix": ["y"]}],
            "simulations": [{"name": "load", "loads": [{"select": {"ids": [2]},
                                                        "force": [F, 0.0]}]}]}
    m = model_of(data)
    want = np.arctanh(0.9) / a if linear_below == 0.0 else F / k
    for engine in (ReferenceEngine(accuracy=1e-12), LammpsEngine(force_tolerance=1e-12)):
        ev, _ = evaluate(engine, m, np.full(2, chi))
        s = ev.results["load"].displacement[1, 0]
        assert abs(s - want) <= 1e-6 * want, (engine.name, s, want)


def test_weak_potential_needs_levels():
    data = beam_dict(nelx=10, nely=4)
    data["interaction"] = {"potential": "weak-t", "k0": 1e8, "a": 4e5}
    with pytest.raises(UnsupportedCase, match="chi map with levels"):
        evaluate(LammpsEngine(), model_of(data), np.ones(38))


def test_pair_table_equals_per_bond_types():
    data = beam_dict(nelx=20, nely=6, force=-1.0)
    data["design"]["chi_map"] = {"levels": 11}
    m = model_of(data)
    assert m.chi_map.n_pairs == 66
    chi = random_design(m, 4)
    eng = LammpsEngine()
    with eng:
        eng.setup(m)
        assert eng.pair_table
        J_table = combine(m, eng.evaluate(chi))[0]
        n_types = eng.lmp.extract_setting("nbondtypes")
        assert n_types == 66
    continuous = copy.deepcopy(data)
    continuous["design"]["chi_map"] = "continuous"
    mc = model_of(continuous)
    J_cont = combine(mc, evaluate(LammpsEngine(), mc, m.chi_map.quantise(chi))[0])[0]
    J_ref = combine(m, evaluate(ReferenceEngine(), m, chi)[0])[0]
    assert abs(J_table - J_cont) / J_cont < 1e-7 and abs(J_table - J_ref) / J_ref < 1e-6


def test_warm_start_and_cache():
    m = model_of(beam_dict(nelx=20, nely=6, force=-1.0))
    chi = random_design(m, 5)
    with LammpsEngine(warm_start=True) as eng:
        eng.setup(m)
        first = eng.evaluate(chi)
        assert eng.evaluate(chi.copy()) is first           # cached on the design
        second = eng.evaluate(np.clip(chi + 0.02, 0, 1))
        assert second.results["load"].info["warm_start"]
        assert second.results["load"].info["residual"] <= 1e-8


def test_non_convergence_is_an_error():
    m = model_of(beam_dict(nelx=20, nely=6, force=-1.0))
    with pytest.raises(ConvergenceError, match=r"\[lammps\].*residual.*LAMMPS: Stopping criterion"):
        evaluate(LammpsEngine(static_solver="minimize", max_iterations=5, restarts=1), m,
                 np.ones(m.n))


def test_lammps_errors_become_exceptions():
    m = model_of(beam_dict(nelx=10, nely=4))
    with pytest.raises(EngineError, match="LAMMPS command 'fix bad all nosuchfix' failed"):
        evaluate(LammpsEngine(commands=["fix bad all nosuchfix"]), m, np.ones(m.n))


@pytest.mark.slow
def test_full_optimisation_matches_reference():
    same, dJ = optimisation_agreement("lammps", 60, 20)
    assert same >= 0.95 and dJ < 0.02


def test_objective_from_lammps_variables():
    """`quantities` are LAMMPS equal-style formulas (computes from engine option `commands`),
    read back in the case's units: the bond energy of a static solve gives the compliance, the
    kinetic energy of a dynamic run equals the one formed from the trajectory."""
    D = 1e-3
    data = beam_dict(nelx=12, nely=4, force=-2.0, k0=3e4)
    data["interaction"]["density"] = 7800.0
    data["simulations"][0].update(objective="expression", expression="work - ebond",
                                  quantities={"ebond": {"expression": "c_eb",
                                                        "dimension": "energy"}})
    data["simulations"].append({
        "name": "shake", "type": "dynamic", "timestep": 2e-7, "steps": 300, "record_every": 30,
        "objective": "expression", "expression": "max(ke)",
        "quantities": {"ke": {"expression": "c_ke", "dimension": "energy"}},
        "loads": [{"select": {"nearest": [6 * D, 0.0]}, "velocity": [0.0, -0.5]}]})
    model = model_of(data)
    options = {"commands": ["compute eb all pe bond", "compute ke all ke"]}
    with LammpsEngine(**options) as eng:
        eng.setup(model)
        ev = eng.evaluate(model.initial_design())
    static, shake = ev.results["load"], ev.results["shake"]
    assert rel(static.quantities["ebond"], static.strain_energy) < 1e-9
    assert rel(shake.quantities["ke"], shake.series["kinetic"]) < 1e-9
    assert shake.series["kinetic"].max() > 0
    _, _, values = combine(model, ev, sensitivities=False)
    assert rel(values["load"], static.external_work - static.strain_energy) < 1e-9
    assert values["shake"] == pytest.approx(shake.series["kinetic"].max(), rel=1e-9)


def test_engine_quantities_are_refused_by_engines_without_them():
    data = beam_dict(nelx=8, nely=4)
    data["simulations"][0].update(objective="expression", expression="e",
                                  quantities={"e": {"expression": "c_x", "dimension": "energy"}})
    with ReferenceEngine() as eng, pytest.raises(UnsupportedCase, match="engine quantities"):
        eng.setup(model_of(data))
