"""Hostile inputs (docs/trust.md): case files, studies and decks run no code, write nothing
outside the run and end as exit status 2 with one line naming the file and the key."""
import os
import tempfile
from pathlib import Path

import pytest
import yaml

from deto_engines.testing import beam_dict
from deto_engines.apps.cli import main
from deto_engines.protocol.registry import ALLOW_PROGRAMS

HOSTILE = '"d$(id>pwned).gz" #/../d$(id>pwned).gz'
needs_lammps = pytest.mark.engine("lammps")


def write_case(folder, data, name="case.yaml"):
    path = Path(folder) / name
    path.write_text(yaml.safe_dump(data))
    return path


def small_case(**over):
    return beam_dict(nelx=8, nely=3, **over)


def pwned(folder):
    """Files a shell command of the hostile inputs would have made, anywhere near the run."""
    return [p for p in Path(folder).rglob("*") if p.name == "pwned"]


@pytest.fixture
def run_here(tmp_path, monkeypatch, capsys):
    """main() run in tmp_path: (exit status, stderr)."""
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv(ALLOW_PROGRAMS, raising=False)

    def run(*argv):
        rc = main([str(a) for a in argv])
        return rc, capsys.readouterr().err
    return run


@needs_lammps
def test_a_keep_directory_outside_the_output_folder_is_refused(tmp_path, run_here):
    data = small_case(engine={"name": "lammps", "options": {"keep_directory": HOSTILE}})
    rc, err = run_here("evaluate", write_case(tmp_path, data), "--no-sensitivity")
    assert rc == 2 and not pwned(tmp_path)
    assert "case.yaml" in err and "engine.options.keep_directory" in err
    assert len(err.strip().splitlines()) == 1
    rc, err = run_here("evaluate", write_case(tmp_path, {**data, "engine": {
        "name": "lammps", "options": {"keep_directory": "/tmp/elsewhere"}}}), "--no-sensitivity")
    assert rc == 2 and "engine.options.keep_directory" in err


@needs_lammps
def test_lammps_never_opens_a_file_named_by_the_case(tmp_path, run_here):
    """Inside the output folder a hostile name is a folder the engine's files are copied to:
    LAMMPS only reads files in a folder the project made, and no shell runs."""
    data = small_case(engine={"name": "lammps", "options": {"keep_directory": HOSTILE}},
                      output={"directory": "."})
    rc, err = run_here("evaluate", write_case(tmp_path, data), "--no-sensitivity")
    assert rc == 0, err
    assert not pwned(tmp_path)
    kept = tmp_path / "d$(id>pwned).gz"
    assert (kept / "log.lammps").is_file() and (kept / "model.data").is_file()


@pytest.mark.engine("liggghts")
@pytest.mark.parametrize("keep", [HOSTILE, "k`touch pwned`", "k;touch pwned|x.bz2"])
def test_liggghts_never_opens_a_file_named_by_the_case(tmp_path, run_here, keep):
    data = small_case(engine={"name": "liggghts", "options": {"keep_directory": keep}},
                      output={"directory": "."})
    rc, err = run_here("evaluate", write_case(tmp_path, data), "--no-sensitivity")
    assert rc == 0, err
    assert not pwned(tmp_path) and (Path(keep) / "model.data").is_file()


@needs_lammps
def test_a_study_variant_cannot_reach_a_shell_through_keep_directory(tmp_path, run_here):
    write_case(tmp_path, small_case(optimiser={"max_iterations": 1}))
    study = {"case": "case.yaml", "engine": "lammps", "output": "out", "variants": [
        {"label": "evil", "set": {"engine": {"name": "lammps",
                                             "options": {"keep_directory": HOSTILE}}}},
        {"label": "kept", "set": {"engine": {"name": "lammps",
                                             "options": {"keep_directory": "out/kept/lmp"}}}}]}
    rc, err = run_here("study", write_case(tmp_path, study, "study.yaml"), "--quiet")
    assert not pwned(tmp_path)
    assert "variant 'evil' failed" in err and "engine.options.keep_directory" in err
    assert (tmp_path / "out" / "kept" / "lmp" / "log.lammps").is_file()


