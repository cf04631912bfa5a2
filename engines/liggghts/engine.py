"""LIGGGHTS adapter: LIGGGHTS processes fed a data file and input commands.

Static equilibrium (default): one LIGGGHTS process per solve reads the design once and evaluates
its forces at the positions the core's Newton corrector sends (set from files, run 0).
Otherwise (static_solver: minimize, and dynamic runs) one process per evaluation runs a template.

The input scripts are templates in `templates/`, parameterised with `-var` on the command line;
the adapter writes the data file (atoms typed by chi-map level, bonds typed by the L(L+1)/2 pair
table or one type per bond, coefficients in the data file) and an include file with the
supports and loads. Static equilibrium is LIGGGHTS's conjugate gradients with the force-based
line search, judged by the force residual on free DOFs relative to the load.

Voids: at chi_min = 1e-3 (stiffness contrast 1e12) CG meets the force criterion while void
particles are still far from equilibrium (sensitivity error 2.3e-3, measured), so the engine
solves with chi floored at `chi_floor` (default 0.02) and evaluates every bond's energy with its
true stiffness k0 chi_i^p chi_j^p at LIGGGHTS's equilibrium positions. On an optimised 60x20
beam (chi_min 1e-3) that gives compliance 3e-9 and sensitivity 2e-5 relative to the reference
engine (floor 0.05: 7e-8 / 1e-4 but 2.4x faster; docs/validation.md has the table).
"""
import os
import re
import shutil
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from deto_engines.backend import Capabilities, CommandWorker, ConvergenceError, DemEngine, \
    EngineError, EngineUnavailable, StaticState, Trajectory, UnsupportedCase, dynamic_result, \
    initial_state, run_process, tail
from deto_backends.granular_family import run_granular
from deto_backends.lammps_family import box, read_frames, support_and_load_commands, write_data

TEMPLATES = Path(__file__).with_name("templates")


MAX_GROUPS = 30          # LIGGGHTS allows 32 groups, 'all' included
# Open MPI singleton start-up: ~0.35 s by default, ~0.04 s with these (measured)
MPI_ENV = {"OMPI_MCA_ess_singleton_isolated": "1", "OMPI_MCA_pml": "ob1"}
# Every isolated singleton takes the same session directory, /tmp/ompi.<host>.<uid>/jf.0/1:
# one LIGGGHTS run ending removes it while another creates it ("A call to mkdir was unable
# to create the desired directory", then orte_ess_init failed). With several engines at once
# on a loaded machine, one finite-difference evaluation in six failed so (measured). Each
# engine's runs therefore keep their session directory in the engine's own folder.
SESSION_DIRECTORY = "OMPI_MCA_orte_tmpdir_base"
HINT = "run with engine option keep_directory to inspect the input, data file and log"


