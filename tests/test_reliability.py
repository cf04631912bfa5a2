"""Bad input and impossible results end in clear errors: non-finite numbers, loads that do no
work, mistyped engine options, spurious equilibria."""
import copy
import dataclasses
import os

import numpy as np
import pytest

from deto_engines.testing import beam_dict, model_of
from deto_engines.inputs.case import parse_case
from deto_engines.apps.cli import main
from deto_engines.common.errors import CaseError, ConvergenceError, EngineError, UnsupportedCase
from deto_engines.protocol.registry import create_engine, engine_class


def mutate(path, value):
    data = beam_dict()
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, key", [
    (("filter", "radius"), float("nan"), "filter.radius"),
    (("optimiser", "tolerance"), float("nan"), "optimiser.tolerance"),
    (("interaction", "k0"), float("inf"), "interaction.k0"),
    (("design", "penalty"), float("nan"), "design.penalty"),
    (("geometry", "nelx"), float("inf"), "geometry.nelx"),
    (("geometry", "nelx"), float("nan"), "geometry.nelx"),
    (("geometry", "nelx"), 10 ** 12, "geometry"),
])
def test_non_finite_and_absurd_numbers_are_refused(path, value, key):
    with pytest.raises(CaseError, match=f"key '{key}'"):
        parse_case(mutate(path, value))


def test_non_finite_vectors_and_boolean_ids_are_refused():
    data = beam_dict()
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [float("nan"), float("nan")]}
    with pytest.raises(CaseError, match=r"loads\[0\].select.nearest'.*finite"):
        parse_case(data)
    data = beam_dict()
    data["simulations"][0]["loads"][0]["force"] = [0.0, float("inf")]
    with pytest.raises(CaseError, match=r"loads\[0\].force'"):
        parse_case(data)
    data = beam_dict()
    data["simulations"][0]["loads"][0]["select"] = {"ids": [True]}
    with pytest.raises(CaseError, match=r"select.ids'"):
        parse_case(data)


def test_loads_that_do_no_work_are_refused():
    data = beam_dict()
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [0.0, 0.0]}    # on the pin
    with pytest.raises(CaseError, match=r"simulations\[0\].loads\[0\]'.*does no work"):
        model_of(data)
    data = beam_dict()
    data["simulations"][0]["weight"] = 0.0
    with pytest.raises(CaseError, match="weight > 0"):
        parse_case(data)


def test_strain_energy_under_forces_points_to_compliance():
    data = beam_dict()
    data["simulations"][0]["objective"] = "strain_energy"
    with pytest.raises(CaseError, match=r"objective'.*compliance for a simulation loaded by"):
        parse_case(data)


@pytest.mark.parametrize("engine, options, expected", [
    ("reference", {"accuracy": "tight"}, "a finite number"),
    ("reference", {"linear_solver": "magic"}, "one of"),
    ("reference", {"warm_start": "yes"}, "true or false"),
    ("lammps", {"max_iterations": 2.5}, "a whole number"),
    ("lammps", {"static_solver": "fire"}, "one of"),
    ("yade", {"damping": float("nan")}, "a finite number"),
    ("liggghts", {"commands": "run 0"}, "a list of strings"),
])
def test_engine_options_are_checked_against_their_declaration(engine, options, expected):
    with pytest.raises(UnsupportedCase, match=f"option {next(iter(options))}.*{expected}"):
        create_engine(engine, options)


def test_command_line_engine_options_read_numbers_as_cases_do(tmp_path, capsys):
    import yaml
    path = tmp_path / "beam.yaml"
    data = beam_dict(nelx=10, nely=4)
    path.write_text(yaml.safe_dump(data))
    assert main(["evaluate", str(path), "--engine-option", "accuracy=1e-9"]) == 0
    assert main(["evaluate", str(path), "--engine-option", "accuracy=tight"]) == 2
    assert "option accuracy" in capsys.readouterr().err


def test_a_result_above_the_undeformed_potential_is_refused():
    """An engine that returns a saddle (here: the equilibrium mirrored, U the same, F.u < 0)
    gets an error, not a negative compliance."""
    base = engine_class("reference")

    class Mirrored(base):
        name = "mirrored"

        def _run(self, sim, chi):
            r = super()._run(sim, chi)
            return dataclasses.replace(r, displacement=-r.displacement,
                                       external_work=-r.external_work)
    model = model_of(beam_dict(nelx=10, nely=4))
    with Mirrored() as eng:
        eng.setup(model)
        with pytest.raises(EngineError, match=r"total potential U - F.u = .* above the "
                                              r"undeformed state"):
            eng.evaluate(np.ones(model.n))


