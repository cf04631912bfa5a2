"""The one-screen summary at the top of docs/validation.md, and the page's other generated
tables, made from committed result files.

    python validation/summary_table.py          # rewrites the tables in docs/validation.md

Summary rows: the thesis item, what the thesis states (quoted, not computed), this project's
value read from its result file (validation/results/ or a committed study folder), and the
verdict, decided from the same numbers where it can be. Each other table stands between
`<!-- table NAME: validation/summary_table.py -->` and `<!-- end of table NAME -->`, NAME a
key of TABLES. tests/test_docs.py checks that the page holds exactly these tables, so every
number in them has a committed source.
"""
import csv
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
    u = _load("mesh_unfiltered.json")["rows"]
    yield ("unfiltered meshes (Fig. 4.9)", "topology changes with the mesh; no checkerboard",
           " / ".join(f"{r['final_objective']:.4g}" for r in u) + " J; "
           f"{sum(r['isolated_solid_particles'] for r in u)} isolated solid particles",
           "no checkerboard" if all(r["isolated_solid_particles"] == 0 for r in u)
           else "isolated particles")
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


def _sensitivities():
    s = _load("full_vs_partial.json")
    worst = max(x["largest_median_e_central"] for x in s["loads"])
    fwd = max(x["snapshots"][str(s["steps"])]["forward"]["median_e"] for x in s["loads"])
    yield ("full vs partial sensitivities, 0.2 / 2 / 20 kN (Eq. 4.2, Figs. 4.12-4.14)",
           "median e 0.001-0.1 %", f"median e at most {_percent(worst)} (central differences); "
           f"{_percent(fwd)} with the thesis's forward delta 0.01", "reproduced, closer")
    b = s["fig_416b"]
    yield ("optimisation with full sensitivities, 20 kN (Fig. 4.16b)", "quantitatively very similar",
           f"U* within {b['largest_relative_difference']:.1e} over {s['steps']} steps",
           "reproduced" if b["largest_relative_difference"] < 1e-3 else "differs")


def _chapter5():
    t = _load("run-two-load-cantilever.json")
    yield ("two-load cantilever (Fig. 5.4)", "a symmetric design",
           f"{t['final_objective']:.4g} J, {t['iterations']} it.", "symmetric (a test checks it)")
    s = _load("single_load_cantilevers.json")["loads"]
    big = max(s, key=lambda x: x["load_N"])
    small = min(s, key=lambda x: x["load_N"])
    yield ("  single loads (Fig. 5.4a, b)", "asymmetric designs (geometric nonlinearity)",
           f"asymmetry {small['runs']['up']['asymmetry']:.3f} at {small['load_N']:g} N, "
           f"{big['runs']['up']['asymmetry']:.3f} at {big['load_N']:g} N; up and down mirror "
           f"images" + (" exactly" if max(x["up_to_mirrored_down"] for x in s) == 0 else
                        f" to {max(x['up_to_mirrored_down'] for x in s):.0e}"),
           "reproduced" if big["runs"]["up"]["asymmetry"] > 2 * small["runs"]["up"]["asymmetry"]
           else "not reproduced")
    for name, size in (("impact_fracture.json", "15 x 5"), ("impact_fracture_45x15.json", "45 x 15")):
        d = _load(name)["designs"]
        comb, comp = d["combined"]["fracture_energy_J"], d["compliance-only"]["fracture_energy_J"]
        yield (f"impact fracture {size} (Fig. 5.6-5.8)", "the combined design takes less fracture "
               "energy than the compliance-only one", f"{comb:.3g} against {comp:.3g} J",
               "reproduced" if comb < comp else "not reproduced")
    rows = {r["variant"]: r for r in _load("validation/chi-levels/summary.json")["rows"]}
    cont, lev = rows["continuous"]["final_objective"], rows["levels-20-lammps"]["final_objective"]
    yield ("20 chi levels on LAMMPS against continuous chi (Fig. 5.1)", "the same topology and "
           "final CE", f"{lev:.4g} against {cont:.4g} J ({100 * (lev / cont - 1):+.1f} %)",
           "reproduced" if abs(lev / cont - 1) < 0.02 else "differs")
    c = _load("cantilever_3d.json")
    yield ("3D cantilever (Fig. 5.3, Appendix A)", "~82,000 particles; ~5 h on 8 processors",
           f"{c['runs'][0]['final_objective']:.6f} J, "
           f"{c['wall_seconds_with_coarse'] / 60:.0f} min on 2 cores (both stages)", "-")


def table():
    """The summary table's markdown."""
    rows = [*_beams(), *_chapter4_studies(), *_nonlinear_materials(), *_sensitivities(),
            *_chapter5()]
    lines = ["| thesis item | thesis | this project | verdict |", "|---|---|---|---|"]
    return "\n".join(lines + [f"| {' | '.join(r)} |" for r in rows])


def _percent(x):
    return f"{100 * x:.2g} %"


