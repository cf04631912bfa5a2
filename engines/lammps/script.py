"""Run the geometry part of a LAMMPS input (a DETO_3D deck's `lammps` lines) in LAMMPS itself and
read back what it built: positions, atom types and the members of every group."""
import re

import numpy as np

from deto_engines.backend import DetoError, EngineError, EngineUnavailable, self_communicator

from .library import load_lammps


def run_script(commands, groups=()):
    """(positions (n, dim), types (n,), {group: bool mask}, dimension, atom ids (n,)) after
    the commands [(line number, command)], atoms in id order (ids may have gaps: a deck's
    formulas name atoms by id). A command LAMMPS refuses raises an EngineError naming its
    line."""
    try:
        lammps = load_lammps()
    except ImportError as e:
        raise EngineUnavailable(f"deto import-deto builds the deck's geometry in LAMMPS: {e}") \
            from None
    lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"],
                 comm=self_communicator())
    try:
        for no, cmd in commands:
            try:
                lmp.command(cmd)
            except Exception as e:
                raise EngineError("lammps", f"line {no}: '{cmd}': {e}",
                                  "the deck's geometry lines must run in plain LAMMPS") from None
        dim = int(lmp.extract_setting("dimension"))
        n = int(lmp.get_natoms())
        if n == 0:
            raise EngineError("lammps", "the deck's LAMMPS lines create no atoms",
                              "check its lattice, region and create_atoms lines")
        ids = np.array(lmp.numpy.extract_atom("id")[:n])
        order = np.argsort(ids)
        x = np.array(lmp.numpy.extract_atom("x")[:n, :dim])[order]
        types = np.array(lmp.numpy.extract_atom("type")[:n])[order]
        masks = {}
        for g in groups:
            if not re.fullmatch(r"[A-Za-z0-9_]{1,64}", g):
                raise DetoError(f"the deck names a group {g[:60]!r}: a LAMMPS group ID is "
                                "letters, digits and underscores")
            try:
                lmp.command(f"variable deto_in_{g} atom gmask({g})")
            except Exception as e:
                raise EngineError("lammps", f"group '{g}' of the deck's loads and supports: {e}",
                                  "define the group in the deck's lammps lines") from None
            masks[g] = np.array(lmp.numpy.extract_variable(f"deto_in_{g}", None, 1)[:n])[order] > 0
        return x, types, masks, dim, ids[order]
    finally:
        lmp.close()
