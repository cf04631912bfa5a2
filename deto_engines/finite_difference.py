"""Finite-difference sensitivities (Eq. 2.7) for objectives without an analytic gradient.

Each design particle's chi is stepped, the simulation re-run and its objective differenced:
forward  dC/dchi_i = (C(chi + h e_i) - C(chi)) / h, stepping down instead where chi_i + h > 1;
central  dC/dchi_i = (C(chi + h e_i) - C(chi - h e_i)) / 2h, one-sided at the bounds.
With a chi map of levels the step is one level, so every perturbed design is one the engine can
represent. The perturbed runs are independent: they go to the ranks of an mpirun launch or to
a pool of local worker processes, each with its own engine, and every run starts from rest (no
warm start), so the gradient has the same bits for any number of workers.
"""
import multiprocessing
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from . import mpi
from .objectives import objective_of
from .registry import create_engine, engine_class

DEFAULT_STEP = 0.01


def step_bounds(model, sim, chi):
    """(down, up): the two chi values differenced for every particle (equal to chi on the side
    a forward difference does not move)."""
    cm, chi_min = model.chi_map, model.chi_min
    if cm.levels is not None:
        idx = cm.level_index(chi)
        top = len(cm.levels) - 1
        up = cm.levels[np.minimum(idx + 1, top)]
        down = cm.levels[np.maximum(idx - 1, 0)]
        base = cm.levels[idx]
        if sim.fd_scheme == "forward":
            down = np.where(idx < top, base, down)
            up = np.where(idx < top, up, base)
        return down, up
    h = sim.fd_step or DEFAULT_STEP
    if sim.fd_scheme == "forward":
        over = chi + h > 1.0
        return np.where(over, chi - h, chi), np.where(over, chi, chi + h)
    return np.maximum(chi - h, min(chi_min, 1.0)), np.minimum(chi + h, 1.0)


class _Worker:
    """The engine for perturbed runs of this process (a pool worker, an MPI rank, or the
    calling process itself)."""
    engine = None

    @classmethod
    def start(cls, engine_name, options, model):
        cls.stop()
        cls.engine = create_engine(engine_name, options).setup(model)

    @classmethod
    def value(cls, task):
        sim_name, objective, statistic, chi = task
        return objective.value(cls.engine.simulate(sim_name, chi), statistic)

    @classmethod
    def stop(cls):
        if cls.engine is not None:
            cls.engine.close()
            cls.engine = None


class _ProcessPool:
    """`workers` spawned processes, each with its own engine."""

    def __init__(self, engine_name, options, model, workers):
        self.workers = workers
        self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_Worker.start,
                                         initargs=(engine_name, options, model))

    def map(self, tasks):
        return self._pool.map(_Worker.value, tasks,
                              chunksize=max(1, len(tasks) // (4 * self.workers)))

    def close(self):
        self._pool.shutdown(cancel_futures=True)


class _SerialPool:
    workers = 1

    def __init__(self, engine_name, options, model):
        _Worker.start(engine_name, options, model)

    def map(self, tasks):
        return map(_Worker.value, tasks)

    def close(self):
        _Worker.stop()


class PerturbationPool:
    """Evaluates objective values of many designs on several engine instances: the ranks of
    an mpirun launch (deto_engines.mpi; use_mpi=False ignores them), else `workers` local
    processes, else this process."""

    def __init__(self, engine_name, options, model, workers=1, use_mpi=True):
        options = dict(options)
        if "warm_start" in engine_class(engine_name).default_options:
            options["warm_start"] = False          # every run from rest: order-independent
        comm = mpi.world() if use_mpi else None
        if comm is not None:
            self._backend = mpi.MPIPool(comm, engine_name, options, model)
        elif workers > 1:
            self._backend = _ProcessPool(engine_name, options, model, workers)
        else:
            self._backend = _SerialPool(engine_name, options, model)
        self.workers = self._backend.workers

    def values(self, sim, designs):
        """Objective values of `designs`, with a progress bar on a terminal."""
        from tqdm import tqdm
        tasks = [(sim.name, objective_of(sim), sim.statistic, d) for d in designs]
        return np.array(list(tqdm(self._backend.map(tasks), total=len(tasks), disable=None,
                                  leave=False, desc=f"finite differences '{sim.name}'",
                                  unit="run")))

    def close(self):
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def fd_gradient(pool, model, sim, chi):
    """dC_s/dchi on the design particles (zero elsewhere) by finite differences."""
    chi = model.chi_map.quantise(chi)
    down, up = step_bounds(model, sim, chi)
    design = np.flatnonzero(model.design_mask)
    designs, keys = [chi], {}
    for i in design:
        for v in (down[i], up[i]):
            if v != chi[i] and (i, v) not in keys:
                keys[(i, v)] = len(designs)
                d = chi.copy()
                d[i] = v
                designs.append(d)
    C = pool.values(sim, designs)
    grad = np.zeros(model.n)
    for i in design:
        c_up = C[keys[(i, up[i])]] if up[i] != chi[i] else C[0]
        c_down = C[keys[(i, down[i])]] if down[i] != chi[i] else C[0]
        grad[i] = (c_up - c_down) / (up[i] - down[i])
    return grad, len(designs)