def eq42_table():
    """Eq. 4.2's figures per load and step (validation/full_vs_partial.py)."""
    s = _load("full_vs_partial.json")
    lines = ["| load | step | largest bond strain | central (h = 1e-3 chi): mean / median / max e "
             "| forward (delta = 0.01): mean / median / max e |", "|---|---|---|---|---|"]
    for load in s["loads"]:
        for step, snap in load["snapshots"].items():
            c, f = snap["central"], snap["forward"]
            lines.append(f"| {load['load_kN']:g} kN | {step} | {_percent(snap['max_bond_strain'])} "
                         f"| {' / '.join(_percent(c[k]) for k in ('mean_e', 'median_e', 'max_e'))} "
                         f"| {' / '.join(_percent(f[k]) for k in ('mean_e', 'median_e', 'max_e'))} |")
    return "\n".join(lines)


def eq42_findings():
    """The Fig. 4.16b and from-rest findings (validation/full_vs_partial.py)."""
    s = _load("full_vs_partial.json")
    b, r = s["fig_416b"], s["from_rest_20kN"]
    x = r["jump_example"]
    lines = [
        f"- **Fig. 4.16b**: at 20 kN the optimisation driven by the full sensitivity (central "
        f"differences at every step) follows the partial one: U* within "
        f"{b['largest_relative_difference']:.1e} (relative) over the {s['steps']} steps, final "
        f"designs within {b['final_designs_largest_chi_difference']:.1e} in chi.",
        f"- **The loading path from rest jumps at 20 kN.** At the uniform design (bond strains "
        f"up to {100 * r['max_bond_strain']:.0f} %), {r['jumps']} of {r['particles']} "
        f"particles' central differences with every perturbed run solved from rest (the "
        f"defined response of each perturbed design) measure a jump to another equilibrium, "
        f"not a slope" + (f" (particle {x['particle']}: {x['from_rest']:.4g} against the exact "
                          f"{x['partial']:.4g})" if x else "") +
        f"; continued from the design's equilibrium they match the partial sensitivity to "
        f"{r['largest_continued_relative_error']:.0e}, at {r['seconds_per_run_continued']:.3f} s "
        f"per run against {r['seconds_per_run_from_rest']:.1f} s from rest. So every static "
        f"finite difference (`deto run`, `deto sensitivity-check`) continues the design's "
        f"equilibrium."]
    return "\n".join(lines)


def fig54_table():
    """The single- and two-load cantilevers (validation/single_load_cantilevers.py)."""
    s = _load("single_load_cantilevers.json")
    lines = ["| load | largest bond strain | up alone: C / asymmetry | down alone: C / asymmetry "
             "| up + down: C / asymmetry | up design against the mirrored down design |",
             "|---|---|---|---|---|---|"]
    for load in s["loads"]:
        r = load["runs"]
        cells = [f"{r[k]['objective']:.4g} J / {r[k]['asymmetry']:.3f}" for k in ("up", "down", "both")]
        lines.append(f"| {load['load_N']:g} N | {_percent(max(x['max_bond_strain'] for x in r.values()))} "
                     f"| {' | '.join(cells)} | {load['up_to_mirrored_down']:.1e} |")
    return "\n".join(lines)


