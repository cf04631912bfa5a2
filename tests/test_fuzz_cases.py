"""Generated malformed cases through `deto evaluate`: each ends with exit status 2 and a one-line
error that names the key, never a traceback, a hang or an accepted invalid value."""
import copy
import math
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from deto_engines.testing import beam_dict
from deto_engines.apps.cli import main
from deto_engines.common.errors import CaseError

BASE = beam_dict(nelx=8, nely=3)
NOT_A_NUMBER = [math.nan, math.inf, -math.inf, "text", True, [1.0], {"a": 1}]
# (path in the case, values that are always wrong there, the key the error must name)
TARGETS = [
    (("geometry", "diameter"), NOT_A_NUMBER + [0.0, -1e-3], "geometry.diameter"),
    (("geometry", "nelx"), NOT_A_NUMBER + [1, 2.5, -4, 10 ** 9], "geometry"),
    (("geometry", "nely"), NOT_A_NUMBER + [0, 1.5], "geometry.nely"),
    (("interaction", "k0"), NOT_A_NUMBER + [0.0, -1.0], "interaction.k0"),
    (("design", "volume_fraction"), NOT_A_NUMBER + [0.0, 1.5, -0.2], "design.volume_fraction"),
    (("design", "penalty"), NOT_A_NUMBER + [0.0, -2.0], "design.penalty"),
    (("design", "chi_min"), NOT_A_NUMBER + [0.0, -0.1, 2.0], "design.chi_min"),
    (("filter", "radius"), NOT_A_NUMBER + [-1.0], "filter.radius"),
    (("optimiser", "max_iterations"), NOT_A_NUMBER + [-1, 2.5], "optimiser.max_iterations"),
    (("optimiser", "tolerance"), NOT_A_NUMBER + [-1.0], "optimiser.tolerance"),
    (("simulations", 0, "weight"), NOT_A_NUMBER + [-1.0], "simulations[0].weight"),
    (("simulations", 0, "loads", 0, "force"),
     [[0.0, math.nan], [math.inf, 0.0], [0.0], "down", [0.0, "x"]], "simulations[0].loads[0].force"),
    (("simulations", 0, "loads", 0, "select", "nearest"),
     [[math.nan, 0.0], [0.0], "here", [0.0, True]], "simulations[0].loads[0].select.nearest"),
    (("supports", 0, "fix"), [["q"], [], "x", [1]], "supports[0].fix"),
]


def _set(data, path, value):
    node = data
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value


def _run(tmp_path, text, capsys):
    path = tmp_path / "case.yaml"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    rc = main(["evaluate", str(path), "--engine", "reference"])
    return rc, capsys.readouterr().err


FUZZ = settings(max_examples=400, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture])


@FUZZ
@given(st.sampled_from(TARGETS).flatmap(
    lambda t: st.tuples(st.just(t[0]), st.sampled_from(t[1]), st.just(t[2]))))
def test_wrong_values_name_their_key(tmp_path, capsys, target):
    path, value, key = target
    data = copy.deepcopy(BASE)
    _set(data, path, value)
    rc, err = _run(tmp_path, yaml.safe_dump(data), capsys)
    assert rc == 2 and f"key '{key}" in err and "Traceback" not in err, (path, value, err)


SECTIONS = [(), ("geometry",), ("interaction",), ("design",), ("optimiser",),
            ("simulations", 0), ("simulations", 0, "loads", 0), ("supports", 0)]


@FUZZ
@given(st.sampled_from(SECTIONS), st.from_regex(r"[a-z_]{1,12}", fullmatch=True))
def test_unknown_keys_are_named(tmp_path, capsys, section, key):
    data = copy.deepcopy(BASE)
    node = data
    for k in section:
        node = node[k]
    if key in node or (section == () and key in ("engine", "filter", "output")) or \
            (section == ("simulations", 0) and key in ("type", "objective", "sensitivity",
                                                       "fd_step", "fd_scheme", "expression",
                                                       "maximise", "quantities")) or \
            (section == ("geometry",) and key in ("nelz", "file", "remove")) or \
            (section == ("design",) and key in ("initial", "fixed", "chi_map")) or \
            (section == ("interaction",) and key in ("a", "bond_cutoff", "density",
                                                     "break_strain", "contact")) or \
            (section == ("optimiser",) and key in ("method", "move_limit", "stop", "window",
                                                   "objective_tolerance", "workers")) or \
            (section == ("simulations", 0, "loads", 0) and key in ("displacement", "velocity")):
        return                                       # a known key: not what this test is for
    node[key] = 1.0
    rc, err = _run(tmp_path, yaml.safe_dump(data), capsys)
    assert rc == 2 and key in err and "Traceback" not in err, (section, key, err)


