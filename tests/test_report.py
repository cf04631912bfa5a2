"""What a run leaves for people: figures with units, supports and loads, units in the files,
and report.html, also of an interrupted or killed run."""
import json
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import yaml

from deto_engines.inputs.case import parse_case
from deto_engines.apps.cli import main
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.outputs.output import boundary_marks, read_history, stress_scale
from deto_engines.outputs.run_writer import RunWriter
from deto_backends.reference import ReferenceEngine

from deto_engines.testing import beam_dict


def write_case(tmp_path, data, name="beam.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("iterations", [0, 1])
def test_a_short_run_draws_without_warnings_and_states_its_units(tmp_path, iterations):
    """--max-iter 0 / 1: one or two evaluations still draw (no 'identical low and high ylims'
    or any other warning), and history.csv, result.json and the page carry the units."""
    data = beam_dict(nelx=12, nely=4, units="SI")
    data["output"] = {"dump_every": 1}
    case = write_case(tmp_path, data)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["run", str(case), "--quiet", "--max-iter", str(iterations),
                     "--out", str(tmp_path / "out")]) == 0
    out = tmp_path / "out"
    header = (out / "history.csv").read_text().splitlines()[0]
    assert header == "iteration,objective [J],volume_fraction,change,seconds [s],load [J]"
    assert [r["iteration"] for r in read_history(out / "history.csv")] == \
        [str(i) for i in range(iterations + 1)]
    units = json.loads((out / "result.json").read_text())["units"]
    assert units["system"].startswith("SI") and units["objective"] == "J"
    assert units["simulations"] == {"load": "J"} and units["seconds"] == "s"
    assert units["stress"] == "N/m"                       # 2D: force per length
    page = (out / "report.html").read_text()
    assert "Finished" in page and " J</td>" in page and "SI (length m" in page
    for f in ("design.png", "stress.png", "convergence.png", "report.html"):
        assert (out / f).stat().st_size > 500, f
    assert f'file="dumps/design.{iterations:05d}.vtu"' in (out / "design.pvd").read_text()


def test_headings_without_stated_units_stay_bare(tmp_path):
    """A case that states no units gets no guessed unit in its headings (wall time is s)."""
    data = beam_dict(nelx=10, nely=4)
    data["output"] = {"dump_every": 0}
    assert main(["run", str(write_case(tmp_path, data)), "--quiet", "--max-iter", "1",
                 "--out", str(tmp_path / "out")]) == 0
    assert (tmp_path / "out" / "history.csv").read_text().startswith(
        "iteration,objective,volume_fraction,change,seconds [s],load\n")


def test_supports_and_loads_are_marked_where_the_model_holds_and_loads():
    data = beam_dict(nelx=12, nely=4, units="SI")
    data["simulations"].append({"name": "push", "loads": [
        {"select": {"nearest": [0.0, 0.0026]}, "displacement": [1e-5, None]}]})
    model = Model.from_case(parse_case(data))
    supports, loads = boundary_marks(model)
    (_, pinned, filled), (_, roller, open_) = supports
    assert filled and not open_
    assert set(pinned) == set(np.flatnonzero(model.supported.all(1)))
    assert set(roller) == set(np.flatnonzero(model.supported.any(1) & ~model.supported.all(1)))
    labels = {label: (idx, vec) for label, _, idx, vec in loads}
    assert set(labels) == {"load: force", "push: imposed displacement"}
    idx, vec = labels["load: force"]
    assert list(idx) == list(np.flatnonzero(model.simulations[0].force.any(1)))
    assert vec[0][1] < 0 and vec[0][0] == 0


def test_the_stress_scale_says_when_it_clips():
    values = np.concatenate([np.linspace(-1.0, 1.0, 99), [50.0]])
    limit, extend, note = stress_scale(values)
    assert limit == pytest.approx(np.percentile(np.abs(values), 98))
    assert extend == "max" and "98th percentile" in note and "50" in note
    assert stress_scale(np.linspace(-1.0, 1.0, 5))[1] == "neither"
    assert stress_scale(np.zeros(4))[0] == 1.0              # no zero-width scale


class Interrupt:
    def on_iteration(self, it, chi, ev, row):
        if it == 2:
            raise KeyboardInterrupt


def interrupted_run(tmp_path, name="test-beam"):
    """A run on the reference engine interrupted after iteration 2, its folder."""
    data = beam_dict(nelx=16, nely=5, units="SI", name=name)
    data["optimiser"] = {"max_iterations": 20}
    data["output"] = {"dump_every": 0}
    case = parse_case(data, tmp_path / "beam.yaml", {"output": {"directory": str(tmp_path / "run")}})
    model = Model.from_case(case)
    with ReferenceEngine() as eng:
        eng.setup(model)
        writer = RunWriter(tmp_path / "run", model, "reference", 0)
        with pytest.raises(KeyboardInterrupt):
            Optimiser(model, eng, case.optimiser, tmp_path / "run" / "checkpoint.npz",
                      [writer, Interrupt()]).run()
    return tmp_path / "run"


def test_an_interrupted_run_gets_its_pictures_and_page(tmp_path):
    run = interrupted_run(tmp_path)
    for f in ("design.png", "stress.png", "convergence.png", "report.html", "run.json",
              "dumps/design.00002.lammpstrj"):
        assert (run / f).is_file(), f
    assert not (run / "result.json").exists() and not (run / "design.pvd").exists()
    page = (run / "report.html").read_text()
    assert "Not finished" in page and "after iteration 2" in page and "--resume" in page
    assert "hex2d 16 x 5" in page and "SI (length m" in page


def test_report_rebuilds_a_killed_runs_page_and_escapes_the_case(tmp_path, capsys):
    """A run killed outright (no pictures, no page) gets both from `deto report`: the model
    from run.json, the design and stress from its newest dump; the case's name is text."""
    run = interrupted_run(tmp_path, name="beam <b>&</b>")
    for f in ("design.png", "stress.png", "convergence.png", "report.html"):
        (run / f).unlink()
    assert main(["report", str(run)]) == 0
    assert str(run / "report.html") in capsys.readouterr().out
    for f in ("design.png", "stress.png", "convergence.png", "design.pvd",
              "dumps/design.00002.vtu"):
        assert (run / f).is_file(), f
    page = (run / "report.html").read_text()
    assert "beam &lt;b&gt;&amp;&lt;/b&gt;" in page and "<b>&</b>" not in page
    assert page.count("<img") == 3 and "<script" not in page


def test_report_refuses_a_folder_that_is_no_run(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "not a run folder" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert not (tmp_path / "missing").exists()


def test_sigterm_leaves_a_page_of_the_run(tmp_path):
    """SIGTERM (a scheduler's end) ends the run as Ctrl-C: exit 130, and the page and pictures
    of the last design evaluated are there."""
    data = beam_dict(nelx=40, nely=12, units="SI")
    data["optimiser"] = {"max_iterations": 500, "stop": ["change"], "tolerance": 0.0}
    data["output"] = {"dump_every": 0}
    case = write_case(tmp_path, data)
    proc = subprocess.Popen([sys.executable, "-m", "deto_engines", "run", str(case), "--quiet",
                             "--out", str(tmp_path / "out")],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    history, t_end = tmp_path / "out" / "history.csv", time.monotonic() + 120
    while not (history.is_file() and len(history.read_text().splitlines()) >= 4):
        assert time.monotonic() < t_end and proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    out = tmp_path / "out"
    assert "Not finished" in (out / "report.html").read_text()
    assert (out / "design.png").is_file() and (out / "stress.png").is_file()
