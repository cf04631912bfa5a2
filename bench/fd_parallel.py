"""One finite-difference sensitivity step on 1 worker and on K workers, measured in one run.

    python bench/fd_parallel.py [--engines reference,lammps] [--workers 2]
    mpirun -n 2 python bench/fd_parallel.py          # the same over MPI ranks (mpi4py)

Prints the pool start-up (engine set-up per worker), the seconds of one forward-difference step
(one run per design particle plus the base design), the speed-up and the largest difference
between the serial and the parallel gradient (0 means the same bits).
"""
import argparse
import copy
import time

import numpy as np

from deto_engines.parallel import mpi
from deto_engines.inputs.case import parse_case
from deto_engines.optimisation.finite_difference import fd_gradient
from deto_engines.optimisation.pools import PerturbationPool, serve, stop_workers
from deto_engines.inputs.model import Model

SIZES = {"reference": (40, 12), "lammps": (20, 8), "yade": (12, 4), "liggghts": (20, 8)}


def beam(nelx, nely):
    D = 1e-3
    w, h = nelx * D, (nely - 1) * np.sqrt(3) / 2 * D
    return {"name": f"fd-{nelx}x{nely}",
            "geometry": {"lattice": "hex2d", "nelx": nelx, "nely": nely, "diameter": D},
            "interaction": {"potential": "harmonic", "k0": 1e8}, "design": {"volume_fraction": 0.5},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"nearest": [0.0, 0.0]}, "fix": ["x", "y"]},
                         {"select": {"nearest": [w, 0.0]}, "fix": ["y"]}],
            "simulations": [{"name": "load", "sensitivity": "finite_difference", "loads": [
                {"select": {"nearest": [w / 2, h]}, "force": [0.0, -1.0]}]}]}


def step(engine, model, chi, workers, use_mpi=False):
    t0 = time.perf_counter()
    with PerturbationPool(engine, {}, model, workers, use_mpi) as pool:
        pool.values(model.simulations[0], [chi])            # every worker's engine is ready
        t1 = time.perf_counter()
        grad, runs = fd_gradient(pool, model, model.simulations[0], chi)
        t2 = time.perf_counter()
    return t1 - t0, t2 - t1, grad, runs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--engines", default="reference,lammps")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    comm = mpi.world()
    if comm is not None:
        if comm.rank > 0:
            return serve(comm)
        args.workers = comm.size
    try:
        run(args, comm is not None)
    finally:
        if comm is not None:
            stop_workers(comm)


def run(args, over_mpi):
    print(f"parallel runs on {'MPI ranks' if over_mpi else 'local processes'}")
    print(f"{'engine':<10} {'lattice':<8} {'runs':>5} {'workers':>7} {'start-up s':>10} "
          f"{'step s':>8} {'speed-up':>8} {'max |diff|':>10}")
    for engine in args.engines.split(","):
        nelx, nely = SIZES[engine]
        model = Model.from_case(parse_case(copy.deepcopy(beam(nelx, nely))))
        chi = np.random.default_rng(0).uniform(0.2, 1.0, model.n)
        _, serial_s, serial, runs = step(engine, model, chi, 1)
        print(f"{engine:<10} {nelx}x{nely:<5} {runs:>5} {1:>7} {'':>10} {serial_s:>8.2f}",
              flush=True)
        start, par_s, par, _ = step(engine, model, chi, args.workers, over_mpi)
        diff = float(np.abs(par - serial).max())
        print(f"{engine:<10} {nelx}x{nely:<5} {runs:>5} {args.workers:>7} {start:>10.2f} "
              f"{par_s:>8.2f} {serial_s / par_s:>8.2f} {diff:>10.1e}", flush=True)


if __name__ == "__main__":
    main()