def test_the_orphan_sweep_removes_only_folders_the_project_marked(tmp_path):
    from deto_engines.protocol.engine import WORKDIR_MARK, _remove_orphaned_workdirs
    dead = 2 ** 22 + 12345              # above pid_max: no such process
    tmp = Path(tempfile.gettempdir())
    user = tmp / f"deto-beam-{dead}-results"
    ours = Path(tempfile.mkdtemp(prefix=f"deto-lammps-{dead}-"))
    forged = Path(tempfile.mkdtemp(prefix=f"deto-lammps-{dead}-"))
    try:
        user.mkdir()
        (user / "result.json").write_text("{}")
        (ours / WORKDIR_MARK).write_text(f"{dead}\n")
        (forged / WORKDIR_MARK).write_text("1\n")      # a mark naming another process
        _remove_orphaned_workdirs()
        assert (user / "result.json").is_file() and forged.is_dir()
        assert not ours.exists()
    finally:
        for p in (user, ours, forged):
            if p.exists():
                for f in p.iterdir():
                    f.unlink()
                p.rmdir()


def test_engine_folders_are_temporary_and_marked(tmp_path):
    from deto_engines.protocol.engine import WORKDIR_MARK
    from deto_backends.reference import ReferenceEngine
    eng = ReferenceEngine()
    path = eng._make_workdir("deto-test-")
    assert path.parent == Path(tempfile.gettempdir())
    assert (path / WORKDIR_MARK).read_text().strip() == str(os.getpid())
    eng._remove_workdir()
    assert not path.exists()


def test_study_labels_make_safe_distinct_folders(tmp_path, run_here):
    write_case(tmp_path, small_case(optimiser={"max_iterations": 1}))
    study = {"case": "case.yaml", "output": "out/study", "variants": [
        {"label": "..", "set": {"design.penalty": 2}},
        {"label": "../../escape", "set": {"design.penalty": 3}}]}
    rc, err = run_here("study", write_case(tmp_path, study, "study.yaml"), "--quiet")
    assert rc == 0, err
    made = sorted(p.name for p in (tmp_path / "out" / "study").iterdir() if p.is_dir())
    assert made == ["_", "escape"]
    assert not (tmp_path / "out" / "history.csv").exists() and not (tmp_path / "escape").exists()
    study["variants"] = [{"label": "a b", "set": {}}, {"label": "a/b", "set": {}}]
    rc, err = run_here("study", write_case(tmp_path, study, "study.yaml"), "--quiet")
    assert rc == 2 and "study.yaml" in err and "variants[1].label" in err


def test_an_invalid_variant_does_not_stop_the_others(tmp_path, run_here):
    write_case(tmp_path, small_case(optimiser={"max_iterations": 1}))
    study = {"case": "case.yaml", "output": "out", "parameter": "design.penalty",
             "values": [-1, 2]}
    rc, err = run_here("study", write_case(tmp_path, study, "study.yaml"), "--quiet")
    assert rc == 0 and "design.penalty" in err
    assert (tmp_path / "out" / "design.penalty=2" / "result.json").is_file()


def test_one_run_per_output_folder(tmp_path, run_here):
    """Every command that writes an output folder holds its lock: a live holder's folder is
    refused before anything is written."""
    import json
    import socket
    import subprocess
    import sys
    from deto_engines.outputs.output import LOCK
    case = write_case(tmp_path, small_case(optimiser={"max_iterations": 1}))
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"case": "case.yaml", "variants": [
        {"label": "p3", "set": {"design.penalty": 3}}]}))
    out = tmp_path / "out"
    out.mkdir()
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / LOCK).write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname(),
                                            "started": "now"}))
        for argv in (["run", case, "--quiet"], ["curve", case, "--steps", "2"],
                     ["compare", case, "--engines", "reference", "--evaluate-only"],
                     ["sensitivity-check", case, "--iterations", "0"],
                     ["study", study, "--quiet"]):
            rc, err = run_here(*argv, "--out", out)
            assert rc == 2 and f"pid {holder.pid}" in err, (argv, err)
            assert sorted(p.name for p in out.iterdir()) == [LOCK], argv
    finally:
        holder.kill()
        holder.wait()
    rc, err = run_here("run", case, "--out", out, "--quiet")     # a stale lock is taken over
    assert rc == 0, err
    assert (out / "result.json").is_file() and not (out / LOCK).exists()


