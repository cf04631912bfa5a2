"""The Engine protocol: what every DEM backend answers.

An engine is built once for a model (`setup`), then evaluates designs. `evaluate` returns one
SimulationResult per simulation of the case and caches them against the design (the chi the
engine actually uses, i.e. after the chi map), like an ASE calculator caches against atoms.
Backends implement `_build` and `_run`; everything generic lives here.
"""
import math
import os
import shutil
import tempfile
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..common.errors import EngineError, UnsupportedCase
from ..physics.mechanics import above_rest, max_bond_strain
from ..physics.supports import check_supported
from ..common.trust import unsafe_text


WORKDIR_MARK = ".deto-engine-folder"   # written in every engine folder: its maker's pid


def machine_variable(engine, option):
    """The environment variable that sets an engine's program option on this machine."""
    return "DETO_" + "".join(c if c.isalnum() else "_" for c in f"{engine}_{option}").upper()


def _remove_orphaned_workdirs():
    """Temporary engine folders (deto-<engine>-<pid>-*) whose process is gone: left by a run
    that was killed before it could clean up. Only folders this project made are touched: a
    folder of this user's holding the mark file with the pid of its name."""
    for path in Path(tempfile.gettempdir()).glob("deto-*-*-*"):
        pid = path.name.split("-")[2]
        mark = path / WORKDIR_MARK
        try:
            ours = (pid.isdigit() and int(pid) != os.getpid() and not path.is_symlink()
                    and path.stat().st_uid == os.getuid() and mark.is_file()
                    and not mark.is_symlink() and mark.read_text().strip() == pid)
        except OSError:
            continue
        if not ours:
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(path, ignore_errors=True)
        except PermissionError:      # another user's live process
            pass


@dataclass(frozen=True)
class Capabilities:
    """What an engine can do; a case asking for anything else fails before any solve."""
    simulation_types: frozenset = frozenset({"static"})
    dimensions: frozenset = frozenset({2, 3})
    potentials: frozenset = frozenset({"harmonic"})
    load_kinds: frozenset = frozenset({"force", "displacement"})
    chi_maps: frozenset = frozenset({"continuous", "levels"})
    breakable_bonds: bool = False
    contacts: bool = False
    granular: bool = False               # granular beds (case section granular, motion loads)
    quantities: str | None = None        # the language of engine quantities, e.g. "LAMMPS variable"
    damping: bool = False                # viscous damping in dynamic runs (simulation.damping)
    level_columns: frozenset = frozenset()   # chi-map columns applied per level in dynamic runs
    spans_ranks: bool = False            # one instance over a --ranks-per-engine group (follow)
    scripts: str | None = None           # the input language run_script takes, e.g. "LAMMPS input"

    def problems(self, model, simulations=None):
        """Human-readable list of what `model` needs and these capabilities lack, for its
        `simulations` (default all of them)."""
        sims = model.simulations if simulations is None else simulations
        dynamic = any(s.type == "dynamic" for s in sims)
        out = []
        if model.dim not in self.dimensions:
            out.append(f"{model.dim}D models (supports {sorted(self.dimensions)}D)")
        if model.potential.name not in self.potentials:
            out.append(f"potential '{model.potential.name}' (supports {sorted(self.potentials)})")
        kind = "continuous" if model.chi_map.continuous else "levels"
        if kind not in self.chi_maps:
            out.append(f"{kind} chi maps (supports {sorted(self.chi_maps)})")
        if model.break_strain is not None and not self.breakable_bonds and dynamic:
            out.append("breakable bonds (interaction.break_strain)")
        if model.contact is not None and not self.contacts and dynamic:
            out.append("contacts (interaction.contact)")
        if model.granular is not None and not self.granular:
            out.append("granular beds (case section granular)")
        lacking = sorted(set(model.level_columns) - self.level_columns)
        if lacking and dynamic:
            out.append(f"per-level chi map columns {lacking} in dynamic runs (applies "
                       f"{sorted(self.level_columns) or 'none'}; LAMMPS applies mass)")
        for s in sims:
            if s.quantities and self.quantities is None:
                out.append(f"engine quantities (simulation '{s.name}' quantities: "
                           f"{sorted(s.quantities)})")
            if s.damping and not self.damping:
                out.append(f"viscous damping (simulation '{s.name}' damping)")
            if s.type not in self.simulation_types:
                out.append(f"{s.type} simulation '{s.name}' (supports {sorted(self.simulation_types)})")
            used = {"force": s.force.any(), "displacement": s.imposed.any(),
                    "velocity": s.velocity.any(), "motion": s.driven is not None}
            for k, v in used.items():
                if v and k not in self.load_kinds:
                    out.append(f"{k} loads in simulation '{s.name}' (supports {sorted(self.load_kinds)})")
        return out