@FUZZ
@given(st.binary(max_size=300))
def test_arbitrary_bytes_end_in_a_clear_error(tmp_path, capsys, blob):
    rc, err = _run(tmp_path, blob, capsys)
    assert rc == 2 and err.startswith("error:") and "Traceback" not in err, err


@pytest.mark.parametrize("text, expected", [
    (b"name: \xff\xfe case", "UTF-8"),
    ("a: " + "[" * 5000 + "]" * 5000, "nested less deeply"),
    ("a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1]\n" + "".join(
        f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
        for p, c in zip("abcdefgh", "bcdefghi")) + "name: *i\n", "aliases expanded"),
])
def test_hostile_files_are_bounded_errors(tmp_path, capsys, text, expected):
    rc, err = _run(tmp_path, text, capsys)
    assert rc == 2 and expected in err and len(err) < 2000, err[:500]


# --- beyond case keys: engine options, study files, command-line arguments ---------------------
TRIED = {}               # kind of input -> how many were tried (conftest reports the count)
HOSTILE_TEXT = st.one_of(
    st.sampled_from(['"d$(id>pwned).gz" #/../d$(id>pwned).gz', "$(touch pwned)", "`id>pwned`",
                     "a;touch pwned", "x|touch pwned", "${HOME}", "../..", "/tmp", "",
                     "a\nshell touch pwned", "tmax 4", "file.gz", "&&", "%s%n"]),
    st.text(max_size=30))
ANY_VALUE = st.one_of(HOSTILE_TEXT, st.integers(-10 ** 30, 10 ** 30), st.floats(),
                      st.booleans(), st.none(), st.lists(HOSTILE_TEXT, max_size=3),
                      st.dictionaries(st.text(max_size=5), st.integers(), max_size=2))
FAST = settings(FUZZ, max_examples=150)


def _tried(name):
    TRIED[name] = TRIED.get(name, 0) + 1


def _no_escape(tmp_path):
    assert not list(tmp_path.rglob("pwned")) and not Path("pwned").exists()


@FAST
@given(st.sampled_from(sorted(__import__("deto_backends.reference", fromlist=["x"])
                              .ReferenceEngine.default_options) + ["keep_directory"]),
       ANY_VALUE)
def test_engine_options_of_any_value_end_cleanly(tmp_path, capsys, key, value):
    _tried("engine options")
    data = copy.deepcopy(BASE)
    data["engine"] = {"name": "reference", "options": {key: value}}
    rc, err = _run(tmp_path, yaml.safe_dump(data), capsys)
    assert rc in (0, 2) and "internal error" not in err, (key, value, err)
    if rc == 2 and not err.startswith("error: [reference]"):   # an engine's failure says
        assert len(err.strip().splitlines()) == 1 and key in err, (key, value, err)  # how to fix
    _no_escape(tmp_path)


@FAST
@given(st.lists(HOSTILE_TEXT, min_size=1, max_size=3))
def test_study_labels_of_any_text_stay_in_the_study(tmp_path, capsys, labels):
    _tried("study labels")
    from deto_engines.apps.study import load_study
    from deto_engines.common.trust import folder_name, inside
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(BASE))
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"case": "case.yaml", "variants": [
        {"label": label, "set": {}} for label in labels]}))
    try:
        load_study(study)
    except CaseError as e:
        assert "label" in str(e)
        return
    for label in labels:
        name = folder_name(label)
        assert inside(tmp_path / "out" / name, tmp_path / "out") and name not in (".", "..")
        assert "/" not in name and name


