"""LAMMPS adapter: builds the particle model once in an in-process LAMMPS, then evaluates designs.

Internally everything is non-dimensional so LAMMPS's absolute thresholds (ftol, dmax, the line
search's energy epsilon) mean the same in any unit system: length unit F0/k0, force unit F0
(the largest load), energy unit F0^2/k0; a bond's intensity is then chi_i^p chi_j^p.

chi maps: with levels, atom type = level + 1 and bond type = index of the level pair in the
L(L+1)/2 pair table (Eq. 3.19), coefficients set once; each design only rewrites the bond types
in place. Continuous chi uses one bond type per bond and rewrites the changed coefficients.
Harmonic bonds use bond_style harmonic; the Weak laws are tabulated (bond_style table), one
table per level pair. Static equilibrium: LAMMPS's forces (`run 0`) driven to zero by the core's
Newton corrector (equilibrium.py), or LAMMPS's own minimiser (FIRE with Jacobi masses) judged
by the force residual on free DOFs relative to the load, never by LAMMPS's stop message.
"""
import time
from contextlib import contextmanager

import numpy as np

from deto_engines.backend import POTENTIALS, Capabilities, ConvergenceError, DemEngine, \
    EngineError, EngineUnavailable, StaticState, Trajectory, UnsupportedCase, bonds_to_break, \
    dynamic_result, group_communicator, hertz_scale, initial_state, jacobi_masses, \
    self_communicator
from deto_backends.granular_family import run_granular
from deto_backends.lammps_family import box, support_and_load_commands, write_data

from . import library
from .ranks import Instance, follow
from .script import run_script

TABLE_POINTS = 10000      # per tabulated bond law: force law to ~1e-8 (measured, a D = 400)
EXP_SIDE = 30.0           # on an exponentially stiffening side the table ends at 30 / a
SATURATING = {"weak": (True, True), "weak-t": (False, True), "weak-c": (True, False)}
THERMO_STYLE = "thermo_style custom step pe ebond fnorm"   # restored after engine quantities
FIX_HINT = "check the case (loads, supports) or the engine options; the LAMMPS log is kept in " \
           "engine option keep_directory"


def write_table(path, keyword, parameters, rows):
    """One LAMMPS table (bond_style or pair_style table) in a file of its own: LAMMPS reads a
    table file from its start up to the section a coefficient command names, so 210 sections
    (20 chi levels' pairs) in one file took 60 s of bond_coeff commands (measured), one file
    each 2 s. rows: index, distance, energy, force."""
    path.write_text(f"# deto-engines, internal units\n\n{keyword}\n{parameters}\n\n" +
                    "%d %.17g %.17g %.17g\n" * len(rows) % tuple(rows.ravel()))


