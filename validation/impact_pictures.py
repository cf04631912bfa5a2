"""The impact study's designs side by side (thesis Figs. 5.6-5.8): the uniform start and each
final design under the same impact, with the bonds it broke, its fracture energy over time and
its static compliance.

    python validation/impact_pictures.py [STUDY.yaml] [--out docs/img/validation]

(default studies/impact_fracture.yaml). Every design is evaluated on the study's engine in the
base case, so all meet the same impact and the same static load whatever weights they were
optimised with. Writes <name>_designs.png and <name>_fracture_energy.png (name: the study's,
with '_' for '-') and validation/results/<name>.json with the figures.
"""
import argparse
import copy
import json
from pathlib import Path

import numpy as np

from deto_engines import __version__
from deto_engines.inputs.case import parse_case
from deto_engines.common.errors import DetoError
from deto_engines.inputs.model import Model
from deto_engines.outputs.output import draw_design, pyplot
from deto_engines.protocol.registry import engine_for_case
from deto_engines.apps.study import load_study
from deto_engines.common.trust import folder_name


def evaluate_designs(study):
    """{variant: figures} of each variant's final design under the base case's impact and
    static load, with the impact's series and broken bonds for the pictures."""
    data, base_path, base, variants = load_study(study)
    folder = Path(data["output"])
    case = parse_case(copy.deepcopy(base), base_path)
    model = Model.from_case(case)
    rows = {}
    designs = {"uniform start": (model.initial_design(), {})}
    for v in variants:
        run = folder / folder_name(v["label"])
        if (run / "chi.npy").is_file():
            designs[v["label"]] = (np.load(run / "chi.npy"),
                                   json.loads((run / "result.json").read_text()))
    with engine_for_case(case) as eng:
        eng.setup(model)
        for label, (chi, result) in designs.items():
            impact = eng.evaluate(chi, ["impact"]).results["impact"]
            row = {"iterations": result.get("iterations", 0),
                   "stopped_by": result.get("stopped_by"),
                   "fracture_energy_J": float(impact.series["fracture"][-1]),
                   "broken_bonds": int(impact.series["broken"][-1]),
                   "grey_level": result.get("grey_level")}
            try:
                static = eng.evaluate(chi, ["static"]).results["static"]
                row["static_compliance_J"] = static.external_work - static.strain_energy
            except DetoError as e:          # a disconnected design carries no static load
                row["static_error"] = str(e).splitlines()[0]
            rows[label] = (row, chi, impact)
    return data, model, type(eng).availability()[1], rows


def draw(model, rows, out, name):
    plt = pyplot()
    fig, axes = plt.subplots(len(rows), 1, figsize=(6, 1.8 * len(rows)), squeeze=False)
    fig2, ax2 = plt.subplots(figsize=(6, 3.5))
    x = model.positions
    for ax, (label, (row, chi, impact)) in zip(axes[:, 0], rows.items()):
        draw_design(fig, ax, model, chi)
        for i, j in model.bonds[impact.info["broken_bonds"]]:
            ax.plot(*x[[i, j]].T, color="red", lw=1.2)
        ax.set_title(f"{label}: U_frac = {row['fracture_energy_J']:.3g} J, "
                     f"{row['broken_bonds']} broken bonds", fontsize=9)
        s = impact.series
        ax2.plot(s["time"] * 1e3, s["fracture"], label=label)
    ax2.set_xlabel("time (ms)")
    ax2.set_ylabel("fracture energy (J)")
    ax2.legend()
    fig.tight_layout()
    fig2.tight_layout()
    fig.savefig(out / f"{name}_designs.png", dpi=120)
    fig2.savefig(out / f"{name}_fracture_energy.png", dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", nargs="?", default="studies/impact_fracture.yaml")
    ap.add_argument("--out", default="docs/img/validation")
    args = ap.parse_args()
    data, model, version, rows = evaluate_designs(args.study)
    name = data["name"].replace("-", "_")
    start = rows["uniform start"][0]
    for row, _, _ in rows.values():        # C with (alpha, beta) = (0.5, 0.5), as in Fig. 5.6b
        if "static_compliance_J" in row:
            row["equal_weights_objective"] = 0.5 * (
                row["fracture_energy_J"] / start["fracture_energy_J"]
                + row["static_compliance_J"] / start["static_compliance_J"])
    draw(model, rows, Path(args.out), name)
    summary = {"study": data["name"], "study_file": args.study, "deto_version": __version__,
               "engine_version": version, "designs": {k: r for k, (r, _, _) in rows.items()}}
    Path("validation/results", f"{name}.json").write_text(json.dumps(summary, indent=2) + "\n")
    for label, (row, _, _) in rows.items():
        print(label, {k: v for k, v in row.items()})


if __name__ == "__main__":
    main()
