"""The MPI launch as the package sees it: how many ranks mpirun started, MPI_COMM_WORLD and
MPI_COMM_SELF when there are several, and child environments without mpirun's variables.

`mpirun -n K deto run CASE` starts K copies of the command; pools.py gives rank 0 the command
and the other ranks the designs to run. Each engine owns one rank (an in-process engine is
handed MPI_COMM_SELF, so it never spans the world) unless `--ranks-per-engine R` groups the
ranks: then ranks r .. r + R - 1 (r a multiple of R) hold one engine instance together, with
the group's first rank (its leader) driving it and taking part in the pool, as DETO_3D's
sub-communicators (`subcomm`). Only LAMMPS spans a group; other engines use its leader alone.
"""
import os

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
