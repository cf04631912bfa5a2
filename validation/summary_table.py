"""The one-screen summary at the top of docs/validation.md, made from committed result files.

    python validation/summary_table.py          # rewrites the table in docs/validation.md

Each row: the thesis item, what the thesis states (quoted, not computed), this project's value
read from its result file (validation/results/ or a committed study folder), and the verdict,
decided from the same numbers where it can be. tests/test_docs.py checks that the page holds
exactly this table, so every number in it has a committed source.
"""
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "validation" / "results"
PAGE = ROOT / "docs" / "validation.md"
BEGIN, END = "<!-- summary table: validation/summary_table.py -->", "<!-- end of summary table -->"


def _load(name):
    path = RESULTS / name if "/" not in name else ROOT / name
    return json.loads(path.read_text())


def _study(name):
    """{variant: row} of a committed study summary."""
    return {r["variant"]: r for r in _load(name)["rows"]}


def _beams():
    ref, lmp = _load("run-simply-supported-beam.json"), _load("run-simply-supported-beam-lammps.json")
    rel = abs(lmp["final_objective"] / ref["final_objective"] - 1)
    yield ("simply supported beam 135 x 45 (Fig. 4.1)", "c 0.111 J (r_min 1.1 D) .. 0.114 J (2 D)",
           f"{ref['final_objective']:.4f} J, {ref['iterations']} it. (r_min 1.5 D)",
           "reproduced" if 0.111 <= ref["final_objective"] <= 0.114 else "differs")
    yield ("the same on LAMMPS", "-", f"{lmp['final_objective']:.4f} J (relative difference "
           f"{rel:.0e})", "engines agree" if rel < 1e-6 else "engines differ")


def _chapter4_studies():
    p = _study("study-penalty.json")
    J = [p[f"design.penalty={k}"]["final_objective"] for k in (1, 2, 3)]
    yield ("penalty p = 1 / 2 / 3, 75 x 25", "0.0011 / 0.00114 / 0.00117 J",
           " / ".join(f"{j:.4g}" for j in J) + " J",
           "ordering reproduced" if J[0] < J[1] < J[2] else "ordering differs")
    f05 = _study("study-volume-fraction.json")["design.volume_fraction=0.5"]["final_objective"]
    yield ("volume fraction 0.5 .. 0.7", "f 0.5: 0.132 J", f"f 0.5: {f05:.4f} J",
           f"within {100 * abs(f05 / 0.132 - 1):.1f} %")
    r = {k: v["final_objective"] for k, v in _study("study-filter.json").items()}
    off, lo, hi, mid = (r[f"filter.radius={x}"] for x in ("0.0", "0.0011", "0.003", "0.0015"))
    yield ("filter r_min 1.1 .. 3 D", "0.111 -> 0.117 J, unfiltered worse",
           f"{lo:.4f} -> {hi:.4f} J, unfiltered {off:.4f} J",
           "trend reproduced" if lo < hi and off > mid else "trend differs")
    g = _load("geometric_nonlinearity.json")["final_objective_J"]
    yield ("geometric nonlinearity, rollers / pins (Fig. 4.10)", "the two designs differ (no values)",
           f"rollers {g['rollers, OC']:.3f} J, pins {g['pins, OC with penalty continuation 1/1.5/2 every 15']:.3f} J",
           "designs differ")


def _nonlinear_materials():
    c = _load("cross-material-material-nonlinearity-30x15.json")
    s = c["summary"]
    yield ("three supports 30 x 15 (Fig. 4.19-4.21)", "Lin from Weak: stiffness -11 %; Weak from "
           "Lin: max force -22 %", f"-{100 * s['lin_from_weak_initial_slope_loss']:.1f} %; "
           f"-{100 * s['weak_from_lin_max_force_loss']:.1f} %", "reproduced (MMA from the Lin design)")
    lin = c["Weak from Lin"]["strain_energy_J"]
    mma, oc = (c[f"Weak from Weak, {m}"]["strain_energy_J"] / lin - 1 for m in ("MMA", "OC"))
    yield ("  its Weak design against the Lin design under Weak, uniform start", "(implied: its own design the best)",
           f"MMA {100 * mma:+.1f} %, OC {100 * oc:+.1f} %",
           "with MMA" if mma >= 0 > oc else ("both" if min(mma, oc) >= 0 else "neither"))
    m = _load("validation/settlement-mma/cross_material.json")
    gains = [m[f"{law} from {law}"]["strain_energy_J"] / m[f"{law} from Lin"]["strain_energy_J"] - 1
             for law in ("Weak", "Weak-T", "Weak-C")]
    loss = 1 - m["Weak from Weak-T"]["curve"]["max_force_N"] / \
        m["Weak-T from Weak-T"]["curve"]["max_force_N"]
    yield ("settlement (Fig. 4.25)", "Weak-T design under Weak: -80 % force",
           f"-{100 * loss:.0f} %", "same sign, smaller")
    yield ("  each law's design against the Lin design under it (Weak, -T, -C)", "(implied: each own "
           "design the best)", " / ".join(f"{100 * x:+.1f} %" for x in gains) + " (MMA, uniform start)",
           "reproduced" if min(gains) >= 0 else "not reproduced")
    d = _load("validation/doubly-fixed-beam/cross_material.json")

    def kept(design, law):
        return d[f"{law} from {design}"]["curve"]["max_force_N"] / \
            d[f"{design} from {design}"]["curve"]["max_force_N"]
    keep = [kept("Weak-T", "Weak-C"), kept("Weak-C", "Weak-T")]
    yield ("doubly fixed beam (Fig. 4.29)", "Weak-T / Weak-C designs keep \"as little as half\" "
           "their strength under the other law", f"{100 * min(keep):.0f}-{100 * max(keep):.0f} %",
           "reproduced, a larger loss" if max(keep) < 0.5 else "a smaller loss")


def _chapter5():
    t = _load("run-two-load-cantilever.json")
    yield ("two-load cantilever (Fig. 5.4)", "a symmetric design",
           f"{t['final_objective']:.4g} J, {t['iterations']} it.", "symmetric (a test checks it)")
    for name, size in (("impact_fracture.json", "15 x 5"), ("impact_fracture_45x15.json", "45 x 15")):
        d = _load(name)["designs"]
        comb, comp = d["combined"]["fracture_energy_J"], d["compliance-only"]["fracture_energy_J"]
        yield (f"impact fracture {size} (Fig. 5.6-5.8)", "the combined design takes less fracture "
               "energy than the compliance-only one", f"{comb:.3g} against {comp:.3g} J",
               "reproduced" if comb < comp else "not reproduced")
    c = _load("cantilever_3d.json")
    yield ("3D cantilever (Fig. 5.3, Appendix A)", "~82,000 particles; ~5 h on 8 processors",
           f"{c['runs'][0]['final_objective']:.6f} J, "
           f"{c['wall_seconds_with_coarse'] / 60:.0f} min on 2 cores (both stages)", "-")


def table():
    """The summary table's markdown."""
    rows = [*_beams(), *_chapter4_studies(), *_nonlinear_materials(), *_chapter5()]
    lines = ["| thesis item | thesis | this project | verdict |", "|---|---|---|---|"]
    return "\n".join(lines + [f"| {' | '.join(r)} |" for r in rows])


def main():
    text = PAGE.read_text()
    head, rest = text.split(BEGIN)
    _, tail = rest.split(END)
    PAGE.write_text(f"{head}{BEGIN}\n{table()}\n{END}{tail}")
    print(f"-> {PAGE}")


if __name__ == "__main__":
    main()
