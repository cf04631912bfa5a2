"""The granular paddle (cases/granular_paddle.yaml) optimised on LIGGGHTS and on LAMMPS: each
final design evaluated on both engines, the engines' flow energy over time on the same design,
the finite-difference noise at the start design, and pictures.

    deto run cases/granular_paddle.yaml --out validation/granular-paddle/liggghts
    deto run cases/granular_paddle.yaml --engine lammps --out validation/granular-paddle/lammps
    python validation/granular_paddle.py

writes validation/results/granular_paddle.json and docs/img/validation/granular_paddle_*.png.
"""
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

from deto_engines.inputs.case import load_case
from deto_engines.optimisation.filter import SensitivityFilter
from deto_engines.optimisation.finite_difference import fd_gradient
from deto_engines.inputs.model import Model
from deto_engines.outputs.output import draw_design, pyplot, read_history
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.protocol.registry import create_engine
from deto_backends.lammps_family import read_frames

ROOT = Path(__file__).resolve().parents[1]
ENGINES = ("liggghts", "lammps")


def history(folder):
    return [(int(r["iteration"]), float(r["stir"]), float(r["seconds"]))
            for r in read_history(folder / "history.csv")]


def dumped_designs(folder, model):
    """{iteration: chi} of the run's dumps (column chi, particle order)."""
    out = {}
    for path in sorted((folder / "dumps").glob("design.*.lammpstrj")):
        lines = path.read_text().splitlines()
        names = lines[8].split()[2:]
        rows = np.loadtxt(lines[9:9 + model.n], ndmin=2)
        out[int(lines[1])] = rows[:, names.index("chi")]
    return out


def same_class(model, a, b):
    """Share of design particles on the same side of the volume-fraction threshold."""
    d = model.design_mask
    f = model.case.design.volume_fraction
    k = int(round(f * d.sum()))

    def solid(c):
        s = np.zeros(d.sum(), dtype=bool)
        s[np.argsort(-c[d], kind="stable")[:k]] = True
        return s
    return float((solid(a) == solid(b)).mean())


def trajectory(engine_name, model, chi):
    """(flow energy over time, final frame rows id x y z vx vy vz) of one run."""
    with tempfile.TemporaryDirectory() as keep:
        with create_engine(engine_name, {"keep_directory": keep}) as e:
            e.setup(model)
            r = e.simulate("stir", chi)
        frames = read_frames(Path(keep) / "records.dump", model.n)
    return r.series["time"], r.series["flow"], frames[-1][1]


def fd_gradient_of(engine_name, model, chi):
    """The finite-difference gradient of the flow energy (one chi level per step), as the
    optimiser forms it."""
    e = create_engine(engine_name)
    with PerturbationPool(engine_name, e.options, model, model.case.optimiser.workers) as pool:
        return fd_gradient(pool, model, model.simulations[0], chi)[0]


def half_solid_paddles(model, engine="liggghts"):
    """{part: flow energy} of 0-1 paddles at about the start's volume: only the front, middle
    or back half of the design particles (by x) solid, the rest void."""
    d = np.flatnonzero(model.design_mask)
    x = model.positions[d, 0]
    mid = np.median(x)
    out = {}
    for part, pick in {"front": x > mid, "middle": np.abs(x - mid) < 0.55 * model.length_scale,
                       "back": x < mid}.items():
        chi = model.initial_design()
        chi[d] = np.where(pick, 1.0, model.chi_min)
        out[part] = {"solid_particles": int(pick.sum()),
                     "flow_energy": float(trajectory(engine, model, chi)[1][-1])}
    return out


def correlation(a, b):
    return float(np.corrcoef(a, b)[0, 1])