class LiggghtsEngine(DemEngine):
    name = "liggghts"
    capabilities = Capabilities(simulation_types=frozenset({"static", "dynamic"}),
                                potentials=frozenset({"harmonic"}),
                                load_kinds=frozenset({"force", "displacement", "velocity",
                                                      "motion"}),
                                chi_maps=frozenset({"continuous", "levels"}), damping=True,
                                granular=True)
    default_options = {               # and DemEngine's (static_solver newton: LIGGGHTS's
                                      # forces, run 0, driven to zero by the core; minimize:
                                      # LIGGGHTS's CG)
        "executable": "liggghts",     # on PATH, or a full path
        "force_tolerance": 2e-5,      # minimize: |residual|_2 on free DOFs relative to the
                                      # load; CG stalls ("linesearch alpha is zero") near 1e-5
        "chi_floor": 0.02,            # minimize: least chi solved with (energies: true chi)
        "max_iterations": 100_000,    # CG iterations per minimize
        "tries": 5,                   # minimize restarts after 'linesearch alpha is zero'
        "dmax": 0.1,                  # max move per CG step, in particle diameters
        "timeout": 900.0,             # seconds per LIGGGHTS run
        "commands": [],               # raw LIGGGHTS commands, run after supports and loads
        "keep_directory": None,
    }

    program_options = {"commands", "executable"}     # options that make a case file code (registry)
    option_choices = {"static_solver": {"newton", "minimize"}}
    option_ranges = {"force_tolerance": (0.0, 1e-2),
                     "timeout": (0.0, 1e6), "dmax": (0.0, 1e3)}

    @classmethod
    def availability(cls):
        exe = shutil.which(cls.machine_defaults()["executable"])
        if exe is None:
            return False, None, ("liggghts is not on PATH: apt-get install -y liggghts, or set "
                                 "DETO_LIGGGHTS_EXECUTABLE")
        return True, f"LIGGGHTS ({exe})", ""

    def _build_engine(self, model):
        exe = shutil.which(self.options["executable"])
        if exe is None:
            raise EngineUnavailable(f"engine 'liggghts': executable "
                                    f"'{self.options['executable']}' not found; install it with "
                                    "apt-get install -y liggghts or set DETO_LIGGGHTS_EXECUTABLE")
        self.argv = ([shutil.which("stdbuf"), "-oL"] if shutil.which("stdbuf") else []) + [exe]
        self.workdir = self._make_workdir("deto-liggghts-")
        self.env = {**os.environ, **MPI_ENV, SESSION_DIRECTORY: str(self.workdir)}
        self._interpreter = None

    # --- input files ----------------------------------------------------------------------
    def _origin(self, sim):
        """Initial positions shifted so that the load's work term -sum F.x (which the minimiser
        adds to the energy) starts at zero: an offset of ~F |x| drowns the energy changes the
        line search compares, and CG stalls ("linesearch alpha is zero") far above tolerance."""
        x0, f = self.units.x0, sim.force / self.units.F0
        total = f.sum(0)
        if not total.any():
            return x0
        return x0 - np.sum(f * x0) / total.dot(total) * total

    def _write_model(self, chi, x0, u, floor, mass=1.0, velocity=None):
        model, units = self.model, self.units
        solve_chi = np.maximum(chi, floor)
        x = np.zeros((model.n, 3))
        x[:, :model.dim] = x0 + u
        lo, hi = box(x, model.dim, np.ptp(x0, axis=0).max() +
                     10 * model.length_scale / units.L0)
        r0 = model.rest_length / units.L0
        cm = model.chi_map
        if cm.levels is not None and np.ptp(r0) <= 1e-9 * r0.mean() and model.table is None:
            level = cm.level_index(chi)
            atom_types, n_types = level, len(cm.levels)
            bond_types = cm.pair_index(level[model.bonds[:, 0]], level[model.bonds[:, 1]])
            k = cm.pair_intensities(model.penalty, floor)
            coeffs = np.column_stack([0.5 * k, np.full(len(k), r0[0])])  # harmonic: K = k / 2
        else:
            atom_types, n_types = np.zeros(model.n, dtype=int), 1
            bond_types = np.arange(len(model.bonds))
            coeffs = np.column_stack([0.5 * model.bond_stiffness(solve_chi) / model.k0, r0])
        v = None
        if velocity is not None:
            v = np.zeros((model.n, 3))
            v[:, :model.dim] = velocity
        write_data(self.workdir / "model.data", x, lo, hi, atom_types, n_types, model.bonds,
                   bond_types, len(coeffs), coeffs, np.full(n_types, mass), v)

    def _write_fixes(self, sim):
        model = self.model
        lines, fixes = support_and_load_commands(model, sim, self.units.F0)
        if len(fixes) > MAX_GROUPS:
            raise EngineError(self.name, f"simulation '{sim.name}' needs {len(fixes)} groups for "
                              f"its supports and loads; LIGGGHTS allows {MAX_GROUPS}",
                              "use fewer distinct load vectors or support patterns")
        if model.dim == 2:
            lines.append("fix plane all enforce2d")
        if sim.type == "dynamic" and sim.damping:
            lines.append(f"fix damp all viscous {self.units.viscous_coefficient(model, sim):.17g}")
        lines += list(self.options["commands"])
        (self.workdir / "fixes.in").write_text("\n".join(lines) + "\n")

    # --- running --------------------------------------------------------------------------
    @contextmanager
    def _static_state(self, sim, chi, newton):
        """For Newton solves one LIGGGHTS interpreter holds the design and the simulation's
        fixes (read once, read_data); each force evaluation is set + run 0 + write_dump. The
        minimiser runs a process of its own."""
        if not newton:
            yield None
            return
        model, units = self.model, self.units
        what = f"simulation '{sim.name}' of case '{model.name}'"
        x0 = units.x0
        self._write_model(chi, x0, np.zeros_like(x0), 0.0)
        self._write_fixes(sim)
        dim = model.dim
        self._interpreter = CommandWorker(
            self.name, self.argv + ["-log", "log.liggghts", "-nocite"], self.workdir, self.env,
            HINT, program="LIGGGHTS")
        self._interpreter.run(["units lj", f"dimension {dim}",
                               f"boundary f f {'p' if dim == 2 else 'f'}",
                               "atom_style molecular", "atom_modify map array sort 0 0.0",
                               "neighbor 0.3 nsq", "bond_style harmonic",
                               "read_data model.data", "pair_style none", "include fixes.in",
                               "compute thermo_pe all pe", "thermo_style custom step",
                               "thermo_modify norm no", "thermo 0"], self.options["timeout"], what)
        ids = np.arange(1, model.n + 1)
        axes = "xyz"[:dim]
        # positions go in as atom-style variables read from files (LIGGGHTS's read_dump needs
        # sphere atoms): `set` then moves every atom at once
        moves = [c for a in axes for c in (f"variable p{a} delete",
                                            f"variable p{a} atomfile p{a}.txt",
                                            f"set group all {a} v_p{a}")]

        def net_force(u):
            x = x0 + u / units.L0
            for a, axis in enumerate(axes):
                np.savetxt(self.workdir / f"p{axis}.txt", np.column_stack([ids, x[:, a]]),
                           fmt=["%d", "%.17g"], header=str(model.n), comments="")
            self._interpreter.run(moves + [
                "run 0", "write_dump all custom forces.dump id fx fy fz modify sort id format "
                '"%d %.17g %.17g %.17g"'], self.options["timeout"], what)
            return np.loadtxt(self.workdir / "forces.dump", skiprows=9,
                              ndmin=2)[:, 1:1 + dim] * units.F0

        try:
            yield StaticState(model.bond_stiffness(chi), net_force)
        finally:
            self._interpreter.close()
            self._interpreter = None

    def _minimise(self, sim, chi, start):
        """LIGGGHTS's conjugate gradients in one process, to the force tolerance or the
        round-off floor, whichever is higher."""
        model, opt, units = self.model, self.options, self.units
        x0 = self._origin(sim)
        self._write_model(chi, x0, self._start(sim, start), opt["chi_floor"])
        self._write_fixes(sim)
        scale = units.load_scale(sim)
        floor = 10 * float(np.finfo(float).eps * np.abs(x0).max()) / scale
        target = max(opt["force_tolerance"], floor)
        text, out = self._liggghts(sim, "static.in", {
            "ftol": f"{target * scale:.6g}", "maxiter": opt["max_iterations"],
            "maxeval": 10 * opt["max_iterations"], "tries": opt["tries"],
            "dmax": f"{opt['dmax'] * model.length_scale / units.L0:.6g}"})
        dump = np.loadtxt(out, skiprows=9, ndmin=2)
        x, f = dump[:, 1:1 + model.dim], dump[:, 4:4 + model.dim]
        free = ~(model.supported | sim.imposed)
        residual = float(np.linalg.norm(f[free])) / scale
        iters = text.count("Minimization stats")
        if residual > target:
            reasons = [ln.strip() for ln in text.splitlines() if "Stopping criterion" in ln]
            raise ConvergenceError(
                self.name, f"simulation '{sim.name}' of case '{model.name}': conjugate gradients "
                f"stopped at relative force residual {residual:.2e} > {target:.1e} after "
                f"{iters} minimize run(s) (LIGGGHTS: "
                f"{reasons[-1] if reasons else 'no stopping criterion in the output'})",
                "use engine option static_solver: newton, raise max_iterations or tries, raise "
                "chi_floor, or relax force_tolerance")
        # the time LIGGGHTS spent in its minimiser loops; the rest of "seconds" is process
        # start-up, input and output
        loops = sum(float(t) for t in re.findall(r"Loop time of ([0-9.eE+-]+)", text))
        return (x - x0) * units.L0, {"solver": "cg", "residual": residual, "floor": floor,
                                     "minimize_runs": iters, "engine_seconds": loops}

    def _liggghts(self, sim, template, variables):
        """Run one input template; (output text, path of its dump) or a clear error."""
        out, log = self.workdir / "result.dump", self.workdir / "liggghts.out"
        out.unlink(missing_ok=True)
        variables = {"dim": self.model.dim, "zbound": "p" if self.model.dim == 2 else "f",
                     "data": "model.data", "fixes": "fixes.in", "out": out.name, **variables}
        argv = self.argv + ["-in", str(TEMPLATES / template), "-log", "log.liggghts", "-nocite"]
        for k, v in variables.items():
            argv += ["-var", k, str(v)]
        run_process(self.name, argv, self.workdir, self.options["timeout"], log, self.env, HINT,
                    program="LIGGGHTS")
        text = log.read_bytes().decode("utf-8", errors="replace")
        if "ERROR" in text or not out.is_file():
            raise EngineError(self.name, f"simulation '{sim.name}' of case '{self.model.name}': "
                              f"LIGGGHTS reported an error:\n{tail(log)}", HINT)
        return text, out

    def _run_granular(self, sim, chi):
        """A granular run (granular_family.py): one LIGGGHTS process."""
        def execute(script):
            log = self.workdir / "liggghts.out"
            run_process(self.name, self.argv + ["-in", str(script), "-log", "log.liggghts",
                                                "-nocite"],
                        self.workdir, self.options["timeout"], log, self.env, HINT,
                        program="LIGGGHTS")
            text = log.read_bytes().decode("utf-8", errors="replace")
            if "ERROR" in text or not (self.workdir / "records.dump").is_file():
                raise EngineError(self.name, f"granular simulation '{sim.name}' of case "
                                  f"'{self.model.name}': LIGGGHTS reported an error:\n"
                                  f"{tail(log)}", HINT)
            return text
        return run_granular(self.model, sim, chi, "liggghts", self.workdir, execute)

    def _run_dynamic(self, sim, chi):
        """Velocity Verlet (fix nve, fix viscous where damped) with the true stiffness (no chi
        floor)."""
        if self.model.granular is not None:
            return self._run_granular(sim, chi)
        model, units, t0 = self.model, self.units, time.perf_counter()
        if np.ptp(model.masses) > 1e-12 * model.masses.mean():
            raise UnsupportedCase(f"engine 'liggghts': dynamic simulation '{sim.name}' needs equal "
                                  "particle masses (masses are per atom type here)")
        T0, M0 = units.time_and_mass(sim)
        u0, v0 = initial_state(model, sim)
        x0 = self._origin(sim)
        self._write_model(chi, x0, u0 / units.L0, 0.0, model.masses[0] / M0,
                          v0 * T0 / units.L0)
        self._write_fixes(sim)
        _, out = self._liggghts(sim, "dynamic.in", {"steps": sim.steps,
                                                    "every": sim.record_every})
        frames = read_frames(out, model.n)
        steps = np.array([f[0] for f in frames])
        keep = (steps % sim.record_every == 0) | (steps == sim.steps)
        dim = model.dim
        x = np.array([f[1][:, 1:1 + dim] for f in frames])[keep]
        v = np.array([f[1][:, 4:4 + dim] for f in frames])[keep]
        return dynamic_result(model, sim, chi,
                              Trajectory(steps[keep], (x - x0) * units.L0, v * units.L0 / T0),
                              {"steps": sim.steps, "seconds": time.perf_counter() - t0})

    def close(self):
        interpreter = getattr(self, "_interpreter", None)
        if interpreter is not None:
            interpreter.close()
            self._interpreter = None
        super().close()
