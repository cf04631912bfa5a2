"""Granular runs on LIGGGHTS: spheres with Hertz contacts whose Young's modulus per atom type
comes from the chi map (E_t = E0 chi_t^p), as in DETO's material tables.

`settle` drops spheres onto a floor under gravity and returns where they come to rest; the
overlap of a resting sphere with the floor is the Hertz solution (tests/test_liggghts.py).
"""
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from deto_engines.errors import EngineError, EngineUnavailable
from deto_engines.processes import run_process, tail

from .engine import HINT, MPI_ENV, TEMPLATES


def hertz_overlap(force, radius, young, poisson, young_wall, poisson_wall):
    """Rest overlap of a sphere pressed on a flat by `force` (Hertz): F = 4/3 E* sqrt(R) d^1.5."""
    e_star = 1.0 / ((1 - poisson ** 2) / young + (1 - poisson_wall ** 2) / young_wall)
    return (3.0 * force / (4.0 * e_star * np.sqrt(radius))) ** (2.0 / 3.0)


def _pair_table(values):
    """'n v11 v12 ... vnn' for a per-type-pair property from per-type values (mean of the two)."""
    v = np.asarray(values, dtype=float)
    table = 0.5 * (v[:, None] + v[None, :])
    return f"{len(v)} " + " ".join(f"{x:.10g}" for x in table.ravel())


def settle(positions, radius, density, chi, chi_map, young0, penalty=2.0, poisson=0.3,
           restitution=0.3, friction=0.5, timestep=None, steps=100_000, timeout=900.0,
           keep_directory=None, executable="liggghts"):
    """Drop spheres (positions (n, 3) in m, z up) on the floor z = 0 and let them settle.

    Atom type = chi-map level of each sphere, Young's modulus per type E0 chi_level^p.
    Returns (final positions (n, 3), atom types (n,), per-type Young's modulus)."""
    exe = shutil.which(executable)
    if exe is None:
        raise EngineUnavailable("engine 'liggghts': executable not found; apt-get install -y "
                                "liggghts")
    if chi_map.levels is None:
        raise ValueError("granular runs need a chi map with levels (one atom type per level)")
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    types = chi_map.level_index(chi)
    young = young0 * chi_map.levels ** penalty
    tmp = None if keep_directory else tempfile.TemporaryDirectory(prefix="deto-granular-")
    work = Path(keep_directory or tmp.name)
    work.mkdir(parents=True, exist_ok=True)
    try:
        lo = positions.min(0) - 4 * radius
        hi = positions.max(0) + 4 * radius
        lo[2] = -radius
        lines = ["deto-engines granular", "", f"{n} atoms", f"{len(young)} atom types", ""]
        lines += [f"{a:.10g} {b:.10g} {c}lo {c}hi" for a, b, c in zip(lo, hi, "xyz")]
        lines += ["", "Atoms", ""]
        lines += [f"{i + 1} {t + 1} {2 * radius:.10g} {density:.10g} {x:.10g} {y:.10g} {z:.10g}"
                  for i, (t, (x, y, z)) in enumerate(zip(types, positions))]
        (work / "spheres.data").write_text("\n".join(lines) + "\n")
        nt = len(young)
        (work / "materials.in").write_text("\n".join([
            "fix m1 all property/global youngsModulus peratomtype " +
            " ".join(f"{e:.10g}" for e in young),
            "fix m2 all property/global poissonsRatio peratomtype " + " ".join([str(poisson)] * nt),
            "fix m3 all property/global coefficientRestitution peratomtypepair " +
            _pair_table([restitution] * nt),
            "fix m4 all property/global coefficientFriction peratomtypepair " +
            _pair_table([friction] * nt)]) + "\n")
        if timestep is None:    # a fiftieth of the Hertz contact time of the stiffest type
            mass = density * 4 / 3 * np.pi * radius ** 3
            e_star = young.max() / (2 * (1 - poisson ** 2))
            v = np.sqrt(2 * 9.81 * 4 * radius)
            timestep = 2.87 * (mass ** 2 / (radius * e_star ** 2 * v)) ** 0.2 / 50
        out, log = work / "settled.dump", work / "liggghts.out"
        argv = [exe, "-in", str(TEMPLATES / "settle.in"), "-log", "log.liggghts", "-nocite"]
        for k, val in {"data": "spheres.data", "materials": "materials.in",
                       "dt": f"{timestep:.6g}", "steps": steps, "out": out.name,
                       "skin": f"{0.2 * radius:.6g}"}.items():
            argv += ["-var", k, str(val)]
        run_process("liggghts", argv, work, timeout, log, {**os.environ, **MPI_ENV}, HINT,
                    program="LIGGGHTS")
        if not out.is_file() or "ERROR" in log.read_bytes().decode("utf-8", "replace"):
            raise EngineError("liggghts", f"granular settling failed:\n{tail(log)}", HINT)
        dump = np.loadtxt(out, skiprows=9, ndmin=2)
        return dump[:, 3:6], dump[:, 1].astype(int) - 1, young
    finally:
        if tmp is not None:
            tmp.cleanup()
