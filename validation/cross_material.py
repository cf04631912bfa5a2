"""Cross-evaluation of the material-nonlinearity designs (thesis Fig. 4.21).

    python validation/cross_material.py [STUDY.yaml]   (default studies/material_nonlinearity.yaml)

Each design of a material study (variants of interaction.potential on cases/three_supports.yaml,
run by any engine) is evaluated on the reference engine under the other materials at the
same imposed displacement. Reported: the strain energy U and the plate force F = 2U/u (secant)
and, for the linear material, the stiffness 2U/u^2. "Lin from Weak" = the Weak design under the
linear material, "Weak from Lin" = the linear design under the Weak material.
"""
import copy
import json
import sys
from pathlib import Path

import numpy as np

from deto_engines.case import parse_case
from deto_engines.errors import DetoError
from deto_engines.model import Model
from deto_engines.registry import create_engine
from deto_engines.study import _slug, load_study

MATERIALS = {"harmonic": "Lin", "weak": "Weak", "weak-t": "Weak-T", "weak-c": "Weak-C"}


def evaluate(base, potential, chi):
    data = copy.deepcopy(base)
    data["interaction"]["potential"] = potential
    model = Model.from_case(parse_case(data))
    with create_engine("reference") as eng:
        eng.setup(model)
        res = eng.evaluate(chi).results[model.simulations[0].name]
    u = float(np.abs(model.simulations[0].displacement).max())
    return res.strain_energy, u


def main(study="studies/material_nonlinearity.yaml"):
    data, _, base, variants = load_study(study)
    folder = Path(data["output"])
    designs = {}
    for v in variants:
        potential = v["set"].get("interaction.potential", base["interaction"]["potential"])
        path = folder / _slug(v["label"]) / "chi.npy"
        if path.is_file():
            designs[potential] = np.load(path)
    table = {}
    for design, chi in designs.items():
        for material in MATERIALS:
            key = f"{MATERIALS[material]} from {MATERIALS[design]}"
            try:
                U, u = evaluate(base, material, chi)
            except DetoError as e:            # e.g. no equilibrium the solver can reach
                table[key] = {"error": str(e).splitlines()[0]}
                continue
            table[key] = {"strain_energy_J": U, "secant_force_N": 2 * U / u,
                          "stiffness_N_per_m": 2 * U / u ** 2}
    lines = ["| material from design | U (J) | 2U/u (N) | 2U/u^2 (kN/mm) |", "|---|---|---|---|"]
    for k, v in table.items():
        if "error" in v:
            lines.append(f"| {k} | {v['error']} | | |")
            continue
        lines.append(f"| {k} | {v['strain_energy_J']:.5g} | {v['secant_force_N']:.5g} | "
                     f"{v['stiffness_N_per_m'] * 1e-6:.4g} |")
    needed = ("Lin from Lin", "Lin from Weak", "Weak from Weak", "Weak from Lin")
    if all(k in table and "error" not in table[k] for k in needed):
        lin, lin_w = table["Lin from Lin"], table["Lin from Weak"]
        weak, weak_l = table["Weak from Weak"], table["Weak from Lin"]
        summary = {"lin_from_weak_stiffness_loss": 1 - lin_w["stiffness_N_per_m"] / lin["stiffness_N_per_m"],
                   "weak_from_lin_strain_energy_loss": 1 - weak_l["strain_energy_J"] / weak["strain_energy_J"]}
        table["summary"] = summary
        lines += ["", f"Lin-from-Weak stiffness loss: {100 * summary['lin_from_weak_stiffness_loss']:.1f} %"
                  " (thesis 11 %)",
                  f"Weak-from-Lin strain-energy loss: {100 * summary['weak_from_lin_strain_energy_loss']:.1f} %"
                  " (thesis: force 22 %, strain energy 10 %)"]
    (folder / "cross_material.json").write_text(json.dumps(table, indent=2))
    (folder / "cross_material.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main(*sys.argv[1:])
