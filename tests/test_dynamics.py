"""Dynamic runs on every engine that declares them: an analytic oscillator, energy
conservation, cross-engine trajectories, and an optimisation with a dynamic objective."""
import copy

import numpy as np
import pytest

from deto_engines.inputs.case import parse_case
from deto_engines.common.errors import CaseError, UnsupportedCase
from deto_engines.optimisation.finite_difference import fd_gradient
from deto_engines.optimisation.objectives import objective_of
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import describe_engines, engine_class

from deto_engines.testing import beam_dict, model_of

DYNAMIC = [r["name"] for r in describe_engines()
           if r["available"] and "dynamic" in r["capabilities"].get("simulation_types", [])]
pytestmark = pytest.mark.skipif(not DYNAMIC, reason="no engine with dynamic runs is installed")

RHO, D, K0 = 2500.0, 1e-3, 1e8


def impact_beam(nelx=20, nely=6, steps=4000):
    """A beam hit at the top centre: a patch of particles starts at 0.1 m/s downwards."""
    data = beam_dict(nelx=nelx, nely=nely)
    data["interaction"]["density"] = RHO
    w, h = nelx * D, float((nely - 1) * np.sqrt(3) / 2 * D)
    data["simulations"] = [{"name": "impact", "type": "dynamic", "timestep": 1e-8,
                            "steps": steps, "record_every": 100, "loads": [
                                {"select": {"box": [[w / 2 - 2 * D, w / 2 + 2 * D],
                                                    [h - 0.1 * D, None]]},
                                 "velocity": [0.0, -0.1]}]}]
    return data


def run(engine, data, chi=None):
    m = model_of(data)
    chi = np.random.default_rng(0).uniform(0.3, 1.0, m.n) if chi is None else chi
    with engine_class(engine)() as eng:
        eng.setup(m)
        return m, eng.evaluate(chi).results[m.simulations[0].name]


@pytest.mark.parametrize("engine", DYNAMIC)
def test_single_bond_oscillator(tmp_path, engine):
    """Two particles, one held: the free one starts at v and oscillates with omega = sqrt(k/m);
    a quarter period turns all kinetic energy into bond energy."""
    (tmp_path / "pair.csv").write_text(f"x,y\n0,0\n{D},0\n")
    m_p = RHO * np.pi / 6 * D ** 3
    omega = np.sqrt(K0 / m_p)
    dt = 2 * np.pi / omega / 400
    data = {"name": "oscillator", "geometry": {"lattice": "file", "file": str(tmp_path / "pair.csv"),
                                               "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0, "density": RHO},
            "design": {"volume_fraction": 0.5},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                         {"select": {"ids": [2]}, "fix": ["y"]}],
            "simulations": [{"name": "swing", "type": "dynamic", "timestep": dt, "steps": 400,
                             "record_every": 1, "statistic": "max", "objective": "strain_energy",
                             "loads": [{"select": {"ids": [2]}, "velocity": [1e-3, 0.0]}]}]}
    model, res = run(engine, data, np.ones(2))
    K0_kin = 0.5 * m_p * 1e-6
    s = res.series
    assert abs(s["strain"].max() - K0_kin) < 1e-3 * K0_kin
    quarter = int(np.argmax(s["strain"][:200]))
    assert abs(quarter - 100) <= 1                            # T / 4 = 100 steps
    u = res.displacement[1, 0]
    assert abs(u - 1e-3 / omega * np.sin(omega * 400 * dt)) < 1e-2 * 1e-3 / omega


@pytest.mark.parametrize("engine", DYNAMIC)
def test_energy_is_conserved(engine):
    _, res = run(engine, impact_beam())
    total = res.series["total"]
    assert np.abs(total - total[0]).max() < 1e-2 * total[0]
    assert res.series["strain"].max() > 0.1 * total[0]     # the impact loads the bonds


