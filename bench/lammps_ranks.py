"""Strong scaling of one LAMMPS instance over MPI ranks (`deto --ranks-per-engine R`).

    python bench/lammps_ranks.py [--size hcp-20k] [--iterations 3] [--ranks 1,2]

A 3D HCP cantilever block on LAMMPS, once per rank count, each in fresh processes: one solve
with LAMMPS's own FIRE minimiser from rest (all the work in LAMMPS: milliseconds per FIRE step,
since the step count to convergence differs with round-off), then a few OC iterations with the
default Newton corrections (LAMMPS computes the forces, the core solves the tangent systems on
the leading rank). Prints the peak resident memory of the largest process and the ratio to one
rank, measured in one run.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).parent))
from iteration_time import SIZES, case_dict  # noqa: E402
from deto_engines.outputs.output import read_history  # noqa: E402

DETO = [sys.executable, "-m", "deto_engines"]
PEAK = ("import resource, subprocess, sys; rc = subprocess.run(sys.argv[1:]).returncode; "
        "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(rc)")


def run(case, ranks, iterations, out):
    launch = [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)] if ranks > 1 else []
    group = ["--ranks-per-engine", str(ranks)] if ranks > 1 else []
    t0 = time.perf_counter()
    # a fresh parent per row: its children's peak resident set is this row's alone
    proc = subprocess.run([sys.executable, "-c", PEAK] + launch + DETO + group +
                          ["run", str(case), "--out", str(out), "--max-iter", str(iterations),
                           "--quiet"], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(proc.stderr[-2000:])
    peak = int(proc.stdout.split()[-1]) / 1024
    history = json.loads((out / "result.json").read_text())
    seconds = [float(r["seconds"]) for r in read_history(out / "history.csv")]
    return wall, seconds, peak, history["final_objective"]


def fire_solve(case, ranks, out):
    """One FIRE solve of the uniform start from rest: (seconds, FIRE steps, peak MB)."""
    launch = [str(Path(sys.executable).parent / "mpirun"), "-n", str(ranks)] if ranks > 1 else []
    group = ["--ranks-per-engine", str(ranks)] if ranks > 1 else []
    proc = subprocess.run([sys.executable, "-c", PEAK] + launch + DETO + group +
                          ["evaluate", str(case), "--json", "--no-sensitivity"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise SystemExit(proc.stderr[-2000:])
    lines = proc.stdout.strip().splitlines()
    info = json.loads("\n".join(lines[:-1]))["info"]["load"]
    return info["seconds"], info["iterations"], int(lines[-1]) / 1024, info


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="hcp-20k", choices=[k for k in SIZES if "hcp" in k])
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--ranks", default="1,2")
    args = ap.parse_args()
    nelx, nely, nelz = SIZES[args.size]
    ranks = [int(x) for x in args.ranks.split(",")]
    print(f"LAMMPS, {args.size} ({os.cpu_count()} cores here), peak MB of the largest process")
    with tempfile.TemporaryDirectory() as tmp:
        cases = {}
        for solver in ("minimize", "newton"):
            data = case_dict(nelx, nely, nelz, "continuous")
            data.update(engine={"name": "lammps", "options": {"static_solver": solver}},
                        output={"directory": tmp, "dump_every": 0},
                        optimiser={"threshold": False})
            cases[solver] = Path(tmp) / f"{solver}.yaml"
            cases[solver].write_text(yaml.safe_dump(data))
        print("FIRE (LAMMPS's minimiser), one solve from rest:")
        print(f"{'ranks':>5} {'seconds':>8} {'steps':>7} {'ms/step':>8} {'peak MB':>8} {'ratio':>6}")
        base = None
        for r in ranks:
            sec, steps, peak, _ = fire_solve(cases["minimize"], r, Path(tmp) / f"fire-{r}")
            per = 1e3 * sec / steps
            base = base or per
            print(f"{r:>5} {sec:>8.2f} {steps:>7} {per:>8.3f} {peak:>8.0f} {base / per:>6.2f}",
                  flush=True)
        print(f"Newton on LAMMPS's forces (the default), {args.iterations} OC iterations:")
        print(f"{'ranks':>5} {'first s':>8} {'later s/it':>10} {'peak MB':>8} {'ratio':>6}  "
              "objective")
        base = None
        for r in ranks:
            _, seconds, peak, J = run(cases["newton"], r, args.iterations, Path(tmp) / f"n-{r}")
            later = sum(seconds[1:]) / max(len(seconds) - 1, 1)
            base = base or later
            print(f"{r:>5} {seconds[0]:>8.2f} {later:>10.2f} {peak:>8.0f} {base / later:>6.2f}  "
                  f"{J:.10g}", flush=True)


if __name__ == "__main__":
    main()
