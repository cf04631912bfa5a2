"""Cross-engine agreement on small cases, for every available engine, and `deto compare`."""
import json

import numpy as np
import pytest
import yaml

from deto_engines.inputs.case import parse_case
from deto_engines.apps.cli import main
from deto_engines.apps.comparison import compare
from deto_engines.inputs.model import Model
from deto_engines.protocol.registry import describe_engines, engine_class

from deto_engines.testing import beam_dict, block_dict

AVAILABLE = [r["name"] for r in describe_engines() if r["available"] and r["name"] != "reference"]


def nonlinear_case(scale=1.0):
    data = beam_dict(nelx=30, nely=10, force=-10.0)     # a*s up to ~0.4: materially nonlinear
    data["interaction"] = {"potential": "weak-t", "k0": 1e8, "a": 4e5}
    data["design"]["chi_map"] = {"levels": 11}
    return data


def displacement_case(scale=1.0):
    data = beam_dict(nelx=30, nely=10)
    data["simulations"][0]["loads"] = [{"select": {"nearest": [0.015, 0.0078]},
                                        "displacement": [None, -1e-5 * scale]}]
    data["simulations"][0]["objective"] = "strain_energy"
    return data


# loads give u/D ~ 1e-3: small, and within reach of every engine (LIGGGHTS's CG steps are limited
# by the round-off of absolute positions near u/D ~ 1e-5)
CASES = {"beam-2d": lambda scale=1.0: beam_dict(nelx=30, nely=10, force=-100.0 * scale),
         "block-3d": lambda scale=1.0: block_dict(nelx=6, nely=5, nelz=4, force=-100.0 * scale),
         "weak-t": nonlinear_case, "imposed-displacement": displacement_case}
# a linear solver is compared where geometric nonlinearity is negligible (u/D ~ 1e-5)
LOAD_SCALE = {"linear": 0.01}


def supported_pairs():
    """(engine, case) pairs where the engine declares what the case needs."""
    out = []
    for name in sorted(CASES):
        model = Model.from_case(parse_case(CASES[name]()))
        out += [(e, name) for e in AVAILABLE if not engine_class(e).capabilities.problems(model)]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("engine, name", supported_pairs())
def test_same_topology_as_reference(tmp_path, engine, name):
    data = CASES[name](LOAD_SCALE.get(engine, 1.0))
    data["optimiser"] = {"max_iterations": 25}
    case = parse_case(data)
    model = Model.from_case(case)
    report = compare(case, model, ["reference", engine], tmp_path)
    pair = report["pairs"][f"reference/{engine}"]
    assert pair["same_classification"] >= 0.95, pair
    assert pair["final_objective_rel"] <= 0.02, pair
    if engine == "linear" and "binary_refused" in report["engines"]["reference"]:
        # a 0-1 design that cut its load path: the geometrically exact engines refuse it, a
        # small-displacement solve answers it, and the verdict says they disagree there
        assert pair["binary_objective_rel"] == np.inf and not pair["agree"]
    else:
        assert pair["agree"], pair


def test_compare_cli_reports_missing_engines(tmp_path, capsys):
    data = beam_dict(nelx=16, nely=6)
    path = tmp_path / "beam.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "cmp"
    rc = main(["compare", str(path), "--engines", "reference,nosuch", "--evaluate-only",
               "--out", str(out)])
    report = json.loads((out / "compare.json").read_text())
    assert report["engines"]["nosuch"]["available"] is False
    assert "no engine named 'nosuch'" in report["engines"]["nosuch"]["reason"]
    assert "not available" in (out / "compare.md").read_text()
    assert rc == 3            # a single engine is no agreement


@pytest.mark.slow
def test_compare_full_run_writes_pictures(tmp_path):
    data = beam_dict(nelx=16, nely=6)
    data["optimiser"] = {"max_iterations": 5}
    case = parse_case(data)
    engines = ["reference"] + AVAILABLE[:1]
    report = compare(case, Model.from_case(case), engines, tmp_path)
    assert (tmp_path / "designs.png").is_file() and (tmp_path / "compare.md").is_file()
    for name in engines:
        assert np.load(tmp_path / f"chi_{name}.npy").shape == (Model.from_case(case).n,)
    if len(engines) > 1:
        assert report["all_agree"]
    (tmp_path / "compare.html").unlink()              # `deto report` draws the page again
    assert main(["report", str(tmp_path)]) == 0
    page = (tmp_path / "compare.html").read_text()
    assert all(name in page for name in engines)