def test_engines_follow_the_same_trajectory():
    if len(DYNAMIC) < 2:
        pytest.skip("fewer than two engines with dynamic runs installed")
    series = {e: run(e, impact_beam())[1].series for e in DYNAMIC}
    first = series[DYNAMIC[0]]
    for e in DYNAMIC[1:]:
        # positions agree closely; YADE's leapfrog reports half-step velocities
        assert np.abs(series[e]["strain"] - first["strain"]).max() < 1e-6 * first["strain"].max()
        assert np.abs(series[e]["kinetic"] - first["kinetic"]).max() < 2e-2 * first["kinetic"][0]


def test_dynamic_cases_need_density_and_differences():
    data = impact_beam()
    del data["interaction"]["density"]
    with pytest.raises(CaseError, match="interaction.density"):
        parse_case(data)
    data = impact_beam()
    data["simulations"][0]["sensitivity"] = "direct"
    with pytest.raises(CaseError, match="finite_difference"):
        parse_case(data)


def test_optimisation_with_a_dynamic_objective():
    """The peak strain energy of an impact as objective (maximised), by finite differences:
    two workers give the same designs as one, and the finite-difference sensitivity is a
    descent direction of J = -max(U). (OC's 0.2 moves do not lower this J: its sensitivity
    changes sign across the design and J is far from linear over such steps.)"""
    engine = "lammps" if "lammps" in DYNAMIC else DYNAMIC[0]
    data = impact_beam(nelx=10, nely=4, steps=1000)
    data["simulations"][0].update(objective="strain_energy", statistic="max")
    data["engine"] = engine
    data["optimiser"] = {"max_iterations": 2}
    runs = []
    for workers in (1, 2):
        case = parse_case(copy.deepcopy(data), overrides={"optimiser": {"workers": workers}})
        model = Model.from_case(case)
        with engine_class(engine)() as eng:
            eng.setup(model)
            runs.append(Optimiser(model, eng, case.optimiser).run())
    a, b = runs
    assert np.array_equal(a.chi, b.chi)
    J = [r["objective"] for r in a.history]
    U = [r["simulations"]["impact"] for r in a.history]
    assert len(J) == 3 and J == pytest.approx([-u for u in U]) and min(U) > 0
    model = Model.from_case(parse_case(copy.deepcopy(data)))
    sim, chi, d = model.simulations[0], model.initial_design(), model.design_mask
    with engine_class(engine)() as eng, PerturbationPool(engine, eng.options, model, 1) as pool:
        eng.setup(model)
        dU, _ = fd_gradient(pool, model, sim, chi)
        step = chi.copy()
        step[d] += 0.01 * dU[d] / np.abs(dU[d]).max()      # up the gradient of max(U)
        U1 = objective_of(sim).value(eng.evaluate(step).results[sim.name], sim.statistic)
    assert U1 > U[0]


def pair_case(tmp_path, v0, break_strain):
    (tmp_path / "pair.csv").write_text(f"x,y\n0,0\n{D},0\n")
    m_p = RHO * np.pi / 6 * D ** 3
    dt = 2 * np.pi / np.sqrt(K0 / m_p) / 2000
    return {"name": "pull", "geometry": {"lattice": "file", "file": str(tmp_path / "pair.csv"),
                                         "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0, "density": RHO,
                            "break_strain": break_strain},
            "design": {"volume_fraction": 0.5}, "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                         {"select": {"ids": [2]}, "fix": ["y"]}],
            "simulations": [{"name": "pull", "type": "dynamic", "timestep": dt, "steps": 2000,
                             "record_every": 1, "objective": "fracture_energy",
                             "loads": [{"select": {"ids": [2]}, "velocity": [v0, 0.0]}]}]}, m_p


@pytest.mark.skipif(not any(engine_class(e).capabilities.breakable_bonds for e in DYNAMIC),
                    reason="no installed engine declares breakable bonds")
