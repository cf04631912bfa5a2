"""The 3D cantilever (thesis Fig. 5.3) from its runs: summary, pictures and a VTU for the docs.

    python validation/cantilever_3d.py REFERENCE_RUN [LAMMPS_RUN] [--coarse RUN] [--uniform RUN]
        [--measured KEY=VALUE ...]

Each RUN is the output directory of `deto run cases/cantilever_3d.yaml [--engine lammps ...]`
(finished: result.json, chi.npy, final.vtu); --coarse the run of cantilever_3d_coarse.yaml it
started from, --uniform a run of the same lattice from the uniform start (design.initial 0.3),
both summarised beside it; --measured what was measured outside the runs (GNU time's elapsed
seconds and peak resident memory), kept as given. Writes validation/results/cantilever_3d.json (per
engine: iterations, stop rule, J, time per iteration, the thresholded design's J; for two runs
the share of particles in the same class, the relative difference of J, the second design's J
on the first run's engine, and a picture of both J histories), copies the
reference run's design, stress and convergence pictures to docs/img/validation/ and writes
its solid particles (chi > 0.5, float32) to docs/cantilever-3d/design_solid.vtu: the whole
design is 84k points, too large for the repository, and ParaView or OVITO show the solid part
alone as the design.
"""
import json
import shutil
import sys
from pathlib import Path

import meshio
import numpy as np

from deto_engines.optimisation.binary import solid
from deto_engines.inputs.case import load_case
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import combine
from deto_engines.outputs.output import plot_stress, pyplot, read_history
from deto_engines.protocol.registry import create_engine

CASE = "cases/cantilever_3d.yaml"
ROOT = Path(__file__).resolve().parent.parent


def run_summary(run):
    result = json.loads((run / "result.json").read_text())
    seconds = [float(r["seconds"]) for r in read_history(run / "history.csv")]
    return {"directory": str(run), "engine": result["engine"],
            "engine_options": result.get("engine_options"),
            "iterations": result["iterations"], "stopped_by": result["stopped_by"],
            "first_objective": float(read_history(run / "history.csv")[0]["objective"]),
            "final_objective": result["final_objective"],
            "thresholded_objective": (result.get("thresholded") or {}).get("objective"),
            "grey_level": result["grey_level"], "volume_fraction": result["volume_fraction"],
            "wall_seconds": result["wall_seconds"],
            "seconds_per_iteration": {"median": float(np.median(seconds[1:])),
                                      "first_20_median": float(np.median(seconds[1:21])),
                                      "last_20_median": float(np.median(seconds[-20:]))},
            "solver": result.get("solver")}


def solid_vtu(run, path):
    mesh = meshio.read(run / "final.vtu")
    keep = mesh.point_data["chi"] > 0.5
    data = {k: np.asarray(v[keep], dtype=np.float32) for k, v in mesh.point_data.items()}
    path.parent.mkdir(parents=True, exist_ok=True)
    meshio.write(path, meshio.Mesh(mesh.points[keep].astype(np.float32),
                                   [("vertex", np.arange(int(keep.sum())).reshape(-1, 1))],
                                   point_data=data), compression="zlib")
    return int(keep.sum())


def stress_picture(model, run):
    """stress.png of a run's final design, evaluated again with the run's engine options."""
    options = json.loads((run / "result.json").read_text()).get("engine_options") or {}
    with create_engine("reference", options) as engine:
        engine.setup(model)
        plot_stress(run / "stress.png", model, np.load(run / "chi.npy"),
                    engine.evaluate(np.load(run / "chi.npy")))


def design_on_engine(model, run, chi):
    """J of design chi on the engine, with the options, of `run`."""
    result = json.loads((run / "result.json").read_text())
    with create_engine(result["engine"], result.get("engine_options") or {}) as engine:
        engine.setup(model)
        return float(combine(model, engine.evaluate(chi), sensitivities=False)[0])


def histories_picture(runs, path):
    """J against iteration of each run, one picture."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.5))
    lowest = np.inf
    for run in runs:
        rows = read_history(run / "history.csv")
        engine = json.loads((run / "result.json").read_text())["engine"]
        J = [float(r["objective"]) for r in rows]
        ax.plot([int(r["iteration"]) for r in rows], J, label=engine)
        lowest = min(lowest, min(J))
    ax.set_xlabel("iteration")
    ax.set_ylabel("J (J)")
    ax.set_ylim(0.97 * lowest, 1.3 * lowest)     # the start's J is ten times the final one
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv):
    stages = {}
    for flag in ("--coarse", "--uniform"):
        if flag in argv:
            i = argv.index(flag)
            stages[flag[2:]] = run_summary(Path(argv[i + 1]))
            argv = argv[:i] + argv[i + 2:]
    measured = {}
    while "--measured" in argv:
        i = argv.index("--measured")
        key, _, value = argv[i + 1].partition("=")
        measured[key] = float(value)
        argv = argv[:i] + argv[i + 2:]
    runs = [Path(a) for a in argv]
    if not runs:
        print(__doc__)
        return 2
    model = Model.from_case(load_case(ROOT / CASE))
    out = {"case": CASE, "command": "deto run cases/cantilever_3d_coarse.yaml; deto run "
           "cases/cantilever_3d.yaml [--engine lammps --engine-option accuracy=1e-4]",
           "runs": [run_summary(r) for r in runs], **stages,
           **({"measured": measured} if measured else {})}
    if "coarse" in stages:
        out["wall_seconds_with_coarse"] = (stages["coarse"]["wall_seconds"] +
                                           out["runs"][0]["wall_seconds"])
    if len(runs) == 2:
        a, b = (np.load(r / "chi.npy") for r in runs)
        ja, jb = (s["final_objective"] for s in out["runs"])
        out["same_class"] = float((solid(model, a) == solid(model, b)).mean())
        out["objective_rel_difference"] = abs(ja - jb) / abs(ja)
        # the engines or the optimisation paths: the second design on the first run's engine
        on_first = design_on_engine(model, runs[0], b)
        out["second_design_on_first_engine"] = {"objective": on_first,
                                                "rel_difference": abs(on_first - jb) / abs(jb)}
        histories_picture(runs, ROOT / "docs" / "img" / "validation" /
                          "cantilever_3d_engines.png")
    if not (runs[0] / "stress.png").exists():       # a run from before stress.png
        stress_picture(model, runs[0])
    img = ROOT / "docs" / "img" / "validation"
    for name in ("design", "stress", "convergence"):
        shutil.copy(runs[0] / f"{name}.png", img / f"cantilever_3d_{name}.png")
    out["solid_particles_in_vtu"] = solid_vtu(runs[0], ROOT / "docs" / "cantilever-3d" /
                                              "design_solid.vtu")
    shutil.copy(runs[0] / "history.csv", ROOT / "docs" / "cantilever-3d" / "history.csv")
    path = ROOT / "validation" / "results" / "cantilever_3d.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
