"""The optimiser end to end on the reference engine: convergence, resume, CLI outputs."""
import json
import os
import shutil

import numpy as np
import pytest
import yaml

from deto_engines.inputs.case import parse_case
from deto_engines.apps.cli import main
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.outputs.output import read_history
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict, block_dict


class Interrupt:
    def __init__(self, at):
        self.at = at

    def on_iteration(self, it, chi, ev, row):
        if it == self.at:
            raise KeyboardInterrupt


def run(case, checkpoint=None, resume=False, observers=()):
    model = Model.from_case(case)
    with ReferenceEngine() as eng:
        eng.setup(model)
        return Optimiser(model, eng, case.optimiser, checkpoint, observers).run(resume=resume)


def test_resume_gives_the_same_history(tmp_path):
    data = beam_dict(nelx=20, nely=6)
    data["optimiser"] = {"max_iterations": 12, "stop": ["change"], "tolerance": 0.0}
    full = run(parse_case(data))
    ck = tmp_path / "checkpoint.npz"
    with pytest.raises(KeyboardInterrupt):
        run(parse_case(data), ck, observers=[Interrupt(5)])
    assert ck.exists() and not list(tmp_path.glob("*.tmp*"))
    resumed = run(parse_case(data), ck, resume=True)
    assert len(resumed.history) == len(full.history) == 13
    for a, b in zip(full.history, resumed.history):
        assert a["iteration"] == b["iteration"]
        assert np.isclose(a["objective"], b["objective"], rtol=1e-10)
        assert np.isclose(a["change"], b["change"], rtol=1e-8, atol=1e-12) or \
            (np.isnan(a["change"]) and np.isnan(b["change"]))
    assert np.allclose(full.chi, resumed.chi, atol=1e-10)


def test_objective_decreases_and_volume_holds():
    data = beam_dict(nelx=30, nely=10)
    data["optimiser"] = {"max_iterations": 40}
    res = run(parse_case(data))
    J = [r["objective"] for r in res.history]
    assert J[-1] < 0.5 * J[0]
    assert all(abs(r["volume_fraction"] - 0.5) < 1e-9 for r in res.history)
    assert ((res.chi > 0.9) | (res.chi < 0.1)).mean() > 0.6      # mostly 0-1 already
    assert np.all((res.chi >= 0.001 - 1e-15) & (res.chi <= 1.0))


def test_cli_run_writes_outputs_and_resumes(tmp_path, capsys):
    data = beam_dict(nelx=20, nely=6, units="SI")
    data["optimiser"] = {"max_iterations": 4}
    data["output"] = {"dump_every": 2}
    case = tmp_path / "beam.yaml"
    case.write_text(yaml.safe_dump(data))
    assert main(["run", str(case), "--quiet", "--out", str(tmp_path / "out")]) == 0
    out = tmp_path / "out"
    for f in ("history.csv", "result.json", "chi.npy", "design.png", "convergence.png",
              "stress.png", "final.lammpstrj", "final.vtu", "dumps/design.00000.lammpstrj",
              "dumps/design.00002.lammpstrj"):
        assert (out / f).is_file(), f
    rows = read_history(out / "history.csv")
    assert [r["iteration"] for r in rows] == ["0", "1", "2", "3", "4"]
    assert set(rows[0]) == {"iteration", "objective", "volume_fraction", "change", "seconds", "load"}
    assert (out / "history.csv").read_text().startswith(         # SI: the units in the headings
        "iteration,objective [J],volume_fraction,change,seconds [s],load [J]\n")
    result = json.loads((out / "result.json").read_text())
    assert result["engine"] == "reference" and result["iterations"] == 4
    assert result["n_particles"] == 117 and result["converged"] is False
    assert np.isclose(result["final_objective"], float(rows[-1]["objective"]), rtol=1e-10)
    dump = (out / "final.lammpstrj").read_text().splitlines()
    assert dump[0] == "ITEM: TIMESTEP" and dump[3] == "117"
    assert dump[8].startswith("ITEM: ATOMS id type x y z radius chi ux_load uy_load uz_load "
                              "shyd_load")
    import meshio
    grid = meshio.read(out / "final.vtu")             # what ParaView opens
    assert len(grid.points) == 117 and grid.point_data["u_load"].shape == (117, 3)
    assert np.allclose(grid.point_data["chi"], np.load(out / "chi.npy"))
    assert result["fingerprint"] and result["deto_version"] and result["solver"]["load"]
    # the 0-1 design after 4 iterations drops the grey load point: reported, not a failure
    assert "no stable equilibrium reached" in result["thresholded"]["error"]
    assert (out / "chi_thresholded.npy").is_file()
    assert "0-1 design not carried" in capsys.readouterr().out
    # resume continues to a larger iteration budget from the checkpoint
    assert main(["run", str(case), "--quiet", "--resume", "--max-iter", "6",
                 "--out", str(tmp_path / "out")]) == 0
    rows2 = read_history(out / "history.csv")
    assert len(rows2) == 7
    assert [r["objective"] for r in rows2[:5]] == [r["objective"] for r in rows]
    assert json.loads((out / "result.json").read_text())["iterations"] == 6



