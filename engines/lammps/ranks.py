"""One LAMMPS instance over the ranks of a group: LAMMPS's own domain decomposition.

The adapter runs on the group's first rank (the leader). Everything it does to LAMMPS goes
through `Instance.call(op, *args)`: the leader broadcasts the operation, every rank of the group
runs it on its own part of the instance, and the leader combines the parts. Operations work on
the atoms a rank owns, found by atom id, so the adapter sees whole arrays in id order on any
number of ranks (atom i + 1 is model particle i); with one rank nothing is sent.

Why not LAMMPS's own gather_atoms / scatter_atoms: they assemble every atom's values on every
rank (an all-reduce of the whole array), where here only the leader receives them, each rank
sending its own atoms; and bond retyping, which the adapter needs per design, has no
counterpart there. With one rank the operations are numpy views of LAMMPS's arrays.

The other ranks of a group wait in `follow`: they open and close instances when the leader does
and run the operations it sends. Several instances may be open at once (an engine and the
finite-difference pool's engine on the same group).
"""
import itertools

import numpy as np

from deto_engines.backend import lead_group, receive_from_leader, self_communicator, \
    send_to_group

from .library import load_lammps

OPS = {}
_ids = itertools.count(1)


def op(f):
    OPS[f.__name__] = f
    return f


def _local_ids(lmp):
    n = lmp.extract_setting("nlocal")
    return np.ctypeslib.as_array(lmp.extract_atom("id"), shape=(n,)).astype(np.int64), n


def _bond_arrays(lmp, n):
    """(num_bond, bond_atom, bond_type) of the first n atoms as numpy views (LAMMPS's 2D
    per-atom arrays are contiguous rows of bond_per_atom entries)."""
    per = max(lmp.extract_setting("bond_per_atom"), 1)
    num = np.ctypeslib.as_array(lmp.extract_atom("num_bond"), shape=(max(n, 1),))[:n]
    if n == 0:
        empty = np.zeros((0, per), dtype=np.int32)
        return num, empty, empty
    atom = np.ctypeslib.as_array(lmp.extract_atom("bond_atom")[0], shape=(n, per))
    btype = np.ctypeslib.as_array(lmp.extract_atom("bond_type")[0], shape=(n, per))
    return num, atom, btype


@op
def command(lmp, commands):
    for c in commands:
        try:
            lmp.command(c)
        except Exception as e:
            raise RuntimeError(f"LAMMPS command '{c[:200]}' failed: {e}") from None


@op
def get(lmp, name, columns):
    """(ids, values) of the atoms this rank owns; `columns` 0 for a per-atom scalar."""
    ids, n = _local_ids(lmp)
    a = lmp.numpy.extract_atom(name)
    return ids, np.array(a[:n] if columns == 0 else a[:n, :columns])


@op
def forces(lmp, x):
    """Forces at positions x (id order, first columns): one round trip per force evaluation."""
    put(lmp, "x", x)
    lmp.command("run 0 post no")
    return get(lmp, "f", x.shape[1])


@op
def put(lmp, name, values):
    """Set the atoms this rank owns from `values` in id order (first columns only)."""
    ids, n = _local_ids(lmp)
    a = lmp.numpy.extract_atom(name)
    if values.ndim == 1:
        a[:n] = values[ids - 1]
    else:
        a[:n, :values.shape[1]] = values[ids - 1]


def _local_bonds(lmp):
    """(slot mask, bond_type view, owner index, partner index) of the bonds this rank stores,
    0-based atom indices (id - 1)."""
    ids, n = _local_ids(lmp)
    num, partner, btype = _bond_arrays(lmp, n)
    used = np.arange(partner.shape[1])[None, :] < num[:, None]
    owner = np.broadcast_to((ids - 1)[:, None], used.shape)[used]
    return used, btype, owner, partner[used].astype(np.int64) - 1


@op
def bonds(lmp):
    """(atom id, partner id) of the bonds this rank stores."""
    _, _, a, b = _local_bonds(lmp)
    return a + 1, b + 1


@op
def retype_bonds(lmp, n_atoms, model_keys, level, n_levels, broken):
    """Bond types of the bonds this rank stores: the level pair's (Eq. 3.19) when `level`
    (per atom, 0-based id order) is given, else the model bond's own; bonds whose key
    (min * n + max of the 0-based ids) is in the sorted `broken` get minus their type, which
    LAMMPS skips."""
    used, btype, a, b = _local_bonds(lmp)
    key = np.minimum(a, b) * n_atoms + np.maximum(a, b)
    if level is None:
        t = np.searchsorted(model_keys, key) + 1
    else:
        la, lb = np.minimum(level[a], level[b]), np.maximum(level[a], level[b])
        t = la * n_levels - la * (la - 1) // 2 + (lb - la) + 1
    if len(broken):
        pos = np.minimum(np.searchsorted(broken, key), len(broken) - 1)
        t = np.where(broken[pos] == key, -t, t)
    btype[used] = t


def _combine(name, parts):
    if name in ("get", "forces"):
        ids = np.concatenate([p[0] for p in parts])
        values = np.concatenate([p[1] for p in parts])
        out = np.empty_like(values)
        out[ids - 1] = values
        return out
    if name == "bonds":
        return tuple(np.concatenate([p[k] for p in parts]) for k in range(2))
    return parts[0]


class Instance:
    """A LAMMPS instance over `comm` (a group's communicator; None: this process alone)."""

    def __init__(self, cmdargs, comm=None):
        self.comm = comm if comm is not None and comm.size > 1 else None
        self.id = next(_ids)
        if self.comm is not None:
            lead_group(self.comm, "lammps")
            send_to_group(self.comm, ("open", self.id, cmdargs))
        self.lmp = load_lammps()(cmdargs=cmdargs, comm=comm or self_communicator())
        self.ranks = 1 if self.comm is None else self.comm.size

    def call(self, name, *args):
        if self.comm is None:
            return _combine(name, [OPS[name](self.lmp, *args)])
        send_to_group(self.comm, (name, self.id, args))
        try:
            local, error = OPS[name](self.lmp, *args), None
        except Exception as e:
            local, error = None, e
        parts = self.comm.gather((local, None if error is None else str(error)), root=0)
        if error is not None:
            raise error
        failed = [msg for _, msg in parts if msg is not None]
        if failed:
            raise RuntimeError(failed[0])
        return _combine(name, [p for p, _ in parts])

    def close(self):
        if self.lmp is None:
            return
        if self.comm is not None:
            send_to_group(self.comm, ("close", self.id, ()))
        self.lmp.close()
        self.lmp = None


def follow(comm):
    """The non-leading ranks of a group: run what the leader sends until it says stop."""
    lammps = load_lammps()
    open_ = {}
    while True:
        name, ident, args = receive_from_leader(comm)
        if name == "stop":
            return 0
        if name == "open":
            open_[ident] = lammps(cmdargs=args, comm=comm)
            continue
        if name == "close":
            open_.pop(ident).close()
            continue
        try:
            local, error = OPS[name](open_[ident], *args), None
        except Exception as e:
            local, error = None, str(e)
        comm.gather((local, error), root=0)
