"""Cross-evaluation of a material study's designs (thesis Fig. 4.21, 4.25, 4.29).

    python validation/cross_material.py [STUDY.yaml] [--curve-to F] [--curve-steps N]

(default studies/material_nonlinearity.yaml). Each design of a material study (variants of
interaction.potential, run by any engine) is evaluated on the reference engine under every
variant's material, in that variant's case (its engine options included), at the imposed
displacement of the case: the strain energy U, the secant force 2U/u and, for the linear
material, the stiffness 2U/u^2. "Lin from Weak" = the Weak design under the linear material.

With --curve-to F each pair is also followed along its loading path, in N equal steps
(default 20) up to F times the case's displacement, each step warm-started from the one
before (deto_engines.apps.curve.load_path): the thesis compares designs by such curves' initial
slope, maximum actuator force and U at the final displacement. Written beside the study:
cross_material.json / .md, and with curves cross_material_curves.csv / .png.
"""
import argparse
import copy
import json
from collections import Counter
from pathlib import Path

import numpy as np

from deto_engines.inputs.case import parse_case
from deto_engines.apps.curve import load_path
from deto_engines.common.errors import DetoError
from deto_engines.inputs.model import Model
from deto_engines.outputs.output import pyplot, write_rows
from deto_engines.protocol.registry import engine_for_case
from deto_engines.apps.study import load_study, set_key
from deto_engines.common.trust import folder_name

MATERIALS = {"harmonic": "Lin", "weak": "Weak", "weak-t": "Weak-T", "weak-c": "Weak-C"}


def material_cases(study):
    """({material name: (case data of its first variant, base path)}, {design name: chi or
    None}), in study order. A design is named by its material, or by its variant's label
    where several variants share a material (e.g. two optimisers)."""
    data, base_path, base, variants = load_study(study)
    folder = Path(data["output"])
    runs = []
    for v in variants:
        case_data = copy.deepcopy(base)
        for key, value in v["set"].items():
            set_key(case_data, key, value, study)
        path = folder / folder_name(v["label"]) / "chi.npy"
        runs.append((MATERIALS[case_data["interaction"]["potential"]], v["label"], case_data,
                     np.load(path) if path.is_file() else None))
    count = Counter(material for material, *_ in runs)
    materials, designs = {}, {}
    for material, label, case_data, chi in runs:
        materials.setdefault(material, (case_data, base_path))
        designs[material if count[material] == 1 else label] = chi
    return folder, materials, designs


def cross_evaluate(case_data, base_path, chi, curve_to=None, curve_steps=20):
    """One design under one material: {strain_energy_J, secant_force_N, stiffness_N_per_m}
    at the case's displacement, and with curve_to the load path's figures and rows."""
    case = parse_case(case_data, base_path)
    model = Model.from_case(case)
    sim = model.simulations[0]
    u = float(np.abs(sim.displacement).max())
    with engine_for_case(case, "reference") as eng:
        eng.setup(model)
        U = eng.evaluate(chi).results[sim.name].strain_energy
    row = {"strain_energy_J": U, "secant_force_N": 2 * U / u, "stiffness_N_per_m": 2 * U / u ** 2}
    if curve_to:
        try:
            with engine_for_case(case, "reference", {"warm_start": True}) as eng:
                eng.setup(model)                  # each step starts from the one before
                c = load_path(eng, model, sim.name, chi, curve_steps, curve_to)
        except DetoError as e:
            row["curve"] = {"error": str(e).splitlines()[0]}
            return row
        row["curve"] = {"to_displacement_m": curve_to * u, "stiffness_N_per_m": c["stiffness"],
                        "max_force_N": c["max_force"], "final_strain_energy_J": c["strain_energy"],
                        "rows": [{"displacement_m": r["drive"], "force_N": r["response"],
                                  "strain_energy_J": r["strain_energy"]} for r in c["rows"]]}
    return row


