"""The MPI launch as the package sees it: how many ranks mpirun started, MPI_COMM_WORLD and
MPI_COMM_SELF when there are several, and child environments without mpirun's variables.

`mpirun -n K deto run CASE` starts K copies of the command; pools.py gives rank 0 the command
and the other ranks the designs to run. Each engine owns one rank (an in-process engine is
handed MPI_COMM_SELF, so it never spans the world).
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