@dataclass
class SimulationResult:
    """What one simulation returns for objectives and sensitivities.

    bond_energy: (m,) energy of each model bond at the end state, in model bond order.
    displacement: (n, dim) final minus initial positions.
    external_work: sum F . u of the imposed forces.
    strain_energy: total bond energy U_tot.
    series: for dynamic runs, arrays step, time, kinetic, strain, work, total.
    info: engine diagnostics (iterations, residual, seconds, ...).
    """
    bond_energy: np.ndarray
    displacement: np.ndarray
    external_work: float
    strain_energy: float
    reaction: np.ndarray | None = None
    series: dict | None = None           # dynamic runs: energies over time (dynamics.py)
    info: dict = field(default_factory=dict)
    quantities: dict | None = None       # engine quantities a simulation declared, case units


def static_result(model, sim, chi, displacement, info, quantities=None):
    """The SimulationResult of an equilibrium an engine found, with every bond's energy from
    the case's law and true stiffness k0 chi_i^p chi_j^p at those positions: an engine that
    solved with floored stiffness or tabulated laws reports what the design really holds.
    The reactions are the internal forces on the supported and imposed DOFs."""
    from ..physics.mechanics import internal_force
    f_int, energy = internal_force(model, model.bond_stiffness(chi), displacement)
    return SimulationResult(bond_energy=energy, displacement=displacement,
                            external_work=float(np.sum(sim.force * displacement)),
                            strain_energy=float(energy.sum()),
                            reaction=np.where(model.supported | sim.imposed, f_int, 0.0),
                            info=info, quantities=quantities or None)


@dataclass
class Evaluation:
    chi: np.ndarray                      # chi the engine used (after the chi map)
    results: dict                        # simulation name -> SimulationResult


