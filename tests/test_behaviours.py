"""Behaviours that users rely on and that no other test pins down: the OC update's infeasible
branches, the window and objective stop rules, simulations of weight 0, the dumps' stress
columns, `deto sensitivity-check`, a broken plugin and the DEM engines' stiffness floor."""
import json

import numpy as np
import pytest
import yaml

from deto_engines.protocol import registry
from deto_engines.optimisation.binary import grey_level
from deto_engines.inputs.case import parse_case
from deto_engines.apps.cli import main
from deto_engines.protocol.engine import Evaluation, SimulationResult
from deto_engines.common.errors import EngineUnavailable
from deto_engines.inputs.model import Model
from deto_engines.optimisation.oc import oc_update
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.outputs.output import write_dump
from deto_engines.protocol.registry import engine_class
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict


def model_of(data):
    return Model.from_case(parse_case(data))


# --- OC -------------------------------------------------------------------------------------

def test_oc_infeasible_within_move_limit_takes_the_closest_bounds():
    design = np.ones(10, dtype=bool)
    dc = -np.linspace(1.0, 2.0, 10)
    chi = np.full(10, 0.9)
    # the volume asks for 0.3 but the move limit allows no lower than 0.8: all at 0.8
    assert np.allclose(oc_update(chi, dc, design, 0.3, 0.1, 1e-3), 0.8)
    chi = np.full(10, 0.1)
    assert np.allclose(oc_update(chi, dc, design, 0.9, 0.1, 1e-3), 0.2)


def test_oc_without_descent_information_keeps_the_volume():
    design = np.array([True] * 8 + [False] * 2)
    chi = np.linspace(0.2, 0.9, 10)
    new = oc_update(chi, np.zeros(10), design, 0.5, 0.2, 1e-3)   # no particle lowers J
    assert new[design].mean() == pytest.approx(0.5, abs=1e-12)
    assert np.array_equal(new[~design], chi[~design])
    assert np.all(np.abs(new - chi) <= 0.2 + 1e-15)


# --- stop rules -----------------------------------------------------------------------------

def _optimise(data):
    model = model_of(data)
    case = model.case
    with ReferenceEngine() as eng:
        eng.setup(model)
        return Optimiser(model, eng, case.optimiser).run()


def test_objective_stop_rule_fires_when_J_settles():
    # this small beam ends in a two-cycle of OC whose J alternates by 1.7 %: a tolerance of
    # 3 % stops it, one of 1e-3 would not
    data = beam_dict(optimiser={"max_iterations": 200, "stop": ["objective"], "window": 5,
                                "objective_tolerance": 0.03})
    res = _optimise(data)
    assert res.stopped_by == "objective" and res.converged and res.iterations < 200
    J = np.array([r["objective"] for r in res.history[-5:]])
    assert J.max() - J.min() <= 0.03 * np.abs(J).max()
    J6 = np.array([r["objective"] for r in res.history[-6:-1]])      # one step earlier: not yet
    assert J6.max() - J6.min() > 0.03 * np.abs(J6).max()


def test_window_stop_rule_compares_averaged_designs():
    data = beam_dict(optimiser={"max_iterations": 200, "stop": ["window"], "window": 4,
                                "tolerance": 0.02})
    res = _optimise(data)
    assert res.stopped_by == "window" and res.iterations < 200
    assert res.iterations >= 2 * 4 - 1          # two full windows are needed


def test_weight_zero_simulation_is_not_run():
    data = beam_dict()
    extra = json.loads(json.dumps(data["simulations"][0]))
    extra.update(name="unused", weight=0.0)
    extra["loads"][0]["force"] = [0.0, -1.0e9]      # would fail to converge if it ran
    data["simulations"].append(extra)
    data["optimiser"]["max_iterations"] = 3
    res = _optimise(data)
    assert res.iterations == 3
    assert set(res.evaluation.results) == {"load"}
    assert all(set(r["simulations"]) == {"load"} for r in res.history)


