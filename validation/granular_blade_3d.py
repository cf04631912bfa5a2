"""The 3D granular blade (cases/granular_blade_3d.yaml), sized for a cluster: what one run of
its start design costs here on LIGGGHTS and on LAMMPS, what an optimisation iteration costs
(one run per design particle plus the design itself), how the two engines' flow energies
compare over the stroke, and a picture of the bed at the end of the stroke.

    python validation/granular_blade_3d.py

writes validation/results/granular_blade_3d.json and docs/img/validation/granular_blade_3d_bed.png.
"""
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from granular_paddle import trajectory   # this folder's script

from deto_engines.inputs.case import load_case
from deto_engines.inputs.model import Model
from deto_engines.outputs.output import pyplot

ROOT = Path(__file__).resolve().parents[1]
ENGINES = ("liggghts", "lammps")


def main(out_json="validation/results/granular_blade_3d.json", img="docs/img/validation"):
    case = load_case(ROOT / "cases/granular_blade_3d.yaml")
    model = Model.from_case(case)
    g = model.granular
    chi = model.initial_design()
    load = os.getloadavg()[0]
    runs, frames = {}, {}
    for name in ENGINES:
        t0 = time.perf_counter()
        t, flow, frames[name] = trajectory(name, model, chi)
        runs[name] = {"seconds": time.perf_counter() - t0, "time": t, "flow": flow}
        print(f"{name}: {runs[name]['seconds']:.1f} s, flow energy {flow[-1]:.6g} J")
    design = int(model.design_mask.sum())
    per_iteration = design + 1                 # forward differences: one level per particle
    a, b = (runs[n]["flow"] for n in ENGINES)
    horizons = [len(a) // 4, len(a) // 2, len(a) - 1]
    summary = {
        "case": "cases/granular_blade_3d.yaml",
        "command": "python validation/granular_blade_3d.py",
        "machine": {"cores": os.cpu_count(), "load_average_before": load},
        "particles": {"total": model.n, "body": int(model.body.sum()),
                      "design": design, "grains": int(g.grains.sum()),
                      "walls": int(g.walls.sum())},
        "steps": model.simulations[0].steps,
        "runs_per_iteration": per_iteration,
        "engines": {n: {"seconds_per_run": r["seconds"], "flow_energy": float(r["flow"][-1]),
                        "seconds_per_iteration_one_core": per_iteration * r["seconds"]}
                    for n, r in runs.items()},
        "start_design_engines": {
            "time_ms": [float(1e3 * runs["liggghts"]["time"][k]) for k in horizons],
            "rel_difference": [float(abs(a[k] - b[k]) / a[k]) for k in horizons]},
    }
    out = ROOT / out_json
    out.write_text(json.dumps(summary, indent=2) + "\n")
    picture(model, frames["liggghts"], ROOT / img / "granular_blade_3d_bed.png")
    print(f"-> {out}")


def picture(model, rows, path):
    """The bed at the end of the stroke (LIGGGHTS, start design), a slab through the blade's
    middle seen from the side, grains coloured by speed, the blade dark."""
    plt = pyplot()
    g = model.granular
    body = model.body
    x, v = rows[:, 1:4], np.linalg.norm(rows[:, 4:7], axis=1)
    mid = 0.5 * (model.positions[body, 1].min() + model.positions[body, 1].max())
    slab = np.abs(x[:, 1] - mid) < 2e-3
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.set_aspect("equal")
    shown = slab & ~g.walls
    ax.set_xlim(x[shown, 0].min() - 2e-3, x[shown, 0].max() + 2e-3)
    ax.set_ylim(x[shown, 2].min() - 2e-3, x[shown, 2].max() + 2e-3)
    fig.canvas.draw()
    ppm = ax.transData.transform([(1, 0)])[0][0] - ax.transData.transform([(0, 0)])[0][0]
    size = (ppm * model.diameters * 72 / fig.dpi) ** 2
    grains = slab & g.grains
    sc = ax.scatter(x[grains, 0], x[grains, 2], c=v[grains], cmap="viridis", vmin=0, vmax=0.3,
                    s=size[grains], linewidths=0)
    ax.scatter(x[body, 0], x[body, 2], color="0.15", s=size[body], linewidths=0)
    ax.set_title("3D blade, start design: grains within 2 mm of the blade's mid-plane, speed "
                 "at the end of the stroke (LIGGGHTS)", fontsize=8)
    ax.axis("off")
    fig.colorbar(sc, ax=ax, label="speed (m/s)", shrink=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    main(*sys.argv[1:])