def test_bond_breaks_at_the_strain_threshold(tmp_path):
    """A bond pulled fast enough breaks at 10 % strain: the energy it held (k (0.1 D)^2 / 2) is
    the fracture energy, the particle flies on with what is left, one broken bond is counted."""
    engine = next(e for e in DYNAMIC if engine_class(e).capabilities.breakable_bonds)
    eps = 0.1
    data, m_p = pair_case(tmp_path, 0.0, eps)
    stored = 0.5 * K0 * (eps * D) ** 2
    v0 = np.sqrt(2 * 2.0 * stored / m_p)            # twice the energy the bond can hold
    data["simulations"][0]["loads"][0]["velocity"] = [v0, 0.0]
    with engine_class(engine)(break_every=1) as eng:
        model = model_of(data)
        eng.setup(model)
        res = eng.evaluate(np.ones(2)).results["pull"]
    s = res.series
    assert s["broken"][0] == 0 and s["broken"][-1] == 1
    assert abs(s["fracture"][-1] - stored) < 0.02 * stored     # broken one step past 10 %
    assert abs(s["kinetic"][-1] - (0.5 * m_p * v0 ** 2 - s["fracture"][-1])) < 1e-3 * stored
    assert res.strain_energy == 0.0
    # a slow pull (half the energy) never breaks and conserves energy
    data["simulations"][0]["loads"][0]["velocity"] = [v0 / 2, 0.0]
    with engine_class(engine)(break_every=1) as eng:
        model = model_of(data)
        eng.setup(model)
        res = eng.evaluate(np.ones(2)).results["pull"]
    assert res.series["broken"][-1] == 0 and abs(res.series["fracture"]).max() < 1e-3 * stored


def test_engines_without_breakable_bonds_refuse_them():
    for e in DYNAMIC:
        if engine_class(e).capabilities.breakable_bonds:
            continue
        data = impact_beam()
        data["interaction"]["break_strain"] = 0.1
        with pytest.raises(UnsupportedCase, match=f"engine '{e}'.*breakable bonds"):
            engine_class(e)().setup(model_of(data))


@pytest.mark.skipif(not any(engine_class(e).capabilities.contacts for e in DYNAMIC),
                    reason="no installed engine declares contacts")
def test_hertz_contact_conserves_energy(tmp_path):
    """A free particle hits a bonded pair head on: the Hertz contact stores and returns the
    energy (total kinetic + bond + contact conserved), and the contact energy the engine's
    forces imply matches the one formed from the trajectory."""
    engine = next(e for e in DYNAMIC if engine_class(e).capabilities.contacts)
    (tmp_path / "three.csv").write_text(f"x,y\n0,0\n{D},0\n{2.3 * D},0\n")
    m_p = RHO * np.pi / 6 * D ** 3
    data = {"name": "hit", "geometry": {"lattice": "file", "file": str(tmp_path / "three.csv"),
                                        "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0, "density": RHO,
                            "contact": {"young": 1e9, "poisson": 0.3}},
            "design": {"volume_fraction": 0.5, "chi_map": {"levels": 11}},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                         {"select": {"ids": [2, 3]}, "fix": ["y"]}],
            "simulations": [{"name": "hit", "type": "dynamic", "timestep": 5e-8, "steps": 12000,
                             "record_every": 10,
                             "loads": [{"select": {"ids": [3]}, "velocity": [-2.0, 0.0]}]}]}
    model = model_of(data)
    with engine_class(engine)() as eng:
        eng.setup(model)
        res = eng.evaluate(np.ones(3)).results["hit"]
    s = res.series
    K0_kin = 0.5 * m_p * 4.0
    assert s["contact"].max() > 0.2 * K0_kin                       # they really collide
    assert np.abs(s["total"] - s["total"][0]).max() < 2e-3 * K0_kin
    assert s["contact"][-1] == 0 and res.displacement[2, 0] > -0.3 * D   # and part again


@pytest.mark.skipif(not any(engine_class(e).capabilities.contacts for e in DYNAMIC),
                    reason="no installed engine declares contacts")