def test_thresholded_design_is_evaluated_at_the_end_of_a_run():
    data = beam_dict(nelx=30, nely=10, optimiser={"max_iterations": 40})
    model = model_of(data)
    res = _optimise(data)
    t = res.thresholded
    assert "error" not in t, t
    chi01 = t["chi"]
    assert set(np.unique(chi01)) == {1e-3, 1.0} and t["grey_level"] < 4e-3 < grey_level(
        model, res.chi)
    assert (chi01 == 1.0).sum() == round(0.5 * model.n)
    assert res.chi[chi01 == 1.0].min() >= res.chi[chi01 < 1.0].max()     # the largest chi
    assert t["volume_fraction"] == pytest.approx(chi01.mean())
    # the engine's objective of that design, independently evaluated
    with ReferenceEngine() as eng:
        eng.setup(model)
        r = eng.evaluate(chi01).results["load"]
    assert t["objective"] == pytest.approx(r.external_work - r.strain_energy, rel=1e-9)
    # grey is penalised (k ~ chi^2p), so the same volume as 0-1 is stiffer here
    assert t["objective"] < res.final_objective


# --- outputs --------------------------------------------------------------------------------

def test_dump_stress_columns_are_the_lattice_elasticity_of_an_affine_strain(tmp_path):
    """Under u = (eps x, 0) the triangular spring lattice has sigma_xx = 9 k eps / (4 sqrt 3)
    and sigma_yy = 3 k eps / (4 sqrt 3) (lambda = mu = sqrt(3) k / 4) in every interior
    particle over its own cell sqrt(3)/2 D^2; the dumps divide by the tributary volume
    V_tot / N of Eq. 3.14 instead, so the hydrostatic and von Mises (plane stress) columns
    must be these times sqrt(3)/2 D^2 N / V_tot."""
    k0, eps = 2.0e7, 1.0e-7
    model = model_of(beam_dict(nelx=12, nely=8, k0=k0))
    chi = np.ones(model.n)
    u = np.zeros((model.n, 2))
    u[:, 0] = eps * model.positions[:, 0]
    res = SimulationResult(np.zeros(len(model.bonds)), u, 0.0, 0.0)
    write_dump(tmp_path / "d.lammpstrj", model, chi, Evaluation(chi, {"load": res}))
    lines = (tmp_path / "d.lammpstrj").read_text().splitlines()
    names = lines[8].split()[2:]
    table = np.loadtxt(lines[9:])
    col = {n: table[:, i] for i, n in enumerate(names)}
    assert np.allclose(col["ux_load"], u[:, 0], rtol=1e-9, atol=0)
    cell = np.sqrt(3) / 2 * 1e-3**2 * model.n / model.volume
    assert 0.9 < cell < 1.0                   # short rows leave half cells at the ends
    sxx, syy = 9 * k0 * eps / (4 * np.sqrt(3)) * cell, 3 * k0 * eps / (4 * np.sqrt(3)) * cell
    degree = np.bincount(model.bonds.ravel(), minlength=model.n)
    interior = degree == 6
    assert interior.sum() > 20
    assert np.allclose(col["shyd_load"][interior], (sxx + syy) / 3, rtol=1e-5)
    assert np.allclose(col["svm_load"][interior], np.sqrt(sxx**2 - sxx * syy + syy**2),
                       rtol=1e-5)
    assert np.all(col["shyd_load"][~interior] < (sxx + syy) / 3)   # fewer bonds at the edges


# --- commands -------------------------------------------------------------------------------

def test_sensitivity_check_command_agrees_with_the_direct_sensitivity(tmp_path, capsys):
    data = beam_dict(nelx=10, nely=4)
    data["simulations"][0].update(fd_step=1e-4, fd_scheme="central")
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(data))
    out = tmp_path / "check"
    assert main(["sensitivity-check", str(case), "--engine", "reference", "--load-factors",
                 "1,10", "--iterations", "0,2", "--out", str(out)]) == 0
    rows = json.loads((out / "check.json").read_text())
    assert [(r["load_factor"], r["iteration"]) for r in rows] == [(1, 0), (1, 2), (10, 0),
                                                                  (10, 2)]
    for r in rows:
        # central differences over every design particle against the direct sensitivity
        assert r["runs"] == 2 * model_of(data).design_mask.sum() + 1   # and the base run
        assert r["relative_norm"] < 1e-5, r
    assert (out / "check.md").is_file() and (out / "eq4.2-x10-it2-load.png").is_file()


