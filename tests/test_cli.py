"""The command line's conventions (global options anywhere, -o/-q/--engine-option wherever they
apply, readable output, progress in logs) and the one-call Python API it is built on."""
import contextlib
import io
import json
import re

import pytest
import yaml

import deto_engines as deto
from deto_engines.testing import beam_dict
from deto_engines.apps.arguments import build_parser
from deto_engines.apps.cli import COMMANDS, main
from deto_engines.inputs.case import parse_case
from deto_engines.outputs.progress import Progress, likely_last_iteration


@pytest.fixture
def case(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "case.yaml"
    path.write_text(yaml.safe_dump(beam_dict(nelx=10, nely=4, units="SI",
                                             optimiser={"max_iterations": 3})))
    return path


@pytest.mark.parametrize("argv", [
    ["run", "C", "-v", "--ranks-per-engine", "1", "--allow-engine-programs"],
    ["-v", "run", "C"], ["evaluate", "C", "-vv"], ["compare", "C", "-v"],
    ["study", "S", "--verbose"], ["curve", "C", "-v"], ["engines", "-v"]])
def test_global_options_are_accepted_after_the_subcommand(argv):
    args = build_parser().parse_args(argv)
    assert args.verbose >= 1 and args.ranks_per_engine == 1


def test_global_options_keep_their_defaults_when_not_given():
    args = build_parser().parse_args(["--allow-engine-programs", "-v", "run", "C"])
    assert args.allow_engine_programs and args.verbose == 1 and args.ranks_per_engine == 1
    args = build_parser().parse_args(["run", "C"])
    assert not args.allow_engine_programs and args.verbose == 0


def test_every_subcommand_uses_the_same_option_names():
    """-o/--out where a command writes, -q/--quiet where it shows progress, --engine-option
    where it runs an engine; every argument has a description."""
    writes = {"run", "compare", "study", "sensitivity-check", "curve", "settle", "import-deto",
              "schema"}
    shows = {"run", "compare", "study", "curve"}
    runs = {"run", "evaluate", "compare", "study", "sensitivity-check", "curve", "settle"}
    for name in COMMANDS:
        text = command_help(name)
        flags = set(re.findall(r"(?<![\w-])(-[\w-]+)", text.split("options:")[-1]))
        assert (name in writes) == ({"-o", "--out"} <= flags), name
        assert (name in shows) == ({"-q", "--quiet"} <= flags), name
        assert (name in runs) == ("--engine-option" in flags), name
        lines = text.split("positional arguments:")[-1].splitlines() + [""]
        bare = [ln.strip() for i, ln in enumerate(lines[:-1]) if re.match(r"  \S", ln) and not
                re.match(r"  \S.*?\s{2,}\S", ln) and not re.match(r" {6,}\S", lines[i + 1])]
        assert not bare, (name, bare)           # every argument has a description


def command_help(name):
    """`deto NAME --help` as a user sees it."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
        build_parser().parse_args([name, "--help"])
    return out.getvalue()


def test_evaluate_prints_numbers_with_units_not_reprs(case, capsys):
    assert main(["evaluate", str(case), "--no-sensitivity"]) == 0
    out = capsys.readouterr().out
    assert "np.float64" not in out and "{" not in out
    assert out.splitlines()[0].endswith(" J") and "stability linear range" in out
    assert main(["evaluate", str(case), "--json", "--no-sensitivity"]) == 0
    found = json.loads(capsys.readouterr().out)
    assert found["units"].startswith("SI") and found["info"]["load"]["iterations"] > 0


def test_engine_options_reach_every_command_that_runs_an_engine(case, capsys):
    study = case.parent / "study.yaml"
    study.write_text(yaml.safe_dump({"case": "case.yaml", "variants": [
        {"label": "p2", "set": {"design.penalty": 2}}]}))
    bad = "--engine-option", "no_such_option=1"
    for argv in (["run", case, "-q"], ["evaluate", case], ["curve", case, "-q"],
                 ["compare", case, "--engines", "reference", "--evaluate-only", "-q"],
                 ["sensitivity-check", case, "--iterations", "0"]):
        assert main([str(a) for a in argv] + list(bad)) == 2, argv
        assert "no_such_option" in capsys.readouterr().err, argv
    assert main(["study", str(study), "-q", *bad]) == 0         # the variant fails, is listed
    assert "no_such_option" in capsys.readouterr().err
    rc = main(["compare", str(case), "--engines", "reference", "--evaluate-only", "-q",
               "--engine-option", "accuracy=1e-9", "-o", "cmp"])
    assert rc in (0, 3) and (case.parent / "cmp" / "compare.json").is_file()


def test_progress_in_a_log_is_a_line_per_phase_and_iteration(case):
    settings = parse_case(beam_dict(optimiser={"max_iterations": 3})).optimiser
    log = io.StringIO()
    shown = Progress("beam", settings, stream=log, terminal=False)
    deto.run(case, out=case.parent / "run", progress=shown)
    text = log.getvalue()
    for phase in ("set-up", "iterations (at most 3)", "iteration 0", "0-1 evaluation",
                  "writing results", "done: 3 iterations"):
        assert f"beam: {phase}" in text, (phase, text)


def test_the_likely_end_follows_the_change_rule():
    settings = parse_case(beam_dict(optimiser={"max_iterations": 300, "tolerance": 0.01,
                                               "stop": "change"})).optimiser
    history = [{"next_change": 0.2 * 0.5 ** k} for k in range(4)]     # 0.2 ... 0.025
    # designs 4, 5, 6 follow by changes 0.025, 0.0125, 0.00625: the rule stops at 6
    assert likely_last_iteration(history, settings, 300) == 6
    flat = [{"next_change": 0.2} for _ in range(6)]                   # OC at its move limit
    assert likely_last_iteration(flat, settings, 300) == 300


def test_the_one_call_api_writes_what_the_command_writes(case, tmp_path):
    data = yaml.safe_load(case.read_text())
    result = deto.run(data, engine="reference", out=tmp_path / "api")
    assert main(["run", str(case), "-o", str(tmp_path / "cli"), "-q"]) == 0
    made = {p.name for p in (tmp_path / "api").iterdir()}
    assert made == {p.name for p in (tmp_path / "cli").iterdir()} and "result.json" in made
    cli = json.loads((tmp_path / "cli" / "result.json").read_text())
    assert result.final_objective == pytest.approx(cli["final_objective"], rel=1e-12)
    found = deto.evaluate(case, result.chi, sensitivity=False)
    assert found["objective"] == pytest.approx(result.final_objective, rel=1e-9)
    report = deto.compare(deto.load_case(case), ["reference"], tmp_path / "cmp",
                          evaluate_only=True)
    assert report["engines"]["reference"]["available"]
    with pytest.raises(deto.DetoError, match="a case is"):
        deto.run(42)