def test_a_3d_run_draws_its_design_and_stress(tmp_path):
    """3D pictures: the solid particles in 3D axes, the hydrostatic stress likewise."""
    data = block_dict(nelx=6, nely=4, nelz=3)
    data["optimiser"] = {"max_iterations": 2}
    data["output"] = {"dump_every": 0}
    case = tmp_path / "block.yaml"
    case.write_text(yaml.safe_dump(data))
    assert main(["run", str(case), "--quiet", "--out", str(tmp_path / "out")]) == 0
    for f in ("design.png", "stress.png", "final.vtu"):
        assert (tmp_path / "out" / f).stat().st_size > 1000, f


class ReplaceHistory:
    """Replaces history.csv by a copy of itself during the run, as a checkout would."""

    def __init__(self, path):
        self.path = path

    def on_iteration(self, it, chi, ev, row):
        if it == 1:
            copy = self.path.with_suffix(".copy")
            shutil.copy(self.path, copy)
            os.replace(copy, self.path)


def test_history_csv_keeps_every_row_when_the_file_is_replaced_during_a_run(tmp_path):
    from deto_engines.outputs.run_writer import RunWriter
    data = beam_dict(nelx=20, nely=6)
    data["optimiser"] = {"max_iterations": 4, "stop": ["change"], "tolerance": 0.0}
    case = parse_case(data)
    model = Model.from_case(case)
    writer = RunWriter(tmp_path, model, "reference", dump_every=0)
    with ReferenceEngine() as eng:
        eng.setup(model)
        Optimiser(model, eng, case.optimiser, None,
                  [writer, ReplaceHistory(tmp_path / "history.csv")]).run()
    rows = read_history(tmp_path / "history.csv")
    assert [r["iteration"] for r in rows] == ["0", "1", "2", "3", "4"]

def test_cli_evaluate_json(tmp_path, capsys):
    data = beam_dict(nelx=10, nely=4)
    case = tmp_path / "beam.yaml"
    case.write_text(yaml.safe_dump(data))
    chi = np.linspace(0.2, 1.0, 38)
    np.save(tmp_path / "chi.npy", chi)
    capsys.readouterr()
    assert main(["evaluate", str(case), "--chi", str(tmp_path / "chi.npy"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_particles"] == 38 and len(out["sensitivity"]) == 38
    assert set(out["simulations"]) == {"load"} and out["objective"] > 0
    assert len(out["positions"]) == 38 and all(s <= 0 for s in out["sensitivity"])


def test_cli_reports_errors(tmp_path, capsys):
    case = tmp_path / "bad.yaml"
    case.write_text("name: x\n")
    assert main(["run", str(case)]) == 2
    assert "geometry" in capsys.readouterr().err
    data = beam_dict()
    case.write_text(yaml.safe_dump(data))
    assert main(["run", str(case), "--engine", "nosuch"]) == 2
    assert "no engine named 'nosuch'" in capsys.readouterr().err


def test_cli_engines_json(capsys):
    assert main(["engines", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert rows["reference"]["available"] is True
    assert "lammps" in rows
