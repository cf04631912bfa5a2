"""The MPI launch as the package sees it: how many ranks mpirun started, MPI_COMM_WORLD and
MPI_COMM_SELF when there are several, and child environments without mpirun's variables.

`mpirun -n K deto run CASE` starts K copies of the command; pools.py gives rank 0 the command
and the other ranks the designs to run. Each engine owns one rank (an in-process engine is
handed MPI_COMM_SELF, so it never spans the world) unless `--ranks-per-engine R` groups the
ranks: then ranks r .. r + R - 1 (r a multiple of R) hold one engine instance together, with
the group's first rank (its leader) driving it and taking part in the pool, as DETO_3D's
sub-communicators (`subcomm`). An engine that spans a group (Capabilities.spans_ranks, e.g.
LAMMPS) announces itself to the group's other ranks (`lead_group`), which then run its
`follow`; with any other engine they wait for the leader's stop.
"""
import os
import time

# set by MPICH/Hydra and Intel MPI (PMI_SIZE) and by Open MPI
_SIZE_VARIABLES = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE")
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


_groups = {"size": 1, "group": None, "leaders": None}


def use_groups(ranks_per_engine):
    """Split MPI_COMM_WORLD into groups of `ranks_per_engine` ranks (collective: every rank
    calls it). Returns (group communicator, leaders' communicator or None on other ranks)."""
    comm = world()
    if comm is None or ranks_per_engine <= 1:
        return None, comm
    if comm.size % ranks_per_engine:
        raise RuntimeError(f"mpirun started {comm.size} ranks, not a multiple of "
                           f"--ranks-per-engine {ranks_per_engine}")
    from mpi4py import MPI
    group = comm.Split(comm.rank // ranks_per_engine, comm.rank)
    leaders = comm.Split(0 if group.rank == 0 else MPI.UNDEFINED, comm.rank)
    _groups.update(size=ranks_per_engine, group=group,
                   leaders=None if leaders == MPI.COMM_NULL else leaders)
    return group, _groups["leaders"]


def group_communicator():
    """The communicator an in-process engine that can span ranks (LAMMPS) runs on: its group
    with --ranks-per-engine, else MPI_COMM_SELF under mpirun, else None (MPI of its own)."""
    return _groups["group"] or self_communicator()


def pool_communicator():
    """The ranks that run finite-difference designs: every rank, or the groups' leaders."""
    return _groups["leaders"] if _groups["group"] is not None else world()


# --- the leader's messages to the other ranks of its group ------------------------------------
_TAG = 7102
_SPIN_SECONDS = 1e-3        # a waiting rank probes this long for the next message, then
_POLL_SECONDS = 1e-3        # sleeps between probes: it must not hold a core the leader needs
_led = {"engine": None}


def send_to_group(comm, message):
    """A message (operation, ident, args) from a group's leader to each of its other ranks."""
    for rank in range(1, comm.size):
        comm.send(message, dest=rank, tag=_TAG)


def receive_from_leader(comm):
    """The leader's next message: probed for a moment (operations come in bursts during a
    solve), then with sleeps (a blocking receive would spin a core while the leader works
    alone on tangent solves or output)."""
    start = time.perf_counter()
    while not comm.iprobe(source=0, tag=_TAG):
        if time.perf_counter() - start > _SPIN_SECONDS:
            time.sleep(_POLL_SECONDS)
    return comm.recv(source=0, tag=_TAG)


def lead_group(comm, engine_name):
    """On a group's leader, before an engine first spans the group: tell the other ranks
    which engine to follow (once; one engine per run)."""
    if comm is None or comm.size < 2:
        return
    if _led["engine"] is None:
        send_to_group(comm, ("follow", 0, (engine_name,)))
        _led["engine"] = engine_name
    elif _led["engine"] != engine_name:
        raise RuntimeError(f"the ranks of this group follow engine '{_led['engine']}', not "
                           f"'{engine_name}'")


def stop_group(comm):
    """On a group's leader at the end: the other ranks return from following (or waiting)."""
    if comm is not None and comm.size > 1:
        send_to_group(comm, ("stop", 0, ()))


def wait_for_leader(comm, engine_class):
    """A group's non-leading rank: follow the engine its leader announces (engine_class(name)
    .follow(comm)) until the leader stops, or just wait for the stop. Returns an exit status."""
    name, _, args = receive_from_leader(comm)
    if name == "stop":
        return 0
    if name != "follow":
        raise RuntimeError(f"rank {comm.rank} of its group got '{name}' before any engine")
    return engine_class(args[0]).follow(comm)
