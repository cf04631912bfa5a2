"""OC against MMA on the shipped static cases: final objective, the thresholded (0-1) design's
objective, iterations, stop rule and wall time, per engine. Each case runs as shipped (its stop
rules, move limit and iteration cap) with only optimiser.method changed.

    python bench/oc_vs_mma.py [--engines reference,lammps] [--cases NAME,...]
                              [--csv validation/results/oc_vs_mma.csv]

Rows already in the CSV are kept and not run again, so an interrupted sweep continues.
"""
import argparse
import csv
import time
from pathlib import Path

from deto_engines.inputs.case import load_case
from deto_engines.common.errors import DetoError
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import engine_for_case

ROOT = Path(__file__).resolve().parents[1]
CASES = ("beam_60x20", "simply_supported_beam", "penalty_75x25", "l_shape_deto",
         "two_load_cantilever", "pinned_beam", "geometric_nonlinearity", "beam_45x15", "l_shape",
         "three_supports", "settlement", "doubly_fixed_beam")
FIELDS = ("case", "engine", "method", "final_objective", "thresholded_objective", "iterations",
          "stopped_by", "volume_fraction", "seconds", "error")


def run(name, engine, method):
    case = load_case(ROOT / "cases" / f"{name}.yaml", {"optimiser": {"method": method}})
    model = Model.from_case(case)
    row = {"case": name, "engine": engine, "method": method}
    t0 = time.perf_counter()
    try:
        with engine_for_case(case, engine) as eng:
            eng.setup(model)
            res = Optimiser(model, eng, case.optimiser).run()
    except DetoError as e:
        return {**row, "error": str(e).splitlines()[0]}
    t = res.thresholded or {}
    return {**row, "final_objective": f"{res.final_objective:.6g}",
            "thresholded_objective": f"{t['objective']:.6g}" if "objective" in t else "",
            "iterations": res.iterations, "stopped_by": res.stopped_by,
            "volume_fraction": f"{res.history[-1]['volume_fraction']:.6f}",
            "seconds": f"{time.perf_counter() - t0:.1f}", "error": t.get("error", "")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engines", default="reference,lammps")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--csv", default=str(ROOT / "validation/results/oc_vs_mma.csv"))
    args = ap.parse_args()
    path = Path(args.csv)
    path.parent.mkdir(parents=True, exist_ok=True)
    done = list(csv.DictReader(open(path))) if path.is_file() else []
    have = {(r["case"], r["engine"], r["method"]) for r in done}
    with open(path, "a", newline="") as fh:
        writer = csv.DictWriter(fh, FIELDS)
        if not done:
            writer.writeheader()
        for name in args.cases.split(","):
            for engine in args.engines.split(","):
                for method in ("oc", "mma"):
                    if (name, engine, method) in have:
                        continue
                    row = run(name, engine, method)
                    writer.writerow(row)
                    fh.flush()
                    print(" ".join(f"{k}={row.get(k, '')}" for k in FIELDS), flush=True)
    print(markdown(list(csv.DictReader(open(path)))))


def markdown(rows):
    """The docs table: per case and engine, OC beside MMA."""
    lines = ["| case | engine | OC: J / 0-1 J / iterations / s | MMA: J / 0-1 J / iterations / s |",
             "|---|---|---|---|"]
    by = {(r["case"], r["engine"], r["method"]): r for r in rows}
    for case, engine in dict.fromkeys((r["case"], r["engine"]) for r in rows):
        cells = []
        for method in ("oc", "mma"):
            r = by.get((case, engine, method))
            cells.append("not run" if r is None else r["error"][:60] if not r["final_objective"]
                         else f"{r['final_objective']} / {r['thresholded_objective'] or '-'} / "
                              f"{r['iterations']} ({r['stopped_by']}) / {r['seconds']}")
        lines.append(f"| {case} | {engine} | {cells[0]} | {cells[1]} |")
    return "\n".join(lines)


if __name__ == "__main__":
    main()
