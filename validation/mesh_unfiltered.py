"""Thesis Figs. 4.8 and 4.9 side by side: the three lattices of studies/mesh.yaml with the
filter (the committed validation/results/study-mesh.json) and without it
(studies/mesh_unfiltered.yaml, run into validation/mesh-unfiltered), with a measure of the
checkerboard the thesis finds absent from DETO's designs: the solid particles (chi > 0.5) none
of whose bonded neighbours is solid, and the bonds joining a solid particle to a void one
(chi < 0.5) as a share of the bonds touching a solid one.

    deto study studies/mesh_unfiltered.yaml -o validation/mesh-unfiltered
    python validation/mesh_unfiltered.py

writes validation/results/mesh_unfiltered.json and validation/mesh-unfiltered/designs.png.
"""
import copy
import json
import sys
from pathlib import Path

import numpy as np

from deto_engines.apps.study import load_study, set_key
from deto_engines.inputs.case import parse_case
from deto_engines.inputs.model import Model
from deto_engines.outputs.output import draw_design, pyplot

ROOT = Path(__file__).resolve().parents[1]
FOLDER = ROOT / "validation/mesh-unfiltered"
RESULT = ROOT / "validation/results/mesh_unfiltered.json"


def checkerboard(model, chi):
    solid = chi > 0.5
    a, b = model.bonds[:, 0], model.bonds[:, 1]
    solid_neighbours = np.bincount(a, solid[b], model.n) + np.bincount(b, solid[a], model.n)
    touching = solid[a] | solid[b]
    return {"isolated_solid_particles": int((solid & (solid_neighbours == 0)).sum()),
            "solid_void_bond_share": float((solid[a] != solid[b]).sum() / touching.sum())}


def variant_model(path, base_path, base, variant):
    data = copy.deepcopy(base)
    for key, value in variant["set"].items():
        set_key(data, key, value, path)
    return Model.from_case(parse_case(data, base_path))


def main():
    path = ROOT / "studies/mesh_unfiltered.yaml"
    _, base_path, base, variants = load_study(path)
    filtered = {r["variant"]: r for r in
                json.loads((ROOT / "validation/results/study-mesh.json").read_text())["rows"]}
    rows = []
    plt = pyplot()
    fig, axes = plt.subplots(len(variants), 1, figsize=(7, 2.6 * len(variants)))
    for ax, variant in zip(axes, variants):
        label = variant["label"]
        model = variant_model(path, base_path, base, variant)
        run = FOLDER / label
        result = json.loads((run / "result.json").read_text())
        chi = np.load(run / "chi.npy")
        rows.append({"variant": label, "particles": model.n,
                     "final_objective": result["final_objective"],
                     "iterations": result["iterations"], "stopped_by": result["stopped_by"],
                     "thresholded_objective": (result.get("thresholded") or {}).get("objective"),
                     "grey_level": result["grey_level"],
                     "filtered_final_objective": filtered[label]["final_objective"],
                     **checkerboard(model, chi)})
        draw_design(fig, ax, model, chi)
        ax.set_title(f"{label}, no filter: J {result['final_objective']:.4g} J", fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(FOLDER / "designs.png", dpi=80)
    plt.close(fig)
    RESULT.write_text(json.dumps({"study": "studies/mesh_unfiltered.yaml", "rows": rows},
                                 indent=1) + "\n")
    print(f"-> {RESULT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
