"""The reference engine against closed forms and against finite differences of itself."""
import numpy as np
import pytest

from deto_engines.common.errors import MechanismError
from deto_engines.optimisation.objectives import combine
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict, model_of, random_design, engine_params


def chain(n_bonds, potential="harmonic", load=None, k0=1.0e8, a=None):
    """Particles on the x axis, first pinned, all others held in y, pulled at the last one."""
    pts = "\n".join(f"{i * 1e-3},0.0" for i in range(n_bonds + 1))
    return pts, {
        "name": "chain",
        "geometry": {"lattice": "file", "file": "PLACEHOLDER", "diameter": 1e-3},
        "interaction": {"potential": potential, "k0": k0, **({"a": a} if a else {})},
        "design": {"volume_fraction": 0.5},
        "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                     {"select": {"box": [[0.5e-3, None], [None, None]]}, "fix": ["y"]}],
        "simulations": [{"name": "pull", "loads": [load or {"select": {"ids": [n_bonds + 1]},
                                                           "force": [10.0, 0.0]}]}],
    }


def chain_model(tmp_path, n_bonds, **kw):
    pts, data = chain(n_bonds, **kw)
    f = tmp_path / "chain.csv"
    f.write_text("x,y\n" + pts + "\n")
    data["geometry"]["file"] = str(f)
    return model_of(data)


def solve(model, chi):
    with ReferenceEngine() as eng:
        eng.setup(model)
        return eng.evaluate(chi)


def test_single_bond_closed_form(tmp_path):
    m = chain_model(tmp_path, 1)
    chi = np.array([1.0, 0.5])
    r = solve(m, chi).results["pull"]
    k = 1e8 * 0.5**2
    assert np.isclose(r.displacement[1, 0], 10.0 / k, rtol=1e-12)
    assert np.isclose(r.strain_energy, 0.5 * 10.0**2 / k, rtol=1e-12)


def test_weak_single_bond_closed_form(tmp_path):
    a, k0 = 4.0e5, 1.0e8
    m = chain_model(tmp_path, 1, potential="weak", a=a, k0=k0)
    F = 0.5 * k0 / a                 # half the Weak bond's strength
    m.simulations[0].force[1, 0] = F
    r = solve(m, np.ones(2)).results["pull"]
    s = np.arctanh(a * F / k0) / a
    assert np.isclose(r.displacement[1, 0], s, rtol=1e-10)
    assert np.isclose(r.strain_energy, k0 / a**2 * np.log(np.cosh(a * s)), rtol=1e-10)


def test_chain_in_series(tmp_path):
    m = chain_model(tmp_path, 6)
    chi = np.array([1.0, 0.9, 0.3, 0.7, 0.2, 1.0, 0.5])
    r = solve(m, chi).results["pull"]
    k = 1e8 * (chi[:-1] * chi[1:]) ** 2
    assert np.isclose(r.displacement[-1, 0], 10.0 * np.sum(1 / k), rtol=1e-11)
    assert np.allclose(np.diff(r.displacement[:, 0]), 10.0 / k, rtol=1e-10)


def test_imposed_displacement_closed_form(tmp_path):
    m = chain_model(tmp_path, 2, load={"select": {"ids": [3]}, "displacement": [2e-6, None]})
    chi = np.array([1.0, 0.5, 1.0])
    r = solve(m, chi).results["pull"]
    k = 1e8 * 0.25            # both bonds chi 1 x 0.5
    assert np.isclose(r.strain_energy, 0.5 * (k / 2) * 2e-6**2, rtol=1e-10)
    assert np.isclose(r.displacement[1, 0], 1e-6, rtol=1e-10)