@pytest.mark.parametrize("engine", ["reference", "lammps"])
def test_absurd_loads_are_flagged(engine):
    """200 kN on a 20 mm beam of 1e8 N/m bonds strains them by 59 %: flagged alike by every
    engine (interaction.max_strain); at 1 MN the load point would move further than the beam
    is long, out of the engines' box: refused alike."""
    model = model_of(beam_dict(nelx=20, nely=6, force=-2e5))
    with create_engine(engine) as eng:
        eng.setup(model)
        info = eng.evaluate(np.ones(model.n)).results["load"].info
    assert info["max_bond_strain"] > 0.5
    assert any("beyond interaction.max_strain 20%" in w for w in info["warnings"])
    model = model_of(beam_dict(nelx=20, nely=6, force=-1e6))
    with create_engine(engine) as eng, pytest.raises(ConvergenceError,
                                                      match="no stable equilibrium reached"):
        eng.setup(model)
        eng.evaluate(np.ones(model.n))
    model = model_of(copy.deepcopy(beam_dict(nelx=20, nely=6)))
    with create_engine("reference") as eng:
        eng.setup(model)
        assert "warnings" not in eng.evaluate(np.ones(model.n)).results["load"].info


def test_resume_refuses_a_changed_case_and_says_what_changed(tmp_path):
    from deto_engines.common.errors import DetoError
    from deto_engines.optimisation.optimiser import Optimiser

    def run(data, resume):
        case = parse_case(data)
        model = model_of(data)
        with create_engine("reference") as eng:
            eng.setup(model)
            return Optimiser(model, eng, case.optimiser, tmp_path / "ck.npz").run(
                max_iterations=2, resume=resume)
    data = beam_dict(nelx=12, nely=4)
    run(data, False)
    run(data, True)                                  # the same problem resumes
    changed = copy.deepcopy(data)
    changed["design"]["volume_fraction"] = 0.4
    with pytest.raises(DetoError, match=r"different problem.*design.volume_fraction: 0.5 -> 0.4"):
        run(changed, True)
    # a checkpoint of an older version lacks the case keys added since, at their defaults:
    # still the same problem
    import numpy as np, json
    state = dict(np.load(tmp_path / "ck.npz"))
    meta = json.loads(str(state["meta"]))
    meta["problem"] = {k: v for k, v in meta["problem"].items()
                       if k not in ("interaction.table", "design.materials",
                                    "design.initial_file", "design.initial_fit",
                                    "interaction.linear_below", "engine.options.damped_steps")}
    state["meta"] = np.asarray(json.dumps(meta))
    np.savez(tmp_path / "ck.npz", **state)
    run(data, True)
    with create_engine("reference", {"damped_steps": "first"}) as eng:   # not the default
        eng.setup(model_of(data))
        with pytest.raises(DetoError, match=r"engine.options.damped_steps: \(unset\)"):
            Optimiser(eng.model, eng, parse_case(data).optimiser, tmp_path / "ck.npz").run(
                max_iterations=2, resume=True)
    # an older Weak-law checkpoint had every bond on the law: the default linear_below is
    # another problem, linear_below 0 the same one
    weak = copy.deepcopy(data)
    weak["interaction"].update(potential="weak", a=4e5)
    (tmp_path / "ck.npz").unlink()
    run(weak, False)
    state = dict(np.load(tmp_path / "ck.npz"))
    meta = json.loads(str(state["meta"]))
    del meta["problem"]["interaction.linear_below"]
    state["meta"] = np.asarray(json.dumps(meta))
    np.savez(tmp_path / "ck.npz", **state)
    with pytest.raises(DetoError, match=r"interaction.linear_below: \(unset\) -> 1e-06"):
        run(weak, True)
    weak["interaction"]["linear_below"] = 0.0
    run(weak, True)


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04truncated", b"not a checkpoint at all"],
                         ids=["empty", "truncated-zip", "foreign"])
def test_unreadable_checkpoints_are_clear_errors(tmp_path, content):
    import yaml
    path = tmp_path / "beam.yaml"
    path.write_text(yaml.safe_dump(beam_dict(nelx=10, nely=4)))
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "checkpoint.npz").write_bytes(content)
    rc = main(["run", str(path), "--out", str(tmp_path / "out"), "--resume", "--quiet"])
    assert rc == 2


