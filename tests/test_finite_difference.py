"""Finite-difference sensitivities (Eq. 2.7) against the direct ones, serial and parallel."""
import copy
import inspect

import numpy as np
import pytest

from deto_engines.inputs.case import parse_case
from deto_engines.common.errors import UnsupportedCase
from deto_engines.optimisation.finite_difference import fd_gradient, step_bounds
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import combine, energy_sensitivity
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import engine_class

from deto_engines.testing import beam_dict, model_of, random_design, rel, engine_params


def fd_beam(scheme="central", step=1e-3, **over):
    data = beam_dict(nelx=12, nely=4, force=-1.0, **over)
    data["simulations"][0].update(sensitivity="finite_difference", fd_scheme=scheme,
                                  fd_step=step)
    return data


def direct_gradient(model, chi):
    with engine_class("reference")() as eng:
        eng.setup(model)
        res = eng.evaluate(chi).results["load"]
    return -energy_sensitivity(model, chi, res.bond_energy)      # dU*/dchi


@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
def test_central_differences_match_direct_sensitivity(engine):
    m = model_of(fd_beam())
    chi = random_design(m, 0, 0.2, 0.9)
    with PerturbationPool(engine, {}, m) as pool:
        grad, runs = fd_gradient(pool, m, m.simulations[0], chi)
    assert runs == 1 + 2 * m.design_mask.sum()
    assert rel(grad, direct_gradient(m, chi)) < 1e-3


def test_forward_differences_step_down_at_the_upper_bound():
    m = model_of(fd_beam(scheme="forward", step=0.01))
    chi = random_design(m, 1, 0.2, 0.9)
    chi[:5] = 1.0
    down, up = step_bounds(m, m.simulations[0], chi)
    assert np.all(up[:5] == 1.0) and np.allclose(down[:5], 0.99)
    assert np.all(down[5:] == chi[5:]) and np.allclose(up[5:], chi[5:] + 0.01)
    with PerturbationPool("reference", {}, m) as pool:
        grad, runs = fd_gradient(pool, m, m.simulations[0], chi)
    assert runs == 1 + m.design_mask.sum()
    assert rel(grad, direct_gradient(m, chi)) < 0.05          # forward: O(h) error


def test_level_chi_map_steps_one_level():
    data = fd_beam(scheme="central")
    data["design"]["chi_map"] = {"levels": 11}
    m = model_of(data)
    chi = m.chi_map.quantise(random_design(m, 2, 0.2, 1.0))
    down, up = step_bounds(m, m.simulations[0], chi)
    top = chi == 1.0
    assert np.allclose((up - chi)[~top], 0.1) and np.all(up[top] == 1.0)
    assert np.allclose((chi - down)[top], 0.1)


def test_parallel_pool_gives_the_same_bits():
    m = model_of(fd_beam())
    chi = random_design(m, 3, 0.2, 0.9)
    with PerturbationPool("reference", {}, m, workers=1) as pool:
        serial, _ = fd_gradient(pool, m, m.simulations[0], chi)
    with PerturbationPool("reference", {}, m, workers=2) as pool:
        parallel, _ = fd_gradient(pool, m, m.simulations[0], chi)
    assert np.array_equal(serial, parallel)


def test_combine_needs_the_gradient():
    m = model_of(fd_beam())
    with engine_class("reference")() as eng:
        eng.setup(m)
        ev = eng.evaluate(m.initial_design())
    with pytest.raises(UnsupportedCase, match="finite-difference"):
        combine(m, ev)


def test_mixed_methods_add_weighted_sensitivities():
    """Two simulations, one direct and one by finite differences (Eq. 5.2), against the same
    case with both direct: the optimiser's designs agree."""
    data = beam_dict(nelx=12, nely=4, force=-1.0)
    w, h = 12e-3, float(3 * np.sqrt(3) / 2 * 1e-3)
    data["simulations"].append({"name": "side", "weight": 0.5, "loads": [
        {"select": {"nearest": [w, h]}, "force": [-1.0, 0.0]}]})
    data["optimiser"] = {"max_iterations": 4}
    runs = []
    for sens in ("direct", "finite_difference"):
        d = copy.deepcopy(data)
        d["simulations"][1].update(sensitivity=sens, fd_scheme="central", fd_step=1e-3)
        case = parse_case(d)
        model = Model.from_case(case)
        with engine_class("reference")() as eng:
            eng.setup(model)
            runs.append(Optimiser(model, eng, case.optimiser).run())
    a, b = runs
    assert np.abs(a.chi - b.chi).max() < 1e-3
    assert abs(a.final_objective - b.final_objective) < 1e-6 * abs(a.final_objective)


def _mpirun():
    """mpirun of the MPI library the mpi4py and lammps wheels use, or a skip saying what is
    missing."""
    import importlib.util
    import shutil
    import sys
    from pathlib import Path
    if importlib.util.find_spec("mpi4py") is None:
        pytest.skip("mpi4py is not installed: pip install 'deto-engines[mpi]'")
    exe = Path(sys.executable).parent / "mpirun"
    exe = str(exe) if exe.is_file() else shutil.which("mpirun")
    if exe is None:
        pytest.skip("no mpirun next to this Python or on PATH (the mpich wheel brings one)")
    return exe