@pytest.mark.parametrize("potential", ["harmonic", "weak-t"])
def test_direct_sensitivity_matches_central_differences(potential):
    data = beam_dict(nelx=10, nely=4, force=-0.5)
    data["interaction"] = {"potential": potential, "k0": 1e8, "a": 4e5}
    m = model_of(data)
    chi = random_design(m, seed=3, lo=0.2)
    J, dJ, _ = combine(m, solve(m, chi))
    h = 1e-5
    fd = np.empty(m.n)
    for i in range(m.n):
        e = np.zeros(m.n)
        e[i] = h
        fd[i] = (combine(m, solve(m, chi + e))[0] - combine(m, solve(m, chi - e))[0]) / (2 * h)
    assert np.linalg.norm(fd - dJ) / np.linalg.norm(fd) < 1e-4
    assert np.max(np.abs(fd - dJ)) / np.max(np.abs(fd)) < 1e-4


def test_geometric_nonlinearity_against_small_load():
    # at a load giving u ~ 1 % of the span the response departs from linear scaling
    data = beam_dict(nelx=20, nely=6)
    m = model_of(data)
    chi = np.ones(m.n)
    small = solve(m, chi).results["load"]
    factor = 0.02 * 0.02 / np.abs(small.displacement).max()     # u_max ~ 2 % of the span
    m.simulations[0].force *= factor
    big = solve(m, chi).results["load"]
    lin = factor * small.displacement
    rel = np.abs(big.displacement - lin).max() / np.abs(lin).max()
    assert 1e-3 < rel < 0.3
    assert big.info["iterations"] > small.info["iterations"]


def test_void_contrast_is_solved_accurately():
    """chi_min = 1e-3 (stiffness contrast 1e12 between void-void and solid bonds): the load
    sits on a solid particle in a void band at the top, carried by void-solid bonds of
    stiffness k0 chi_void^p, so the compliance follows 1 / chi_void^2 from 1e-2 to 1e-3 (the
    solid below adds a part that does not scale), at a residual of 1e-10 or better. At 10 uN
    the particle moves 0.007 % of its diameter (at 1 N the void bonds would stretch 250 % or
    more: refused, beyond what they carry within 100 % strain)."""
    from deto_engines.optimisation.objectives import combine
    m = model_of(beam_dict(nelx=20, nely=6, force=-1e-5))
    J = {}
    for void in (1e-2, 1e-3):
        chi = np.full(m.n, 1.0)
        chi[m.positions[:, 1] > 0.003] = void              # a void band at the top
        chi[np.flatnonzero(m.simulations[0].force[:, 1])] = 1.0
        ev = solve(m, chi)
        assert ev.results["load"].info["residual"] < 1e-10
        J[void] = combine(m, ev)[0]
    assert 90.0 < J[1e-3] / J[1e-2] < 100.0


def test_floating_cluster_is_reported():
    data = beam_dict(nelx=20, nely=6)
    data["geometry"]["remove"] = [{"box": [[0.006, 0.008], [None, None]]},   # an island
                                  {"box": [[0.012, 0.014], [None, None]]}]
    with pytest.raises(MechanismError, match="floating cluster"):
        ReferenceEngine().setup(model_of(data))


def test_rigid_body_mode_is_reported():
    data = beam_dict(nelx=20, nely=6)
    data["supports"] = [{"select": {"nearest": [0.0, 0.0]}, "fix": ["y"]}]  # free in x
    m = model_of(data)
    with pytest.raises(MechanismError, match=r"rigid bodies.*translation along \(1, 0\)"):
        solve(m, np.ones(m.n))


def test_weighted_simulations_match_central_differences():
    """J = 0.3 C1 + 0.7 C2 (Eq. 5.1) over two load cases on the same design."""
    data = beam_dict(nelx=10, nely=4, force=-0.5)
    second = {"name": "side", "weight": 0.7,
              "loads": [{"select": {"nearest": [0.005, 0.0026]}, "force": [0.4, 0.0]}]}
    data["simulations"][0]["weight"] = 0.3
    data["simulations"].append(second)
    m = model_of(data)
    chi = random_design(m, seed=5, lo=0.2)
    J, dJ, values = combine(m, solve(m, chi))
    assert np.isclose(J, 0.3 * values["load"] + 0.7 * values["side"], rtol=1e-14)
    h, fd = 1e-5, np.empty(m.n)
    for i in range(m.n):
        e = np.zeros(m.n)
        e[i] = h
        fd[i] = (combine(m, solve(m, chi + e))[0] - combine(m, solve(m, chi - e))[0]) / (2 * h)
    assert np.linalg.norm(fd - dJ) / np.linalg.norm(fd) < 1e-4