def _descendants(pid):
    """PIDs of every live descendant of pid (Linux /proc)."""
    import os
    parent = {}
    for p in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{p}/stat") as fh:
                parent[int(p)] = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
    out, frontier = set(), {pid}
    while frontier:
        frontier = {c for c, pp in parent.items() if pp in frontier} - out
        out |= frontier
    return out


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_a_killed_run_leaves_no_engine_process_or_folder(tmp_path, sig):
    """LIGGGHTS runs as a child; SIGTERM ends the run like Ctrl-C, SIGKILL takes the child with
    it (parent-death signal) and the next engine removes the orphaned folder."""
    import glob
    import os
    import signal
    import subprocess
    import sys
    import tempfile
    import time
    proc = subprocess.Popen([sys.executable, "-m", "deto_engines", "run",
                             "cases/simply_supported_beam.yaml", "--engine", "liggghts",
                             "--out", str(tmp_path / "run"), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t_end = time.monotonic() + 120
    while not any("liggghts" in open(f"/proc/{c}/cmdline", "rb").read().decode(errors="replace")
                  for c in _descendants(proc.pid) if os.path.exists(f"/proc/{c}/cmdline")):
        assert time.monotonic() < t_end and proc.poll() is None, proc.communicate()
        time.sleep(0.1)
    children = _descendants(proc.pid)
    folders = glob.glob(os.path.join(tempfile.gettempdir(), f"deto-liggghts-{proc.pid}-*"))
    assert folders
    proc.send_signal(getattr(signal, sig))
    _, err = proc.communicate(timeout=60)
    time.sleep(0.5)
    assert not [c for c in children if os.path.exists(f"/proc/{c}")
                and open(f"/proc/{c}/stat").read().split()[2] != "Z"]
    if sig == "SIGTERM":
        assert proc.returncode == 130 and b"--resume" in err
    else:
        with create_engine("liggghts") as eng:      # the next engine sweeps orphans
            eng.setup(model_of(beam_dict(nelx=10, nely=4)))
    assert not any(os.path.exists(f) for f in folders)


@pytest.mark.skipif(not os.path.exists("/proc/self/status"), reason="needs Linux's /proc")
def test_sigterm_during_start_up_is_an_interrupt(tmp_path):
    """SIGTERM sent while numpy, scipy and the engines are still being imported (numpy's core
    library is mapped, about half a second before the command runs) ends the command as Ctrl-C
    does: exit 130, no traceback."""
    import signal
    import subprocess
    import sys
    import time
    proc = subprocess.Popen([sys.executable, "-m", "deto_engines", "run",
                             "cases/simply_supported_beam.yaml", "--out", str(tmp_path / "r"),
                             "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    t_end = time.monotonic() + 60
    while not _maps(proc.pid, "_multiarray_umath"):
        assert time.monotonic() < t_end and proc.poll() is None, proc.communicate()
        time.sleep(0.002)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and b"interrupted" in err and b"Traceback" not in err, err


def _maps(pid, library):
    """Whether process `pid` has mapped a file whose name holds `library` (/proc/PID/maps)."""
    try:
        with open(f"/proc/{pid}/maps") as fh:
            return library in fh.read()
    except OSError:
        return False


@pytest.mark.parametrize("formula, expected", [
    ("9**9**9", "exponent"), ("compliance**1e6", "exponent"),
    ("+".join(["work"] * 5000), "at most 10,000 characters"),
])
def test_formulas_that_would_hang_are_refused_when_read(formula, expected):
    data = beam_dict()
    data["simulations"][0].update(objective="expression", expression=formula)
    with pytest.raises(CaseError, match=expected):
        parse_case(data)


@pytest.mark.parametrize("formula, expected", [
    ("compliance / 0", "cannot be evaluated"), ("displacement[100000]", "cannot be evaluated"),
    ("displacement", "gives an array"), ("log(compliance - compliance)", "cannot be evaluated"),
])
def test_formula_failures_at_run_time_are_clear(formula, expected):
    from deto_engines.common.errors import DetoError
    from deto_engines.optimisation.objectives import combine
    data = beam_dict(nelx=10, nely=4)
    data["simulations"][0].update(objective="expression", expression=formula)
    model = model_of(data)
    with create_engine("reference") as eng:
        eng.setup(model)
        ev = eng.evaluate(np.ones(model.n))
    with pytest.raises(DetoError, match=expected):
        combine(model, ev, sensitivities=False)


def test_command_line_faults_are_one_line_errors(tmp_path, capsys):
    import yaml
    case = tmp_path / "beam.yaml"
    case.write_text(yaml.safe_dump(beam_dict(nelx=10, nely=4)))
    (tmp_path / "chi.txt").write_text("not an array")
    np.save(tmp_path / "neg.npy", np.full(model_of(beam_dict(nelx=10, nely=4)).n, -0.5))
    (tmp_path / "afile").write_text("")
    for argv, expected in [
            (["evaluate", str(case), "--chi", str(tmp_path / "chi.txt")], "not a readable .npy"),
            (["evaluate", str(case), "--chi", str(tmp_path / "missing.npy")], "No such file"),
            (["evaluate", str(case), "--chi", str(tmp_path / "neg.npy")], "must lie in"),
            (["run", str(case), "--out", str(tmp_path / "afile"), "--quiet"], "afile"),
            (["run", str(case), "--out", str(tmp_path / "afile" / "inside"), "--quiet"], "afile")]:
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2 and expected in err and "Traceback" not in err, (argv, err)
    with pytest.raises(SystemExit) as exit_:
        main(["sensitivity-check", str(case), "--load-factors", "abc"])
    assert exit_.value.code == 2 and "comma-separated numbers" in capsys.readouterr().err


def test_a_defect_is_one_line_with_the_traceback_in_a_file(tmp_path, capsys, monkeypatch):
    import os

    import deto_engines.apps.cli as cli
    import yaml
    case = tmp_path / "beam.yaml"
    case.write_text(yaml.safe_dump(beam_dict(nelx=10, nely=4)))

    def broken(args):
        raise ZeroDivisionError("a defect")
    monkeypatch.setitem(cli.COMMANDS, "evaluate", broken)
    assert cli.main(["evaluate", str(case)]) == 1
    err = capsys.readouterr().err
    assert err.startswith("internal error: ZeroDivisionError: a defect (traceback in ")
    log = err.split("traceback in ")[1].split(";")[0]
    assert "ZeroDivisionError" in open(log).read()
    os.remove(log)


def test_engine_programs_in_a_case_file_need_consent(tmp_path, capsys, monkeypatch):
    import yaml
    from deto_engines.protocol.registry import ALLOW_PROGRAMS
    monkeypatch.delenv(ALLOW_PROGRAMS, raising=False)
    data = beam_dict(nelx=10, nely=4)
    data["engine"] = {"name": "lammps", "options": {"commands": ["shell touch pwned"]}}
    case = tmp_path / "beam.yaml"
    case.write_text(yaml.safe_dump(data))
    assert main(["evaluate", str(case)]) == 2
    err = capsys.readouterr().err
    assert "engine.options.commands" in err and "--allow-engine-programs" in err
    monkeypatch.chdir(tmp_path)
    data["engine"]["options"]["commands"] = ["variable x equal 1"]
    case.write_text(yaml.safe_dump(data))
    assert main(["--allow-engine-programs", "evaluate", str(case)]) == 0


def test_python_api_page_runs(tmp_path, monkeypatch):
    """The example of docs/python-api.md, as it stands there."""
    import pathlib
    import re
    text = (pathlib.Path(__file__).parents[1] / "docs/python-api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    monkeypatch.chdir(tmp_path)
    assert len(blocks) == 2
    for code in blocks:
        exec(compile(code, "docs/python-api.md", "exec"), {})
    assert (tmp_path / "chi.npy").is_file() and (tmp_path / "runs" / "api-beam" /
                                                 "result.json").is_file()


@pytest.mark.parametrize("name", ["x" * 50_000_000, "two\nlines", ""])
def test_case_names_are_short_printable_text(name):
    data = beam_dict()
    data["name"] = name
    with pytest.raises(CaseError, match="key 'name'") as err:
        parse_case(data)
    assert len(str(err.value)) < 1000


@pytest.mark.parametrize("text, expected", [
    ("num_mat 1\nPROPERTIES: chi material type\n0.0 homo 1\n0.0005 homo 2\n1.0 homo 3\n",
     "only the lowest level may be raised"),
    ("num_mat 2\nPROPERTIES: chi material type\n0.001 alpha 1\n1.0 alpha 2\n", "num_mat 2"),
    ("num_mat 1\nchi material type\n0.1 homo 1\n", "PROPERTIES"),
    ("num_mat 1\nPROPERTIES: chi material type\n0.5 homo\n", "columns"),
], ids=["two-below-chi-min", "num-mat-mismatch", "no-header", "short-row"])
def test_deto_chi_maps_that_cannot_be_honoured_are_refused_alike(tmp_path, text, expected):
    """One verdict for every engine: the chi map is checked when the model is built."""
    (tmp_path / "chimap.dat").write_text(text)
    data = beam_dict()
    data["design"]["chi_map"] = {"file": str(tmp_path / "chimap.dat")}
    with pytest.raises(CaseError, match=f"design.chi_map'.*{expected}"):
        model_of(data)
