"""Seconds per optimisation iteration, per engine and lattice, measured in one run.

    python bench/iteration_time.py [--engines reference,lammps] [--iterations 5] [--sizes ...]

Each row runs a few OC iterations of a simply supported beam (or a 3D HCP cantilever block)
from the uniform start and reports the engine set-up (for YADE: the session start-up and scene
build), the first and the mean of the later iterations, and for engines that report the time
inside their solver loop (LIGGGHTS, YADE) the mean time outside it per iteration: process
start-up, input and output files, protocol. For LAMMPS it also compares continuous
chi with a 20-level chi map; for LAMMPS, YADE and LIGGGHTS the default static solver (Newton
corrections of the engine's forces, warm started) with the engine's own minimiser.
`l-shape-deto` runs cases/l_shape_deto.yaml as shipped. Each row runs in a fresh process, so
its peak memory (resident set, MB) is its own: the larger of that process and of the engine
processes it started (YADE's session, LIGGGHTS).
"""
import argparse
import copy
import multiprocessing
import resource
import time
from pathlib import Path

import numpy as np

from deto_engines.inputs.case import load_case, parse_case
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_engines.protocol.registry import create_engine

SIZES = {"40x12": (40, 12, None), "60x20": (60, 20, None), "75x25": (75, 25, None),
         "135x45": (135, 45, None), "hcp-20k": (34, 24, 26), "hcp-84k": (75, 45, 25),
         "l-shape-deto": "l_shape_deto.yaml"}
ROOT = Path(__file__).resolve().parents[1]
# (chi map, engine options) measured per engine; the first is the engine's default (Newton
# corrections of the engine's forces, warm started), then the engine's own minimiser
VARIANTS = {"lammps": [("continuous", {}), ({"levels": 20}, {}),
                       ("continuous", {"static_solver": "minimize", "warm_start": False})],
            "yade": [("continuous", {}), ("continuous", {"static_solver": "relaxation"})],
            "liggghts": [("continuous", {}), ("continuous", {"static_solver": "minimize"})]}


def case_dict(nelx, nely, nelz, chi_map):
    D = 1e-3
    if nelz is None:
        w, h = nelx * D, (nely - 1) * np.sqrt(3) / 2 * D
        geom = {"lattice": "hex2d", "nelx": nelx, "nely": nely, "diameter": D}
        supports = [{"select": {"nearest": [0.0, 0.0]}, "fix": ["x", "y"]},
                    {"select": {"nearest": [w, 0.0]}, "fix": ["y"]}]
        loads = [{"select": {"nearest": [w / 2, h]}, "force": [0.0, -1000.0]}]
    else:
        geom = {"lattice": "hcp3d", "nelx": nelx, "nely": nely, "nelz": nelz, "diameter": D}
        supports = [{"select": {"box": [[None, 0.6 * D], [None, None], [None, None]]},
                     "fix": ["x", "y", "z"]}]
        loads = [{"select": {"box": [[(nelx - 1) * D, None], [None, None], [None, None]]},
                  "force": [0.0, -1000.0, 0.0]}]
    return {"name": f"bench-{nelx}x{nely}" + (f"x{nelz}" if nelz else ""), "geometry": geom,
            "interaction": {"potential": "harmonic", "k0": 1e8},
            "design": {"volume_fraction": 0.5, "chi_map": chi_map}, "filter": {"radius": 1.5 * D},
            "supports": supports, "simulations": [{"name": "load", "loads": loads}]}


class Timer:
    """Seconds per iteration, and the part spent outside the engine's own solver loop
    (process start-up, files, protocol) where the engine reports its loop time."""
    def __init__(self):
        self.t, self.outside = [], []

    def on_iteration(self, it, chi, ev, row):
        self.t.append(row["seconds"])
        infos = [r.info for r in ev.results.values()]
        if all("engine_seconds" in i for i in infos):
            self.outside.append(sum(i["seconds"] - i["engine_seconds"] for i in infos))


def measure(engine_name, data, iterations, options):
    limit = {"optimiser": {"max_iterations": iterations}}
    case = load_case(ROOT / "cases" / data, limit) if isinstance(data, str) else \
        parse_case(copy.deepcopy(data), overrides=limit)
    model = Model.from_case(case)
    timer = Timer()
    with create_engine(engine_name, options) as eng:
        t0 = time.perf_counter()
        eng.setup(model)
        setup = time.perf_counter() - t0
        Optimiser(model, eng, case.optimiser, observers=[timer]).run()
    outside = float(np.mean(timer.outside)) if timer.outside else float("nan")
    return model.n, setup, timer.t[0], float(np.mean(timer.t[1:])), outside


def _row(queue, engine_name, data, iterations, options):
    result = measure(engine_name, data, iterations, options)
    peak_kb = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
                  resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
    queue.put((*result, peak_kb / 1024.0))


def measure_apart(engine_name, data, iterations, options):
    """measure() in a fresh process, with that process's peak memory."""
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_row, args=(queue, engine_name, data, iterations, options))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--engines", default="reference,lammps")
    ap.add_argument("--sizes", default="75x25,135x45,hcp-20k")
    ap.add_argument("--iterations", type=int, default=5)
    args = ap.parse_args()
    print(f"{'engine':<10} {'chi map':<11} {'solver':<18} {'lattice':<12} {'particles':>9} "
          f"{'setup s':>8} {'first s/it':>10} {'later s/it':>10} {'outside s/it':>12} "
          f"{'peak MB':>8}")
    for size in args.sizes.split(","):
        for engine in args.engines.split(","):
            for chi_map, options in VARIANTS.get(engine, [("continuous", {})]):
                if isinstance(SIZES[size], str):      # a shipped case, as it is
                    if chi_map != "continuous":
                        continue
                    data, label = SIZES[size], "(case's)"
                else:
                    data = case_dict(*SIZES[size], chi_map)
                    label = chi_map if isinstance(chi_map, str) else f"{chi_map['levels']} levels"
                n, setup, first, later, outside, peak = measure_apart(
                    engine, data, args.iterations, dict(options))
                solver = options.get("static_solver", "default") + \
                    (" cold" if options.get("warm_start") is False else "")
                print(f"{engine:<10} {label:<11} {solver:<18} {size:<12} {n:>9} {setup:>8.2f} "
                      f"{first:>10.3f} {later:>10.3f} {outside:>12.3f} {peak:>8.0f}", flush=True)


if __name__ == "__main__":
    main()
