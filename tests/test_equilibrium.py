"""Static equilibrium on every engine against an independent solution, at loads from 1e-6 D to
1e-2 D tip displacement, in a non-SI unit system, on a particle file far from the origin; and
the same mechanism refusals everywhere."""
import os

import numpy as np
import pytest

from deto_engines.inputs.case import parse_case
from deto_engines.protocol.engine import static_result
from deto_engines.common.errors import MechanismError
from deto_engines.common.geometry import hex2d
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import combine
from deto_engines.protocol.registry import create_engine, engine_class
from deto_engines.testing import beam_dict, independent_equilibrium

ENGINES = ["reference", "lammps", "yade", "liggghts"]
D, K0 = 2.0, 50.0                # plain numbers: a unit system that is not SI
ORIGIN = np.array([1.0e3, -2.0e3]) * D


def available(name):
    return pytest.param(name, marks=pytest.mark.engine(name), id=name)


def cantilever(tmp_path, tip_force, nelx=12, nely=5, chi_map="continuous"):
    """A cantilever read from a particle file whose origin is 1e3 D away, clamped on its left
    end, loaded at the middle of its right end."""
    x = hex2d(nelx, nely, D) + ORIGIN
    path = tmp_path / "particles.csv"
    np.savetxt(path, x, delimiter=",", header="x,y", comments="")
    tip = [float(x[:, 0].max()), float(np.median(x[:, 1]))]
    return {"name": "far-cantilever", "geometry": {"lattice": "file", "file": str(path),
                                                   "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0},
            "design": {"volume_fraction": 0.5, "chi_map": chi_map, "chi_min": 1e-3},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"box": [[None, float(x[:, 0].min()) + 0.6 * D],
                                             [None, None]]}, "fix": ["x", "y"]}],
            "simulations": [{"name": "tip", "loads": [{"select": {"nearest": tip},
                                                        "force": [0.0, -tip_force]}]}]}


@pytest.mark.parametrize("engine", [available(e) for e in ENGINES])
@pytest.mark.parametrize("tip_over_d, chi_map", [(1e-6, "continuous"), (1e-2, "continuous"),
                                                (1e-4, {"levels": 11})],
                         ids=["tip-1e-6D", "tip-1e-2D", "tip-1e-4D-levels"])
def test_matches_independent_equilibrium(tmp_path, engine, tip_over_d, chi_map):
    probe = Model.from_case(parse_case(cantilever(tmp_path, 1.0, chi_map=chi_map)))
    chi = probe.chi_map.quantise(np.random.default_rng(3).uniform(0.05, 1.0, probe.n))
    unit_tip = np.abs(independent_equilibrium(probe, chi, probe.simulations[0], True)).max()
    force = tip_over_d * D / unit_tip          # the force that gives this tip displacement
    model = Model.from_case(parse_case(cantilever(tmp_path, force, chi_map=chi_map)))
    sim = model.simulations[0]
    u = independent_equilibrium(model, chi, sim)
    assert 0.3 * tip_over_d < np.abs(u).max() / D < 3 * tip_over_d
    from deto_engines.protocol.engine import Evaluation
    J_ref, dJ_ref, _ = combine(model, Evaluation(chi, {"tip": static_result(model, sim, chi, u,
                                                                               {})}))
    with create_engine(engine) as eng:
        eng.setup(model)
        ev = eng.evaluate(chi)
        J, dJ, _ = combine(model, ev)
    info = ev.results["tip"].info
    assert abs(J - J_ref) <= 1e-6 * abs(J_ref), (J, J_ref, info)
    assert np.linalg.norm(dJ - dJ_ref) <= 1e-5 * np.linalg.norm(dJ_ref), info
    if engine != "reference":
        assert info["displacement_error"] <= 1e-6 and info["objective_error"] <= 1e-6, info


