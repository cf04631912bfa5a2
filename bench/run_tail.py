"""Where a short 3D run's time goes: its iterations, the 0-1 evaluation and the outputs.

    python bench/run_tail.py [--engine reference] [--size 48x16x24] [--iterations 4]
                             [--json FILE]

Runs `deto run` on a generated hcp3d cantilever (clamped at x = 0, a tip force on the far
bottom edge, volume fraction 0.3, p = 3) from the uniform start, with the progress observer's
phases timed, and prints the seconds spent in the iterations, in the 0-1 evaluation of the
thresholded design and in writing the results, and the fraction after the last iteration;
--json adds them to FILE (one entry per engine and size).
"""
import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from deto_engines.apps import api


class PhaseClock:
    """An observer that notes when the run starts, each iteration ends and each later phase
    (the 0-1 evaluation, writing the results) starts."""

    def __init__(self):
        self.start = time.perf_counter()
        self.iteration_ends, self.phases = [], []

    def on_start(self, model, history, max_iterations):
        self.iterations_start = time.perf_counter()

    def on_iteration(self, it, chi, evaluation, row):
        self.iteration_ends.append(time.perf_counter())

    def on_phase(self, name):
        self.phases.append((name, time.perf_counter()))

    def on_finish(self, result):
        self.done = time.perf_counter()

    def say(self, text):
        pass

    def close(self):
        pass


def cantilever(nelx, nely, nelz, D=1e-3):
    return {"name": f"tail-{nelx}x{nely}x{nelz}", "units": "SI",
            "geometry": {"lattice": "hcp3d", "nelx": nelx, "nely": nely, "nelz": nelz,
                         "diameter": D},
            "interaction": {"potential": "harmonic", "k0": 1e8},
            "design": {"volume_fraction": 0.3, "penalty": 3},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"box": [[None, 0.6 * D], [None, None], [None, None]]},
                          "fix": ["x", "y", "z"]}],
            "simulations": [{"name": "tip", "loads": [
                {"select": {"box": [[(nelx - 1.5) * D, None], [None, D], [None, None]]},
                 "force": [0.0, -1.0, 0.0]}]}]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine", default="reference")
    ap.add_argument("--size", default="48x16x24", help="nelx x nely x nelz")
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--json", help="a JSON file the figures are added to")
    args = ap.parse_args()
    nelx, nely, nelz = (int(v) for v in args.size.split("x"))
    clock = PhaseClock()
    with tempfile.TemporaryDirectory() as out:
        result = api.run(cantilever(nelx, nely, nelz), engine=args.engine, out=Path(out),
                         max_iterations=args.iterations, progress=clock)
        returned = time.perf_counter()
    c = clock
    iterations = np.diff([c.iterations_start] + c.iteration_ends)
    last, total = c.iteration_ends[-1], returned - c.start
    tail = returned - last
    after = {name: t_next - t for (name, t), (_, t_next) in
             zip(c.phases, c.phases[1:] + [("done", c.done)])}
    after["closing the engine"] = returned - c.done
    t = result.thresholded or {}
    figures = {"engine": args.engine, "size": args.size, "particles": nelx * nely * nelz,
               "iterations": len(iterations), "seconds": round(total, 2),
               "set_up_seconds": round(c.iterations_start - c.start, 2),
               "iteration_seconds": [round(float(s), 2) for s in iterations],
               "after_last_iteration_seconds": round(tail, 2),
               "after_last_iteration_fraction": round(tail / total, 4),
               "phases_after_last_iteration": {k: round(v, 2) for k, v in after.items()},
               "zero_one_design": t.get("objective", t.get("error"))}
    print(f"{args.engine} {args.size}: set-up {figures['set_up_seconds']} s, iterations "
          f"{figures['iteration_seconds']} s")
    for name, seconds in after.items():
        print(f"  {name:<55} {seconds:8.1f} s")
    print(f"  after the last iteration: {tail:.1f} s of {total:.1f} s ({tail / total:.0%}); "
          f"0-1 design: {figures['zero_one_design']}")
    if args.json:
        path = Path(args.json)
        rows = json.loads(path.read_text()) if path.exists() else []
        rows = [r for r in rows if (r["engine"], r["size"]) != (args.engine, args.size)]
        path.write_text(json.dumps(rows + [figures], indent=1) + "\n")


if __name__ == "__main__":
    main()
