"""LAMMPS across several ranks per instance (`mpirun -n N deto --ranks-per-engine R`): LAMMPS's
own domain decomposition gives the one-rank results to solver tolerance, static and dynamic,
alone and with the finite-difference pool over the groups' leaders."""
import json
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from deto_engines.testing import beam_dict
from test_finite_difference import _mpirun, fd_beam

DETO = [sys.executable, "-m", "deto_engines"]


def deto(args, launch=(), timeout=600, cwd=None):
    proc = subprocess.run(list(launch) + DETO + args, capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc.stdout


def evaluate(case, ranks, *extra):
    launch = [_mpirun(), "-n", str(ranks)] if ranks > 1 else []
    group = ["--ranks-per-engine", str(ranks)] if ranks > 1 else []
    return json.loads(deto(group + ["evaluate", str(case), "--json", *extra], launch,
                           cwd=Path(case).parent))


@pytest.mark.parametrize("chi_map, solver", [("continuous", "newton"), ({"levels": 11}, "newton"),
                                             ({"levels": 11}, "minimize")])
def test_two_ranks_per_instance_give_the_one_rank_static_result(tmp_path, chi_map, solver):
    data = beam_dict(nelx=40, nely=12)
    data["design"]["chi_map"] = chi_map
    data["engine"] = {"name": "lammps", "options": {"static_solver": solver,
                                                     "keep_directory": "lmp"}}
    data["output"] = {"directory": "."}      # keep_directory lies inside it
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(data))
    one, two = evaluate(case, 1), evaluate(case, 2)
    assert two["objective"] == pytest.approx(one["objective"], rel=1e-9)
    assert np.allclose(two["sensitivity"], one["sensitivity"], rtol=1e-7,
                       atol=1e-9 * np.abs(one["sensitivity"]).max())
    log = (tmp_path / "lmp" / "log.lammps").read_text()
    assert "on 2 procs" in log                       # the last run was decomposed


def test_two_ranks_per_instance_give_the_one_rank_fracture_run(tmp_path):
    """A dynamic impact with bonds breaking: the same energies and broken bonds."""
    data = yaml.safe_load(open("cases/impact_fracture.yaml"))
    case = tmp_path / "impact.yaml"
    case.write_text(yaml.safe_dump(data))
    one, two = (evaluate(case, r, "--engine", "lammps", "--no-sensitivity") for r in (1, 2))
    impact = [r["simulations"]["impact"] for r in (one, two)]
    assert impact[1] == pytest.approx(impact[0], rel=1e-9)
    broken = [r["info"]["impact"]["broken"] for r in (one, two)]
    assert broken[0] > 0 and broken[0] == broken[1]


@pytest.mark.slow
def test_groups_of_two_ranks_share_finite_differences(tmp_path):
    """mpirun -n 4 --ranks-per-engine 2: two LAMMPS instances of two ranks each, the groups'
    leaders splitting the perturbed runs, give the serial optimisation."""
    data = fd_beam()
    data.update(engine="lammps", optimiser={"max_iterations": 2})
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(data))
    deto(["run", str(case), "--out", str(tmp_path / "serial"), "--quiet"])
    deto(["--ranks-per-engine", "2", "run", str(case), "--out", str(tmp_path / "mpi"), "--quiet"],
         [_mpirun(), "-n", "4"], timeout=900)
    serial, par = (np.load(tmp_path / o / "chi.npy") for o in ("serial", "mpi"))
    assert np.ptp(serial) > 0.1 and np.abs(serial - par).max() < 1e-6
    J = [json.loads((tmp_path / o / "result.json").read_text())["final_objective"]
         for o in ("serial", "mpi")]
    assert J[1] == pytest.approx(J[0], rel=1e-8)


def test_a_rank_count_that_does_not_divide_is_refused(tmp_path):
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(beam_dict()))
    proc = subprocess.run([_mpirun(), "-n", "2"] + DETO + ["--ranks-per-engine", "3",
                                                           "evaluate", str(case)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0 and "not a multiple of --ranks-per-engine 3" in proc.stderr


def test_an_engine_that_spans_no_ranks_runs_on_its_leader(tmp_path):
    """--ranks-per-engine 2 with the reference engine: the group's second rank waits for the
    leader's stop (it follows no engine), and the result is the one-rank result."""
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(beam_dict(nelx=12, nely=4)))
    one, two = evaluate(case, 1), evaluate(case, 2)
    assert two["objective"] == pytest.approx(one["objective"], rel=1e-12)