def pinned_cases():
    """(name, supports) of structures that can move as rigid bodies."""
    w = 11.5 * D
    return [("single-pin", [{"select": {"nearest": [0.5 * D, 0.0]}, "fix": ["x", "y"]}]),
            # a roller whose free direction is perpendicular to the line to the pin: rotation
            ("pin-and-collinear-roller",
             [{"select": {"nearest": [0.5 * D, 0.0]}, "fix": ["x", "y"]},
              {"select": {"nearest": [w, 0.0]}, "fix": ["x"]}]),
            ("rollers-only", [{"select": {"nearest": [0.5 * D, 0.0]}, "fix": ["y"]},
                              {"select": {"nearest": [w, 0.0]}, "fix": ["y"]}])]


def mechanism_case(supports, remove=None):
    data = {"name": "mechanism", "geometry": {"lattice": "hex2d", "nelx": 12, "nely": 4,
                                              "diameter": D},
            "interaction": {"potential": "harmonic", "k0": K0},
            "design": {"volume_fraction": 0.5}, "filter": {"radius": 1.5 * D},
            "supports": supports,
            "simulations": [{"name": "load", "loads": [{"select": {"nearest": [6 * D, 3 * D]},
                                                         "force": [0.0, -1.0]}]}]}
    if remove:
        data["geometry"]["remove"] = remove
    return data


@pytest.mark.parametrize("name, supports", pinned_cases(), ids=[c[0] for c in pinned_cases()])
def test_mechanisms_refused_alike_by_every_engine(name, supports):
    model = Model.from_case(parse_case(mechanism_case(supports)))
    messages = []
    for engine in ENGINES:
        if not engine_class(engine).availability()[0]:
            continue
        with create_engine(engine) as eng:
            with pytest.raises(MechanismError) as info:
                eng.setup(model)
        messages.append(str(info.value).replace(f"[{engine}]", "[engine]"))
    assert len(set(messages)) == 1, messages
    assert "under-supported cluster of 46 particle(s)" in messages[0]
    assert ("rotation about z" in messages[0]) == (name != "rollers-only")
    assert ("translation along (1, 0)" in messages[0]) == (name == "rollers-only")


def test_floating_part_is_named():
    """A column cut out of a beam held at its left end leaves the right part floating."""
    supports = [{"select": {"box": [[None, 1.1 * D], [None, None]]}, "fix": ["x", "y"]}]
    data = mechanism_case(supports, remove=[{"box": [[3.9 * D, 5.1 * D], [None, None]]}])
    model = Model.from_case(parse_case(data))
    with create_engine("reference") as eng:
        with pytest.raises(MechanismError, match=r"floating cluster of \d+ particle\(s\).*"
                           r"rotation about z.*translation along"):
            eng.setup(model)


def test_a_pin_and_a_roller_hold_a_beam():
    supports = [{"select": {"nearest": [0.5 * D, 0.0]}, "fix": ["x", "y"]},
                {"select": {"nearest": [11.5 * D, 0.0]}, "fix": ["y"]}]
    model = Model.from_case(parse_case(mechanism_case(supports)))
    from deto_engines.physics.supports import unheld_clusters
    assert unheld_clusters(model, model.supported) == []


@pytest.mark.parametrize("kind", ["static", "dynamic"])
def test_only_static_runs_are_checked_for_mechanisms(kind):
    """One pin leaves a rotation: refused for a static solve, allowed for a dynamic run (a
    pendulum may swing)."""
    from deto_engines.physics.supports import check_supported
    sim = {"name": "swing", "loads": [{"select": {"nearest": [6 * D, 3 * D]},
                                       "force": [0.0, -1.0]}]}
    if kind == "dynamic":
        sim.update(type="dynamic", timestep=0.01, steps=10)
    model = Model.from_case(parse_case({
        **mechanism_case([{"select": {"nearest": [0.5 * D, 0.0]}, "fix": ["x", "y"]}]),
        "interaction": {"potential": "harmonic", "k0": K0, "density": 1.0},
        "simulations": [sim]}))
    if kind == "static":
        with pytest.raises(MechanismError, match="rotation"):
            check_supported(model, "any")
    else:
        assert check_supported(model, "any") is None


