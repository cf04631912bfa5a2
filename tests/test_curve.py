"""Load-path curves against a closed form (two Weak bonds in series under displacement
control, through saturation), between engines, and from the command line."""
import json

import numpy as np
import pytest
import yaml
from scipy.optimize import brentq

from deto_engines.inputs.case import parse_case
from deto_engines.apps.cli import main
from deto_engines.apps.curve import load_path
from deto_engines.inputs.model import Model
from deto_engines.protocol.registry import engine_class

from deto_engines.testing import beam_dict, engine_params


def chain(tmp_path, a=50.0, k0=1.0e3, u_max=0.16):
    (tmp_path / "chain.csv").write_text("x,y\n0,0\n1,0\n2,0\n")
    return {"name": "chain", "geometry": {"lattice": "file", "file": str(tmp_path / "chain.csv"),
                                          "diameter": 1.0},
            "interaction": {"potential": "weak", "k0": k0, "a": a},
            "design": {"volume_fraction": 0.5},
            "supports": [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                         {"select": {"ids": [2]}, "fix": ["y"]}],
            "simulations": [{"name": "pull", "loads": [
                {"select": {"ids": [3]}, "displacement": [u_max, 0.0]}]}]}


@pytest.mark.parametrize("engine", engine_params("reference", "lammps"))
def test_two_weak_bonds_in_series_follow_the_closed_form_through_saturation(tmp_path, engine):
    a, k0 = 50.0, 1.0e3                             # saturation from ~5 % strain
    data = chain(tmp_path, a, k0)
    options = {}
    if engine == "lammps":           # LAMMPS tabulates the Weak law per pair of chi levels
        data["design"]["chi_map"] = {"levels": 6}     # 0.001, 0.2, ..., 0.8, 1
    model = Model.from_case(parse_case(data))
    chi = np.array([1.0, 1.0, 0.8])
    k1, k2 = k0, k0 * 0.8 ** 2                       # bonds 1-2 and 2-3, p = 2
    with engine_class(engine)(**options) as eng:
        eng.setup(model)
        curve = load_path(eng, model, "pull", chi, steps=16)
    for r in curve["rows"][1:]:
        u = r["drive"]
        s1 = brentq(lambda s: k1 * np.tanh(a * s) - k2 * np.tanh(a * (u - s)), 0.0, u)
        assert r["response"] == pytest.approx(k1 * np.tanh(a * s1) / a, rel=1e-6)
    assert curve["kind"] == "displacement"
    assert curve["max_force"] < k2 / a and curve["max_force"] > 0.99 * k2 / a   # saturated
    assert curve["stiffness"] == pytest.approx(
        curve["rows"][1]["response"] / curve["rows"][1]["drive"])


@pytest.mark.engine("lammps")
def test_engines_give_the_same_geometrically_nonlinear_curve():
    data = beam_dict(nelx=16, nely=5)
    data["supports"][1]["fix"] = ["x", "y"]                   # pins: catenary stiffening
    data["simulations"][0]["loads"][0]["force"] = [0.0, -2.0e3]
    model = Model.from_case(parse_case(data))
    chi = np.random.default_rng(1).uniform(0.4, 1.0, model.n)
    curves = {}
    for name in ("reference", "lammps"):
        with engine_class(name)() as eng:
            eng.setup(model)
            curves[name] = load_path(eng, model, "load", chi, steps=6)
    ref, lmp = curves["reference"]["rows"], curves["lammps"]["rows"]
    assert [r["response"] for r in lmp] == pytest.approx([r["response"] for r in ref], rel=1e-6)
    y = np.array([r["response"] for r in ref[1:]]) / np.array([r["drive"] for r in ref[1:]])
    assert abs(y[-1] / y[0] - 1) > 0.05           # far from proportional


def test_curve_command_writes_csv_json_and_png(tmp_path, capsys):
    data = beam_dict(nelx=12, nely=4)
    path = tmp_path / "beam.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "curve"
    assert main(["curve", str(path), "--steps", "4", "--to", "2", "--out", str(out)]) == 0
    figures = json.loads((out / "curve.json").read_text())
    rows = (out / "curve.csv").read_text().splitlines()
    assert len(rows) == 1 + 5 and rows[0].startswith("factor,drive,response,strain_energy")
    assert (out / "curve.png").stat().st_size > 1000
    assert figures["kind"] == "force" and figures["stiffness"] > 0
    # linear regime: the work is F delta / 2 at the end
    last = [float(x) for x in rows[-1].split(",")[:3]]
    assert figures["work"] == pytest.approx(0.5 * last[1] * last[2], rel=1e-3)
    assert "stiffness" in capsys.readouterr().out
    assert main(["curve", str(path), "--simulation", "nope", "--out", str(out)]) == 2
