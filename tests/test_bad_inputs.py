"""Malformed and oversized inputs end as exit status 2 with one line naming the file and the key,
never as a traceback (exit 1), a hang, an exhausted memory or a silently accepted value."""
import copy
import gzip
import json
import os

import numpy as np
import pytest
import yaml

from deto_engines import CaseError
from deto_engines.inputs.case import parse_case
from deto_engines.inputs.model import Model
from deto_engines.testing import beam_dict, engine_params
from deto_engines.apps.cli import main

BASE = beam_dict(nelx=8, nely=3)


@pytest.fixture
def deto(tmp_path, monkeypatch, capsys):
    """main() in tmp_path: (exit status, stderr)."""
    monkeypatch.chdir(tmp_path)

    def run(*argv):
        rc = main([str(a) for a in argv])
        captured = capsys.readouterr()
        return rc, captured.err
    return run


def case_file(tmp_path, data=None, text=None, name="case.yaml"):
    path = tmp_path / name
    path.write_text(text if text is not None else yaml.safe_dump(data))
    return path


def with_(path, value, data=None):
    """A copy of the base case (or `data`) with the dotted `path` set to `value`."""
    data = copy.deepcopy(data or BASE)
    node = data
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    return data


def refused(rc, err, *words):
    assert rc == 2, err
    assert "internal error" not in err and len(err.strip().splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)


HUGE = 10 ** 400


@pytest.mark.parametrize("path, value, key", [
    ("geometry.nelx", HUGE, "geometry.nelx"),
    ("interaction.k0", HUGE, "interaction.k0"),
    ("optimiser.max_iterations", HUGE, "optimiser.max_iterations"),
    ("supports.0.select", {"ids": [HUGE]}, "supports[0].select.ids"),
    ("simulations.0.name", "two\nlines", "simulations[0].name"),
    ("simulations.0.name", "", "simulations[0].name"),
    ("simulations.0.name", {"a": 1}, "simulations[0].name"),
    ("optimiser.workers", 100000, "optimiser.workers"),
    ("geometry.remove", [{"box": [[None, None], [None, None]]}], "geometry"),
    ("engine", {"name": "reference", "options": {"damped_steps": [1]}}, "damped_steps"),
    ("engine", {"name": "lammps", "options": {"keep_directory": [1, 2]}}, "keep_directory"),
    ("engine", {"name": "lammps", "options": {"min_modify": "tmax 4 $(id)"}}, "min_modify"),
])
def test_bad_values_name_their_key(tmp_path, deto, path, value, key):
    rc, err = deto("evaluate", case_file(tmp_path, with_(path, value)), "--no-sensitivity")
    refused(rc, err, "case.yaml", key)


def test_a_filter_radius_too_large_for_memory_is_refused_before_it_is_built(tmp_path, deto):
    data = beam_dict(nelx=200, nely=80, filter={"radius": 1.0})     # 1.3e8 neighbour pairs
    rc, err = deto("run", case_file(tmp_path, data), "--out", tmp_path / "out", "--quiet")
    refused(rc, err, "case.yaml", "filter.radius", "GiB")


def test_deeply_nested_expressions_are_refused_when_read(tmp_path, deto):
    data = with_("simulations.0.objective", "expression")
    data["simulations"][0].update(expression="-" * 1500 + "work",
                                  sensitivity="finite_difference")
    rc, err = deto("evaluate", case_file(tmp_path, data), "--no-sensitivity")
    refused(rc, err, "simulations[0].expression", "nested")


def test_engine_quantities_are_formulas_not_commands(tmp_path, deto):
    data = with_("simulations.0.objective", "expression")
    data["simulations"][0].update(
        expression="q", sensitivity="finite_difference",
        quantities={"q": {"expression": 'ebond" # ${x}', "dimension": "energy"}})
    rc, err = deto("evaluate", case_file(tmp_path, data), "--no-sensitivity")
    refused(rc, err, "simulations[0].quantities.q.expression")