@pytest.mark.parametrize("engine", [available(e) for e in ("reference", "lammps")])
def test_iterative_tangent_solves_match_direct_ones_in_3d(engine):
    """AMG-preconditioned CG (the default for 3D tangents from 30k free DOFs) against SuperLU on
    a heterogeneous 3D design, for the reference engine's Newton and the DEM corrector."""
    D = 1e-3
    model = Model.from_case(parse_case({
        "name": "block", "geometry": {"lattice": "hcp3d", "nelx": 12, "nely": 6, "nelz": 5,
                                      "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 1e8},
        "design": {"volume_fraction": 0.4}, "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, 0.6 * D], [None, None], [None, None]]},
                      "fix": ["x", "y", "z"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"box": [[11 * D, None], [None, None], [None, None]]},
             "force": [0.0, -10.0, 0.0]}]}]}))
    chi = np.random.default_rng(5).uniform(0.05, 1.0, model.n)
    out = {}
    for solver in ("superlu", "amg"):
        with create_engine(engine, {"linear_solver": solver}) as eng:
            eng.setup(model)
            out[solver] = combine(model, eng.evaluate(chi))
    (J0, dJ0, _), (J1, dJ1, _) = out["superlu"], out["amg"]
    assert abs(J1 - J0) <= 1e-9 * abs(J0)
    assert np.linalg.norm(dJ1 - dJ0) <= 1e-7 * np.linalg.norm(dJ0)


def test_loose_reference_tolerances_keep_objective_and_sensitivities():
    """The 3D cantilever case stops its solves at an estimated displacement error of 1e-4
    (AMG-CG, forcing terms tied to it): on a
    polarised 3D design and a warm-started neighbour, J stays within 1e-6 and the
    sensitivities within 1e-4 of direct solves to 1e-10."""
    D = 1.0
    model = Model.from_case(parse_case({
        "name": "block", "geometry": {"lattice": "hcp3d", "nelx": 14, "nely": 7, "nelz": 5,
                                      "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 200.0},
        "design": {"volume_fraction": 0.3, "chi_min": 0.05}, "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, 0.6 * D], [None, None], [None, None]]},
                      "fix": ["x", "y", "z"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"box": [[13 * D, None], [None, None], [None, None]]},
             "force": [0.0, 0.02, 0.0]}]}]}))
    rng = np.random.default_rng(7)
    first = np.where(rng.random(model.n) < 0.8, 1.0, 0.05)
    second = np.clip(first + rng.choice([-0.1, 0.0, 0.1], model.n), 0.05, 1.0)
    out = {}
    for label, options in (("direct", {"linear_solver": "superlu"}),
                           ("loose", {"linear_solver": "amg", "accuracy": 1e-4})):
        with create_engine("reference", options) as eng:
            eng.setup(model)
            out[label] = [combine(model, eng.evaluate(chi))[:2] for chi in (first, second)]
    for (J0, dJ0), (J1, dJ1) in zip(out["direct"], out["loose"]):
        assert abs(J1 - J0) <= 1e-6 * abs(J0)
        assert np.abs(dJ1 - dJ0).max() <= 1e-4 * np.abs(dJ0).max()


