"""Loading the LAMMPS Python module, making its MPI library loadable without LD_LIBRARY_PATH.

The PyPI `lammps` wheel links against libmpi.so.12, which the `mpich` wheel installs in
<prefix>/lib — not on the loader path. Loading it first with RTLD_GLOBAL fixes that.
"""
import ctypes
import functools
import glob
import os
import sys

from deto_engines.backend import self_communicator

REQUIRED_PACKAGES = ("MOLECULE",)   # bond styles harmonic and table
_MPI_NAMES = ("libmpi.so.12", "libmpi.so.40", "libmpi.so")


def _preload_mpi():
    for prefix in dict.fromkeys((sys.prefix, sys.base_prefix, os.path.dirname(sys.executable) + "/..")):
        for name in _MPI_NAMES:
            for path in glob.glob(os.path.join(prefix, "lib", name)):
                try:
                    ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
                    return path
                except OSError:
                    continue
    return None


def load_lammps():
    """The `lammps.lammps` class, or ImportError with a message that says how to fix it."""
    _preload_mpi()
    try:
        from lammps import lammps
    except ImportError as e:
        raise ImportError(f"the LAMMPS Python module cannot be imported ({e}); install it with "
                          "pip install 'deto-engines[lammps]' (brings the lammps and mpich wheels)")
    except OSError as e:
        raise ImportError(f"the LAMMPS shared library failed to load ({e}); reinstall with "
                          "pip install --force-reinstall 'lammps[mpi]'")
    return lammps


@functools.lru_cache(maxsize=None)
def probe():
    """(available, version, reason, installed packages) without keeping an instance; found
    once per process (test collection and `deto engines` ask many times)."""
    try:
        lammps = load_lammps()
        lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"],
                     comm=self_communicator())
    except Exception as e:   # any failure to start is a reason, not a crash of the listing
        return False, None, str(e), []
    try:
        version, packages = lmp.version(), list(lmp.installed_packages)
    finally:
        lmp.close()
    missing = [p for p in REQUIRED_PACKAGES if p not in packages]
    if missing:
        return False, str(version), f"LAMMPS lacks package(s) {missing}", packages
    return True, f"LAMMPS {version} (packages {', '.join(REQUIRED_PACKAGES)} present)", "", packages
