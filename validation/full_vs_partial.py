"""Full against partial sensitivities (thesis Ch. 4.3.1: Eq. 4.2, Figs. 4.12-4.16) on
cases/full_vs_partial.yaml at 0.2, 2 and 20 kN.

For each load an OC optimisation of 30 iterations runs with the partial sensitivity (the direct
one, Eq. 3.9: -dU/dchi at fixed positions). At every iteration the full sensitivity is found
by central differences (h = 1e-3 chi, every perturbed run continuing the design's equilibrium,
as `deto run` does) and at steps 1, 15 and 30 also by the thesis's forward differences
(delta = 0.01); e_i = |full_i - partial_i| / mean_j |full_j| over the design particles
(Eq. 4.2). At 20 kN a second optimisation is driven by the full (central) sensitivity itself
(Fig. 4.16b). Last, at 20 kN on the uniform design, ten particles' central differences with
every perturbed run started from rest instead (the defined response of each perturbed design)
against the continued ones: where the loading path from rest reaches another equilibrium, the
difference measures a jump.

    python validation/full_vs_partial.py        # about 40 min on one core; resumable by stage

writes validation/full-vs-partial/ (one JSON per stage, pictures) and
validation/results/full_vs_partial.json (what docs/validation.md quotes).
"""
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from deto_engines.apps.sensitivity_check import scaled
from deto_engines.inputs.case import load_case, parse_case
from deto_engines.inputs.model import Model
from deto_engines.optimisation.finite_difference import fd_gradient
from deto_engines.optimisation.objectives import energy_sensitivity, objective_of
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.outputs.output import draw_design, pyplot
from deto_engines.protocol.registry import create_engine

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "validation/full-vs-partial"
RESULT = ROOT / "validation/results/full_vs_partial.json"
LOADS = (0.2, 2.0, 20.0)             # kN: factors on the case's 1 kN
STEPS = 30                           # optimisation steps (the thesis's first 30)
SNAPSHOTS = (1, 15, 30)              # steps of the histograms (Figs. 4.12-4.14)
FROM_REST = 10                       # particles differenced from rest at 20 kN


def model_at(factor, sensitivity="direct"):
    case = load_case(ROOT / "cases/full_vs_partial.yaml")
    data = scaled(case.raw, factor)
    data["simulations"][0]["sensitivity"] = sensitivity
    case = parse_case(data, case.path)
    settings = dataclasses.replace(case.optimiser, max_iterations=STEPS - 1, stop=("change",),
                                   tolerance=0.0, threshold=False)
    return case, Model.from_case(case), settings


def errors(full, partial, mask):
    """Eq. 4.2's e_i over the design particles, and its figures."""
    e = np.abs(full[mask] - partial[mask]) / np.abs(full[mask]).mean()
    return e, {"mean_e": float(e.mean()), "median_e": float(np.median(e)),
               "max_e": float(e.max()),
               "relative_norm": float(np.linalg.norm(full[mask] - partial[mask])
                                      / np.linalg.norm(full[mask]))}


def short(values):
    """A list of values to 6 digits: the per-particle figures of the committed files."""
    return [float(f"{v:.6g}") for v in values]


class Compare:
    """Optimiser observer: at every iteration the full sensitivity beside the partial one."""

    def __init__(self, model, pool):
        self.model, self.pool, self.rows, self.snapshots = model, pool, [], {}
        self.sim = model.simulations[0]
        self.forward = dataclasses.replace(self.sim, fd_scheme="forward", fd_step=0.01)

    def on_iteration(self, it, chi, ev, row):
        model, mask, step = self.model, self.model.design_mask, it + 1
        res = ev.results[self.sim.name]
        partial = -energy_sensitivity(model, ev.chi, res.bond_energy)        # dU*/dchi
        t0 = time.perf_counter()
        full, runs = fd_gradient(self.pool, model, self.sim, ev.chi, ev)
        seconds = time.perf_counter() - t0
        e, figures = errors(full, partial, mask)
        self.rows.append({"step": step, "objective": row["objective"],
                          "mean_abs_full": float(np.abs(full[mask]).mean()),
                          "mean_abs_partial": float(np.abs(partial[mask]).mean()),
                          "max_bond_strain": res.info["max_bond_strain"],
                          "runs": runs, "fd_seconds": seconds, **figures})
        if step in SNAPSHOTS:
            fwd, _ = fd_gradient(self.pool, model, self.forward, ev.chi, ev)
            e_fwd, fig_fwd = errors(fwd, partial, mask)
            self.snapshots[step] = {"chi": short(ev.chi), "e_central": short(e),
                                    "e_forward": short(e_fwd), "forward": fig_fwd}
        print(f"  step {step}: J {row['objective']:.6g}, median e {figures['median_e']:.2e}, "
              f"max e {figures['max_e']:.2e}, {runs} runs in {seconds:.1f} s", flush=True)


