"""Static solvers of the DEM engines over many optimisation designs: the share that converges and
the distribution of their cost, Newton corrections of the engine's forces (the default) against
each engine's own minimiser (LAMMPS FIRE, YADE damped relaxation, LIGGGHTS CG).

    python bench/static_solvers.py [--engines lammps,yade,liggghts] [--iterations 20]
                                   [--every 4] [--solvers newton,native] [--csv FILE]

The designs are the iterates of a reference-engine OC run on each case (every `every`-th),
replayed in order on one engine instance per case, as an optimisation would send them (warm
starts included). A design converges when the engine returns a result whose objective is within
1e-4 of the reference engine's. Cases: heterogeneous OC designs with chi_min 1e-3, p 2 and 3,
continuous chi and levels, 2D and 3D, particle files, plain units 1e3 D from the origin at a
1e-6 D tip load.
"""
import argparse
import copy
import csv
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from deto_engines.inputs.case import load_case, parse_case
from deto_engines.common.errors import DetoError
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import combine
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import create_engine
from deto_engines.testing import trajectory_case

ROOT = Path(__file__).resolve().parents[1]
NATIVE = {"lammps": ({"static_solver": "minimize"}, "iterations"),
          "yade": ({"static_solver": "relaxation", "wall_seconds": 60.0}, "steps"),
          "liggghts": ({"static_solver": "minimize", "timeout": 120.0}, "minimize_runs")}


def cases(folder):
    beam = ROOT / "cases/beam_60x20.yaml"
    return {"beam-60x20-p2": load_case(beam),
            "beam-75x25-p3": load_case(ROOT / "cases/penalty_75x25.yaml",
                                       {"design": {"penalty": 3}}),
            "l-shape-deto (levels, file)": load_case(ROOT / "cases/l_shape_deto.yaml"),
            "far-2d-tip-1e-6D (file)": parse_case(trajectory_case(folder, "2d-file-far", 1e-6,
                                                                  "continuous")),
            "block-3d-tip-1e-3D": parse_case(trajectory_case(folder, "3d", 1e-3, "continuous"))}


def designs(case, iterations, every):
    model = Model.from_case(case)

    class Keep:
        chi = []

        def on_iteration(self, it, chi, evaluation, row):
            if it % every == 0:
                self.chi.append(chi.copy())
    keep = Keep()
    with create_engine("reference") as ref:
        ref.setup(model)
        try:
            Optimiser(model, ref, case.optimiser, observers=[keep]).run(iterations)
        except DetoError as e:          # keep the designs up to where the reference failed
            print(f"{case.name}: the reference run stopped: {str(e).splitlines()[0]}")
        J = [combine(model, ref.evaluate(c))[0] for c in keep.chi]
    return model, keep.chi, J


def replay(engine, options, cost_key, model, chis, J_ref):
    rows = []
    with create_engine(engine, copy.deepcopy(options)) as eng:
        eng.setup(model)
        for chi, J0 in zip(chis, J_ref):
            t0 = time.perf_counter()
            try:
                ev = eng.evaluate(chi)
                J = combine(model, ev)[0]
                info = next(iter(ev.results.values())).info
                ok = abs(J - J0) <= 1e-4 * abs(J0)
                cost, why = info.get(cost_key, np.nan), "" if ok else f"J off by {abs(J/J0-1):.1e}"
            except DetoError as e:
                ok, cost, why = False, np.nan, str(e).splitlines()[0]
            rows.append((ok, cost, time.perf_counter() - t0, why))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engines", default="lammps,yade,liggghts")
    ap.add_argument("--solvers", default="newton,native")
    ap.add_argument("--iterations", type=int, default=20)
    ap.add_argument("--every", type=int, default=4)
    ap.add_argument("--csv", default=None)
    args = ap.parse_args(argv)
    out = []
    with tempfile.TemporaryDirectory() as folder:
        for name, case in cases(folder).items():
            model, chis, J = designs(case, args.iterations, args.every)
            for engine in args.engines.split(","):
                for solver in args.solvers.split(","):
                    options, key = ({}, "iterations") if solver == "newton" else NATIVE[engine]
                    rows = replay(engine, options, key, model, chis, J)
                    ok = [r for r in rows if r[0]]
                    cost = np.array([r[1] for r in ok], dtype=float)
                    sec = np.array([r[2] for r in rows])
                    line = {"case": name, "n": model.n, "engine": engine, "solver": solver,
                            "designs": len(rows), "converged": len(ok),
                            "cost": key if solver != "newton" else "force evaluations",
                            "cost_min": np.nanmin(cost) if len(ok) else np.nan,
                            "cost_median": np.nanmedian(cost) if len(ok) else np.nan,
                            "cost_max": np.nanmax(cost) if len(ok) else np.nan,
                            "seconds_median": float(np.median(sec)),
                            "seconds_max": float(sec.max()),
                            "failure": next((r[3] for r in rows if not r[0]), "")}
                    out.append(line)
                    print(f"{name:30s} {engine:8s} {solver:7s} {len(ok):3d}/{len(rows):<3d} "
                          f"{line['cost']} {line['cost_min']:.0f}/{line['cost_median']:.0f}/"
                          f"{line['cost_max']:.0f}  s {line['seconds_median']:.3f}/"
                          f"{line['seconds_max']:.3f}  {line['failure']}", flush=True)
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(out[0]))
            w.writeheader()
            w.writerows(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
