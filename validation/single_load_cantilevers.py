"""Thesis Fig. 5.4: the cantilever of cases/two_load_cantilever.yaml optimised for its upward
load alone (a), its downward load alone (b) and both (c, C = 0.5 C1 + 0.5 C2), at the case's
100 N and at a load large enough for geometric nonlinearity.

Under small displacements the designs for +F and -F are the same, and symmetric about the
mid-height (the load acts there); with large displacements the single-load designs lose that
symmetry and become mirror images of each other, while the two-load design stays symmetric
(Fig. 5.4a-c). Measured per design: the asymmetry |chi(x, y) - chi(x, H - y)| (mean over the
particles) and, for the two single-load designs, how far one is from the mirror image of the
other.

    python validation/single_load_cantilevers.py      # about 10 min on one core; resumable

writes validation/single-load-cantilevers/ (one JSON per run, designs.png, history.png) and
validation/results/single_load_cantilevers.json.
"""
import copy
import json
import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from deto_engines.inputs.case import load_case, parse_case
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.outputs.output import draw_design, pyplot
from deto_engines.protocol.registry import create_engine

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "validation/single-load-cantilevers"
RESULT = ROOT / "validation/results/single_load_cantilevers.json"
LOADS = (100.0, 500.0)        # N: the case's, and one at 12 % bond strain (tip 14 % of the span)
RUNS = {"up": ("up",), "down": ("down",), "both": ("up", "down")}


def case_of(load, simulations):
    case = load_case(ROOT / "cases/two_load_cantilever.yaml")
    data = copy.deepcopy(case.raw)
    data["simulations"] = [s for s in data["simulations"] if s["name"] in simulations]
    for s in data["simulations"]:
        s["weight"] = 1.0 / len(simulations)
        for ld in s["loads"]:
            ld["force"] = [0.0, load if s["name"] == "up" else -load]
    return parse_case(data, case.path)


def mirror_index(model):
    """For each particle, the particle at its mirror image about the mid-height."""
    p = model.positions
    mid = 0.5 * (p[:, 1].min() + p[:, 1].max())
    q = np.column_stack([p[:, 0], 2 * mid - p[:, 1]])
    dist, idx = cKDTree(p).query(q)
    if dist.max() > 1e-6 * model.length_scale:
        raise ValueError("the lattice is not symmetric about its mid-height")
    return idx


def optimise(load, name):
    case = case_of(load, RUNS[name])
    model = Model.from_case(case)
    with create_engine(case.engine) as eng:
        eng.setup(model)
        result = Optimiser(model, eng, case.optimiser).run()
    return {"load_N": load, "run": name, "chi": [float(f"{c:.6g}") for c in result.chi],
            "iterations": result.iterations, "stopped_by": result.stopped_by,
            "objective": result.final_objective,
            "history": [r["objective"] for r in result.history],
            "max_bond_strain": max(r.info["max_bond_strain"]
                                   for r in result.evaluation.results.values()),
            "seconds": result.wall_seconds}


def stage(load, name):
    path = OUT / f"{name}-{load:g}N.json"
    if not path.exists():
        print(f"{name} at {load:g} N", flush=True)
        path.write_text(json.dumps(optimise(load, name)))
    return json.loads(path.read_text())


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    runs = {(load, name): stage(load, name) for load in LOADS for name in RUNS}
    model = Model.from_case(case_of(LOADS[0], RUNS["both"]))
    m = mirror_index(model)
    summary = {"case": "cases/two_load_cantilever.yaml", "loads": []}
    for load in LOADS:
        chi = {name: np.asarray(runs[(load, name)]["chi"]) for name in RUNS}
        summary["loads"].append({
            "load_N": load,
            "runs": {name: {"objective": runs[(load, name)]["objective"],
                            "iterations": runs[(load, name)]["iterations"],
                            "stopped_by": runs[(load, name)]["stopped_by"],
                            "max_bond_strain": runs[(load, name)]["max_bond_strain"],
                            "asymmetry": float(np.abs(c - c[m]).mean())}
                     for name, c in chi.items()},
            "up_to_mirrored_down": float(np.abs(chi["up"] - chi["down"][m]).mean()),
            "up_to_down": float(np.abs(chi["up"] - chi["down"]).mean())})
    RESULT.write_text(json.dumps(summary, indent=1) + "\n")

    plt = pyplot()
    fig, axes = plt.subplots(len(LOADS), len(RUNS), figsize=(12, 2.3 * len(LOADS)),
                             squeeze=False)
    for row, load in zip(axes, LOADS):
        s = next(x for x in summary["loads"] if x["load_N"] == load)
        for ax, name in zip(row, RUNS):
            draw_design(fig, ax, model, np.asarray(runs[(load, name)]["chi"]))
            r = s["runs"][name]
            ax.set_title(f"{load:g} N, {' + '.join(RUNS[name])}: C {r['objective']:.4g} J, "
                         f"asymmetry {r['asymmetry']:.3f}", fontsize=9)
            ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(OUT / "designs.png", dpi=80)
    plt.close(fig)
    fig, axes = plt.subplots(1, len(LOADS), figsize=(11, 3.5), squeeze=False)
    for ax, load in zip(axes[0], LOADS):
        for name in RUNS:
            h = runs[(load, name)]["history"]
            ax.semilogy(range(len(h)), h, label=" + ".join(RUNS[name]))
        ax.set_xlabel("iteration")
        ax.set_ylabel("objective C (J)")
        ax.set_title(f"{load:g} N (Fig. 5.4d)", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "history.png", dpi=90)
    plt.close(fig)
    print(f"-> {RESULT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
