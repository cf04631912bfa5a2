"""YADE adapter: a YADE session in its own process (session.py), driven over JSON lines.

The scene is built once per case; each evaluation sends the bond stiffnesses of the design, the
particle masses, the start positions and the loads. Static equilibrium is damped dynamic
relaxation (YADE's NewtonIntegrator, local damping) with each particle's mass set to its
diagonal stiffness sum_j k_ij and dt = 1 in internal units, stopped by the force residual on
free DOFs relative to the load, never by YADE's unbalancedForce (which counts reactions); or
(the default) YADE's forces at given positions driven to zero by the core's Newton corrector.
"""
import functools
import glob
import os
import subprocess
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from deto_engines.backend import Capabilities, ConvergenceError, DemEngine, EngineUnavailable, \
    JsonLineWorker, StaticState, Trajectory, dynamic_result, initial_state, jacobi_masses, \
    row_groups

SESSION = Path(__file__).with_name("session.py")
HINT = "check the case's supports and loads, or the yade engine options (max_steps, " \
       "wall_seconds, force_tolerance); the session log is kept with option keep_directory"


def _default_yade_path():
    found = sorted(glob.glob("/usr/lib/*/yade-double/py")) + sorted(glob.glob("/usr/lib/*/yade/py"))
    return found[0] if found else ""


@functools.lru_cache(maxsize=None)
def _probe(python, yade_path):
    if not Path(python).is_file():
        return False, None, (f"{python} not found (YADE needs Debian's python3; set "
                             "DETO_YADE_PYTHON to another)")
    if not yade_path or not Path(yade_path).is_dir():
        return False, None, ("YADE is not installed: apt-get install -y yade (or set "
                             "DETO_YADE_YADE_PATH to its py folder)")
    code = f"import sys; sys.path.insert(0, {yade_path!r}); import yade.config; " \
           "print(yade.config.version)"
    try:
        out = subprocess.run([python, "-c", code], capture_output=True, text=True, timeout=60,
                             env={**os.environ, "OMP_NUM_THREADS": "1"})
    except (OSError, subprocess.TimeoutExpired) as e:
        return False, None, f"cannot run {python}: {e}"
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        return False, None, f"YADE does not import under {python}: {last}"
    return True, f"YADE {out.stdout.strip().splitlines()[-1]} ({yade_path})", ""