@pytest.mark.parametrize("text, expected", [
    ("name: a\nname: b\n", "twice"),
    ("a: &a [1,1,1,1,1,1,1,1,1]\nb: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]\nc: &c [*b,*b,*b,*b,*b,*b,*b,"
     "*b,*b]\nd: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]\ne: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]\nf: &f [*e,*e,"
     "*e,*e,*e,*e,*e,*e,*e]\ng: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]\nname: [*g,*g,*g,*g,*g,*g,*g]\n",
     "aliases expanded"),
])
def test_yaml_that_would_mislead_or_explode_is_refused(tmp_path, deto, text, expected):
    rc, err = deto("evaluate", case_file(tmp_path, text=text))
    refused(rc, err, "case.yaml", expected)


def test_devices_fifos_and_symlink_loops_are_not_inputs(tmp_path, deto):
    rc, err = deto("evaluate", "/dev/zero")
    refused(rc, err, "/dev/zero", "regular file")
    fifo = tmp_path / "case.fifo"
    os.mkfifo(fifo)
    rc, err = deto("evaluate", fifo)                    # would block for ever if opened
    refused(rc, err, "case.fifo", "regular file")
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    data = with_("geometry", {"lattice": "file", "file": "loop", "diameter": 1e-3})
    rc, err = deto("evaluate", case_file(tmp_path, data))
    refused(rc, err, "geometry.file")
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"case": "/dev/zero", "parameter": "design.penalty",
                                     "values": [1]}))
    rc, err = deto("study", study, "--quiet")
    refused(rc, err, "/dev/zero", "regular file")


@pytest.mark.parametrize("rows", ["x,y\n0,0\n0.001,nan\n", "x,y\n0,0\ninf,0\n",
                                  "x,y,x\n0,0,0\n0.001,0,0\n",
                                  "x,y\n0,0\n0.001,0\n0.0010001,0\n",          # a duplicate
                                  "x,y\n0,0\n1e308,0\n-1e308,0\n",              # overflows
                                  "x,y,diameter\n0,0,0.001\n0.001,0,1.0\n"])    # 1000 D
def test_particle_files_hold_finite_distinct_columns(tmp_path, deto, rows):
    (tmp_path / "p.csv").write_text(rows)
    data = with_("geometry", {"lattice": "file", "file": "p.csv", "diameter": 1e-3})
    rc, err = deto("evaluate", case_file(tmp_path, data))
    refused(rc, err, "case.yaml", "geometry.file")


def test_gzipped_particle_files_are_read_within_a_limit(tmp_path, deto, monkeypatch):
    """A .gz particle file reads as its text does; a truncated one, or one that unpacks past
    the text limit (a small file that would fill memory), is refused naming geometry.file."""
    from deto_engines.common import text_files
    rows = "x,y\n" + "".join(f"{1e-3 * i},{1e-3 * j}\n" for i in range(6) for j in range(3))
    (tmp_path / "p.csv").write_text(rows)
    (tmp_path / "p.csv.gz").write_bytes(gzip.compress(rows.encode()))
    (tmp_path / "cut.csv.gz").write_bytes(gzip.compress(rows.encode())[:30])
    models = [Model.from_case(parse_case(with_("geometry", {"lattice": "file", "file": name,
                                                             "diameter": 1e-3}),
                                         tmp_path / "case.yaml")) for name in ("p.csv", "p.csv.gz")]
    assert np.array_equal(models[0].positions, models[1].positions) and models[0].n == 18
    rc, err = deto("evaluate", case_file(tmp_path, with_("geometry", {
        "lattice": "file", "file": "cut.csv.gz", "diameter": 1e-3})))
    refused(rc, err, "case.yaml", "geometry.file", "gzipped")
    monkeypatch.setattr(text_files, "MAX_CHARACTERS", 100)
    with pytest.raises(CaseError, match=r"geometry.file.*more than 100 characters"):
        Model.from_case(parse_case(with_("geometry", {"lattice": "file", "file": "p.csv.gz",
                                                      "diameter": 1e-3}), tmp_path / "case.yaml"))