DECKS = Path(__file__).parent / "data" / "deto3d"


def deck_folder(tmp_path, lammps_first=None, deck_lines=None):
    """A copy of the L-shape deck: `lammps_first` put first in its LAMMPS file, `deck_lines`
    {old line: new line} changed in the deck."""
    import shutil
    src = tmp_path / "deck"
    shutil.copytree(DECKS, src)
    if lammps_first is not None:
        lmp = src / "in.lshape_lmp"
        lmp.write_text(lammps_first + "\n" + lmp.read_text())
    deck = src / "lshape.dat"
    text = deck.read_text()
    for old, new in (deck_lines or {}).items():
        assert old in text
        text = text.replace(old, new)
    deck.write_text(text)
    return deck


@needs_lammps
@pytest.mark.parametrize("line", [
    'processors * * * file "d$(id>pwned).gz"',
    'read_data "d$(id>pwned).gz" add append',
    "read_data d$(id>pwned).gz add append",
    "shell id > pwned",
    "variable p file pwned.gz",
    "variable k getenv HOME",
    "include ../outside.lmp",
    "include in.lshape_lmp",                 # includes itself
    "print hello file pwned",
    "processors * * * file {victim}",
])
def test_a_deck_runs_no_program_and_writes_nothing(tmp_path, run_here, line):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    (tmp_path / "outside.lmp").write_text("shell id > pwned\n")
    deck = deck_folder(tmp_path, line.format(victim=victim))
    rc, err = run_here("import-deto", deck, "-o", tmp_path / "case" / "lshape.yaml")
    assert rc == 2, err
    assert not pwned(tmp_path) and victim.read_text() == "keep me\n"
    assert "in.lshape_lmp" in err and line.split()[0] in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "case" / "lshape.yaml").exists()


@needs_lammps
@pytest.mark.parametrize("old, new, key", [
    ("addforce 0 -0.1 0", "addforce 0 nan 0", "addforce"),
    ("opt_type 0.1 0.5", "opt_type 5 -3", "opt_type"),
    ("subcomm 1", "subcomm abc", "subcomm"),
    ("subcomm 1", "subcomm 100000", "subcomm"),
    ("subcomm 1", "lammps", "lammps"),
    ("opt_map_chi chimap_11.dat", "opt_map_chi /etc/hostname", "opt_map_chi"),
    ("subcomm 1", "opt_constraint mat1 avgchi scale 7.5", "avgchi"),
    ("force force_group addforce", "force ${nelx} addforce", "group ID"),
    ("force force_group addforce", 'force "a" addforce', "group ID"),
    ("read_potentials potfile_11.dat", "read_potentials lshape.dat", "potential file"),
    ("objective_function v_c1", "objective_function e*v_c1", "objective_function"),
])
def test_deck_values_are_checked_at_import(tmp_path, run_here, old, new, key):
    deck = deck_folder(tmp_path, deck_lines={old: new})
    rc, err = run_here("import-deto", deck, "-o", tmp_path / "case" / "lshape.yaml")
    assert rc == 2, err
    assert "lshape.dat" in err and key in err and len(err.strip().splitlines()) == 1


@needs_lammps
def test_binary_garbage_is_not_a_deck(tmp_path, run_here):
    deck = tmp_path / "garbage.dat"
    deck.write_bytes(bytes(range(256)) * 4)
    rc, err = run_here("import-deto", deck, "-o", tmp_path / "g.yaml")
    assert rc == 2 and "garbage.dat" in err and "UTF-8" in err


@needs_lammps
def test_import_never_overwrites_its_deck(tmp_path, run_here):
    deck = deck_folder(tmp_path)
    named = deck.with_suffix(".yaml")
    deck.rename(named)
    before = named.read_text()
    os.chdir(named.parent)
    rc, err = run_here("import-deto", named.name)
    assert rc == 2 and "overwrite" in err and named.read_text() == before
    rc, err = run_here("import-deto", named.name, "-o", "case.yaml")
    assert rc == 0, err