def test_void_particles_pass_through_each_other(tmp_path):
    """A void particle (contact modulus chi_min^2p E0) flies through a void bonded pair,
    passing 1e-5 D from a particle's centre: the run goes on (LAMMPS stops at a pair closer
    than its contact table's first distance) and the particle comes out on the far side."""
    engine = next(e for e in DYNAMIC if engine_class(e).capabilities.contacts)
    (tmp_path / "three.csv").write_text(f"x,y\n0,0\n{D},0\n{-2 * D},{1e-5 * D}\n")
    data = {"name": "through", "geometry": {"lattice": "file",
                                            "file": str(tmp_path / "three.csv"), "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0, "density": RHO,
                            "contact": {"young": 1e9, "poisson": 0.3}},
            "design": {"volume_fraction": 0.5, "chi_map": {"levels": 11}},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"ids": [1, 2]}, "fix": ["x", "y"]}],
            "simulations": [{"name": "fly", "type": "dynamic", "timestep": 5e-8, "steps": 40000,
                             "record_every": 1000,
                             "loads": [{"select": {"ids": [3]}, "velocity": [2.0, 0.0]}]}]}
    model = model_of(data)
    with engine_class(engine)() as eng:
        eng.setup(model)
        res = eng.evaluate(np.full(3, model.chi_min)).results["fly"]
    assert res.displacement[2, 0] > 3.5 * D


DAMPED = [e for e in DYNAMIC if engine_class(e).capabilities.damping]


def oscillator(tmp_path, damping, steps=400):
    (tmp_path / "pair.csv").write_text(f"x,y\n0,0\n{D},0\n")
    m_p = RHO * np.pi / 6 * D ** 3
    dt = 2 * np.pi / np.sqrt(K0 / m_p) / 400
    return {"name": "oscillator", "geometry": {"lattice": "file",
                                               "file": str(tmp_path / "pair.csv"), "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0, "density": RHO},
            "design": {"volume_fraction": 0.5}, "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                         {"select": {"ids": [2]}, "fix": ["y"]}],
            "simulations": [{"name": "swing", "type": "dynamic", "timestep": dt, "steps": steps,
                             "record_every": 1, "damping": damping,
                             "loads": [{"select": {"ids": [2]}, "velocity": [1e-3, 0.0]}]}]}, dt


@pytest.mark.skipif(not DAMPED, reason="no engine with viscous damping is installed")
@pytest.mark.parametrize("engine", DAMPED)
def test_damped_oscillator(tmp_path, engine):
    """F = -c m v: u(t) = v0 / omega_d exp(-c t / 2) sin(omega_d t), and the energy the
    damping took closes the balance (total conserved)."""
    m_p = RHO * np.pi / 6 * D ** 3
    omega = np.sqrt(K0 / m_p)
    c = 0.2 * omega
    data, dt = oscillator(tmp_path, c)
    _, res = run(engine, data, np.ones(2))
    s = res.series
    wd = np.sqrt(omega ** 2 - c ** 2 / 4)
    u = 1e-3 / wd * np.exp(-c * s["time"] / 2) * np.sin(wd * s["time"])
    assert abs(res.displacement[1, 0] - u[-1]) < 1e-2 * 1e-3 / omega
    # one period at c = 0.2 omega leaves exp(-0.4 pi) = 28 % of the energy
    assert 0.6 < s["damped"][-1] / s["kinetic"][0] < 0.8
    # the dissipation is integrated from the recorded velocities (trapezoidal rule, every
    # step here); velocity Verlet applies the drag with half-step velocities: 1.5e-3 measured
    assert np.abs(s["total"] - s["total"][0]).max() < 5e-3 * s["total"][0]
    assert np.abs(s["total"] - s["total"][0]).max() < 0.01 * s["damped"][-1]


def test_engines_without_damping_refuse_it(tmp_path):
    from deto_engines.common.errors import UnsupportedCase
    undamped = [e for e in DYNAMIC if e not in DAMPED]
    if not undamped:
        pytest.skip("every installed dynamic engine has viscous damping")
    data, _ = oscillator(tmp_path, 100.0)
    with engine_class(undamped[0])() as eng, pytest.raises(UnsupportedCase, match="damping"):
        eng.setup(model_of(data))


def test_damping_belongs_to_dynamic_simulations():
    data = beam_dict()
    data["simulations"][0]["damping"] = 10.0
    with pytest.raises(CaseError, match="type: dynamic"):
        parse_case(data)