def partial_run(factor):
    """The optimisation with partial sensitivities, compared at every step."""
    case, model, settings = model_at(factor)
    t0 = time.perf_counter()
    with create_engine("reference") as eng, \
            PerturbationPool("reference", eng.options, model) as pool:
        eng.setup(model)
        compare = Compare(model, pool)
        Optimiser(model, eng, settings, observers=[compare]).run()
    return {"load_kN": factor, "sensitivity": "partial", "steps": compare.rows,
            "snapshots": compare.snapshots, "chi": compare.snapshots[STEPS]["chi"],
            "seconds": time.perf_counter() - t0}


def full_run(factor):
    """The optimisation driven by the full (central-difference) sensitivity."""
    case, model, settings = model_at(factor, "finite_difference")
    t0 = time.perf_counter()
    with create_engine("reference") as eng:
        eng.setup(model)
        result = Optimiser(model, eng, settings).run()
    return {"load_kN": factor, "sensitivity": "full",
            "steps": [{"step": r["iteration"] + 1, "objective": r["objective"]}
                      for r in result.history],
            "chi": short(result.chi), "seconds": time.perf_counter() - t0}


def from_rest(factor, seed=0):
    """Central differences of FROM_REST particles at the uniform design, each perturbed run from
    rest and continued, against the partial sensitivity."""
    case, model, _ = model_at(factor)
    sim, objective = model.simulations[0], objective_of(model.simulations[0])
    chi = model.initial_design()
    picks = np.random.default_rng(seed).choice(np.flatnonzero(model.design_mask), FROM_REST,
                                               replace=False)
    rows = []
    with create_engine("reference", {"warm_start": False}) as eng:
        eng.setup(model)
        base = eng.evaluate(chi).results[sim.name]
        partial = -energy_sensitivity(model, chi, base.bond_energy)
        for i in picks:
            h = 1e-3 * chi[i]
            row = {"particle": int(i) + 1, "partial": float(partial[i])}
            for label, start in (("from_rest", None), ("continued", base.displacement)):
                values, seconds = [], 0.0
                for sign in (1, -1):
                    d = chi.copy()
                    d[i] += sign * h
                    r = eng.simulate(sim.name, d, start)
                    values.append(objective.value(r))
                    seconds += r.info["seconds"]
                row[label] = (values[0] - values[1]) / (2 * h)
                row[label + "_seconds"] = seconds / 2
            rows.append(row)
            print(f"  particle {i + 1}: partial {row['partial']:.6g}, from rest "
                  f"{row['from_rest']:.6g}, continued {row['continued']:.6g}", flush=True)
    return {"load_kN": factor, "max_bond_strain": base.info["max_bond_strain"],
            "particles": rows}


def stage(name, compute):
    path = OUT / f"{name}.json"
    if path.exists():
        return json.loads(path.read_text())
    print(name, flush=True)
    path.write_text(json.dumps(compute()))
    return json.loads(path.read_text())