def fig51_table():
    """Continuous chi against 20 levels (studies/chi_levels.yaml, run into
    validation/chi-levels)."""
    rows = _load("validation/chi-levels/summary.json")["rows"]
    lines = ["| variant | engine | iterations (stopped by) | first J | final J | 0-1 design J |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        result = _load(f"validation/chi-levels/{r['variant']}/result.json")
        first = _history_first(f"validation/chi-levels/{r['variant']}/history.csv")
        lines.append(f"| {r['variant']} | {r['engine']} | {r['iterations']} ({r['stopped_by']}) "
                     f"| {first:.5g} J | {r['final_objective']:.5g} J "
                     f"| {result['thresholded']['objective']:.5g} J |")
    return "\n".join(lines)


def _history_first(name):
    """The first objective of a run's history.csv."""
    line = (ROOT / name).read_text().splitlines()[1]
    return float(line.split(",")[1])


def fig49_table():
    """The lattices with and without the filter (validation/mesh_unfiltered.py)."""
    rows = _load("mesh_unfiltered.json")["rows"]
    lines = ["| lattice | particles | J, filtered (r_min 1.5 mm) | J, no filter | iterations "
             "(stopped by) | 0-1 design J, no filter | isolated solid particles | solid-void "
             "share of solid bonds |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['variant']} | {r['particles']:,} | {r['filtered_final_objective']:.4g} J "
                     f"| {r['final_objective']:.4g} J | {r['iterations']} ({r['stopped_by']}) "
                     f"| {r['thresholded_objective']:.4g} J | {r['isolated_solid_particles']} "
                     f"| {_percent(r['solid_void_bond_share'])} |")
    return "\n".join(lines)


NATIVE = {"lammps": "FIRE", "yade": "relaxation", "liggghts": "CG"}


def _static_solver_rows():
    with open(RESULTS / "static_solvers.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _count(x):
    x = float(x)
    return f"{x / 1000:.2g}k" if x >= 1000 else f"{x:.0f}"


def _failure(text):
    """A failure message without its engine and case prefix and its figures."""
    return text.split("': ", 1)[-1].split(" at relative")[0]


def _solver_cell(r):
    done = f"{r['converged']}/{r['designs']}"
    if r["solver"] == "newton":
        head = done
    else:
        head = f"{NATIVE[r['engine']]} {done}"
    cost = "" if r["cost_min"] in ("", "nan") else \
        ", " + " / ".join(_count(r[k]) for k in ("cost_min", "cost_median", "cost_max"))
    failure = f" (first failure: {_failure(r['failure'])})" if r["failure"] else ""
    return f"{head}{cost}, {float(r['seconds_median']):.2g} s{failure}"


def static_solvers_table():
    """Newton against the engines' own minimisers over optimisation designs
    (bench/static_solvers.py --csv validation/results/static_solvers.csv)."""
    rows = _static_solver_rows()
    lines = ["| case (particles) | engine | Newton: converged, force evaluations min / median / "
             "max, median time | own minimiser: converged, cost, median time |",
             "|---|---|---|---|"]
    cases = list(dict.fromkeys(r["case"] for r in rows))
    for case in cases:
        for i, engine in enumerate(dict.fromkeys(r["engine"] for r in rows if r["case"] == case)):
            cell = {r["solver"]: _solver_cell(r) for r in rows
                    if r["case"] == case and r["engine"] == engine}
            n = next(r["n"] for r in rows if r["case"] == case)
            lines.append(f"| {f'{case} ({n})' if i == 0 else ''} | {engine} "
                         f"| {cell.get('newton', '-')} | {cell.get('native', '-')} |")
    total = {}
    for r in rows:
        key = "Newton" if r["solver"] == "newton" else NATIVE[r["engine"]]
        k = (key, r["engine"])
        done, of = total.get(k, (0, 0))
        total[k] = (done + int(r["converged"]), of + int(r["designs"]))
    lines += ["", "Converged in all: " + "; ".join(f"{solver} on {engine} {d}/{n}"
                                                   for (solver, engine), (d, n) in total.items())
              + "."]
    return "\n".join(lines)


def fd_engines():
    """Central differences against the direct sensitivity on every engine
    (validation/fd_steps.py)."""
    e = _load("fd_steps.json")["engines_12x4_central_1e-3"]
    return ("Central differences (`python validation/fd_steps.py`; h = 1e-3, 12 x 4 beam, 1 N) "
            "against the direct sensitivity, relative difference in norm: "
            + ", ".join(f"{name} {x:.1e}" for name, x in e.items()) + " (the 1e-3 target).")


def fd_steps_table():
    """Schemes and steps on the held-out cantilever (validation/fd_steps.py)."""
    rows = _load("fd_steps.json")["cantilever_14x5_steps"]
    lines = ["| scheme | step | error in norm | largest error per particle | runs |",
             "|---|---|---|---|---|"]
    for r in rows:
        default = r["scheme"] == "central" and r["step"] == "1e-3 chi"
        cells = [r["scheme"] + (" (the default for static)" if default else ""), str(r["step"]),
                 f"{r['norm_error']:.1e}", f"{r['largest_error']:.1e}"]
        if default:
            cells = [f"**{c}**" for c in cells]
        lines.append(f"| {' | '.join(cells)} | {r['runs']} |")
    return "\n".join(lines)


def _bench_output(name):
    """A bench's printed table, as committed (validation/results/NAME), in a code block."""
    lines = [x for x in (RESULTS / name).read_text().splitlines() if not x.startswith("(case)")]
    return "\n".join(["```", *lines, "```"])


def held_out_table():
    """The held-out comparisons (validation/held_out.py)."""
    return "\n".join(_load("held_out.json")["rows"])


TABLES = {"iteration_time": lambda: _bench_output("iteration_time.txt"),
          "fd_engines": fd_engines, "fd_steps": fd_steps_table,
          "static_solvers": static_solvers_table, "held_out": held_out_table, "eq42": eq42_table, "eq42_findings": eq42_findings, "fig54": fig54_table,
          "fig51": fig51_table, "fig49": fig49_table}


def begin(name):
    return f"<!-- table {name}: validation/summary_table.py -->"


def end(name):
    return f"<!-- end of table {name} -->"


def _replace(text, first, last, body):
    head, rest = text.split(first)
    _, tail = rest.split(last)
    return f"{head}{first}\n{body}\n{last}{tail}"


def main():
    text = _replace(PAGE.read_text(), BEGIN, END, table())
    for name, make in TABLES.items():
        text = _replace(text, begin(name), end(name), make())
    PAGE.write_text(text)
    print(f"-> {PAGE}")


if __name__ == "__main__":
    main()
