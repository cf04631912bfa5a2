"""Result files people can open: CSV history, JSON summary, chi.npy, PNGs, OVITO-readable dumps."""
import csv
import json
import os
import socket
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from .binary import grey_level
from .errors import DetoError
from .local_volume import LocalVolume
from .mechanics import particle_stress
from .objectives import simulations_run


def result_warnings(evaluation):
    """The engines' warnings about an evaluation's results (e.g. bond strains past 50 %)."""
    if evaluation is None:
        return []
    return [w for r in evaluation.results.values() for w in r.info.get("warnings", [])]


SOLVER_KEYS = ("solver", "iterations", "steps", "load_steps", "damped", "relaxed", "saddles_left",
               "residual", "displacement_error", "objective_error", "floor", "stability",
               "warm_start", "max_bond_strain", "seconds")


def solver_summary(evaluation):
    """What each simulation's last solve reported: solver, iterations, residual, errors."""
    if evaluation is None:
        return {}
    return {name: {k: (float(v) if isinstance(v, np.floating) else v)
                   for k, v in r.info.items() if k in SOLVER_KEYS}
            for name, r in evaluation.results.items()}


def atomic_write_text(path, text):
    tmp = Path(str(path) + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


LOCK = ".deto-run.lock"


@contextmanager
def output_lock(directory):
    """One run per output folder: a lock file naming its holder (pid, host, start) for the
    run's length. A second run on the folder is refused with the holder's name; a lock left by
    a process of this host that is gone is taken over."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname(),
          "started": datetime.now(timezone.utc).isoformat(timespec="seconds")}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            break
        except FileExistsError:
            holder = _lock_holder(path)
            if holder is not None:
                raise DetoError(f"{directory}: another deto run writes here (pid "
                                f"{holder.get('pid')} on {holder.get('host')}, since "
                                f"{holder.get('started')}; lock file {path}): wait for it to "
                                "end or use another output folder") from None
            path.unlink(missing_ok=True)       # its holder is gone
    else:
        raise DetoError(f"{directory}: could not take the lock file {path}")
    with os.fdopen(fd, "w") as fh:
        json.dump(me, fh)
    try:
        yield path
    finally:
        path.unlink(missing_ok=True)


def _lock_holder(path):
    """The holder of lock file `path` if it may still run (None: a stale lock)."""
    try:
        holder = json.loads(path.read_text())
        pid = int(holder["pid"])
    except (OSError, ValueError, KeyError, TypeError):
        return {"pid": "?", "host": "?", "started": "?"}   # being written, or not ours to judge
    if holder.get("host") != socket.gethostname():
        return holder
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass
    return holder


def particle_fields(model, chi, evaluation):
    """{name: (n,) or (n, 3) array} of what the outputs show per particle: type, radius, chi,
    and per simulation the displacement and the hydrostatic / von Mises stress (Eq. 3.14-3.16,
    tension > 0). `type` is the chi-map level (1-based) for level maps; 1 = design,
    2 = non-design otherwise."""
    n, dim = model.n, model.dim
    types = np.where(model.design_mask, 1, 2) if model.chi_map.continuous else \
        model.chi_map.level_index(chi) + 1
    out = {"type": types, "radius": 0.5 * model.diameters, "chi": np.asarray(chi, dtype=float)}
    k = model.bond_stiffness(chi)
    for name, res in (evaluation.results.items() if evaluation else []):
        _, hyd, vm = particle_stress(model, k, res.displacement)
        u = np.zeros((n, 3))
        u[:, :dim] = res.displacement
        tag = name.replace(" ", "_")
        out.update({f"u_{tag}": u, f"shyd_{tag}": hyd, f"svm_{tag}": vm})
    return out


def _positions3(model):
    pos = np.zeros((model.n, 3))
    pos[:, :model.dim] = model.positions
    return pos


def write_dump(path, model, chi, evaluation, timestep=0):
    """LAMMPS-style text dump (OVITO): id type x y z radius chi, then per simulation
    ux uy uz shyd svm. Positions are the initial ones (the design)."""
    pos, fields = _positions3(model), particle_fields(model, chi, evaluation)
    cols, names = [np.arange(1, model.n + 1), fields.pop("type"), pos[:, 0], pos[:, 1],
                   pos[:, 2]], ["id", "type", "x", "y", "z"]
    for name, v in fields.items():
        if v.ndim == 2:
            tag = name[2:]
            cols += [v[:, 0], v[:, 1], v[:, 2]]
            names += [f"ux_{tag}", f"uy_{tag}", f"uz_{tag}"]
        else:
            cols.append(v)
            names.append(name)
    lo, hi = pos.min(0) - 0.5 * model.diameters.max(), pos.max(0) + 0.5 * model.diameters.max()
    lines = ["ITEM: TIMESTEP", str(timestep), "ITEM: NUMBER OF ATOMS", str(model.n),
             "ITEM: BOX BOUNDS ss ss ss"] + [f"{a:.10g} {b:.10g}" for a, b in zip(lo, hi)]
    lines.append("ITEM: ATOMS " + " ".join(names))
    table = np.column_stack(cols)
    fmt = ["%d", "%d"] + ["%.10g"] * (table.shape[1] - 2)
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
        np.savetxt(fh, table, fmt=fmt)


def write_vtu(path, model, chi, evaluation):
    """The design as a VTK unstructured grid of vertices (ParaView): the fields of
    particle_fields as point data, displacements as vectors."""
    import meshio
    pos = _positions3(model)
    cells = [("vertex", np.arange(model.n).reshape(-1, 1))]
    meshio.write(str(path), meshio.Mesh(pos, cells,
                                        point_data=particle_fields(model, chi, evaluation)))


def draw_design(fig, ax, model, chi, bed=True):
    """Particles shaded by chi (2D: disks to scale; 3D: the body's solid particles,
    chi > 0.5); in 2D a granular bed's grains in sand colour and its walls in grey around the
    body (bed=False: the body alone)."""
    p, d = model.positions, float(np.median(model.diameters))
    g, body = model.granular, model.body
    if model.dim == 2:
        shown = p if bed else p[body]
        ax.set_xlim(shown[:, 0].min() - d, shown[:, 0].max() + d)
        ax.set_ylim(shown[:, 1].min() - d, shown[:, 1].max() + d)
        ax.set_aspect("equal")
        fig.canvas.draw()
        ppd = ax.transData.transform([(d, 0)])[0][0] - ax.transData.transform([(0, 0)])[0][0]
        size = (ppd * 72 / fig.dpi * model.diameters / d) ** 2
        if g is not None and bed:
            for mask, colour in ((g.grains, "#e8d9b5"), (g.walls, "0.55")):
                ax.scatter(p[mask, 0], p[mask, 1], s=size[mask], color=colour, linewidths=0)
        ax.scatter(p[body, 0], p[body, 1], c=chi[body], cmap="gray_r", vmin=0, vmax=1,
                   s=size[body], linewidths=0)
        ax.axis("off")
    else:
        solid = (chi > 0.5) & body
        ax.scatter(*p[solid].T, c=chi[solid], cmap="gray_r", vmin=0, vmax=1, s=4)
        ax.set_box_aspect(np.ptp(p[body], axis=0) + d)


def pyplot():
    """matplotlib.pyplot on the file-only Agg backend (no display needed), imported when a
    picture is drawn: the package itself does not need matplotlib to load."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def projection(model, chi, axis):
    """(image, extent) of chi averaged along `axis` over a grid of one diameter: an X-ray of a
    3D design, in which members show without hiding one another."""
    p, d = model.positions, float(np.median(model.diameters))
    a, b = [k for k in range(3) if k != axis]
    lo = p.min(0)
    i = np.floor((p[:, a] - lo[a]) / d + 0.5).astype(int)
    j = np.floor((p[:, b] - lo[b]) / d + 0.5).astype(int)
    total = np.zeros((j.max() + 1, i.max() + 1))
    count = np.zeros_like(total)
    np.add.at(total, (j, i), chi)
    np.add.at(count, (j, i), 1.0)
    image = np.where(count > 0, total / np.maximum(count, 1.0), 0.0)
    extent = (lo[a] - d / 2, lo[a] + (i.max() + 0.5) * d, lo[b] - d / 2, lo[b] + (j.max() + 0.5) * d)
    return image, extent


def plot_design(path, model, chi, title=""):
    """design.png: 2D, the particles to scale; 3D, the solid particles in perspective and the
    mean chi along each axis (three projections)."""
    plt = pyplot()
    p, d = model.positions, float(np.median(model.diameters))
    if model.dim == 2:
        span = p.max(0) - p.min(0) + d
        fig, ax = plt.subplots(figsize=(8, max(2.0, 8 * span[1] / span[0])))
        draw_design(fig, ax, model, chi)
        ax.set_title(title)
    else:
        fig = plt.figure(figsize=(11, 8))
        ax = fig.add_subplot(2, 2, 1, projection="3d")
        draw_design(fig, ax, model, chi)
        ax.set_title("solid particles (chi > 0.5)", fontsize=9)
        for k, (axis, name) in enumerate(((2, "along z (x-y)"), (1, "along y (x-z)"),
                                          (0, "along x (y-z)"))):
            image, extent = projection(model, np.asarray(chi, dtype=float), axis)
            a2 = fig.add_subplot(2, 2, k + 2)
            a2.imshow(image, origin="lower", extent=extent, cmap="gray_r", vmin=0, vmax=1,
                      interpolation="nearest")
            a2.set_title(f"mean chi {name}", fontsize=9)
            a2.set_aspect("equal")
        fig.suptitle(title)
        fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_stress(path, model, chi, evaluation):
    """stress.png: the solid particles (chi > 0.5) coloured by hydrostatic stress (Eq. 3.15,
    tension red, compression blue), one panel per simulation, as the thesis draws its 3D
    cantilever (Fig. 5.3c). The colour scale is symmetric at the 98th percentile of |stress|,
    so a few loaded or clamped particles do not wash the members out."""
    plt = pyplot()
    fields = particle_fields(model, chi, evaluation)
    names = [name for name in fields if name.startswith("shyd_")]
    if not names:
        return
    body = model.body                        # bond stress: grains have no bonds
    solid = (np.asarray(chi) > 0.5) & body
    p, d = model.positions, float(np.median(model.diameters))
    three = model.dim == 3
    fig = plt.figure(figsize=(7 * len(names), 6 if three else 3.5))
    for k, name in enumerate(names):
        ax = fig.add_subplot(1, len(names), k + 1, **({"projection": "3d"} if three else {}))
        hyd = fields[name][solid]
        limit = float(np.percentile(np.abs(hyd), 98)) if hyd.size else 1.0
        art = ax.scatter(*p[solid].T, c=hyd, cmap="coolwarm", vmin=-limit, vmax=limit,
                         s=4 if three else 8, linewidths=0)
        if three:
            ax.set_box_aspect(np.ptp(p[body], axis=0) + d)
        else:
            ax.set_aspect("equal")
            ax.axis("off")
        ax.set_title(f"hydrostatic stress, {name[5:]}", fontsize=9)
        fig.colorbar(art, ax=ax, shrink=0.6)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_convergence(path, history):
    plt = pyplot()
    it = [r["iteration"] for r in history]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(it, [r["objective"] for r in history], "-k")
    a1.set_ylabel("objective J")
    a2.semilogy(it[1:], [max(r["change"], 1e-16) for r in history[1:]], "-b")
    a2.set_ylabel("max |chi change|")
    a2.set_xlabel("iteration")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_rows(path, rows):
    """A CSV of dict rows, the columns every key in order of first appearance; returns them."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    return keys


def write_curve(directory, title, curve):
    """curve.csv (one row per load step), curve.json (the figures) and curve.png."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    rows = curve["rows"]
    write_rows(directory / "curve.csv", rows)
    figures = {k: v for k, v in curve.items() if k != "rows"}
    atomic_write_text(directory / "curve.json", json.dumps(figures, indent=2) + "\n")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    d = [r["drive"] for r in rows]
    y = [r["response"] for r in rows]
    if curve["kind"] == "displacement":
        ax.plot(d, y, "o-", ms=3)
        ax.set_xlabel("imposed displacement")
        ax.set_ylabel("force")
    else:
        ax.plot(y, d, "o-", ms=3)
        ax.set_xlabel("displacement (work-conjugate to the load)")
        ax.set_ylabel("load")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(directory / "curve.png", dpi=120)
    plt.close(fig)


def _thresholded_summary(thresholded):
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
    """Optimiser observer that writes everything under one output directory."""

    def __init__(self, directory, model, engine_name, dump_every=10, provenance=None):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        (self.dir / "dumps").mkdir(exist_ok=True)
        self.model, self.engine_name, self.dump_every = model, engine_name, dump_every
        self.provenance = dict(provenance or {})     # versions, options, case, fingerprint
        self.sim_names = simulations_run(model, model.case.optimiser.constraints
                                         if model.case else ())

    def _row(self, r):
        return [r["iteration"], f"{r['objective']:.12g}", f"{r['volume_fraction']:.12g}",
                "" if np.isnan(r["change"]) else f"{r['change']:.6g}", f"{r['seconds']:.4f}"] + \
            [f"{r['simulations'][s]:.12g}" for s in self.sim_names]

    def _write_history(self, rows, mode):
        """history.csv opened for each write, so that the file on disk is always the one
        written to (a checkout or copy that replaces it during a run does not cut it off)."""
        with open(self.dir / "history.csv", mode, newline="") as fh:
            csv.writer(fh).writerows(rows)

    def on_start(self, model, history, max_iterations):
        header = ["iteration", "objective", "volume_fraction", "change", "seconds"]
        self._write_history([header + self.sim_names] + [self._row(r) for r in history], "w")

    def on_iteration(self, it, chi, evaluation, row):
        self._write_history([self._row(row)], "a")
        if self.dump_every and it % self.dump_every == 0:
            write_dump(self.dir / "dumps" / f"design.{it:05d}.lammpstrj", self.model, chi,
                       evaluation, it)

    def on_finish(self, result):
        model = self.model
        np.save(self.dir / "chi.npy", result.chi)
        write_dump(self.dir / "dumps" / f"design.{result.iterations:05d}.lammpstrj", model,
                   result.chi, result.evaluation, result.iterations)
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
                   "thresholded": _thresholded_summary(result.thresholded),
                   "constraints": [{"simulation": c.simulation, "max": c.max,
                                    "value": result.history[-1]["simulations"][c.simulation]}
                                   for c in (model.case.optimiser.constraints
                                             if model.case else [])],
                   "materials": material_summary(model, result.chi),
                   "solver": solver_summary(result.evaluation),
                   "finished": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                   **self.provenance}
        atomic_write_text(self.dir / "result.json", json.dumps(summary, indent=2) + "\n")
        if result.thresholded is not None:
            np.save(self.dir / "chi_thresholded.npy", result.thresholded["chi"])
        plot_design(self.dir / "design.png", model, result.chi,
                    f"{model.name} ({self.engine_name}): J = {result.final_objective:.4g}")
        plot_stress(self.dir / "stress.png", model, result.chi, result.evaluation)
        plot_convergence(self.dir / "convergence.png", result.history)


def material_summary(model, chi):
    """Per material (several only): its volume fraction against the target and, with a local
    limit, the largest local mean chi over it."""
    if len(model.groups) < 2:
        return {}
    out = {}
    for g in model.groups:
        row = {"volume_fraction": float(np.asarray(chi)[g.mask].mean()), "target": g.fraction}
        if g.local_radius is not None:
            row["local_max"] = g.local_max
            row["largest_local_mean_over_max"] = LocalVolume(
                model.positions, g.mask, g.local_radius, g.local_max).largest(chi)
        out[g.name] = row
    return out