class LammpsEngine(DemEngine):
    name = "lammps"
    run_script = staticmethod(run_script)      # deto import-deto builds a deck's geometry here
    follow = staticmethod(follow)              # the other ranks of a --ranks-per-engine group
    capabilities = Capabilities(simulation_types=frozenset({"static", "dynamic"}),
                                potentials=frozenset(POTENTIALS),
                                load_kinds=frozenset({"force", "displacement", "velocity",
                                                      "motion"}),
                                chi_maps=frozenset({"continuous", "levels"}),
                                breakable_bonds=True, contacts=True, granular=True,
                                quantities="LAMMPS equal-style variable formula", damping=True,
                                level_columns=frozenset({"mass"}), spans_ranks=True,
                                scripts="LAMMPS input")
    default_options = {              # and DemEngine's (static_solver newton: LAMMPS's
                                     # forces, run 0, driven to zero by the core; minimize:
                                     # LAMMPS's minimiser)
        "min_style": "fire",         # damped dynamics with Jacobi masses (see _apply_design)
        "fire_timestep": 0.07,       # internal units; measured best of 0.03..0.14 (docs)
        "line_search": "forcezero",  # for min_style cg: energy-based searches stall (measured)
        "force_tolerance": 1e-8,     # minimize: |residual|_2 on free DOFs relative to the load
        "max_iterations": 50_000,    # minimize: per minimisation; FIRE needs ~3,000 at 60 x 20
        "restarts": 4,               # minimize: further tries from rest, other timesteps
        "dmax": 10.0,                # max move per step, in particle diameters
        "min_modify": "",            # extra min_modify keywords (e.g. FIRE's tmax, abcfire)
        "stiffness_floor": 1e-12,    # least k / k0 solved with (chi_min^(2p) at p = 3 is 1e-18,
                                     # where FIRE stalled at 7e-4, measured); energies use the
                                     # true stiffness
        "break_every": 10,           # dynamic runs: steps between checks for broken bonds
        "commands": [],              # raw LAMMPS commands run after the model is built
        "keep_directory": None,      # where to keep the data file and log (default: temporary)
    }

    program_options = {"commands"}     # options that make a case file code (registry)
    option_ranges = {"force_tolerance": (0.0, 1e-2), "dmax": (0.0, 1e3)}
    option_choices = {"static_solver": {"newton", "minimize"},
                      "min_style": {"fire", "cg", "quickmin", "sd", "hftn"},
                      "line_search": {"backtrack", "quadratic", "forcezero"}}

    @classmethod
    def availability(cls):
        ok, version, reason, _ = library.probe()
        return ok, version, reason

    # --- building -------------------------------------------------------------------------
    def _call(self, op, *args):
        """An operation on the LAMMPS instance (ranks.OPS), its failures as EngineErrors."""
        try:
            return self.lammps.call(op, *args)
        except Exception as e:
            raise EngineError(self.name, f"case '{self.model.name}': {e}", FIX_HINT) from None

    def _cmd(self, *commands):
        self._call("command", list(commands))

    def _get(self, name, columns):
        """Per-atom array `name` in particle order (atom id - 1), first `columns` columns."""
        return self._call("get", name, columns)

    def _put(self, name, values):
        self._call("put", name, np.ascontiguousarray(values))

    def _build_engine(self, model):
        try:
            lammps = library.load_lammps()
        except ImportError as e:
            raise EngineUnavailable(f"engine 'lammps': {e}") from None
        self.workdir = self._make_workdir("deto-lammps-")
        self._lammps_class = lammps
        if model.granular is not None:      # granular runs start an instance of their own
            self.lammps = None
            return
        self.lammps = Instance(["-log", str(self.workdir / "log.lammps"), "-screen", "none",
                                "-nocite"], group_communicator())
        self.lmp = self.lammps.lmp          # the leader's part: global values, thermo
        self.F0, self.L0, self.x0 = self.units.F0, self.units.L0, self.units.x0
        self.force_floor = self.units.force_floor
        self._write_data(model)
        dim = model.dim
        pot = model.potential
        self._cmd("units lj", f"dimension {dim}",
                  "boundary f f p" if dim == 2 else "boundary f f f",
                  "atom_style bond", "atom_modify map array sort 0 0.0",
                  "special_bonds lj/coul 1.0 1.0 1.0", "comm_modify cutoff 0.0",
                  "bond_style harmonic" if pot.name == "harmonic" else
                  f"bond_style table spline {TABLE_POINTS}",
                  f"read_data {self.workdir / 'model.data'}",
                  "thermo 0", THERMO_STYLE, "thermo_modify norm no")
        if dim == 2:
            self._cmd("fix plane all enforce2d")
        self._cmd("fix masses all property/atom rmass")
        self._check_bonds(model)
        self._set_coefficients(model)
        if model.contact is not None:
            self._define_contacts()
        self._cmd(*self.options["commands"])
        self._applied = None

    def _write_data(self, model):
        n, m, dim = model.n, len(model.bonds), model.dim
        r0 = model.rest_length / self.L0
        levels = model.chi_map.levels
        uniform = np.ptp(r0) <= 1e-9 * r0.mean()
        self.pair_table = levels is not None and uniform and model.table is None
        if model.potential.name != "harmonic" and not self.pair_table:
            raise UnsupportedCase(
                f"engine 'lammps': the {model.potential.name} potential is tabulated per bond "
                "type (bond_style table), so it needs a chi map with levels and equal rest "
                "lengths; set design.chi_map: {levels: 20} (lepton, the alternative, re-parses "
                "every expression every step: ~0.5 ms per bond type per step, measured)")
        if model.contact is not None and levels is None:
            raise UnsupportedCase(
                "engine 'lammps': Hertz contacts are tabulated per pair of particle types "
                "(pair_style table), so they need a chi map with levels; set design.chi_map: "
                "{levels: 20}")
        n_types = 1 if levels is None else len(levels)
        n_btypes = model.chi_map.n_pairs if self.pair_table else m
        x = np.zeros((n, 3))
        x[:, :dim] = self.x0
        lo, hi = box(x, dim, np.ptp(x[:, :dim], axis=0).max() + 10 * model.length_scale / self.L0)
        atom_types = np.zeros(n, dtype=int)
        bond_types = np.zeros(m, dtype=int) if self.pair_table else np.arange(m)
        write_data(self.workdir / "model.data", x, lo, hi, atom_types, n_types, model.bonds,
                   bond_types, n_btypes)
        self.r0 = r0

    def _check_bonds(self, model):
        """Fails unless LAMMPS holds exactly the model's bonds; they are retyped later by key
        (min * n + max of the 0-based ids; ranks.retype_bonds), wherever LAMMPS keeps them."""
        owner, partner = self._call("bonds")
        a, b, n = owner - 1, partner - 1, model.n
        key = np.sort(np.minimum(a, b) * n + np.maximum(a, b))
        self._keys = model.bonds[:, 0] * n + model.bonds[:, 1]   # sorted: find_bonds lexsorts
        if not np.array_equal(key, self._keys):
            raise EngineError(self.name, f"LAMMPS holds {len(key)} bonds, the model "
                              f"{len(self._keys)}: the topology does not match the model")
        self._level = None

    def _retype(self, broken=()):
        """Bond types from the current levels (pair table) or the model bonds' own, with the
        bonds of `broken` (model bond indices) switched off."""
        self._call("retype_bonds", self.model.n, self._keys, self._level,
                   len(self.model.chi_map.levels) if self._level is not None else 0,
                   np.sort(self._keys[np.asarray(broken, dtype=int)]))

    def _coeff(self, btype, k, r0):
        return f"bond_coeff {btype} {0.5 * k:.17g} {r0:.17g}"   # harmonic: K = k / 2

    def _write_tables(self, model, intensities):
        """One bond_style table per bond type (write_table): E = k g(s), F = -k g'(s)."""
        pot, r0 = model.potential, self.r0[0]
        a = pot.a * self.L0
        # a saturating side (constant force) may stretch far at equilibrium: cover +-0.5 r0 in
        # tension and compression (50 % strain); an exponential side never goes past ~30 / a
        soft_c, soft_t = SATURATING[pot.name]
        lo = -0.5 * r0 if soft_c else -min(EXP_SIDE / a, 0.5 * r0)
        hi = 0.5 * r0 if soft_t else min(EXP_SIDE / a, 0.5 * r0)
        s = np.linspace(lo, hi, TABLE_POINTS)
        idx = np.arange(1, TABLE_POINTS + 1)
        commands = []
        for t, k in enumerate(intensities):
            law = model.bond_law(np.full(TABLE_POINTS, k * model.k0))  # Lin below
            g = law.energy(s * self.L0) / self.L0 ** 2                # linear_below
            dg = law.force(s * self.L0) / self.L0
            path = self.workdir / f"bond{t + 1}.table"
            write_table(path, f"B{t + 1}", f"N {TABLE_POINTS}",
                        np.column_stack([idx, r0 + s, k * g, -k * dg]))
            commands.append(f"bond_coeff {t + 1} {path} B{t + 1}")
        return commands

    def _set_coefficients(self, model):
        if self.pair_table:
            # k / k0 of pair type 1, 2, ... (floored: see option stiffness_floor)
            k = np.maximum(model.chi_map.pair_intensities(model.penalty),
                           self.options["stiffness_floor"])
            if model.potential.name == "harmonic":
                self._cmd(*[self._coeff(t + 1, kt, self.r0[0]) for t, kt in enumerate(k)])
            else:
                self._cmd(*self._write_tables(model, k))
            self._k_applied = None
        else:
            self._k_applied = np.full(len(model.bonds), np.nan)

    def _apply_design(self, chi):
        if self._applied is not None and np.array_equal(self._applied, chi):
            return
        model = self.model
        k = np.maximum(model.bond_stiffness(chi) / model.k0, self.options["stiffness_floor"])
        self._k_solve = k
        if model.chi_map.levels is not None:
            level = model.chi_map.level_index(chi)
            self._put("type", (level + 1).astype(np.int32))
        if self.pair_table:
            self._level = level
            self._retype()
        else:
            changed = np.flatnonzero(k != self._k_applied)
            self._cmd(*[self._coeff(i + 1, k[i], self.r0[i]) for i in changed])
            self._k_applied = k
        # Jacobi preconditioning of the damped dynamics (FIRE): each particle's mass is its
        # diagonal stiffness sum_j k_ij, so a 1e12 stiffness contrast does not set the pace
        diag = jacobi_masses(model, k)
        self._put("rmass", diag)
        self._applied = chi.copy()

    # --- running --------------------------------------------------------------------------
    def _simulation_fixes(self, sim):
        """Support, imposed-displacement and load fixes for one simulation; returns fix ids."""
        commands, fixes = support_and_load_commands(self.model, sim, self.F0)
        self._cmd(*commands)
        return fixes

    @contextmanager
    def _static_state(self, sim, chi, newton):
        """LAMMPS holds design chi and the simulation's fixes while a static solve runs."""
        self._apply_design(chi)
        fixes = self._simulation_fixes(sim)
        try:
            yield StaticState(self._k_solve * self.model.k0, lambda u: self._net_force(sim, u))
        finally:
            self._cmd(*[f"unfix {f}" for f in fixes], *[f"group {f} delete" for f in fixes])

    def _net_force(self, sim, u):
        """The net force LAMMPS computes (bonds, addforce; held DOFs zeroed by setforce) at
        displacements u (case units), in case units."""
        return self._call("forces", np.ascontiguousarray(self.x0 + u / self.L0)) * self.F0

    def _minimise(self, sim, chi, start):
        """LAMMPS's own minimiser (min_style), judged by the force residual on free DOFs
        relative to the load, never below what round-off of the positions allows."""
        model, opt = self.model, self.options
        dim = model.dim
        scale = self.units.load_scale(sim)
        floor = 10 * self.force_floor / scale
        target = max(opt["force_tolerance"], floor)
        iters, residual = 0, np.inf
        dmax = opt["dmax"] * model.length_scale / self.L0
        # FIRE occasionally crawls from one start and converges in a few thousand steps from
        # another (measured): after the warm start, retry from rest with other timesteps.
        tries = ([(start, 1.0)] if start is not None else []) + \
            [(None, f) for f in (1.0, 0.8, 1.25, 0.6, 1.5, 0.5, 0.4, 2.0)]
        style = opt["min_style"]
        for u0, factor in tries[: 1 + opt["restarts"]]:
            self._place(sim, u0)
            self._cmd(f"min_style {style}",
                      f"min_modify dmax {dmax:.6g}" +
                      (f" line {opt['line_search']}" if style == "cg" else "") +
                      (f" {opt['min_modify']}" if opt["min_modify"] else ""),
                      f"timestep {opt['fire_timestep'] * factor:.6g}",
                      f"minimize 0.0 {target * scale:.6g} {opt['max_iterations']} "
                      f"{10 * opt['max_iterations']}")
            iters += int(self.lmp.extract_global("ntimestep") or 0)
            self._cmd("reset_timestep 0")
            f = self._get("f", dim)
            free = ~(model.supported | sim.imposed)
            residual = float(np.linalg.norm(f[free])) / scale
            if residual <= target:
                break
        else:
            raise ConvergenceError(
                self.name, f"simulation '{sim.name}' of case '{model.name}': {style} "
                f"minimisation stopped at relative force residual {residual:.2e} > "
                f"{target:.1e} after {iters} iterations ({1 + opt['restarts']} tries; LAMMPS: "
                f"{self._stop_reason()})",
                "use engine option static_solver: newton, raise restarts or max_iterations, or "
                "relax force_tolerance")
        xs = self._get("x", dim)
        # energies from the analytic law at LAMMPS's positions (static_result): floored bonds
        # count with what they really hold, and tabulated laws lose the table's spline offset
        # ~ k (h a)^4 / (384 a^2) per bond (7e-12 J measured at 2 um imposed displacement)
        return (xs - self.x0) * self.L0, {"solver": style, "iterations": iters,
                                          "residual": residual, "floor": floor,
                                          "warm_start": u0 is not None}

    def _run_dynamic(self, sim, chi):
        """Velocity Verlet (fix nve) with physical masses, constant loads and held DOFs."""
        if self.model.granular is not None:
            return self._run_granular(sim, chi)
        t0 = time.perf_counter()
        self._place_dynamic_state(sim, chi)
        with self._dynamic_fixes(sim):
            trajectory, records, intact = self._integrate(sim)
        model = self.model
        result = dynamic_result(model, sim, chi, trajectory,
                                {"steps": sim.steps, "broken": int((~intact).sum()),
                                 "broken_bonds": np.flatnonzero(~intact).tolist(),
                                 "seconds": time.perf_counter() - t0})
        if sim.quantities:
            result.quantities = {k: np.array([r[k] for r in records]) for k in sim.quantities}
        return result

    def _place_dynamic_state(self, sim, chi):
        """The design, physical masses and the simulation's initial displacements and velocities."""
        model, units = self.model, self.units
        T0, M0 = units.time_and_mass(sim)
        self._apply_design(chi)
        self._put("rmass", model.particle_masses(chi) / M0)
        self._applied = None            # the next static solve restores the Jacobi masses
        u0, v0 = initial_state(model, sim)
        self._put("x", self.x0 + u0 / self.L0)
        self._put("v", v0 * T0 / self.L0)

    @contextmanager
    def _dynamic_fixes(self, sim):
        """The integrator, damping, loads and held DOFs of one dynamic run, removed afterwards
        (with contacts between all particles switched on for the run only)."""
        model, units = self.model, self.units
        fixes = self._simulation_fixes(sim)
        if model.contact is not None:
            self._cmd("neigh_modify exclude none")
        self._cmd("fix integrate all nve", "timestep 1.0", "reset_timestep 0")
        if sim.damping:
            self._cmd(f"fix damp all viscous {units.viscous_coefficient(model, sim):.17g}")
        try:
            yield
        finally:
            if model.contact is not None:
                self._cmd("neigh_modify exclude group all all")
            self._cmd("unfix integrate", *(["unfix damp"] if sim.damping else []),
                      *[f"unfix {f}" for f in fixes],
                      *[f"group {f} delete" for f in fixes], "reset_timestep 0")

    def _integrate(self, sim):
        """Run the steps, recording every `record_every` and breaking bonds every `break_every`.

        Returns the trajectory, the recorded quantities and the mask of bonds left intact.
        """
        model = self.model
        T0, _ = self.units.time_and_mass(sim)
        breakable = model.break_strain is not None
        intact = np.ones(len(model.bonds), dtype=bool)
        steps, us, vs, alive, records = [], [], [], [], []
        try:
            done, fresh = 0, True
            while True:
                x = self._get("x", model.dim)
                u = (x - self.x0) * self.L0
                if breakable:
                    # bonds past the break strain are switched off (LAMMPS skips bonds of type
                    # <= 0 when it rebuilds its bond list at the next run's set-up)
                    gone = bonds_to_break(model, u, intact)
                    if gone.any():
                        intact &= ~gone
                        self._retype(np.flatnonzero(~intact))
                        fresh = True
                if done % sim.record_every == 0 or done >= sim.steps:
                    steps.append(done)
                    us.append(u)
                    vs.append(self._get("v", model.dim) * self.L0 / T0)
                    alive.append(intact.copy())
                    if sim.quantities:      # a new thermo style: the next run needs set-up
                        records.append(self._quantities(sim))
                        fresh = True
                if done >= sim.steps:
                    break
                to_record = sim.record_every - done % sim.record_every
                n = min(to_record, sim.steps - done,
                        self.options["break_every"] if breakable else to_record)
                self._cmd(f"run {n} pre {'yes' if fresh else 'no'} post no")
                done, fresh = done + n, False
        finally:
            if breakable and not intact.all():
                self._retype()
        trajectory = Trajectory(np.array(steps), np.array(us), np.array(vs),
                                np.array(alive) if breakable else None)
        return trajectory, records, intact

    def _quantities(self, sim):
        """The simulation's engine quantities now, in case units: {name: value}. Each is an
        equal-style variable printed by thermo, so the computes it uses are current; a `run 0`
        first brings them up to date where no run has ended at this state yet."""
        if not sim.quantities:
            return {}
        names = {k: f"deto_q_{k}" for k in sim.quantities}
        self._cmd(*[f"variable {names[k]} equal {expr}" for k, (expr, _) in sim.quantities.items()],
                  "thermo_style custom step pe " + " ".join(f"v_{v}" for v in names.values()),
                  "thermo_modify norm no", "run 0 post no")
        last = self.lmp.last_thermo()
        self._cmd(THERMO_STYLE, "thermo_modify norm no")
        return {k: float(last[f"v_{names[k]}"]) * self.units.unit_of(dim, sim)
                for k, (_, dim) in sim.quantities.items()}

    def _define_contacts(self):
        """Hertz contacts between all particles closer than D (bonded or not), one table per
        pair of chi levels with the modulus penalised like the bonds (Eq. 3.18). Defined once;
        neighbour exclusion switches them off outside dynamic runs."""
        model, n = self.model, 1000
        D = model.length_scale / self.L0
        k = model.chi_map.pair_intensities(model.penalty)
        scale = hertz_scale(model, 1.0, 1.0) * k * self.L0 ** 1.5 / self.F0   # internal units
        # deep overlaps stay in the table: LAMMPS stops a run at a pair closer than its first
        # distance, and near-void particles (contact modulus ~chi_min^2p E0) pass through each
        # other, in an impact down to 8e-5 D (measured). The cutoff sits just inside D so that
        # pairs at their rest distance D (zero force) never land on the table's last interval
        r = np.linspace(1e-7 * D, D, n)
        overlap = np.maximum(D - r, 0.0)
        for t, c in enumerate(scale):
            write_table(self.workdir / f"contact{t + 1}.table", f"H{t + 1}",
                        f"N {n} R {r[0]:.17g} {r[-1]:.17g}",
                        np.column_stack([np.arange(1, n + 1), r, 0.4 * c * overlap ** 2.5,
                                         c * overlap ** 1.5]))
        L = len(model.chi_map.levels)
        ti, tj = np.triu_indices(L)

        def coeff(a, b):
            t = model.chi_map.pair_index(a, b) + 1
            return f"pair_coeff {a + 1} {b + 1} {self.workdir / f'contact{t}.table'} H{t} " \
                f"{(1 - 1e-9) * D:.17g}"
        self._cmd(f"pair_style table linear {n}", *[coeff(a, b) for a, b in zip(ti, tj)],
                  f"neighbor {0.2 * D:.6g} bin", "neigh_modify every 1 delay 0 check yes",
                  "neigh_modify exclude group all all")

    def _place(self, sim, start):
        """Positions at the start of a minimisation: `start` (case units) or rest, plus the
        imposed displacements; velocities zero."""
        self._put("x", self.x0 + self._start(sim, start))
        self._put("v", np.zeros((self.model.n, 3)))

    def _run_granular(self, sim, chi):
        """A granular run (granular_family.py) in an instance of its own, on this rank."""
        def execute(script):
            log = self.workdir / "granular.log"
            lmp = self._lammps_class(cmdargs=["-log", str(log), "-screen", "none", "-nocite"],
                                     comm=self_communicator())
            try:
                lmp.file(str(script))
            except Exception as e:
                raise EngineError(self.name, f"granular simulation '{sim.name}' of case "
                                  f"'{self.model.name}': {e}", FIX_HINT) from None
            finally:
                lmp.close()
            return log.read_text(errors="replace")
        return run_granular(self.model, sim, chi, "lammps", self.workdir, execute)

    def _stop_reason(self):
        try:
            lines = (self.workdir / "log.lammps").read_text(errors="replace").splitlines()
            return next(ln.strip() for ln in reversed(lines) if "Stopping criterion" in ln)
        except (OSError, StopIteration):
            return "no stopping criterion in the log"

    def close(self):
        lammps = getattr(self, "lammps", None)
        if lammps is not None:
            lammps.close()
            self.lammps = self.lmp = None
        super().close()