class YadeEngine(DemEngine):
    name = "yade"
    capabilities = Capabilities(simulation_types=frozenset({"static", "dynamic"}),
                                potentials=frozenset({"harmonic"}),
                                load_kinds=frozenset({"force", "displacement", "velocity"}),
                                chi_maps=frozenset({"continuous", "levels"}))
    default_options = {                   # and DemEngine's (static_solver newton: YADE's
                                          # forces driven to zero by the core; relaxation:
                                          # damped dynamics)
        "python": "/usr/bin/python3",     # the interpreter YADE was built for
        "yade_path": None,                # YADE's py folder (default: Debian's yade-double)
        "force_tolerance": 1e-6,          # relaxation: |residual|_2 on free DOFs / the load
        "damping": 0.1,                   # NewtonIntegrator local damping (0.1..0.7 measured)
        "timestep": 1.0,                  # internal units with Jacobi masses (stable below ~1.4)
        "check_every": 200,               # steps between residual checks
        "max_steps": 2_000_000,
        "stall_steps": 400_000,           # steps without a 1 % better residual = stalled
        "wall_seconds": 900.0,            # per static solve, checked by the session
        "request_timeout": None,          # the adapter's limit per request (wall_seconds + 60)
        "keep_directory": None,
    }

    program_options = {"python", "yade_path"}     # options that make a case file code (registry)
    option_choices = {"static_solver": {"newton", "relaxation"}}
    option_ranges = {"force_tolerance": (0.0, 1e-2),
                     "request_timeout": (0.0, 1e6), "wall_seconds": (0.0, 1e6)}

    @classmethod
    def availability(cls):
        opts = cls.machine_defaults()
        return _probe(opts["python"], opts["yade_path"] or _default_yade_path())

    def _build_engine(self, model):
        opt = self.options
        ok, _, reason = _probe(opt["python"], opt["yade_path"] or _default_yade_path())
        if not ok:
            raise EngineUnavailable(f"engine 'yade': {reason}")
        self.workdir = self._make_workdir("deto-yade-")
        self.worker = JsonLineWorker(
            self.name, [opt["python"], str(SESSION), opt["yade_path"] or _default_yade_path()],
            self.workdir / "session.log", env={**os.environ, "OMP_NUM_THREADS": "1"}, hint=HINT)
        self.worker.request("build", 120.0, dim=model.dim, positions=self.units.x0.tolist(),
                            radii=(0.5 * model.diameters / self.units.L0).tolist(),
                            bonds=model.bonds.tolist())

    def _held_and_forces(self, sim):
        held = self.model.supported | sim.imposed
        return ([(int(j), "".join(a for a, h in zip("xyz", row) if h))
                 for j, row in enumerate(held) if row.any()],
                [(vec.tolist(), idx.tolist()) for vec, idx in row_groups(sim.force / self.units.F0)])

    @contextmanager
    def _static_state(self, sim, chi, newton):
        """YADE's session holds the design's bond stiffness, supports and loads."""
        k = self.model.bond_stiffness(chi)
        if newton:
            held, forces = self._held_and_forces(sim)
            self.worker.request("design", 120.0, stiffness=(k / self.model.k0).tolist(),
                                held=held, forces=forces)
        yield StaticState(k, self._net_force)

    def _net_force(self, u):
        """YADE's net force on every body at displacements u (case units), in case units."""
        units = self.units
        reply = self.worker.request("forces", 120.0, positions=(units.x0 + u / units.L0).tolist())
        return np.asarray(reply["forces"]) * units.F0

    def _minimise(self, sim, chi, start):
        """YADE's damped dynamic relaxation with Jacobi masses, to the force tolerance or the
        round-off floor, whichever is higher."""
        model, opt, units = self.model, self.options, self.units
        k = model.bond_stiffness(chi) / model.k0
        held, forces = self._held_and_forces(sim)
        u = self._start(sim, start)
        scale = units.load_scale(sim)
        floor = 10 * units.force_floor / scale
        target = max(opt["force_tolerance"], floor)
        reply = self.worker.request(
            "static", opt["request_timeout"] or opt["wall_seconds"] + 60.0, stiffness=k.tolist(),
            mass=jacobi_masses(model, k).tolist(), start=(units.x0 + u).tolist(),
            held=held, forces=forces,
            tolerance=target * scale, check_every=opt["check_every"],
            max_steps=opt["max_steps"], stall_steps=opt["stall_steps"],
            wall_seconds=opt["wall_seconds"], damping=opt["damping"], dt=opt["timestep"])
        residual = reply["residual"] / scale
        if reply["status"] != "converged":
            raise ConvergenceError(
                self.name, f"simulation '{sim.name}' of case '{model.name}': damped relaxation "
                f"{reply['status']} after {reply['steps']} steps at relative force residual "
                f"{residual:.2e} > {target:.1e}",
                "use engine option static_solver: newton, raise max_steps / wall_seconds or "
                "relax force_tolerance")
        u = (np.asarray(reply["positions"]) - units.x0) * units.L0
        return u, {"solver": "relaxation", "steps": reply["steps"], "residual": residual,
                   "floor": floor, "engine_seconds": reply["seconds"]}

    def _run_dynamic(self, sim, chi):
        model, units, t0 = self.model, self.units, time.perf_counter()
        T0, M0 = units.time_and_mass(sim)
        u0, v0 = initial_state(model, sim)
        held, forces = self._held_and_forces(sim)
        reply = self.worker.request(
            "dynamic", self.options["request_timeout"] or self.options["wall_seconds"] + 60.0,
            stiffness=(model.bond_stiffness(chi) / model.k0).tolist(),
            mass=(model.masses / M0).tolist(), start=(units.x0 + u0 / units.L0).tolist(),
            velocity=(v0 * T0 / units.L0).tolist(), held=held, forces=forces,
            steps=sim.steps, record_every=sim.record_every)
        steps = np.array([r[0] for r in reply["records"]])
        u = (np.array([r[1] for r in reply["records"]]) - units.x0) * units.L0
        v = np.array([r[2] for r in reply["records"]]) * units.L0 / T0
        return dynamic_result(model, sim, chi, Trajectory(steps, u, v),
                              {"steps": sim.steps, "seconds": time.perf_counter() - t0,
                               "engine_seconds": reply["seconds"]})

    def close(self):
        worker = getattr(self, "worker", None)
        if worker is not None:
            worker.close()
            self.worker = None
        super().close()