@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
def test_a_warm_start_that_reaches_a_saddle_is_solved_again_from_rest(engine):
    """The pinned beam of Fig. 4.10 (10 kN, geometric nonlinearity): after the rollers'
    optimised design and the pins' OC design, Newton warm-started on the pins' MMA design lands
    on a saddle (U - F.u = +46 J, measured); the engine must notice and solve from rest, as a
    cold engine does. (LAMMPS's corrector, with its one-diameter steps, does not land there;
    it is held to the same answer.)"""
    import copy
    from pathlib import Path
    from deto_engines.inputs.case import load_case, parse_case
    from deto_engines.inputs.model import Model
    from deto_engines.protocol.registry import engine_class
    root = Path(__file__).resolve().parent
    raw = copy.deepcopy(load_case(root.parent / "cases/geometric_nonlinearity.yaml").raw)
    raw["supports"][0]["fix"] = raw["supports"][1]["fix"] = ["x", "y"]
    m = Model.from_case(parse_case(raw))
    *before, second = (np.load(root / "data" / f"gnl_{d}.npy")
                       for d in ("rollers_oc", "pins_oc", "pins_mma"))
    with engine_class(engine)() as warm, engine_class(engine)() as cold:
        warm.setup(m)
        cold.setup(m)
        for chi in before:
            warm.evaluate(chi)
        a = warm.evaluate(second).results["load"]
        b = cold.evaluate(second).results["load"]
    assert a.strain_energy - a.external_work < 0
    assert a.external_work - a.strain_energy == pytest.approx(
        b.external_work - b.strain_energy, rel=1e-8)


@pytest.mark.parametrize("damped_first", [False, True])
def test_saturated_weak_design_reaches_a_stable_equilibrium(damped_first):
    """A Weak-law block between a solid plate and three solid supports, pressed by 0.2 mm
    (1.2 % of its height): bonds saturate up to 14 % strain (tangent ~1e-48 k). Plain
    Newton-Raphson from rest fails at 1 and 4 predicted load steps and reaches a saddle
    along 16 (a negative tangent eigenvalue: rejected), so the solve goes on to damped
    steps, as it does when they come first. Their equilibrium: forces balance, the tangent
    there is positive definite (a stable state, checked by its smallest eigenvalue), and
    the plate pushes no harder than the bonds under it can."""
    from scipy.sparse.linalg import eigsh

    from deto_engines.physics.mechanics import internal_force
    from deto_engines.physics.tangent import Tangent

    supports = [[None, 6.33e-3], [15.0e-3, 24.33e-3], [33.0e-3, None]]
    plate = [[13.0e-3, 26.33e-3], [16.1e-3, None]]
    solid = [{"box": [s, [None, 5e-4]]} for s in supports] + [{"box": plate}]
    data = {
        "name": "weak-press",
        "geometry": {"lattice": "hex2d", "nelx": 40, "nely": 20, "diameter": 1e-3},
        "interaction": {"potential": "weak", "k0": 1e8, "a": 4e5},
        "design": {"volume_fraction": 0.3, "chi_min": 1e-3,
                   "fixed": [{"select": sel, "chi": 1.0} for sel in solid]},
        "supports": [{"select": sel, "fix": ["x", "y"]} for sel in solid[:3]],
        "simulations": [{"name": "press", "objective": "strain_energy",
                         "loads": [{"select": solid[3], "displacement": [0.0, -2e-4]}]}],
    }
    model = model_of(data)
    chi = model.initial_design()
    with ReferenceEngine(damped_steps="first" if damped_first else "last") as eng:
        eng.setup(model)
        res = eng.evaluate(chi).results["press"]
    assert res.info["damped"]
    sim, k = model.simulations[0], model.bond_stiffness(chi)
    fixed = (model.supported | sim.imposed).ravel()
    f_int, _ = internal_force(model, k, res.displacement)
    assert np.abs(f_int.ravel()[~fixed]).max() <= 1e-7 * np.abs(f_int).max()
    K = Tangent(model).matrix(k, res.displacement, Tangent.free_map(fixed))
    lowest = eigsh(K, k=1, sigma=-1e-3 * abs(K.diagonal()).max(), which="LM",
                   return_eigenvectors=False)[0]
    assert lowest > -1e-9 * abs(K.diagonal()).max()
    # the cut under the 14-particle plate crosses 2 bonds per particle and one more, each
    # carrying at most chi^2 k0 / a (chi 1 above, 0.3 below), whose vertical part is sin 60
    plate_force = -f_int[sim.imposed[:, 1], 1].sum()
    cap = (2 * 14 + 1) * 0.3 ** 2 * 1e8 / 4e5 * np.sin(np.pi / 3)
    assert 0 < plate_force <= cap


