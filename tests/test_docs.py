"""The docs are held to the code: the annotated case example is a case, every engine option is
documented, and keys that do nothing are reported."""
import logging
import re
from pathlib import Path

import pytest
import yaml

from deto_engines import CaseError
from deto_engines.case import _Loader, parse_case
from deto_engines.model import Model
from deto_engines.registry import engine_class
from deto_engines.study import load_study

from conftest import beam_dict

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_annotated_case_example_is_a_valid_case(tmp_path):
    text = (DOCS / "case-format.md").read_text()
    example = re.search(r"```yaml\n(name: .*?)```", text, re.S).group(1)
    case = parse_case(yaml.load(example, Loader=_Loader), tmp_path / "example.yaml")
    assert case.warnings == []
    assert [s.type for s in case.simulations] == ["static", "dynamic"]
    model = Model.from_case(case)
    assert model.n > 1000 and model.design_mask.sum() < model.n


@pytest.mark.parametrize("name", ["reference", "lammps", "yade", "liggghts"])
def test_every_engine_option_is_documented(name):
    rows = [line.split("|") for line in (DOCS / "case-format.md").read_text().splitlines()
            if line.startswith("| ") and line.count("|") >= 5]
    documented = set()
    for row in rows:
        engines = {e.strip() for e in row[1].split(",")}
        if name in engines:
            documented |= {o.strip() for o in row[2].split(",")}
    missing = set(engine_class(name).default_options) - documented
    assert not missing, f"{name} options missing from docs/case-format.md: {sorted(missing)}"


def test_keys_that_do_nothing_are_reported(tmp_path, caplog):
    data = beam_dict()
    data["interaction"]["a"] = 4.0e5                 # harmonic: no a
    data["geometry"]["nelz"] = 3                     # hex2d: 2D
    with caplog.at_level(logging.WARNING, logger="deto_engines"):
        case = parse_case(data, tmp_path / "c.yaml")
    assert len(case.warnings) == 2
    assert any("interaction.a is ignored" in w and "harmonic" in w for w in case.warnings)
    assert any("geometry.nelz is ignored" in w for w in case.warnings)
    assert all(str(tmp_path / "c.yaml") in w for w in case.warnings)
    assert len(caplog.records) == 2
    data["interaction"]["potential"] = "weak"        # now a is the weak law's parameter
    del data["geometry"]["nelz"]
    assert parse_case(data, tmp_path / "c.yaml").warnings == []


def test_study_unknown_key_is_an_error(tmp_path):
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(beam_dict()))
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump({"case": "case.yaml", "parameter": "filter.radius",
                                     "values": [0.0], "fitt": "exponential"}))
    with pytest.raises(CaseError, match=r"s\.yaml.*fitt.*known keys"):
        load_study(study)