def main(out_json="validation/results/granular_paddle.json", img="docs/img/validation"):
    img = ROOT / img
    case = load_case(ROOT / "cases/granular_paddle.yaml")
    model = Model.from_case(case)
    start = model.initial_design()
    runs = {e: ROOT / "validation/granular-paddle" / e for e in ENGINES
            if (ROOT / "validation/granular-paddle" / e / "result.json").is_file()}
    summary = {"case": "cases/granular_paddle.yaml", "n_particles": model.n,
               "n_design": int(model.design_mask.sum()),
               "n_grains": int(model.granular.grains.sum()), "runs": {}}
    finals = {}
    for name, folder in runs.items():
        res = json.loads((folder / "result.json").read_text())
        h = history(folder)
        finals[name] = np.load(folder / "chi.npy")
        summary["runs"][name] = {
            "iterations": res["iterations"], "stopped_by": res["stopped_by"],
            "wall_seconds": res["wall_seconds"], "seconds_per_iteration": float(
                np.median([s for _, _, s in h])),
            "start_flow_energy": h[0][1], "final_flow_energy": h[-1][1],
            "best_flow_energy": max(f for _, f, _ in h),
            "gain": h[-1][1] / h[0][1] - 1.0, "grey_level": res["grey_level"],
            "thresholded_flow_energy": (res["thresholded"] or {}).get("simulations", {}).get(
                "stir")}
    # every final design on every engine
    for name, chi in finals.items():
        summary["runs"][name]["on_engines"] = {}
        for other in ENGINES:
            _, flow, _ = trajectory(other, model, chi)
            summary["runs"][name]["on_engines"][other] = float(flow[-1])
    if len(finals) == 2:
        summary["same_class"] = same_class(model, *finals.values())
    # the bound of a paddle all solid (twice the volume), on each engine
    solid = start.copy()
    solid[model.design_mask] = 1.0
    summary["solid_paddle_flow_energy"] = {e: float(trajectory(e, model, solid)[1][-1])
                                           for e in ENGINES}
    summary["half_solid_paddles"] = half_solid_paddles(model)
    # the engines on the start design, over time
    series = {e: trajectory(e, model, start) for e in ENGINES}
    t, fa, frame_start = series["liggghts"]
    fb = series["lammps"][1]
    quarter = [len(t) // 4, len(t) // 2, len(t) - 1]
    summary["start_design_engines"] = {
        "time": [float(t[i]) for i in quarter],
        "liggghts": [float(fa[i]) for i in quarter], "lammps": [float(fb[i]) for i in quarter],
        "rel_difference": [float(abs(fa[i] - fb[i]) / fa[i]) for i in quarter]}
    # finite-difference noise at the start design: the two engines' gradients differ by the
    # chaos of their runs (their true gradients are the same), raw and filtered
    grads = {e: fd_gradient_of(e, model, start) for e in ENGINES}
    d = model.design_mask
    filt = SensitivityFilter(model.positions, model.filter_radius, model.filter_groups)
    raw = [grads[e][d] for e in ENGINES]
    filtered = [filt(start, grads[e])[d] for e in ENGINES]
    summary["fd_noise"] = {
        "step": "one chi level", "filter_radius": model.filter_radius,
        "correlation_raw": correlation(*raw), "correlation_filtered": correlation(*filtered),
        "rel_difference_raw": float(np.linalg.norm(raw[0] - raw[1]) / np.linalg.norm(raw[0])),
        "rel_difference_filtered": float(np.linalg.norm(filtered[0] - filtered[1])
                                         / np.linalg.norm(filtered[0]))}
    (ROOT / out_json).write_text(json.dumps(summary, indent=2) + "\n")
    pictures(model, runs, finals, start, frame_start, series, img)
    print(json.dumps(summary, indent=2))


def pictures(model, runs, finals, start, frame_start, series, img):
    plt = pyplot()
    # designs over iterations (LIGGGHTS run), and the LAMMPS run's final design
    designs = {}
    if "liggghts" in runs:
        dumps = dumped_designs(runs["liggghts"], model)
        keys = sorted(dumps)
        for k in keys[::max(1, len(keys) // 5)] + [keys[-1]]:
            designs[f"LIGGGHTS, iteration {k}"] = dumps[k]
    if "lammps" in finals:
        designs["LAMMPS, final"] = finals["lammps"]
    fig, axes = plt.subplots(1, len(designs), figsize=(1.4 * len(designs), 3.2), squeeze=False)
    for ax, (title, chi) in zip(axes[0], designs.items()):
        draw_design(fig, ax, model, chi, bed=False)
        ax.set_title(title, fontsize=7)
    fig.tight_layout()
    fig.savefig(img / "granular_paddle_designs.png", dpi=150)
    plt.close(fig)
    # the bed at the end of the run: start design and LIGGGHTS's final design, by speed
    frames = {"start design": frame_start}
    if "liggghts" in finals:
        frames["optimised design (LIGGGHTS)"] = trajectory("liggghts", model,
                                                           finals["liggghts"])[2]
    fig, axes = plt.subplots(len(frames), 1, figsize=(6.5, 3.0 * len(frames)), squeeze=False)
    for ax, (title, rows) in zip(axes[:, 0], frames.items()):
        x, v = rows[:, 1:3], np.hypot(rows[:, 4], rows[:, 5])
        ax.set_aspect("equal")
        ax.set_xlim(x[:, 0].min() - 2e-3, x[:, 0].max() + 2e-3)
        ax.set_ylim(x[:, 1].min() - 2e-3, x[:, 1].max() + 2e-3)
        fig.canvas.draw()
        ppm = ax.transData.transform([(1, 0)])[0][0] - ax.transData.transform([(0, 0)])[0][0]
        sc = ax.scatter(x[:, 0], x[:, 1], c=v, cmap="viridis", vmin=0, vmax=0.3,
                        s=(ppm * model.diameters * 72 / fig.dpi) ** 2, linewidths=0)
        ax.set_title(f"{title}: speed at the end of the stroke", fontsize=8)
        ax.axis("off")
        fig.colorbar(sc, ax=ax, label="speed (m/s)", shrink=0.8)
    fig.tight_layout()
    fig.savefig(img / "granular_paddle_bed.png", dpi=150)
    plt.close(fig)
    # convergence and the engines' flow energy over time on the start design
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    for name, folder in runs.items():
        h = history(folder)
        a1.plot([i for i, _, _ in h], [1e6 * f for _, f, _ in h], "o-", ms=3, label=name)
    a1.set_xlabel("iteration")
    a1.set_ylabel("flow energy (uJ)")
    a1.legend()
    for name, (t, flow, _) in series.items():
        a2.plot(1e3 * t, 1e6 * flow, label=name)
    a2.set_xlabel("time (ms)")
    a2.set_ylabel("flow energy, start design (uJ)")
    a2.legend()
    fig.tight_layout()
    fig.savefig(img / "granular_paddle_convergence.png", dpi=150)
    plt.close(fig)


if __name__ == "__main__":
    main(*sys.argv[1:])