@pytest.mark.slow
@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
def test_mpirun_ranks_give_the_serial_optimisation(engine, tmp_path):
    """`mpirun -n 2 deto run` (rank 0 optimises, both ranks run perturbed designs) writes the
    same history and design bits as the serial run."""
    import subprocess
    import sys
    import yaml
    mpirun = _mpirun()
    data = fd_beam()
    data.update(engine=engine, optimiser={"max_iterations": 2})
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(data))
    deto = [sys.executable, "-m", "deto_engines"]
    for out, launch in (("serial", []), ("mpi", [mpirun, "-n", "2"])):
        proc = subprocess.run(launch + deto + ["run", str(case), "--out", str(tmp_path / out),
                                               "--quiet"], capture_output=True, text=True,
                              timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
    serial, par = (np.load(tmp_path / o / "chi.npy") for o in ("serial", "mpi"))
    assert np.ptp(serial) > 0.1 and np.array_equal(serial, par)
    history = [(tmp_path / o / "history.csv").read_text().splitlines() for o in ("serial", "mpi")]
    objective = [[ln.split(",")[1] for ln in h] for h in history]
    assert len(history[0]) == 4 and objective[0] == objective[1]


def test_expression_objective_by_finite_differences():
    """objective: expression is differenced like any other: '2 * compliance' has twice the
    direct sensitivity of the compliance, on any engine (here the reference engine)."""
    data = fd_beam()
    data["simulations"][0].update(objective="expression", expression="2 * compliance")
    m = model_of(data)
    chi = random_design(m, 4, 0.2, 0.9)
    with PerturbationPool("reference", {}, m) as pool:
        grad, _ = fd_gradient(pool, m, m.simulations[0], chi)
    d = m.design_mask
    assert rel(grad[d], 2 * direct_gradient(model_of(fd_beam()), chi)[d]) < 1e-3
    with engine_class("reference")() as eng:
        eng.setup(m)
        ev = eng.evaluate(chi)
    J, dJ, _ = combine(m, ev, {"load": grad})
    res = ev.results["load"]
    assert J == pytest.approx(2 * (res.external_work - res.strain_energy), rel=1e-12)
    assert np.array_equal(dJ, grad)


def test_mpirun_reports_an_engine_failure_on_any_rank(tmp_path):
    """A perturbed run that fails (here: every one, the engine may not iterate) ends the whole
    mpirun with the engine's message on rank 0, instead of leaving ranks waiting."""
    import subprocess
    import sys
    import yaml
    mpirun = _mpirun()
    data = fd_beam()
    data["engine"] = {"name": "reference", "options": {"max_load_steps": 1, "newton_iterations": 1}}
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(data))
    proc = subprocess.run([mpirun, "-n", "2", sys.executable, "-m", "deto_engines", "evaluate",
                           str(case)], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0
    assert "no stable equilibrium reached" in proc.stderr


def void_under_the_load(model):
    """The start design with the loaded particle and its neighbours void: a design the engine
    refuses at once (its load cannot reach a support), an EngineError of the solve itself."""
    chi, sim = model.initial_design(), model.simulations[0]
    loaded = model.positions[np.abs(sim.force).sum(1) > 0]
    gap = np.linalg.norm(model.positions[:, None] - loaded[None], axis=2).min(1)
    chi[(gap < 1.6 * model.diameters.max()) & model.design_mask] = model.chi_min
    return chi


MPI_POOL_SCRIPT = """
import sys, numpy as np, yaml
from deto_engines.parallel import mpi
from deto_engines.optimisation import pools
from deto_engines.inputs.case import parse_case
from deto_engines.common.errors import EngineError
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.inputs.model import Model
comm = mpi.world()
if comm.rank > 0:
    sys.exit(pools.serve(comm))
model = Model.from_case(parse_case(yaml.safe_load(open(sys.argv[1]))))
good = model.initial_design()
""" + inspect.getsource(void_under_the_load) + """
bad = void_under_the_load(model)              # the first chunk, which rank 1 runs
try:
    with PerturbationPool("reference", {}, model) as pool:
        try:
            pool.values(model.simulations[0], [bad] + [good] * 7)
        except EngineError as e:
            print("raised on rank 0:", str(e).splitlines()[0])
        print("then", pool.values(model.simulations[0], [good] * 4).tolist())
finally:
    pools.stop_workers(comm)
"""


def test_mpi_pool_raises_a_failure_of_another_rank_and_goes_on(tmp_path):
    import subprocess
    import sys
    import yaml
    mpirun = _mpirun()
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(fd_beam()))
    (tmp_path / "pool.py").write_text(MPI_POOL_SCRIPT)
    proc = subprocess.run([mpirun, "-n", "2", sys.executable, str(tmp_path / "pool.py"),
                           str(tmp_path / "case.yaml")], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "raised on rank 0: [reference]" in proc.stdout
    assert "then [" in proc.stdout


def test_process_pool_raises_the_engine_error_of_a_worker():
    """Engine errors cross process boundaries whole (they pickle by their parts)."""
    from deto_engines.common.errors import EngineError
    m = model_of(fd_beam())
    bad = void_under_the_load(m)
    with PerturbationPool("reference", {}, m, workers=2) as pool, \
            pytest.raises(EngineError, match=r"\[reference\].*the load cannot reach a support"):
        pool.values(m.simulations[0], [bad, m.initial_design()])


def test_default_differences_are_within_one_percent_of_the_direct_sensitivity():
    """A cantilever in mm / N under a small (linear) tip load, chi in [0.05, 1] with void
    patches: the default (central, h = 1e-3 chi) against the exact direct sensitivity, particle
    by particle (those that carry load). The old default (forward, h = 0.01) misses by far
    more at low chi."""
    D = 1.0
    data = beam_dict(nelx=14, nely=5, D=D, k0=1.0e3, force=-1.0e-3)
    data["geometry"] = {"lattice": "hex2d", "nelx": 14, "nely": 5, "diameter": D}
    data["supports"] = [{"select": {"box": [[None, 0.6 * D], [None, None]]}, "fix": ["x", "y"]}]
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [13.5 * D, 0.0]}
    data["simulations"][0]["sensitivity"] = "finite_difference"
    m = model_of(data)
    assert m.simulations[0].fd_scheme == "central" and m.simulations[0].fd_step is None
    rng = np.random.default_rng(7)
    chi = rng.uniform(0.05, 1.0, m.n)
    chi[rng.random(m.n) < 0.2] = 0.05
    exact = direct_gradient(m, chi)
    d = m.design_mask
    with PerturbationPool("reference", {}, m) as pool:
        grad, _ = fd_gradient(pool, m, m.simulations[0], chi)
        old = copy.deepcopy(m.simulations[0])
        old.fd_scheme, old.fd_step = "forward", 0.01
        coarse, _ = fd_gradient(pool, m, old, chi)
    carries = d & (np.abs(exact) > 1e-12 * np.abs(exact).max())   # not a dangling particle
    assert carries.sum() > 0.9 * d.sum() and chi[carries].min() == 0.05
    err = np.abs(grad[carries] - exact[carries]) / np.abs(exact[carries])
    assert err.max() < 1e-2, err.max()
    assert np.linalg.norm(grad[d] - exact[d]) / np.linalg.norm(exact[d]) < 1e-3
    assert np.linalg.norm(coarse[d] - exact[d]) / np.linalg.norm(exact[d]) > 0.05