class Engine(ABC):
    """Abstract DEM engine. Subclasses set `name`, `capabilities` and implement the hooks."""

    name = "abstract"
    capabilities = Capabilities()
    default_options = {}

    option_choices = {}     # option -> the values it may take
    option_ranges = {}      # option -> (lo, hi): a number in (lo, hi] (None allowed if default)
    program_options = frozenset()   # options that start programs or run raw engine commands

    def __init_subclass__(cls, **kwargs):
        """A backend declares only its own options, choices, ranges and program options; its
        bases' are merged in (its own win), so a DemEngine backend keeps the static solver's."""
        super().__init_subclass__(**kwargs)
        for attr in ("default_options", "option_choices", "option_ranges"):
            merged = {}
            for base in reversed(cls.__mro__):
                merged.update(base.__dict__.get(attr, {}))
            setattr(cls, attr, merged)
        cls.program_options = frozenset().union(
            *(base.__dict__.get("program_options", ()) for base in cls.__mro__))

    def __init__(self, **options):
        unknown = set(options) - set(self.default_options)
        if unknown:
            raise UnsupportedCase(f"engine '{self.name}' has no option(s) {sorted(unknown)}; "
                                  f"known options: {sorted(self.default_options)}")
        for key, value in options.items():
            self._check_option(key, value)
        whole = {k for k, v in self.default_options.items()       # 1e4 given for an integer
                 if isinstance(v, int) and not isinstance(v, bool) and k not in self.option_choices}
        self.options = {**self.machine_defaults(),
                        **{k: int(v) if k in whole else v for k, v in options.items()}}
        self.model = None
        self._cache = None

    # --- discovery ------------------------------------------------------------------------
    @classmethod
    def machine_defaults(cls):
        """The default options with this machine's programs: a program option whose default
        is a path or a name (an executable, an interpreter, a library folder) is taken from
        the environment variable DETO_<ENGINE>_<OPTION> where set, e.g. DETO_LIGGGHTS_EXECUTABLE
        or DETO_YADE_PYTHON, as ASE's calculators take their commands from the environment.
        A case file cannot set them without the user's consent (registry.engine_for_case)."""
        out = dict(cls.default_options)
        for key in cls.program_options:
            if isinstance(out.get(key), (str, type(None))):
                value = os.environ.get(machine_variable(cls.name, key))
                if value:
                    out[key] = value
        return out

    @classmethod
    def availability(cls):
        """(available, version, reason): whether this engine can run on this machine."""
        return True, None, ""

    # --- lifecycle ------------------------------------------------------------------------
    def setup(self, model):
        """Build the engine's model once; fails early if the case needs what it lacks or a static
        simulation leaves a part free to move as a rigid body (the same check on every engine).
        A simulation of weight 0 is not run by an optimisation (unless a constraint bounds it):
        what it needs is checked when it is asked for."""
        self._refuse(model, [s for s in model.simulations if s.weight != 0])
        check_supported(model, self.name)
        self.model = model
        self._cache = None
        self._build(model)
        return self

    def _refuse(self, model, simulations):
        problems = self.capabilities.problems(model, simulations)
        if problems:
            raise UnsupportedCase(f"engine '{self.name}' cannot run case '{model.name}': it does "
                                  "not support " + "; ".join(problems))

    def close(self):
        """Release processes, files and libraries. Safe to call twice. A backend releases its
        own, then calls super().close() (which removes the engine folder)."""
        self._remove_workdir()

    # --- hooks a backend may provide --------------------------------------------------------
    @classmethod
    def follow(cls, group):
        """Run on the non-leading ranks of a --ranks-per-engine group whose leader announced
        this engine (deto_engines.parallel.mpi.lead_group): take part in the leader's instances until
        it sends stop, then return 0. Engines with Capabilities.spans_ranks provide it."""
        raise NotImplementedError(f"engine '{cls.name}' does not span ranks")

    @classmethod
    def run_script(cls, commands, groups=()):
        """Run an input script in the engine's own language (Capabilities.scripts) without a
        case: what `deto import-deto` builds a deck's geometry with. Returns the engine's
        particles and the named groups' members (engines/lammps/script.py)."""
        raise NotImplementedError(f"engine '{cls.name}' runs no input scripts")

    def _check_option(self, key, value):
        """An option's value against its declared choices, or the type of its default (a
        default of None takes anything): a clear error instead of a failure deep in a solve."""
        default, expected = self.default_options[key], None
        if key == "keep_directory":
            if value is not None and (not isinstance(value, str) or not value):
                expected = "a folder path"
        elif key in self.option_choices:
            if not isinstance(value, (str, int, float)) or value not in self.option_choices[key]:
                expected = f"one of {sorted(self.option_choices[key])}"
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                expected = "true or false"
        elif isinstance(default, (int, float)):
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not number or not math.isfinite(value) or value < 0:
                expected = "a finite number >= 0"
            elif isinstance(default, int) and value != int(value):
                expected = "a whole number"
        elif isinstance(default, str):
            if not isinstance(value, str):
                expected = "a string"
            elif key not in self.program_options and unsafe_text(value):
                expected = ("engine command words on one line (no quotes, #, ;, $, |, &, <, >, "
                            "braces or backquotes)")
        elif isinstance(default, list):
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                expected = "a list of strings"
        if not expected and key in self.option_ranges and value is not None:
            lo, hi = self.option_ranges[key]
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not number or not lo < value <= hi:
                expected = f"a number in ({lo:g}, {hi:g}]"
        if expected:
            raise UnsupportedCase(f"engine '{self.name}': option {key} (engine.options.{key} "
                                  f"or --engine-option {key}=...): expected {expected}, got "
                                  f"{value!r}")

    def _make_workdir(self, prefix):
        """The folder for an engine's input files and logs: always a temporary one this
        project makes and names, so that no text from a case reaches a file name an engine
        opens. With option keep_directory its files are copied there on close."""
        keep = self.options.get("keep_directory")
        if keep:
            Path(keep).mkdir(parents=True, exist_ok=True)   # fails now, not after the run
        _remove_orphaned_workdirs()
        self._workdir = Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-"))
        (self._workdir / WORKDIR_MARK).write_text(f"{os.getpid()}\n")
        return self._workdir

    def _remove_workdir(self):
        """Copy the engine folder's files to keep_directory (if set), then remove it."""
        path, self._workdir = getattr(self, "_workdir", None), None
        if path is None:
            return
        try:
            keep = self.options.get("keep_directory")
            if keep:
                for f in path.iterdir():
                    if f.name != WORKDIR_MARK and f.is_file() and not f.is_symlink():
                        shutil.copyfile(f, Path(keep) / f.name)
        finally:
            shutil.rmtree(path, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    # --- evaluation -----------------------------------------------------------------------
    def evaluate(self, chi, names=None):
        """Run the case's simulations (or those in `names`) on design chi, cached on the chi the
        engine uses and the simulations asked for."""
        self._require_setup("evaluate")
        used = self.model.chi_map.quantise(self._design(chi))
        sims = [s for s in self.model.simulations if names is None or s.name in names]
        self._refuse(self.model, [s for s in sims if s.weight == 0])
        if self._cache is not None and np.array_equal(self._cache.chi, used) and \
                set(self._cache.results) == {s.name for s in sims}:
            return self._cache
        results = {s.name: self._checked(s, self._run(s, used)) for s in sims}
        self._cache = Evaluation(used, results)
        return self._cache

    def simulate(self, name, chi, start=None):
        """One simulation on design chi, uncached: what finite differences perturb. `start`
        (static simulations): the equilibrium displacements (n, dim) of a nearby design, which
        the solve continues, so that a perturbed design stays on its base design's branch
        (from rest, a design at large strain can reach another equilibrium); an engine that
        cannot continue a state solves from rest."""
        self._require_setup("simulate")
        sim = next((s for s in self.model.simulations if s.name == name), None)
        if sim is None:
            raise KeyError(f"case '{self.model.name}' has no simulation '{name}'")
        if start is None or sim.type != "static":
            return self._solve(sim, chi)
        start = np.asarray(start, dtype=float)
        if start.shape != (self.model.n, self.model.dim) or not np.isfinite(start).all():
            raise ValueError(f"engine '{self.name}': start has shape {start.shape} or values "
                             f"that are not finite, expected finite ({self.model.n}, "
                             f"{self.model.dim}) displacements")
        return self._solve(sim, chi, start)

    def solve_static(self, sim, chi):
        """One static solve of a SimulationModel that keeps a simulation's name and supports
        but may scale its loads (a point of a loading path): uncached, and warm-started from
        the previous solve of that name, so a path is followed step by step."""
        self._require_setup("solve_static")
        if sim.type != "static":
            raise UnsupportedCase(f"simulation '{sim.name}' is {sim.type}: a loading path is "
                                  "a sequence of static solves")
        return self._solve(sim, chi)

    def _require_setup(self, caller):
        if self.model is None:
            raise RuntimeError(f"engine '{self.name}': call setup(model) before {caller}()")

    def _solve(self, sim, chi, start=None):
        """One checked, uncached run of `sim` on chi (after the chi map), from rest or the
        engine's warm start, or continuing the displacements `start`."""
        used = self.model.chi_map.quantise(self._design(chi))
        result = self._run(sim, used) if start is None else self._continue(sim, used, start)
        return self._checked(sim, result)

    def _design(self, chi):
        """chi as an array of the model's particles, each value finite and in [chi_min, 1]: a
        design from a script or a file (the command line checks its own) is checked here, so
        that no engine solves with a negative or absent stiffness."""
        chi = np.asarray(chi, dtype=float)
        if chi.shape != (self.model.n,):
            raise ValueError(f"chi has shape {chi.shape}, expected ({self.model.n},)")
        lo, hi = self.model.chi_min * (1 - 1e-9), 1.0 + 1e-9
        bad = ~(np.isfinite(chi) & (chi >= lo) & (chi <= hi))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"engine '{self.name}': chi of {int(bad.sum())} particle(s) outside "
                             f"[design.chi_min = {self.model.chi_min:g}, 1], e.g. particle "
                             f"{i + 1}: {float(chi[i])!r}")
        return chi

    def _checked(self, sim, result):
        """What every static result must satisfy, whatever the engine: finite values, and under
        dead loads a total potential U - F.u at or below the undeformed state's (a stable
        equilibrium minimises it; above 0 is a saddle or a spurious state). Bond strains past
        the case's interaction.max_strain are kept but flagged in info['warnings']."""
        if sim.type != "static":
            return result
        u = result.displacement
        if not (np.all(np.isfinite(u)) and np.isfinite(result.strain_energy)
                and np.isfinite(result.external_work)):
            raise EngineError(self.name, f"simulation '{sim.name}' of case '{self.model.name}':"
                              " the engine returned non-finite displacements or energies",
                              "check the loads and supports; the design may be a mechanism")
        if (sim.force.any() or (sim.imposed & (sim.displacement != 0)).any()) and \
                result.strain_energy == 0.0:
            raise EngineError(self.name, f"simulation '{sim.name}' of case '{self.model.name}':"
                              " the loads leave no strain energy that double precision holds",
                              "the loads are too small for this stiffness: scale them (or k0) "
                              "up; objectives and designs scale with them")
        potential = above_rest(sim, result.strain_energy, result.external_work)
        if potential is not None:
            raise EngineError(
                self.name, f"simulation '{sim.name}' of case '{self.model.name}': total "
                f"potential U - F.u = {potential:.3e} is above the undeformed state's 0 "
                f"(U = {result.strain_energy:.3e}, F.u = {result.external_work:.3e}): a "
                "saddle or spurious equilibrium, not a stable one",
                "follow the loading path (engine option min_load_steps) or "
                "lower the load")
        strain = max_bond_strain(self.model, u)
        result.info["max_bond_strain"] = strain
        if strain > self.model.max_strain:
            result.info.setdefault("warnings", []).append(
                f"simulation '{sim.name}': bond strains up to {strain:.0%}, beyond "
                f"interaction.max_strain {self.model.max_strain:.0%}: outside the small-strain "
                "bond model")
        return result

    @abstractmethod
    def _build(self, model):
        """Create the engine-side model (particles, bonds, supports) once."""

    @abstractmethod
    def _run(self, simulation, chi):
        """Run one simulation on quantised chi and return a SimulationResult."""

    def _continue(self, simulation, chi, start):
        """A static simulation on quantised chi from the displacements `start` (simulate):
        engines with a static solver of the core override it; others solve from rest."""
        return self._run(simulation, chi)
