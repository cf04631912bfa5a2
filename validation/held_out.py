"""Cases that are not shipped, run on every engine with `deto compare` (whole optimisations).

    python validation/held_out.py [OUT]       (default runs/held-out)

Each case is generated here, unlike the shipped ones: plain numbers (D 2, k0 50) on a particle
file 1e3 D from the origin at a 1e-6 D tip load with p 3; a beam in mm and N with 11 chi levels
at a geometrically nonlinear 1e-2 D; a 3D bridge with 20 levels; a cantilever under an imposed
tip displacement (strain energy maximised). OUT/summary.md collects the pairwise agreement;
validation/results/held_out.json keeps its rows for docs/validation.md.
"""
import copy
import json
import sys
from pathlib import Path

import numpy as np
import yaml

from deto_engines.inputs.case import parse_case
from deto_engines.apps.comparison import compare
from deto_engines.common.geometry import hcp3d, hex2d
from deto_engines.inputs.model import Model
from deto_engines.protocol.registry import create_engine

ROOT = Path(__file__).resolve().parents[1]
ENGINES = ["reference", "lammps", "yade", "liggghts"]
TRIAL = 1e-6            # the trial load of _scale_to_tip, as a factor on the case's


def _file(folder, name, x):
    path = Path(folder) / f"{name}.csv"
    np.savetxt(path, x, delimiter=",", header=",".join("xyz"[:x.shape[1]]), comments="")
    return str(path.resolve())


def _scale_to_tip(data, tip_over_d, D):
    """Set the load so that the start design's largest displacement is tip_over_d D (linear
    estimate on the reference engine, from a trial load a millionth of the given one)."""
    trial = copy.deepcopy(data)
    for ld in trial["simulations"][0]["loads"]:
        ld["force"] = [c * TRIAL for c in ld["force"]]
    model = Model.from_case(parse_case(trial))
    with create_engine("reference") as ref:
        ref.setup(model)
        u = ref.evaluate(model.initial_design()).results["load"].displacement
    factor = TRIAL * tip_over_d * D / np.abs(u).max()
    for ld in data["simulations"][0]["loads"]:
        ld["force"] = [c * factor for c in ld["force"]]
    return data


def held_out_cases(folder):
    cases = {}
    # 1. plain numbers, particle file far from the origin, tiny load, p = 3
    D = 2.0
    x = hex2d(40, 10, D) + np.array([1e3, 1e3]) * D
    cases["cantilever-plain-far-1e-6D-p3"] = _scale_to_tip({
        "name": "cantilever-plain-far-1e-6D-p3",
        "geometry": {"lattice": "file", "file": _file(folder, "cantilever", x), "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 50.0},
        "design": {"volume_fraction": 0.4, "penalty": 3, "chi_min": 1e-3},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, float(x[:, 0].min()) + 0.6 * D], [None, None]]},
                      "fix": ["x", "y"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"nearest": [float(x[:, 0].max()), float(x[:, 1].min())]},
             "force": [0.0, -1.0]}]}],
        "optimiser": {"move_limit": 0.2, "max_iterations": 60}}, 1e-6, D)
    # 2. mm and N, 11 levels, geometrically nonlinear load
    D = 1.0
    w, h = 50 * D, 15 * np.sqrt(3) / 2 * D
    cases["beam-mm-N-levels-1e-2D"] = _scale_to_tip({
        "name": "beam-mm-N-levels-1e-2D",
        "geometry": {"lattice": "hex2d", "nelx": 50, "nely": 16, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 1.0e5},
        "design": {"volume_fraction": 0.5, "penalty": 2, "chi_min": 1e-3,
                   "chi_map": {"levels": 11}},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"nearest": [0.0, 0.0]}, "fix": ["x", "y"]},
                     {"select": {"nearest": [w, 0.0]}, "fix": ["x", "y"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"nearest": [w / 3, h]}, "force": [0.0, -1.0]}]}],
        "optimiser": {"move_limit": 0.2, "max_iterations": 60}}, 1e-2, D)
    # 3. a 3D bridge, 20 levels
    D = 1e-3
    x = hcp3d(14, 5, 4, D)
    lo, hi = x.min(0), x.max(0)
    cases["bridge-3d-levels-1e-3D"] = _scale_to_tip({
        "name": "bridge-3d-levels-1e-3D",
        "geometry": {"lattice": "hcp3d", "nelx": 14, "nely": 5, "nelz": 4, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 1.0e8},
        "design": {"volume_fraction": 0.4, "chi_min": 1e-3, "chi_map": {"levels": 20}},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, lo[0] + 1.1 * D], [None, lo[1] + 0.5 * D],
                                          [None, None]]}, "fix": ["x", "y", "z"]},
                     {"select": {"box": [[hi[0] - 1.1 * D, None], [None, lo[1] + 0.5 * D],
                                          [None, None]]}, "fix": ["x", "y", "z"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"box": [[0.4 * hi[0], 0.6 * hi[0]], [hi[1] - 0.5 * D, None],
                                [None, None]]}, "force": [0.0, -1.0, 0.0]}]}],
        "optimiser": {"move_limit": 0.2, "max_iterations": 40}}, 1e-3, D)
    # 4. imposed displacement at the tip, strain energy maximised
    D = 1.0
    cases["cantilever-imposed-1e-4D"] = {
        "name": "cantilever-imposed-1e-4D",
        "geometry": {"lattice": "hex2d", "nelx": 36, "nely": 12, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 3.0},
        "design": {"volume_fraction": 0.5, "chi_min": 1e-3},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, 1.1 * D], [None, None]]}, "fix": ["x", "y"]}],
        "simulations": [{"name": "load", "objective": "strain_energy", "loads": [
            {"select": {"nearest": [36 * D, 5 * np.sqrt(3) / 2 * D]},
             "displacement": [None, -1e-4 * D]}]}],
        "optimiser": {"move_limit": 0.2, "max_iterations": 60}}
    return cases


def main(out="runs/held-out"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = ["| case | n | engines finishing | worst same class | worst final J rel. | worst "
            "initial J rel. | worst initial dJ rel. | all agree |", "|---|---|---|---|---|---|---|---|"]
    for name, data in held_out_cases(out).items():
        data = json.loads(json.dumps(data, default=float))      # plain floats for YAML
        (out / f"{name}.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
        case = parse_case(copy.deepcopy(data), out / f"{name}.yaml")
        report = compare(case, Model.from_case(case), ENGINES, out / name)
        pairs = [p for k, p in report["pairs"].items() if k.startswith("reference/")]
        done = [n for n, r in report["engines"].items() if r.get("available")
                and not r.get("failed")]
        worst = lambda k, f=max: f(p[k] for p in pairs) if pairs else float("nan")  # noqa: E731
        rows.append(f"| {name} | {report['n_particles']} | {len(done)}/{len(ENGINES)} | "
                    f"{worst('same_classification', min):.3f} | {worst('final_objective_rel'):.1e} | "
                    f"{worst('initial_objective_rel'):.1e} | "
                    f"{worst('initial_sensitivity_rel'):.1e} | "
                    f"{'yes' if report['all_agree'] else 'NO'} |")
        print(rows[-1], flush=True)
        (out / "summary.json").write_text(json.dumps({"rows": rows}, indent=1))
    (out / "summary.md").write_text("\n".join(rows) + "\n")
    (ROOT / "validation/results/held_out.json").write_text(json.dumps({"rows": rows}, indent=1)
                                                          + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