@pytest.mark.parametrize("output", ["/tmp/deto-victim", "../outside", "a/../../outside",
                                    "a\nb", ""])
def test_a_case_file_writes_only_under_the_working_directory(tmp_path, run_here, output):
    """output.directory from a file is a relative folder without '..'; --out (the user's own
    choice) may name any place."""
    case = write_case(tmp_path, small_case(output={"directory": output}))
    rc, err = run_here("run", case, "--quiet", "--max-iter", "1")
    assert rc == 2 and "output.directory" in err and "case.yaml" in err
    assert not (tmp_path.parent / "outside").exists()
    rc, err = run_here("run", case, "--quiet", "--max-iter", "1", "--out", tmp_path / "mine")
    assert rc == 0, err


def test_a_case_name_is_no_path(tmp_path, run_here):
    case = write_case(tmp_path, small_case(name="../../../escaped"))
    rc, err = run_here("run", case, "--quiet", "--max-iter", "1")
    assert rc == 0, err
    assert (tmp_path / "runs" / "escaped" / "result.json").is_file()
    assert not (tmp_path.parent / "escaped").exists()


def test_a_study_writes_only_under_the_working_directory(tmp_path, run_here):
    write_case(tmp_path, small_case(optimiser={"max_iterations": 1}))
    for output in ("/tmp/deto-victim-study", "../up"):
        study = write_case(tmp_path, {"case": "case.yaml", "output": output, "variants": [
            {"label": "a", "set": {}}]}, "study.yaml")
        rc, err = run_here("study", study, "--quiet")
        assert rc == 2 and "study.yaml" in err and "'output'" in err
    study = write_case(tmp_path, {"case": "case.yaml", "name": "../../up", "variants": [
        {"label": "a", "set": {}}]}, "study.yaml")
    assert run_here("study", study, "--quiet")[0] == 0
    assert (tmp_path / "runs" / "studies" / "up" / "summary.csv").is_file()


@pytest.mark.parametrize("study", [{"case": 5}, {"case": ["a"]}, {"case": None},
                                   {"case": "case.yaml", "output": 5},
                                   {"case": "case.yaml", "engine": ["x"]},
                                   {"case": "case.yaml", "parameter": 5, "values": [1]},
                                   {"case": "case.yaml", "variants": [{"label": "a",
                                                                       "set": {1: 2}}]}])
def test_study_values_of_the_wrong_kind_are_bad_input(tmp_path, run_here, study):
    write_case(tmp_path, small_case())
    rc, err = run_here("study", write_case(tmp_path, study, "study.yaml"), "--quiet")
    assert rc == 2 and "study.yaml" in err and len(err.strip().splitlines()) == 1, err


def test_a_link_in_the_output_folder_is_refused(tmp_path, run_here):
    """A folder unpacked from an archive may hold links: a run would write through them."""
    victim = tmp_path / "victim.npy"
    victim.write_text("keep me\n")
    out = tmp_path / "out"
    (out / "dumps").mkdir(parents=True)
    (out / "dumps" / "design.00000.lammpstrj").symlink_to(victim)
    case = write_case(tmp_path, small_case())
    rc, err = run_here("run", case, "--quiet", "--max-iter", "1", "--out", out)
    assert rc == 2 and "symbolic link" in err and "design.00000.lammpstrj" in err
    assert victim.read_text() == "keep me\n"


def test_simulation_names_make_plain_file_and_field_names(tmp_path, run_here):
    data = small_case()
    data["simulations"][0]["name"] = 's/../../x"<b>&\'c'
    case = write_case(tmp_path, data)
    rc, err = run_here("run", case, "--quiet", "--max-iter", "1", "--out", tmp_path / "out")
    assert rc == 0, err
    import xml.etree.ElementTree as ET
    ET.parse(tmp_path / "out" / "final.vtu")               # well-formed XML
    rc, err = run_here("sensitivity-check", case, "--load-factors", "1", "--iterations", "0",
                       "--out", tmp_path / "check")
    assert rc == 0, err
    assert list((tmp_path / "check").glob("eq4.2-x1-it0-*.png"))
    for above in (tmp_path, tmp_path.parent, tmp_path.parent.parent):
        assert not [p for p in above.iterdir() if p.suffix == ".png"], above