def test_an_indefinite_warm_start_falls_back_to_rest_with_amg_cg():
    """CG cannot solve an indefinite tangent: where a warm start lies far from the new
    design's equilibrium (here every bond compressed by 40 %), that Newton attempt ends and the
    next one, from rest, finds the equilibrium a solve from rest finds."""
    from deto_engines.physics.equilibrium import SolverOptions, StaticSolver
    from deto_engines.physics.mechanics import internal_force
    D = 1.0
    model = Model.from_case(parse_case({
        "name": "block", "geometry": {"lattice": "hcp3d", "nelx": 10, "nely": 5, "nelz": 4,
                                      "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 200.0},
        "design": {"volume_fraction": 0.5, "chi_min": 0.05},
        "supports": [{"select": {"box": [[None, 0.6 * D], [None, None], [None, None]]},
                      "fix": ["x", "y", "z"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"box": [[9 * D, None], [None, None], [None, None]]},
             "force": [0.0, 0.05, 0.0]}]}]}))
    sim = model.simulations[0]
    k = model.bond_stiffness(np.random.default_rng(3).uniform(0.5, 1.0, model.n))
    solver = StaticSolver("reference", model, SolverOptions(linear_solver="amg"))

    def net_force(u):
        return sim.force - internal_force(model, k, u)[0]

    extent = float(np.abs(model.positions).max())
    rest, _ = solver.solve(sim, k, net_force, extent)
    squeezed = -0.4 * (model.positions - model.positions.min(0))
    u, info = solver.solve(sim, k, net_force, extent, start=squeezed)
    assert not info["warm_start"]
    assert np.abs(u - rest).max() <= 1e-9 * np.abs(rest).max()


def test_pardiso_factors_do_not_pile_up_in_memory():
    """Each PARDISO factor lives in MKL's memory: a static solver that factors the tangent
    again and again (Newton iterations, the load-step ladder, every design of a run) must
    release each one (20 factors of a 40k-DOF tangent kept 660 MB when they were not)."""
    pytest.importorskip("pypardiso", reason="pypardiso (the `fast` extra) is not installed")
    import scipy.sparse as sp
    from deto_engines.physics.tangent import _Pardiso

    def rss_mb():
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20

    n = 200
    A = sp.diags([-1.0, 2.0, -1.0], [-1, 0, 1], shape=(n, n))
    K = (sp.kron(sp.eye(n), A) + sp.kron(A, sp.eye(n))).tocsr()
    b = np.ones(K.shape[0])
    _Pardiso(K).solve(b)
    before = rss_mb()
    for _ in range(20):
        x = _Pardiso(K).solve(b)
    assert np.allclose(K @ x, b)
    assert rss_mb() - before < 150


def island_beam(force):
    """The small beam solid everywhere but for a ring of void around its loaded particle: the
    load reaches the supports only through the ring's void bonds (k0 chi_min^p each)."""
    model = Model.from_case(parse_case(beam_dict(force=force)))
    loaded = np.flatnonzero(np.abs(model.simulations[0].force).sum(axis=1))
    ring = np.setdiff1d(model.bonds[np.isin(model.bonds, loaded).any(axis=1)], loaded)
    chi = np.ones(model.n)
    chi[ring] = model.chi_min
    return model, chi, loaded


@pytest.mark.parametrize("engine", [available(e) for e in ENGINES])
def test_a_design_that_cuts_its_load_path_is_refused_at_once(engine):
    """The ring's four bonds carry at most k0 chi_min^p r0 each within 100 % strain (0.1 N
    here): under 10 N no equilibrium stretches them less, and every static solve says so at once,
    where the ladder once spent its every rung; the same check passes the solid beam."""
    model, chi, loaded = island_beam(-10.0)
    with create_engine(engine) as eng:
        eng.setup(model)
        with pytest.raises(MechanismError, match=r"the load cannot reach a support: the "
                           rf"bonds joining 1 particle \(ids \[{loaded[0] + 1}\]\) to the "
                           r"rest carry at most 0\.4 within 100% strain, and their load "
                           r"is 10"):
            eng.evaluate(chi)
        assert eng.evaluate(np.ones(model.n)).results["load"].info["stability"] in \
            ("positive definite", "linear range")


