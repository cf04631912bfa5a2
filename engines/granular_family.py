"""Granular runs on the LAMMPS family: one input script and data file for LIGGGHTS and LAMMPS,
which differ only in the atom style and in how the contact law is declared.

A plane case runs as spheres at z = 0 in a 3D box, so that every force stays in the x-y plane
(the engines' granular styles are 3D); a 3D case runs as it is. Units are the case's own
(declared `si`: nothing in the run depends on the unit name). The body's bonds are harmonic,
one bond type per bond (K = k_ij / 2); particle types are chi-map levels, the top level
(chi = 1, grains and walls) type 1 as LIGGGHTS requires, each with Young's modulus
young chi_level^p.
Bonded pairs are also in contact (special_bonds lj 1 1 1), as in the other dynamic runs.
Particles a motion load drives are frozen (fix freeze: no force, no torque) after their
velocity is set, so they keep it; the force the rest exerts on them is what freeze reports,
and the motion's power -sum F.v, averaged over each recording window by fix ave/time, goes to
the thermo output at every record: flow(t) = sum of window averages * window duration, the
sum over every step.
"""
import time

import numpy as np

from deto_engines.backend import Trajectory, dynamic_result, initial_state, \
    tangential_damping_ratio

from .lammps_family import id_ranges, read_frames


def write_granular_data(path, model, chi, u0):
    """Data file of a granular run: atoms 'id type x y z diameter density molecule' (hybrid
    sphere + bond, types = chi-map levels), one bond type per bond with its coefficients."""
    types = len(model.chi_map.levels) - model.chi_map.level_index(chi)     # 1: chi = 1
    x = np.zeros((model.n, 3))
    x[:, :model.dim] = model.positions + u0
    reach = np.ptp(model.positions, axis=0).max() + 10 * model.length_scale
    lo, hi = x.min(0) - reach, x.max(0) + reach
    if model.dim == 2:
        lo[2], hi[2] = -model.length_scale, model.length_scale
    k = model.bond_stiffness(chi)
    density = model.masses / (np.pi / 6 * model.diameters ** 3)
    m = len(model.bonds)
    head = ["deto-engines granular model", "", f"{model.n} atoms", f"{m} bonds",
            f"{len(model.chi_map.levels)} atom types", f"{max(m, 1)} bond types", ""]
    head += [f"{a:.17g} {b:.17g} {c}lo {c}hi" for a, b, c in zip(lo, hi, "xyz")]
    with open(path, "w") as fh:
        fh.write("\n".join(head) + "\n\nBond Coeffs\n\n")
        np.savetxt(fh, np.column_stack([np.arange(1, m + 1), 0.5 * k, model.rest_length]),
                   fmt=["%d", "%.17g", "%.17g"])
        fh.write("\nAtoms\n\n")
        np.savetxt(fh, np.column_stack([np.arange(1, model.n + 1), types, x,
                                        model.diameters, density, np.ones(model.n)]),
                   fmt=["%d", "%d"] + ["%.17g"] * 5 + ["%d"])
        fh.write("\nBonds\n\n")
        np.savetxt(fh, np.column_stack([np.arange(1, m + 1), np.arange(1, m + 1),
                                        model.bonds + 1]), fmt="%d")


def _materials(model, dialect):
    """The contact law, per particle type: LIGGGHTS's property/global tables with its Hertz
    model, or LAMMPS's pair granular with the same Hertz-Mindlin law (restitution damping,
    tangential damping in LIGGGHTS's ratio) and LAMMPS's mixing of the moduli."""
    g, levels = model.granular, model.chi_map.levels
    young = g.type_young(levels[::-1], model.penalty)      # type 1: the top level
    nt = len(levels)
    if dialect == "liggghts":
        def pairs(v):
            return f"{nt} " + " ".join([f"{v:.17g}"] * nt * nt)
        return ["fix m1 all property/global youngsModulus peratomtype " +
                " ".join(f"{e:.17g}" for e in young),
                "fix m2 all property/global poissonsRatio peratomtype " +
                " ".join([f"{g.poisson:.17g}"] * nt),
                f"fix m3 all property/global coefficientRestitution peratomtypepair "
                f"{pairs(g.restitution)}",
                f"fix m4 all property/global coefficientFriction peratomtypepair "
                f"{pairs(g.friction)}",
                "pair_style gran model hertz tangential history", "pair_coeff * *"]
    ratio = tangential_damping_ratio(g.poisson)
    return ["pair_style granular"] + [
        f"pair_coeff {t + 1} {t + 1} hertz/material {e:.17g} {g.restitution:.17g} "
        f"{g.poisson:.17g} tangential mindlin NULL {ratio:.17g} {g.friction:.17g} "
        "damping coeff_restitution" for t, e in enumerate(young)]