def test_the_descent_direction_of_a_compressed_straight_chain_is_its_buckling_mode(tmp_path):
    """Two harmonic bonds on the x axis, the end particles held, the far one pushed 1 %
    inwards: the straight state is an equilibrium and a saddle (the middle particle's
    sideways stiffness is the compressed bonds' geometric stiffness, negative). The descent
    direction is that particle moving sideways, of negative curvature and unit size."""
    from deto_engines.physics.tangent import Tangent, descent_direction, stability
    pts, data = chain(2, load={"select": {"ids": [3]}, "displacement": [-2e-5, None]})
    (tmp_path / "chain.csv").write_text("x,y\n" + pts + "\n")
    data["geometry"]["file"] = str(tmp_path / "chain.csv")
    data["supports"][1]["select"] = {"ids": [3]}    # the middle particle is free sideways
    model = model_of(data)
    k = model.bond_stiffness(np.ones(model.n))
    u = np.zeros((3, 2))
    u[1, 0], u[2, 0] = -1e-5, -2e-5                 # the straight state: equal strains
    fixed = (model.supported | model.simulations[0].imposed).ravel()
    free_map = Tangent.free_map(fixed)
    tangent = Tangent(model)
    assert stability(tangent, k, u, free_map) == "saddle"
    v = descent_direction(tangent, k, u, free_map)
    K = tangent.matrix(k, u, free_map)
    assert v @ (K @ v) < 0
    assert np.abs(v).max() == 1.0
    free = np.flatnonzero(~fixed)
    assert np.abs(v[free == 3]) == pytest.approx(1.0)          # particle 2's y DOF
    assert np.abs(v[free != 3]).max() <= 1e-12


@pytest.mark.parametrize("potential", ["harmonic", "weak-t"])
def test_tangent_applied_without_assembly_is_the_assembled_tangent(potential):
    """Tangent.apply (the predictor's K v over all DOFs) equals the assembled tangent with
    every DOF free, at a deformed, partly compressed state; and both are the derivative of
    the internal force (central differences)."""
    from deto_engines.physics.mechanics import internal_force
    from deto_engines.physics.tangent import Tangent
    model = model_of(beam_dict(nelx=8, nely=4, interaction={"potential": potential,
                                                            "k0": 1e8, "a": 4e5}))
    rng = np.random.default_rng(3)
    k = model.bond_stiffness(random_design(model, seed=1))
    u = 2e-5 * rng.standard_normal((model.n, model.dim))
    v = rng.standard_normal((model.n, model.dim))
    tangent = Tangent(model)
    K = tangent.matrix(k, u, Tangent.free_map(np.zeros(u.size, bool)))
    applied = tangent.apply(k, u, v)
    assert np.allclose(applied.ravel(), K @ v.ravel(), rtol=1e-12,
                       atol=1e-12 * np.abs(applied).max())
    h = 1e-9
    fd = (internal_force(model, k, u + h * v)[0] - internal_force(model, k, u - h * v)[0]) / (2 * h)
    assert np.allclose(applied, fd, rtol=1e-5, atol=1e-5 * np.abs(applied).max())