def test_the_load_path_bound_holds_where_an_equilibrium_exists():
    """Under 0.05 N the island hangs on its ring at over 12.5 % strain: the check passes,
    the solver finds the equilibrium, and its largest strain is at least the bound's
    load / capacity (harmonic bonds: capacity grows in proportion to strain)."""
    from deto_engines.physics.load_path import unreachable_load
    from deto_engines.physics.mechanics import max_bond_strain
    model, chi, loaded = island_beam(-0.05)
    sim = model.simulations[0]
    k = model.bond_stiffness(chi)
    assert unreachable_load(model, sim, k) is None
    _, _, part = unreachable_load(model, sim, k, strain=0.01)    # 0.004 N within 1 %
    assert part.tolist() == loaded.tolist()
    with create_engine("reference") as eng:
        eng.setup(model)
        u = eng.evaluate(chi).results["load"].displacement
    ring_capacity_per_strain = 0.4
    assert max_bond_strain(model, u) >= 0.05 / ring_capacity_per_strain


def test_a_warm_start_is_given_up_at_the_first_correction_past_warm_strain(caplog):
    """The solid beam under 1 kN strains its bonds 0.75 %, the uniform chi = 0.5 design 15 %
    (beyond warm_strain 5 %): from the solid beam's equilibrium the first correction already
    strains past 5 %, so the warm start is given up there (not after converging, to be refused
    then) and the design is solved from rest, to the cold solve's answer."""
    import logging
    from deto_engines.physics.mechanics import max_bond_strain
    model = Model.from_case(parse_case(beam_dict(force=-1000.0)))
    half = np.full(model.n, 0.5)
    with create_engine("reference") as cold:
        cold.setup(model)
        ev = cold.evaluate(half)
        J_cold, cold_evaluations = combine(model, ev)[0], ev.results["load"].info["iterations"]
    with create_engine("reference") as eng:
        eng.setup(model)
        solid = eng.evaluate(np.ones(model.n)).results["load"].displacement
        assert max_bond_strain(model, solid) < 0.01
        with caplog.at_level(logging.INFO, logger="deto_engines.physics.equilibrium"):
            ev = eng.evaluate(half)
    info = ev.results["load"].info
    assert "a correction from the warm start strained bonds by" in caplog.text
    assert not info["warm_start"] and info["iterations"] <= cold_evaluations + 3
    assert max_bond_strain(model, ev.results["load"].displacement) > 0.05
    assert combine(model, ev)[0] == pytest.approx(J_cold, rel=1e-12)


@pytest.mark.parametrize("engine", [available(e) for e in ENGINES])
@pytest.mark.parametrize("bad", [np.nan, np.inf, 1e300], ids=["nan", "inf", "overflow"])
def test_a_chi_that_is_no_finite_number_is_refused_before_any_check(bad, engine):
    """A NaN, inf or overflowing chi would give bond stiffnesses that are not finite: the
    engine protocol refuses the design before any engine takes it, alike on every engine
    (LAMMPS once refused its own 'bond_coeff 6 nan' instead)."""
    model = Model.from_case(parse_case(beam_dict()))
    chi = np.ones(model.n)
    chi[3] = bad
    with create_engine(engine) as eng:
        eng.setup(model)
        with pytest.raises(ValueError, match=r"chi of 1 particle\(s\) outside \[design.chi_min"):
            with np.errstate(over="ignore"):
                eng.evaluate(chi)


def test_the_static_solver_refuses_stiffnesses_that_are_not_finite():
    """The solver's own guard, below the protocol's check of chi: a stiffness vector with a
    NaN or inf (from a backend's own table, say) is refused before any solve."""
    from deto_engines.common.errors import EngineError
    from deto_engines.physics.equilibrium import SolverOptions, StaticSolver
    model = Model.from_case(parse_case(beam_dict(nelx=10, nely=4)))
    solver = StaticSolver("reference", model, SolverOptions())
    k = model.bond_stiffness(np.full(model.n, 0.5))
    for bad in (np.nan, np.inf):
        k_bad = k.copy()
        k_bad[2] = bad
        with pytest.raises(EngineError, match="bond stiffnesses are not finite"):
            solver.check_load_path(model.simulations[0], k_bad)