def test_a_broken_plugin_is_reported_and_does_not_hide_the_others(monkeypatch, tmp_path):
    """An installed package whose entry point names a module that does not import."""
    info = tmp_path / "broken_plugin-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\n"
                                   "Version: 1.0\n")
    (info / "entry_points.txt").write_text(f"[{registry.GROUP}]\n"
                                           "broken = no_such_module_xyz:Engine\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert "broken" in registry.engine_names()
    with pytest.raises(EngineUnavailable, match=r"engine 'broken' failed to load "
                                                 r"\(no_such_module_xyz:Engine\).*ModuleNotFound"):
        engine_class("broken")
    rows = {r["name"]: r for r in registry.describe_engines()}
    assert rows["broken"]["available"] is False and "failed to load" in rows["broken"]["reason"]
    assert rows["reference"]["available"] is True


# --- the stiffness floor of the DEM engines -------------------------------------------------

@pytest.mark.engine("lammps")
def test_lammps_stiffness_floor_solves_with_floored_voids_but_reports_true_energies():
    """p = 3 voids at chi_min 1e-3 have k / k0 = 1e-18, below the floor 1e-12: the solve uses
    the floor, the bond energies the true stiffness, so J matches the reference engine (whose
    equilibrium has the true voids) to the floor's effect and the voids' energies are ~0."""
    data = beam_dict(nelx=16, nely=6)
    data["design"]["penalty"] = 3
    model = model_of(data)
    rng = np.random.default_rng(3)
    chi = np.clip(rng.uniform(0.3, 1.0, model.n), 1e-3, 1)
    chi[rng.random(model.n) < 0.15] = 1e-3
    chi[model.design_mask & (np.abs(model.positions[:, 1]) < 1e-4)] = 1.0
    lammps = engine_class("lammps")
    with ReferenceEngine() as ref, lammps() as lmp:
        ref.setup(model)
        lmp.setup(model)
        a, b = ref.evaluate(chi).results["load"], lmp.evaluate(chi).results["load"]
    assert lmp.options["stiffness_floor"] == 1e-12
    assert b.external_work == pytest.approx(a.external_work, rel=1e-6)
    k = model.bond_stiffness(chi)
    void = k < 1e-12 * model.k0
    assert void.any()
    # energies from the true stiffness: a void bond's energy is k (stretch)^2 / 2, not floored
    assert np.all(b.bond_energy[void] <= a.bond_energy.max() * 1e-6)


def test_3d_design_pictures_project_the_mean_chi(tmp_path):
    from deto_engines.testing import block_dict
    from deto_engines.outputs.output import plot_design, projection
    model = model_of(block_dict(nelx=12, nely=6, nelz=4))
    chi = np.full(model.n, 0.3)
    image, extent = projection(model, chi, 2)
    assert np.allclose(image[image > 0], 0.3)
    assert extent[0] < model.positions[:, 0].min() < model.positions[:, 0].max() < extent[1]
    high = model.positions[:, 2] > np.median(model.positions[:, 2])     # solid upper half
    chi = np.where(high, 1.0, 0.05)
    side, _ = projection(model, chi, 1)                                  # x-z: rows are z
    assert side[0].max() == pytest.approx(0.05) and side[-1].min() == pytest.approx(1.0)
    top, _ = projection(model, chi, 2)                                   # along z: mixed
    assert 0.05 < top[top > 0].mean() < 1.0
    plot_design(tmp_path / "d.png", model, chi, "block")
    assert (tmp_path / "d.png").stat().st_size > 10_000
