"""Runs under mpirun: rank 0 optimises, every rank evaluates finite-difference designs.

`mpirun -n K deto run CASE` starts K copies of the command. Rank 0 runs it as usual; ranks
1..K-1 wait in `serve` for work. A perturbation pool on rank 0 sends each rank its share of the
designs, every rank (rank 0 included) runs them on its own engine instance, and rank 0 puts
the objective values back in order, so the gradient has the same bits as a serial run. Each
engine owns one rank (an in-process engine is handed MPI_COMM_SELF, so it never spans the
world).
"""
import os
import time

# set by MPICH/Hydra and Intel MPI (PMI_SIZE) and by Open MPI
_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE")
_TAG = 7101                 # the pool's messages
_POLL_SECONDS = 0.002
_LAUNCH_PREFIXES = ("PMI_", "PMIX_", "OMPI_COMM_WORLD_", "HYDRA_", "MPI_LOCAL")


def launched_size():
    """Number of ranks mpirun started, from its environment (1 when not under mpirun)."""
    for var in _SIZE_VARIABLES:
        if os.environ.get(var, "").isdigit():
            return int(os.environ[var])
    return 1


def child_environment(env=None):
    """The environment for an engine's child process without mpirun's launch variables: a
    child that inherited them would try to join this job's MPI world."""
    env = dict(os.environ if env is None else env)
    for key in list(env):
        if key.startswith(_LAUNCH_PREFIXES):
            del env[key]
    return env


def world():
    """MPI_COMM_WORLD when launched on several ranks, else None."""
    if launched_size() <= 1:
        return None
    try:
        from mpi4py import MPI
    except ImportError as e:
        raise RuntimeError(f"launched by mpirun on {launched_size()} ranks, but mpi4py cannot be "
                           f"imported ({e}); install it with pip install 'deto-engines[mpi]'")
    return MPI.COMM_WORLD


def self_communicator():
    """MPI_COMM_SELF for an in-process engine when running under mpirun, else None (the
    engine then initialises MPI on its own, as a single process)."""
    if world() is None:
        return None
    from mpi4py import MPI
    return MPI.COMM_SELF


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
    from .finite_difference import _Worker
    while True:
        kind, *payload = _receive(comm)
        if kind == "setup":
            _Worker.start(*payload)
        elif kind == "values":
            try:
                reply = ("ok", [_Worker.value(t) for t in payload[0]])
            except Exception as e:          # rank 0 raises it: no rank waits forever
                reply = ("error", e)
            comm.send(reply, dest=0, tag=_TAG)
        else:                                   # "close" the engine, or "stop": rank 0 is done
            _Worker.stop()
            if kind == "stop":
                return 0


def stop_workers(comm):
    _send_all(comm, ("stop",))


class MPIPool:
    """The perturbation pool of rank 0: every rank runs designs on its own engine."""

    def __init__(self, comm, engine_name, options, model):
        from .finite_difference import _Worker
        self.comm, self.workers, self._local = comm, comm.size, _Worker   # rank 0's engine
        _send_all(comm, ("setup", engine_name, options, model))
        _Worker.start(engine_name, options, model)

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
            self._local.stop()
            self.comm = None