COMMANDS = [["evaluate", "{case}", "--no-sensitivity"], ["run", "{case}", "--quiet"],
            ["sensitivity-check", "{case}"], ["curve", "{case}"]]
FLAGS = ["--workers", "--max-iter", "--iterations", "--steps", "--to", "--engine-option",
         "--chi", "--engine", "--load-factors", "--ranks-per-engine"]


@FAST
@given(st.sampled_from(COMMANDS), st.sampled_from(FLAGS), ANY_VALUE.map(str))
def test_command_line_values_end_cleanly(tmp_path, capsys, monkeypatch, command, flag, value):
    """A wrong value is an argparse error or exit status 2, never a defect; commands whose
    values pass are not run here (only parsed and checked)."""
    _tried("command-line values")
    from deto_engines.apps import cli
    monkeypatch.chdir(tmp_path)
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(BASE))
    argv = [a.format(case=case) for a in command]
    argv = ([flag, value] + argv) if flag == "--ranks-per-engine" else argv + [flag, value]
    monkeypatch.setitem(cli.COMMANDS, "run", lambda args: 0)          # parse, do not optimise
    monkeypatch.setitem(cli.COMMANDS, "sensitivity-check", lambda args: 0)
    try:
        args = cli.build_parser().parse_args(argv)
    except SystemExit as e:
        assert e.code == 2
        return
    if args.command in ("evaluate", "curve") and flag in ("--engine-option", "--chi", "--engine",
                                                          "--to"):
        rc = main(argv)
        assert rc in (0, 2) and "internal error" not in capsys.readouterr().err, (argv,)
    _no_escape(tmp_path)



DECK = Path(__file__).parent / "data" / "deto3d"
DECK_FUZZ = FAST


@pytest.mark.engine("lammps")
@DECK_FUZZ
@given(st.integers(0, 200), st.integers(0, 12), HOSTILE_TEXT, st.booleans())
def test_decks_with_any_word_changed_end_cleanly(tmp_path_factory, capsys, line, word, text,
                                                 insert):
    """The L-shape deck (deck or LAMMPS file) with one word replaced or one line inserted:
    an import ends as a case or as exit 2, runs nothing and writes only its case."""
    import shutil
    _tried("deck lines")
    tmp_path = tmp_path_factory.mktemp("deck")
    src = tmp_path / "deck"
    shutil.copytree(DECK, src)
    files = [src / "lshape.dat", src / "in.lshape_lmp"]
    target = files[line % 2]
    lines = target.read_text().splitlines()
    k = line % len(lines)
    if insert:
        lines.insert(k, text)
    else:
        words = lines[k].split() or [""]
        words[word % len(words)] = text
        lines[k] = " ".join(words)
    target.write_text("\n".join(lines) + "\n")
    before = {p.name for p in tmp_path.parent.iterdir()}
    rc = main(["import-deto", str(src / "lshape.dat"), "-o", str(tmp_path / "out" / "c.yaml")])
    err = capsys.readouterr().err
    assert rc in (0, 2) and "internal error" not in err, (target.name, k, text, err)
    _no_escape(tmp_path)
    assert {p.name for p in tmp_path.parent.iterdir()} == before
    assert {p.name for p in tmp_path.iterdir()} <= {"deck", "out"}


@FAST
@given(st.sampled_from(["case", "name", "engine", "output", "parameter", "values", "variants",
                        "fit"]), ANY_VALUE)
def test_study_files_with_any_value_end_cleanly(tmp_path_factory, key, value):
    """A study file with one key of any value: read, or refused naming the file."""
    from deto_engines.apps.study import load_study
    _tried("study values")
    tmp_path = tmp_path_factory.mktemp("study")
    (tmp_path / "case.yaml").write_text(yaml.safe_dump(BASE))
    study = {"case": "case.yaml", "parameter": "design.penalty", "values": [2, 3], key: value}
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(study))
    try:
        load_study(path)
    except CaseError as e:
        assert "study.yaml" in str(e) or "case" in str(e), (key, value, e)