def pictures(partial, full, model):
    plt = pyplot()
    fig, axes = plt.subplots(len(LOADS), len(SNAPSHOTS), figsize=(12, 8), squeeze=False)
    for row, run in zip(axes, partial):
        for ax, step in zip(row, SNAPSHOTS):
            snap = run["snapshots"][str(step)]
            for key, label in (("e_forward", "forward, delta 0.01"),
                               ("e_central", "central, h 1e-3 chi")):
                e = 100 * np.maximum(snap[key], 1e-12)
                ax.hist(e, bins=np.logspace(-8, 3, 45), alpha=0.6, label=label)
            ax.set_xscale("log")
            ax.set_title(f"{run['load_kN']:g} kN, step {step}", fontsize=9)
            ax.set_xlabel("e_i (%) = |full - partial| / mean |full|", fontsize=8)
            ax.set_ylabel("particles", fontsize=8)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "eq42_histograms.png", dpi=110)
    plt.close(fig)

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.8))
    for run in partial:
        steps = [r["step"] for r in run["steps"]]
        mean = [r["mean_abs_partial"] for r in run["steps"]]
        a1.semilogy(steps, mean, label=f"{run['load_kN']:g} kN partial")
        a1.semilogy(steps, [r["mean_abs_full"] for r in run["steps"]], "k:",
                    label=f"{run['load_kN']:g} kN full" if run is partial[0] else None)
    a1.set_xlabel("optimisation step")
    a1.set_ylabel("mean |dU*/dchi| (J)")
    a1.set_title("Fig. 4.16a: mean sensitivities", fontsize=9)
    a1.legend(fontsize=7)
    p20 = next(r for r in partial if r["load_kN"] == 20.0)
    for run, style, label in ((p20, "-", "partial sensitivity"), (full, "--", "full sensitivity")):
        a2.plot([r["step"] for r in run["steps"]], [r["objective"] for r in run["steps"]],
                style, label=label)
    a2.set_xlabel("optimisation step")
    a2.set_ylabel("complementary work U* (J)")
    a2.set_title("Fig. 4.16b: 20 kN", fontsize=9)
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / "fig416.png", dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(len(LOADS) + 1, 1, figsize=(6, 8))
    for ax, run in zip(axes, partial + [full]):
        draw_design(fig, ax, model, np.asarray(run["chi"]), marks=True)
        ax.set_title(f"{run['load_kN']:g} kN, {run['sensitivity']} sensitivity, step {STEPS}: "
                     f"U* {run['steps'][-1]['objective']:.4g} J", fontsize=9)
        ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(OUT / "designs.png", dpi=80)
    plt.close(fig)


def summary(partial, full, rest):
    """The figures the docs quote."""
    out = {"case": "cases/full_vs_partial.yaml", "steps": STEPS, "loads": []}
    for run in partial:
        snaps = {}
        for step in SNAPSHOTS:
            s = run["snapshots"][str(step)]
            row = next(r for r in run["steps"] if r["step"] == step)
            snaps[str(step)] = {
                "central": {k: row[k] for k in ("mean_e", "median_e", "max_e")},
                "forward": {k: s["forward"][k] for k in ("mean_e", "median_e", "max_e")},
                "max_bond_strain": row["max_bond_strain"]}
        out["loads"].append({
            "load_kN": run["load_kN"], "final_objective": run["steps"][-1]["objective"],
            "largest_median_e_central": max(r["median_e"] for r in run["steps"]),
            "largest_relative_norm_central": max(r["relative_norm"] for r in run["steps"]),
            "mean_abs_partial_first_last": [run["steps"][0]["mean_abs_partial"],
                                            run["steps"][-1]["mean_abs_partial"]],
            "seconds_per_central_gradient": float(np.median([r["fd_seconds"]
                                                             for r in run["steps"]])),
            "snapshots": snaps})
    p20 = next(r for r in partial if r["load_kN"] == 20.0)
    a, b = np.array(p20["chi"]), np.array(full["chi"])
    out["fig_416b"] = {
        "partial_objective": [r["objective"] for r in p20["steps"]],
        "full_objective": [r["objective"] for r in full["steps"]],
        "largest_relative_difference": float(max(
            abs(x["objective"] - y["objective"]) / abs(x["objective"])
            for x, y in zip(p20["steps"], full["steps"]))),
        "final_designs_largest_chi_difference": float(np.abs(a - b).max()),
        "seconds_partial": p20["seconds"], "seconds_full": full["seconds"]}
    tol = 1e-3
    jumps = [r for r in rest["particles"]
             if abs(r["from_rest"] - r["partial"]) > tol * abs(r["partial"])]
    out["from_rest_20kN"] = {
        "particles": len(rest["particles"]), "jumps": len(jumps),
        "max_bond_strain": rest["max_bond_strain"],
        "largest_continued_relative_error": float(max(
            abs(r["continued"] - r["partial"]) / abs(r["partial"]) for r in rest["particles"])),
        "seconds_per_run_from_rest": float(np.mean([r["from_rest_seconds"]
                                                    for r in rest["particles"]])),
        "seconds_per_run_continued": float(np.mean([r["continued_seconds"]
                                                    for r in rest["particles"]])),
        "jump_example": jumps[0] if jumps else None}
    return out


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    partial = [stage(f"partial-{f:g}kN", lambda f=f: partial_run(f)) for f in LOADS]
    full = stage("full-20kN", lambda: full_run(20.0))
    rest = stage("from-rest-20kN", lambda: from_rest(20.0))
    pictures(partial, full, model_at(1.0)[1])
    RESULT.write_text(json.dumps(summary(partial, full, rest), indent=1) + "\n")
    print(f"-> {RESULT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
