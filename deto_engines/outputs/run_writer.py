"""The optimiser's observer that writes a run's files: run.json at the start, history.csv and
dumps as it goes, result files, pictures and the report page at the end (or of the last design
when interrupted). Its own module, above output (the files) and report (the page), which it
puts together."""
import csv
import json
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..optimisation.binary import grey_level
from ..optimisation.objectives import simulations_run
from ..common.units import objective_dimension
from .output import (HISTORY_COLUMNS, atomic_write_text, case_units, column, design_title,
                     lattice_text, material_summary, plot_convergence, plot_design, plot_stress,
                     result_warnings, simulation_dimension, solver_summary, units_entry,
                     write_dump, write_vtu)
from .report import write_run_report


def thresholded_summary(thresholded):
    """The 0-1 design's figures for result.json (its objective, or why the engine could not
    carry it)."""
    if thresholded is None:
        return None
    out = {k: v for k, v in thresholded.items() if k not in ("chi", "evaluation")}
    if "evaluation" in thresholded:
        out["solver"] = solver_summary(thresholded["evaluation"])
        out["warnings"] = result_warnings(thresholded["evaluation"])
    return out



class RunWriter:
    """Optimiser observer that writes everything under one output directory: run.json at the
    start, history.csv and dumps as it goes, result files, pictures and report.html at the
    end, and pictures and report.html of the last design evaluated when interrupted."""

    def __init__(self, directory, model, engine_name, dump_every=10, provenance=None,
                 constraints=()):
        from .. import __version__
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "dumps").mkdir(exist_ok=True)
        self.model, self.engine_name, self.dump_every = model, engine_name, dump_every
        self.provenance = {"deto_version": __version__,   # versions, options, case, fingerprint
                           **dict(provenance or {})}
        self.constraints = constraints     # the optimiser's: their simulations are run too
        self.sim_names = simulations_run(model, constraints)
        self.rows, self.last = [], None    # the history so far; (it, chi, evaluation) last seen

    def _row(self, r):
        return [r["iteration"], f"{r['objective']:.12g}", f"{r['volume_fraction']:.12g}",
                "" if np.isnan(r["change"]) else f"{r['change']:.6g}", f"{r['seconds']:.4f}"] + \
            [f"{r['simulations'][s]:.12g}" for s in self.sim_names]

    def _header(self):
        """history.csv's headings, with the case's units (column)."""
        model, units = self.model, case_units(self.model)
        sims = {s.name: s for s in model.simulations}
        dims = {"objective": objective_dimension(model.simulations)}
        return [column(n, units, dims.get(n, d)) for n, d in HISTORY_COLUMNS] + \
            [column(n, units, simulation_dimension(sims[n])) for n in self.sim_names]

    def _write_history(self, rows, mode):
        """history.csv opened for each write, so that the file on disk is always the one
        written to (a checkout or copy that replaces it during a run does not cut it off)."""
        with open(self.dir / "history.csv", mode, newline="") as fh:
            csv.writer(fh).writerows(rows)

    def _run_summary(self):
        """run.json: what the run is (case, particles, engine, versions, units), written at
        its start, so that a page of an interrupted run can say it."""
        model, case = self.model, self.model.case
        where = {} if case is None else {"case_data": case.raw, "case_path": str(
            Path(case.path).resolve()) if case.path else None}
        return {"case": model.name, "engine": self.engine_name, "lattice": lattice_text(model),
                "dim": model.dim, "n_particles": model.n, "n_bonds": len(model.bonds),
                "simulations": self.sim_names, "dump_every": self.dump_every,
                "units": units_entry(model, self.sim_names),
                "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                **self.provenance, **where}

    def on_start(self, model, history, max_iterations):
        atomic_write_text(self.dir / "run.json", json.dumps(self._run_summary(), indent=2,
                                                             default=str) + "\n")
        self.rows = list(history)
        self._write_history([self._header()] + [self._row(r) for r in history], "w")

    def on_iteration(self, it, chi, evaluation, row):
        self._write_history([self._row(row)], "a")
        self.rows.append(row)
        self.last = (it, np.array(chi), evaluation)
        if self.dump_every and it % self.dump_every == 0:
            write_dump(self._dump_path(it), self.model, chi, evaluation, it)

    def _dump_path(self, it):
        return self.dir / "dumps" / f"design.{it:05d}.lammpstrj"

    def _pictures(self, chi, evaluation, objective, note=""):
        """design.png, stress.png and convergence.png of one design."""
        model = self.model
        plot_design(self.dir / "design.png", model, chi,
                    design_title(model, self.engine_name, objective, note))
        plot_stress(self.dir / "stress.png", model, chi, evaluation)
        plot_convergence(self.dir / "convergence.png", self.rows, case_units(model),
                         objective_dimension(model.simulations))

    def on_interrupt(self):
        """Ctrl-C or SIGTERM: the last design evaluated is dumped and drawn and the page
        written, so that an interrupted run shows where it got to (the checkpoint resumes it)."""
        if self.last is not None:
            it, chi, evaluation = self.last
            if not self._dump_path(it).is_file():
                write_dump(self._dump_path(it), self.model, chi, evaluation, it)
            self._pictures(chi, evaluation, self.rows[-1]["objective"],
                           f"interrupted at iteration {it}")
        write_run_report(self.dir, self.model, series=False)

    def on_finish(self, result):
        model = self.model
        np.save(self.dir / "chi.npy", result.chi)
        write_dump(self._dump_path(result.iterations), model, result.chi, result.evaluation,
                   result.iterations)
        write_dump(self.dir / "final.lammpstrj", model, result.chi, result.evaluation,
                   result.iterations)
        write_vtu(self.dir / "final.vtu", model, result.chi, result.evaluation)
        summary = {"case": model.name, "engine": self.engine_name,
                   "iterations": result.iterations, "converged": result.converged,
                   "stopped_by": result.stopped_by, "final_objective": result.final_objective,
                   "final_simulations": result.history[-1]["simulations"],
                   "volume_fraction": float(result.chi[model.design_mask].mean()),
                   "wall_seconds": result.wall_seconds, "n_particles": model.n,
                   "n_bonds": len(model.bonds), "warnings": result_warnings(result.evaluation),
                   "grey_level": grey_level(model, result.chi),
                   "thresholded": thresholded_summary(result.thresholded),
                   "constraints": [{"simulation": c.simulation, "max": c.max,
                                    "value": result.history[-1]["simulations"][c.simulation]}
                                   for c in self.constraints],
                   "materials": material_summary(model, result.chi),
                   "solver": solver_summary(result.evaluation),
                   "units": units_entry(model, self.sim_names),
                   "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                   **self.provenance}
        atomic_write_text(self.dir / "result.json", json.dumps(summary, indent=2) + "\n")
        if result.thresholded is not None:
            np.save(self.dir / "chi_thresholded.npy", result.thresholded["chi"])
        self.rows = list(result.history)
        self._pictures(result.chi, result.evaluation, result.final_objective)
        write_run_report(self.dir, model)