def test_start_designs_that_are_truncated_out_of_range_or_coincident(tmp_path, deto):
    dump = "ITEM: NUMBER OF ATOMS\n2\nITEM: ATOMS id x y chi\n1 0 0 nan\n2 1 0 0.5\n"
    (tmp_path / "nan.lammpstrj").write_text(dump)
    (tmp_path / "cut.lammpstrj.gz").write_bytes(gzip.compress(dump.encode() * 50)[:40])
    (tmp_path / "seven.lammpstrj").write_text(dump.replace("nan", "7"))
    (tmp_path / "twice_named.lammpstrj").write_text(dump.replace("nan", "0.5").replace(
        "id x y chi", "id x y chi chi").replace(" 0.5\n", " 0.5 0.5\n"))
    (tmp_path / "twice.lammpstrj").write_text(dump.replace("nan", "0.2").replace("2 1 0", "2 0 0"))
    for name in ("nan.lammpstrj", "cut.lammpstrj.gz", "seven.lammpstrj", "twice.lammpstrj",
                 "twice_named.lammpstrj"):
        data = with_("design.initial", {"file": name})
        rc, err = deto("evaluate", case_file(tmp_path, data))
        refused(rc, err, "case.yaml", "design.initial.file", name)


@pytest.mark.parametrize("levels, header, extra", [
    ("0.001 3.0", "chi material type", ""), ("0.001 nan", "chi material type", ""),
    ("0.001 1.0", "chi material type type", " 1"), ("0.001 1.0", "chi material type mass",
                                                    " nan")])
def test_chi_map_levels_lie_in_0_1(tmp_path, deto, levels, header, extra):
    rows = "\n".join(f"{v} homo {k + 1}{extra}" for k, v in enumerate(levels.split()))
    (tmp_path / "chimap.dat").write_text(f"num_mat 1\nPROPERTIES: {header}\n{rows}\n")
    rc, err = deto("evaluate", case_file(tmp_path, with_("design.chi_map",
                                                         {"file": "chimap.dat"})))
    refused(rc, err, "case.yaml", "design.chi_map")


def test_a_chi_file_is_checked_before_it_is_read(tmp_path, deto):
    case = case_file(tmp_path, BASE)
    huge = tmp_path / "huge.npy"
    with open(huge, "wb") as fh:                 # a header that claims 1e12 values
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (10 ** 12,)})
    rc, err = deto("evaluate", case, "--chi", huge)
    refused(rc, err, "huge.npy", "expected")
    rc, err = deto("evaluate", case, "--chi", "/dev/zero")
    refused(rc, err, "--chi", "regular file")


@pytest.mark.parametrize("argv", [
    ["run", "{case}", "--max-iter", "-1"],
    ["--ranks-per-engine", "0", "evaluate", "{case}"],
    ["evaluate", "{case}", "--workers", "0"],
    ["evaluate", "{case}", "--workers", "100000"],
    ["sensitivity-check", "{case}", "--iterations", "abc"],
    ["sensitivity-check", "{case}", "--iterations", "-3"],
])
def test_command_line_values_are_checked(tmp_path, deto, argv, capsys):
    case = case_file(tmp_path, BASE)
    with pytest.raises(SystemExit) as e:
        main([a.format(case=case) for a in argv])
    assert e.value.code == 2
    assert f"argument {next(a for a in argv if a.startswith('--'))}" in capsys.readouterr().err


def test_engine_options_from_the_command_line_are_yaml(tmp_path, deto):
    rc, err = deto("evaluate", case_file(tmp_path, BASE), "--engine-option", "x=[unclosed")
    refused(rc, err, "--engine-option x=[unclosed", "YAML")


def test_compare_needs_one_registered_engine(tmp_path, deto):
    rc, err = deto("compare", case_file(tmp_path, BASE), "--engines", ",,nosuch,",
                   "--evaluate-only")
    refused(rc, err, "--engines")


def test_crafted_checkpoints_do_not_resume(tmp_path, deto):
    case = case_file(tmp_path, with_("optimiser.max_iterations", 2))
    out = tmp_path / "out"
    rc, err = deto("run", case, "--out", out, "--quiet")
    assert rc == 0, err
    good = dict(np.load(out / "checkpoint.npz"))
    n = len(good["chi"])
    history = json.loads(str(good["history"]))

    def rows(**change):
        return np.asarray(json.dumps([{**r, **change} for r in history]))
    no_next = np.asarray(json.dumps([{k: v for k, v in r.items() if k != "next_change"}
                                     for r in history]))
    for field, value in [("chi", good["chi"][:-1]), ("chi", np.full(n, 7.0)),
                         ("iteration", np.asarray(-5)),
                         ("history", np.asarray(json.dumps([{"objective": 1}]))),
                         ("history", no_next), ("history", rows(seconds="x")),
                         ("history", rows(next_change=None)), ("history", rows(simulations="x")),
                         ("meta", np.asarray(json.dumps([1]))),
                         ("meta", np.asarray(json.dumps({"problem": [1]}))),
                         ("meta", np.asarray(json.dumps({"problem": {"a": 1}}))),
                         ("recent", np.full_like(good["recent"], 7.0)),
                         ("mma_bogus", np.zeros(n))]:
        np.savez(out / "checkpoint.npz", **{**good, field: value})
        rc, err = deto("run", case, "--out", out, "--quiet", "--resume")
        refused(rc, err, "checkpoint.npz", "not a checkpoint of this run")


