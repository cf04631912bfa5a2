"""Engine workers for runs of many designs (finite differences): this process, spawned local
processes, or the ranks of an mpirun launch, each with an engine of its own.

Every run starts from rest (no warm start), or from the one state its caller gives (a static
finite difference's base equilibrium), so the results have the same bits for any number of
workers and any order. Under mpirun (with --ranks-per-engine: among the groups' first
ranks, mpi.pool_communicator) rank 0 runs the command; ranks 1..K-1 wait in `serve`
for designs, run them on their own engine and send the objective values back; rank 0 puts them
back in order.
"""
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from ..parallel.mpi import pool_communicator
from .objectives import objective_of
from ..protocol.registry import create_engine, engine_class

_TAG = 7101                 # the pool's messages
_POLL_SECONDS = 0.002


class EngineRunner:
    """One engine set up for a model, answering (simulation, objective, statistic, chi, start)
    tasks with the objective value (start: None, or the displacements the run continues)."""

    def __init__(self, engine_name, options, model):
        self.engine = create_engine(engine_name, options).setup(model)

    def value(self, task):
        sim_name, objective, statistic, chi, start = task
        return objective.value(self.engine.simulate(sim_name, chi, start), statistic)

    def close(self):
        if self.engine is not None:
            self.engine.close()
            self.engine = None


# A spawned worker process holds one runner: ProcessPoolExecutor's initializer and tasks can
# reach it only through the process's own module state.
_process_runner = None


def _start_process_runner(engine_name, options, model):
    global _process_runner
    _process_runner = EngineRunner(engine_name, options, model)


def _process_value(task):
    return _process_runner.value(task)


class _ProcessPool:
    """`workers` spawned processes, each with its own engine."""

    def __init__(self, engine_name, options, model, workers):
        self.workers = workers
        self._pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                         initializer=_start_process_runner,
                                         initargs=(engine_name, options, model))

    def map(self, tasks):
        return self._pool.map(_process_value, tasks,
                              chunksize=max(1, len(tasks) // (4 * self.workers)))

    def close(self):
        self._pool.shutdown(cancel_futures=True)


class _SerialPool:
    workers = 1

    def __init__(self, engine_name, options, model):
        self._runner = EngineRunner(engine_name, options, model)

    def map(self, tasks):
        return map(self._runner.value, tasks)

    def close(self):
        self._runner.close()


class PerturbationPool:
    """Evaluates objective values of many designs on several engine instances: the ranks of
    an mpirun launch (use_mpi=False ignores them), else `workers` local processes, else this
    process."""

    def __init__(self, engine_name, options, model, workers=1, use_mpi=True):
        options = dict(options)
        if "warm_start" in engine_class(engine_name).default_options:
            options["warm_start"] = False          # every run from rest: order-independent
        comm = pool_communicator() if use_mpi else None
        if comm is not None:
            self._backend = MPIPool(comm, engine_name, options, model)
        elif workers > 1:
            self._backend = _ProcessPool(engine_name, options, model, workers)
        else:
            self._backend = _SerialPool(engine_name, options, model)
        self.workers = self._backend.workers

    def values(self, sim, designs, start=None):
        """Objective values of `designs`, every run from rest or from `start` (Engine.simulate),
        with a progress bar on a terminal."""
        from tqdm import tqdm
        tasks = [(sim.name, objective_of(sim), sim.statistic, d, start) for d in designs]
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


def _wait_all(requests):
    for request in requests:
        request.wait()


def _send_all(comm, message):
    for rank in range(1, comm.size):
        comm.send(message, dest=rank, tag=_TAG)


def _receive(comm):
    """A message from rank 0, polled with sleeps: a blocking receive would spin a core for as
    long as rank 0 works alone (its own simulations, the update, output)."""
    while not comm.iprobe(source=0, tag=_TAG):
        time.sleep(_POLL_SECONDS)
    return comm.recv(source=0, tag=_TAG)


def serve(comm):
    """Ranks > 0: run finite-difference designs sent by rank 0 until told to stop."""
    runner = None
    while True:
        kind, *payload = _receive(comm)
        if kind == "setup":
            if runner is not None:
                runner.close()
            runner = EngineRunner(*payload)
        elif kind == "values":
            try:
                reply = ("ok", [runner.value(t) for t in payload[0]])
            except Exception as e:          # rank 0 raises it: no rank waits forever
                reply = ("error", e)
            comm.send(reply, dest=0, tag=_TAG)
        else:                                   # "close" the engine, or "stop": rank 0 is done
            if runner is not None:
                runner.close()
                runner = None
            if kind == "stop":
                return 0


def stop_workers(comm):
    _send_all(comm, ("stop",))


class MPIPool:
    """The perturbation pool of rank 0: every rank runs designs on its own engine."""

    def __init__(self, comm, engine_name, options, model):
        self.comm, self.workers = comm, comm.size
        _send_all(comm, ("setup", engine_name, options, model))
        self._local = EngineRunner(engine_name, options, model)       # rank 0's engine

    def map(self, tasks):
        """Objective values of `tasks` in order. Load-balanced: every other rank holds up to
        two chunks of designs (the next one queued while it runs the first, so it never waits
        for rank 0), and rank 0 runs single designs in between, collecting finished chunks.
        A failure on any rank is raised here once every rank has answered."""
        comm, values = self.comm, [None] * len(tasks)
        queue = list(range(len(tasks)))[::-1]          # popped from the end: in order
        chunk = max(1, len(tasks) // (8 * comm.size))
        pending = {rank: [] for rank in range(1, comm.size)}   # chunks sent, not yet answered
        sends = []            # non-blocking: a large chunk for a busy rank must not block rank 0

        def hand_out(rank):
            if queue:
                indices = [queue.pop() for _ in range(min(chunk, len(queue)))]
                pending[rank].append(indices)
                sends.append(comm.isend(("values", [tasks[i] for i in indices]), dest=rank,
                                        tag=_TAG))

        def collect(rank):
            indices = pending[rank].pop(0)
            status, reply = comm.recv(source=rank, tag=_TAG)
            if status == "error":
                raise reply
            for i, v in zip(indices, reply):
                values[i] = v

        try:
            for _ in range(2):
                for rank in pending:
                    hand_out(rank)
            while queue:
                i = queue.pop()
                values[i] = self._local.value(tasks[i])
                for rank in [r for r in pending if pending[r] and comm.iprobe(source=r, tag=_TAG)]:
                    collect(rank)
                    hand_out(rank)
            for rank in pending:
                while pending[rank]:
                    collect(rank)
            _wait_all(sends)
        except BaseException:
            for rank in pending:                       # every rank back to waiting
                while pending[rank]:
                    pending[rank].pop(0)
                    comm.recv(source=rank, tag=_TAG)
            _wait_all(sends)
            raise
        return values

    def close(self):
        if self.comm is not None:
            _send_all(self.comm, ("close",))
            self._local.close()
            self.comm = None