def summarise(table):
    """The thesis's two headline losses, where the Lin and Weak rows are there."""
    needed = ("Lin from Lin", "Lin from Weak", "Weak from Weak", "Weak from Lin")
    if not all(k in table and "error" not in table[k] for k in needed):
        return {}
    lin, lin_w = table["Lin from Lin"], table["Lin from Weak"]
    weak, weak_l = table["Weak from Weak"], table["Weak from Lin"]
    s = {"lin_from_weak_stiffness_loss":
         1 - lin_w["stiffness_N_per_m"] / lin["stiffness_N_per_m"],
         "weak_from_lin_strain_energy_loss":
         1 - weak_l["strain_energy_J"] / weak["strain_energy_J"]}
    if all("rows" in table[k].get("curve", {}) for k in needed):
        s["lin_from_weak_initial_slope_loss"] = (
            1 - lin_w["curve"]["stiffness_N_per_m"] / lin["curve"]["stiffness_N_per_m"])
        s["weak_from_lin_max_force_loss"] = (
            1 - weak_l["curve"]["max_force_N"] / weak["curve"]["max_force_N"])
    return s


def draw_curves(path, table, materials):
    """One panel per material: every design's force against displacement under it."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(materials), figsize=(4 * len(materials), 3.4),
                             squeeze=False)
    for ax, material in zip(axes[0], materials):
        for key, row in table.items():
            if key.startswith(f"{material} from ") and "rows" in row.get("curve", {}):
                pts = row["curve"]["rows"]
                ax.plot([1e3 * p["displacement_m"] for p in pts],
                        [1e-3 * p["force_N"] for p in pts], ".-", ms=3,
                        label=key.split(" from ")[1] + " design")
        ax.set(title=f"under {material}", xlabel="imposed displacement (mm)",
               ylabel="actuator force (kN)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", nargs="?", default="studies/material_nonlinearity.yaml")
    ap.add_argument("--curve-to", type=float, help="follow each pair's loading path to this "
                    "multiple of the case's displacement")
    ap.add_argument("--curve-steps", type=int, default=20)
    args = ap.parse_args(argv)
    folder, materials, designs = material_cases(args.study)
    table = {}
    for design, chi in designs.items():
        if chi is None:
            continue
        for material, (case_data, base_path) in materials.items():
            key = f"{material} from {design}"
            try:
                table[key] = cross_evaluate(case_data, base_path, chi, args.curve_to,
                                            args.curve_steps)
            except DetoError as e:            # e.g. no equilibrium the solver can reach
                table[key] = {"error": str(e).splitlines()[0]}
            print(key, {k: v for k, v in table[key].items() if k != "curve"}, flush=True)
    lines = ["| material from design | U (J) | 2U/u (N) | 2U/u^2 (kN/mm) | initial slope "
             "(kN/mm) | max force (N) | U at the curve's end (J) |",
             "|---|---|---|---|---|---|---|"]
    for k, v in table.items():
        if "error" in v:
            lines.append(f"| {k} | {v['error']} | | | | | |")
            continue
        c = v.get("curve", {})
        curve = (f"{c['stiffness_N_per_m'] * 1e-6:.4g} | {c['max_force_N']:.5g} | "
                 f"{c['final_strain_energy_J']:.5g}" if "rows" in c else
                 f"{c.get('error', '')} | | ")
        lines.append(f"| {k} | {v['strain_energy_J']:.5g} | {v['secant_force_N']:.5g} | "
                     f"{v['stiffness_N_per_m'] * 1e-6:.4g} | {curve} |")
    summary = summarise(table)
    if summary:
        table["summary"] = summary
        lines += ["", f"Lin-from-Weak stiffness loss: "
                  f"{100 * summary['lin_from_weak_stiffness_loss']:.1f} %",
                  f"Weak-from-Lin strain-energy loss: "
                  f"{100 * summary['weak_from_lin_strain_energy_loss']:.1f} %"]
        if "weak_from_lin_max_force_loss" in summary:
            lines += [f"Lin-from-Weak initial-slope loss: "
                      f"{100 * summary['lin_from_weak_initial_slope_loss']:.1f} %; Weak-from-Lin "
                      f"maximum-force loss: {100 * summary['weak_from_lin_max_force_loss']:.1f} %"]
    if args.curve_to:
        write_rows(folder / "cross_material_curves.csv",
                   [{"pair": k, **p} for k, v in table.items()
                    for p in v.get("curve", {}).get("rows", [])])
        draw_curves(folder / "cross_material_curves.png", table, list(materials))
    (folder / "cross_material.json").write_text(json.dumps(table, indent=2))
    (folder / "cross_material.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