def test_a_load_too_small_for_double_precision_is_refused(tmp_path, deto):
    """A force of 1e-300 N leaves a strain energy that underflows to 0: refused, not an
    optimisation of J = 0 that stops at once."""
    data = with_("simulations.0.loads.0.force", [0.0, -1e-300])
    rc, err = deto("evaluate", case_file(tmp_path, data), "--no-sensitivity")
    assert rc == 2 and "no strain energy that double precision holds" in err, err
    assert "internal error" not in err


@pytest.mark.parametrize("engine, option", [
    ("lammps", "force_tolerance=1e308"), ("lammps", "dmax=0"), ("liggghts", "timeout=1e308"),
    ("liggghts", "dmax=0"), ("yade", "request_timeout=abc"), ("yade", "request_timeout=-5"),
    ("reference", "accuracy=1e300"), ("reference", "max_error=0.5")])
def test_engine_options_out_of_range_are_refused(tmp_path, deto, engine, option):
    """A tolerance of the size of the load would pass a state far from equilibrium; a timeout
    past what a clock holds, or a step limit of 0, would never end."""
    rc, err = deto("evaluate", case_file(tmp_path, BASE), "--engine", engine,
                   "--engine-option", option, "--no-sensitivity")
    refused(rc, err, option.split("=")[0], "a number in")


def test_a_folder_is_no_case_study_or_deck(tmp_path, deto):
    (tmp_path / "folder").mkdir()
    for argv in (["evaluate", "folder"], ["study", "folder"], ["import-deto", "folder"]):
        rc, err = deto(*argv)
        refused(rc, err, "folder", "not a FIFO, device or folder")


def test_two_fixed_entries_may_not_disagree_on_a_particle(tmp_path, deto):
    data = with_("design.fixed", [{"select": {"ids": [1, 2]}, "chi": 0.5},
                                  {"select": {"ids": [2]}, "chi": 0.7}])
    rc, err = deto("evaluate", case_file(tmp_path, data), "--no-sensitivity")
    refused(rc, err, "design.fixed[1]", "particle 2")


@pytest.mark.engine("lammps")
@pytest.mark.parametrize("char", ["\x0b", "\x0c", "\x85", "\u2028"])
def test_invisible_line_breaks_never_reach_lammps(tmp_path, deto, char):
    data = with_("engine", {"name": "lammps", "options": {"min_modify": f"dmax 0.1{char}x"}})
    rc, err = deto("evaluate", case_file(tmp_path, data), "--no-sensitivity")
    refused(rc, err, "min_modify")


@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
@pytest.mark.parametrize("value", [-1.0, 0.0, 1.5, float("nan"), float("inf")])
def test_a_script_design_outside_chi_min_1_is_refused_by_every_engine(engine, value):
    """A design handed to an engine from a script (the command line checks its own files):
    a chi below design.chi_min, above 1 or not finite is refused before any solve."""
    import numpy as np
    import deto_engines as deto
    from deto_engines.inputs.case import parse_case
    from deto_engines.inputs.model import Model
    model = Model.from_case(parse_case(beam_dict(nelx=10, nely=4)))
    chi = np.full(model.n, 0.5)
    chi[7] = value
    with deto.create_engine(engine, {}) as eng:
        eng.setup(model)
        with pytest.raises(ValueError, match=rf"engine '{engine}': chi of 1 particle\(s\) "
                                             r"outside \[design.chi_min = 0.001, 1\], e.g. "
                                             r"particle 8"):
            eng.evaluate(chi)
        with pytest.raises(ValueError, match="outside"):
            eng.simulate("load", chi)
        assert eng.evaluate(np.full(model.n, 0.5)).results["load"].strain_energy > 0