def granular_script(model, sim, dialect, data="model.data", dump="records.dump"):
    """The input script of one granular run (dialect liggghts or lammps)."""
    g, every = model.granular, sim.record_every
    style = {"liggghts": ["atom_style hybrid granular molecular", "newton off",
                          "communicate single vel yes", "soft_particles yes"],
             "lammps": ["atom_style hybrid sphere bond", "newton off", "comm_modify vel yes"]}
    lines = ["units si", *style[dialect], "atom_modify map array", "boundary f f f",
             "bond_style harmonic", "special_bonds lj 1 1 1", f"read_data {data}",
             f"neighbor {0.2 * model.diameters.max():.17g} bin", "neigh_modify delay 0",
             *_materials(model, dialect),
             f"timestep {sim.timestep:.17g}",
             f"group walls id {id_ranges(np.flatnonzero(g.walls) + 1)}",
             f"group grains id {id_ranges(np.flatnonzero(g.grains) + 1)}",
             "group mobile subtract all walls"]

    def xyz(v):
        return " ".join(f"{c:.17g}" for c in (*v, 0.0)[:3])

    gmag = float(np.linalg.norm(g.gravity))
    if gmag > 0:
        lines.append(f"fix gravity grains gravity {gmag:.17g} vector {xyz(g.gravity / gmag)}")
    power = []
    driven = np.flatnonzero(sim.driven)
    velocities, which = np.unique(sim.motion[driven], axis=0, return_inverse=True)
    for k, v in enumerate(velocities):
        ids = driven[which.ravel() == k] + 1
        lines += [f"group drive{k} id {id_ranges(ids)}", f"velocity drive{k} set {xyz(v)}",
                  f"fix drive{k} drive{k} freeze"]
        power.append("+".join(f"f_drive{k}[{a + 1}]*({c:.17g})" for a, c in enumerate(v)))
    lines += ["fix integrate mobile nve/sphere",
              f"variable power equal -({'+'.join(power)})",
              f"fix power all ave/time 1 {every} {every} v_power",
              "thermo_style custom step f_power",
              "thermo_modify format float %.17g lost error",
              f"thermo {every}",
              f"dump records all custom {every} {dump} id x y z vx vy vz",
              "dump_modify records sort id format " + ("line " if dialect == "lammps" else "") +
              '"%d %.17g %.17g %.17g %.17g %.17g %.17g"',
              f"run {sim.steps}"]
    return "\n".join(lines) + "\n"


def read_granular_run(model, sim, log_text, dump_path):
    """The Trajectory of a granular run from its dump and the power column of its log."""
    frames = read_frames(dump_path, model.n)
    steps = np.array([f[0] for f in frames])
    dim = model.dim
    x = np.array([f[1][:, 1:1 + dim] for f in frames])
    v = np.array([f[1][:, 4:4 + dim] for f in frames])
    rows, lines = [], log_text.splitlines()
    for i, line in enumerate(lines):
        if line.split()[:1] == ["Step"]:
            for row in lines[i + 1:]:
                parts = row.split()
                try:
                    rows.append((int(parts[0]), float(parts[1])))
                except (ValueError, IndexError):
                    break
    power = dict(rows)
    window = sim.record_every * sim.timestep
    flow = np.cumsum([0.0 if s == 0 else power[s] * window for s in steps])
    return Trajectory(steps, x - model.positions, v, flow=flow)


def run_granular(model, sim, chi, dialect, workdir, execute):
    """One granular run: the data file and script written in `workdir`, `execute(script)`
    (the engine's way to run it, returning its log text or raising), the result read back."""
    t0 = time.perf_counter()
    u0, _ = initial_state(model, sim)
    data, dump, script = (workdir / f for f in ("granular.data", "records.dump", "granular.in"))
    write_granular_data(data, model, chi, u0)
    dump.unlink(missing_ok=True)
    script.write_text(granular_script(model, sim, dialect, data, dump))
    trajectory = read_granular_run(model, sim, execute(script), dump)
    return dynamic_result(model, sim, chi, trajectory,
                          {"steps": sim.steps, "seconds": time.perf_counter() - t0})