def pinned_beam(force, nelx=12, nely=5, D=1.0e-3):
    """Both bottom corners pinned: large loads stretch the beam (catenary), strains of tens of
    per cent."""
    return beam_dict(nelx=nelx, nely=nely, force=force, supports=[
        {"select": {"nearest": [0.0, 0.0]}, "fix": ["x", "y"]},
        {"select": {"nearest": [nelx * D, 0.0]}, "fix": ["x", "y"]}])


@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
def test_static_differences_continue_the_base_equilibrium_at_large_strain(engine):
    """At 90 % bond strain the perturbed runs continue the base design's equilibrium: the
    central difference equals the exact (direct) sensitivity, on any number of workers, and
    every run is a short continuation, not a ladder from rest."""
    m = model_of(pinned_beam(-5000.0))
    chi = random_design(m, 4, 0.3, 1.0)
    sim = m.simulations[0]
    with engine_class(engine)() as eng:
        eng.setup(m)
        base = eng.evaluate(chi)
        assert base.results["load"].info["max_bond_strain"] > 0.5
        start = base.results["load"].displacement.copy()
        continued = eng.simulate("load", chi, start)
        assert continued.info["warm_start"] and continued.info["iterations"] <= 3
        assert rel(continued.displacement, start) < 1e-9
        assert np.array_equal(eng._warm["load"][0], start)   # simulate left the warm start
    exact = direct_gradient(m, chi)
    with PerturbationPool(engine, {}, m) as pool:
        serial, runs = fd_gradient(pool, m, sim, chi, base)
    assert runs == 1 + 2 * m.design_mask.sum()
    assert rel(serial, exact) < 1e-5
    with PerturbationPool(engine, {}, m, workers=2) as pool:
        parallel, _ = fd_gradient(pool, m, sim, chi, base)
    assert np.array_equal(serial, parallel)


def test_a_start_of_the_wrong_shape_is_refused():
    m = model_of(pinned_beam(-1.0))
    with engine_class("reference")() as eng:
        eng.setup(m)
        for bad in (np.zeros((m.n, 3)), np.full((m.n, 2), np.nan)):
            with pytest.raises(ValueError, match=r"start has shape .* expected finite"):
                eng.simulate("load", m.initial_design(), bad)
