"""Result files people can open: CSV history, JSON summary, chi.npy, PNGs, OVITO-readable dumps."""
import csv
import json
import os
import re
import socket
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ..common.errors import DetoError
from ..optimisation.local_volume import LocalVolume
from ..physics.mechanics import particle_stress
from ..common.trust import folder_name, refuse_links
from ..common.units import OBJECTIVE_DIMENSIONS, Units, objective_dimension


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
    refuse_links(directory)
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
        tag = folder_name(name)          # a column and XML attribute name: plain characters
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


def case_units(model):
    """The model's unit system (its case's `units`)."""
    return model.units


def quantity(value, units, dimension, dim=3, fmt=".4g"):
    """'0.1127 J' (a stated unit), '0.1127 [energy (case units)]' or '0.1127' (a pure
    number): a figure in a title or a page says what it is."""
    unit = units.of(dimension, dim)
    text = format(value, fmt)
    return text if not unit else f"{text} {unit}" if units.stated else f"{text} [{unit}]"


def draw_design(fig, ax, model, chi, bed=True, marks=False):
    """Particles shaded by chi (2D: disks to scale; 3D: the body's solid particles,
    chi > 0.5); in 2D a granular bed's grains in sand colour and its walls in grey around the
    body (bed=False: the body alone); marks=True adds the supports and loads (draw_boundary).
    Returns the chi artist, for a colour bar."""
    p, d = model.positions, float(np.median(model.diameters))
    g, body = model.granular, model.body
    arrows = boundary_arrows(model) if marks else []
    if model.dim == 2:
        shown = np.vstack([p if bed else p[body]] + [tail for *_, tail, _ in arrows])
        ax.set_xlim(shown[:, 0].min() - d, shown[:, 0].max() + d)
        ax.set_ylim(shown[:, 1].min() - d, shown[:, 1].max() + d)
        ax.set_aspect("equal")
        fig.canvas.draw()
        ppd = ax.transData.transform([(d, 0)])[0][0] - ax.transData.transform([(0, 0)])[0][0]
        size = (ppd * 72 / fig.dpi * model.diameters / d) ** 2
        if g is not None and bed:
            for mask, colour in ((g.grains, "#e8d9b5"), (g.walls, "0.55")):
                ax.scatter(p[mask, 0], p[mask, 1], s=size[mask], color=colour, linewidths=0)
        art = ax.scatter(p[body, 0], p[body, 1], c=chi[body], cmap="gray_r", vmin=0, vmax=1,
                         s=size[body], linewidths=0)
        ax.axis("off")
    else:
        solid = (chi > 0.5) & body
        art = ax.scatter(*p[solid].T, c=chi[solid], cmap="gray_r", vmin=0, vmax=1, s=4)
        ax.set_box_aspect(np.ptp(p[body], axis=0) + d)
        label_axes_3d(ax, case_units(model))
    if marks:
        draw_boundary(ax, model, arrows)
    return art


def label_axes_3d(ax, units):
    """x, y, z axis labels with the length unit and few ticks: a 3D view has no other scale,
    and crowded tick labels run into the labels."""
    from matplotlib.ticker import MaxNLocator
    for axis, name in zip((ax.xaxis, ax.yaxis, ax.zaxis), "xyz"):
        axis.set_label_text(units.label(name, "length"), fontsize=8)
        axis.labelpad = 10 if name == "z" else 6
        axis.set_major_locator(MaxNLocator(4))
    ax.tick_params(labelsize=7)


MAX_ARROWS = 12      # per simulation and kind: a distributed load is shown, not hidden


def _spread(indices, most=MAX_ARROWS):
    """At most `most` of `indices`, evenly spread (a load over 200 particles reads as 12)."""
    return indices if len(indices) <= most else \
        indices[np.linspace(0, len(indices) - 1, most).round().astype(int)]


def boundary_marks(model):
    """What the design figure marks, as ([(label, indices, filled)], [(label, colour,
    indices, directions)]): held particles (every axis, or some: a roller) and, per
    simulation, the particles it loads (force, imposed displacement, initial velocity,
    driven motion) with the directions of their loads. A granular bed's walls are left out."""
    body = model.body
    held = model.supported & body[:, None]
    for s in model.simulations:                 # a displacement held at zero is a support
        held = held | (s.imposed & (s.displacement == 0) & body[:, None])
    supports = [("support (every axis held)", np.flatnonzero(held.all(1)), True),
                ("support (some axes held)", np.flatnonzero(held.any(1) & ~held.all(1)),
                 False)]
    loads, colours = [], ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange")
    for k, s in enumerate(model.simulations):
        shown = {"force": s.force, "imposed displacement": np.where(s.imposed, s.displacement, 0),
                 "initial velocity": s.velocity,
                 "driven motion": s.motion if s.motion is not None else np.zeros_like(s.force)}
        for kind, vec in shown.items():
            idx = _spread(np.flatnonzero(np.abs(vec).max(1) > 0))
            if idx.size:
                loads.append((f"{s.name}: {kind}", colours[k % len(colours)], idx, vec[idx]))
    return [m for m in supports if m[1].size], loads


def boundary_arrows(model):
    """[(label, colour, tails, vectors)] of the load arrows: each ends at its loaded particle,
    its length a fixed share of the body (the direction is what it shows)."""
    p = model.positions
    length = 0.12 * float(np.ptp(p[model.body], axis=0).max())
    out = []
    for label, colour, idx, vec in boundary_marks(model)[1]:
        u = vec / np.linalg.norm(vec, axis=1, keepdims=True) * length
        out.append((label, colour, p[idx] - u, u))
    return out


def draw_boundary(ax, model, arrows=None):
    """Supports as triangles on the held particles and loads as arrows (boundary_arrows),
    2D or 3D, with a legend below the figure: where the structure is held and pushed shows on
    the design."""
    supports = boundary_marks(model)[0]
    arrows = boundary_arrows(model) if arrows is None else arrows
    p = model.positions
    for label, idx, filled in supports:
        ax.scatter(*p[idx].T, marker="^", s=45, label=label, zorder=5, linewidths=1.2,
                   facecolors="tab:green" if filled else "none", edgecolors="darkgreen")
    for label, colour, tail, u in arrows:
        if model.dim == 2:
            ax.quiver(*tail.T, *u.T, angles="xy", scale_units="xy", scale=1, color=colour,
                      width=0.004, label=label, zorder=6)
        else:
            ax.quiver(*tail.T, *u.T, color=colour, label=label, arrow_length_ratio=0.3)
    if supports or arrows:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.02), fontsize=7, frameon=False,
                  ncol=min(3, len(supports) + len(arrows)))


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


def design_title(model, engine_name, objective, note=""):
    """'case (engine): J = 0.1127 J' and a note (e.g. 'interrupted at iteration 7')."""
    J = quantity(objective, case_units(model), objective_dimension(model.simulations))
    return f"{model.name} ({engine_name}): J = {J}" + (f", {note}" if note else "")


def _chi_mappable():
    """A colour-bar source for chi in [0, 1] (gray_r, as the particles are drawn)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import Normalize
    return ScalarMappable(Normalize(0, 1), "gray_r")


def plot_design(path, model, chi, title="", marks=True):
    """design.png: 2D, the particles to scale; 3D, the solid particles in perspective and the
    mean chi along each axis (three projections); a chi colour bar, and (marks) the supports
    and loads."""
    plt = pyplot()
    p, d = model.positions, float(np.median(model.diameters))
    units = case_units(model)
    if model.dim == 2:
        span = p.max(0) - p.min(0) + d
        fig, ax = plt.subplots(figsize=(8, max(2.5, 8 * span[1] / span[0])))
        # the colour bar first: the disks are sized to the axes it leaves
        fig.colorbar(_chi_mappable(), ax=ax, fraction=0.03, pad=0.02, label="chi")
        draw_design(fig, ax, model, chi, marks=marks)
        ax.set_title(title)
    else:
        fig = plt.figure(figsize=(11, 8))
        ax = fig.add_subplot(2, 2, 1, projection="3d")
        draw_design(fig, ax, model, chi, marks=marks)
        ax.set_title("solid particles (chi > 0.5)", fontsize=9)
        for k, (axis, name) in enumerate(((2, "along z (x-y)"), (1, "along y (x-z)"),
                                          (0, "along x (y-z)"))):
            image, extent = projection(model, np.asarray(chi, dtype=float), axis)
            a2 = fig.add_subplot(2, 2, k + 2)
            a2.imshow(image, origin="lower", extent=extent, cmap="gray_r", vmin=0, vmax=1,
                      interpolation="nearest")
            a, b = [units.label(c, "length") for i, c in enumerate("xyz") if i != axis]
            a2.set_xlabel(a, fontsize=8)
            a2.set_ylabel(b, fontsize=8)
            a2.tick_params(labelsize=7)
            a2.set_title(f"mean chi {name}", fontsize=9)
            a2.set_aspect("equal")
        fig.suptitle(title)
        # room between the panels: the 3D view's z labels stand right of its box
        fig.subplots_adjust(left=0.06, right=0.88, top=0.92, wspace=0.35, hspace=0.3)
        fig.colorbar(_chi_mappable(), cax=fig.add_axes((0.91, 0.25, 0.015, 0.5)), label="chi")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


CLIP_PERCENTILE = 98


def stress_scale(values):
    """(limit, extend, note) of a stress colour scale symmetric at the 98th percentile of
    |stress|, so that a few loaded or clamped particles do not wash the members out; `note`
    says so, with the full range, when values lie beyond it."""
    if not values.size:
        return 1.0, "neither", ""
    limit = float(np.percentile(np.abs(values), CLIP_PERCENTILE))
    lo, hi = float(values.min()), float(values.max())
    limit = limit or max(abs(lo), abs(hi)) or 1.0
    extend = {(True, True): "both", (True, False): "min", (False, True): "max",
              (False, False): "neither"}[(lo < -limit, hi > limit)]
    note = "" if extend == "neither" else \
        f"clipped at ±{limit:.3g} ({CLIP_PERCENTILE}th percentile of |stress|); " \
        f"full range {lo:.3g} .. {hi:.3g}"
    return limit, extend, note


def stress_label(units, dim):
    """The colour-bar label of stress, saying that 2D stress is a force per length."""
    label = units.label("hydrostatic stress", "stress", dim)
    if dim == 2 and units.stated:
        label += "\n2D: force per length (volume = area)"
    return label


def plot_stress(path, model, chi, evaluation):
    """stress.png of an evaluation: its hydrostatic stress (Eq. 3.15) per simulation."""
    fields = particle_fields(model, chi, evaluation)
    plot_stress_fields(path, model, chi, {k[5:]: v for k, v in fields.items()
                                          if k.startswith("shyd_")})


def plot_stress_fields(path, model, chi, stresses):
    """stress.png: the solid particles (chi > 0.5) coloured by hydrostatic stress
    ({simulation: (n,)}, tension red, compression blue), one panel per simulation, as the
    thesis draws its 3D cantilever (Fig. 5.3c); the scale as stress_scale sets it."""
    if not stresses:
        return
    plt = pyplot()
    body = model.body                        # bond stress: grains have no bonds
    solid = (np.asarray(chi) > 0.5) & body
    p, d = model.positions, float(np.median(model.diameters))
    three, units = model.dim == 3, case_units(model)
    span = np.ptp(p[body], axis=0) + d
    fig = plt.figure(figsize=(7 * len(stresses), 6 if three else
                              max(2.5, 6 * span[1] / span[0]) + 1.0))
    for k, (name, values) in enumerate(stresses.items()):
        ax = fig.add_subplot(1, len(stresses), k + 1, **({"projection": "3d"} if three else {}))
        hyd = np.asarray(values)[solid]
        limit, extend, note = stress_scale(hyd)
        art = ax.scatter(*p[solid].T, c=hyd, cmap="coolwarm", vmin=-limit, vmax=limit,
                         s=4 if three else 8, linewidths=0)
        if three:
            ax.set_box_aspect(np.ptp(p[body], axis=0) + d)
            label_axes_3d(ax, units)
        else:
            ax.set_aspect("equal")
            ax.axis("off")
        ax.set_title(f"hydrostatic stress (tension > 0), {name}" + (f"\n{note}" if note else ""),
                     fontsize=8)
        bar = fig.colorbar(art, ax=ax, shrink=0.6 if three else 0.9, extend=extend,
                           pad=0.16 if three else 0.03, label=stress_label(units, model.dim))
        bar.formatter.set_powerlimits((-3, 4))
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def plot_convergence(path, history, units=None, dimension="none"):
    """convergence.png: J and the design change against the iteration, with J's unit; a run
    of one or two evaluations still draws (flat or single values get a range of their own)."""
    from matplotlib.ticker import MaxNLocator
    plt = pyplot()
    units = units or Units()
    it = [r["iteration"] for r in history]
    J = [r["objective"] for r in history]
    change = [(i, r["change"]) for i, r in zip(it, history) if np.isfinite(r["change"])]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    a1.plot(it, J, "-ok" if len(it) < 3 else "-k", ms=3)
    a1.set_ylabel(units.label("objective J", dimension))
    if J and min(J) == max(J):
        pad = abs(J[0]) * 0.05 or 1.0
        a1.set_ylim(J[0] - pad, J[0] + pad)
    if change:
        x, y = zip(*change)
        y = [max(v, 1e-16) for v in y]
        a2.semilogy(x, y, "-ob" if len(x) < 3 else "-b", ms=3)
        if min(y) == max(y):
            a2.set_ylim(y[0] / 3, y[0] * 3)
    else:
        a2.text(0.5, 0.5, "no design change yet (one evaluation)", ha="center", va="center",
                transform=a2.transAxes, fontsize=9, color="0.4")
        a2.set_yticks([])
    a2.set_ylabel("max |chi change|")
    a2.set_xlabel("iteration")
    a2.xaxis.set_major_locator(MaxNLocator(integer=True))
    if len(it) == 1:
        a2.set_xlim(it[0] - 1, it[0] + 1)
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


HISTORY_COLUMNS = (("iteration", "none"), ("objective", None), ("volume_fraction", "none"),
                   ("change", "none"), ("seconds", "wall"))
_UNIT_SUFFIX = re.compile(r" \[[^\[\]]*\]$")


def column(name, units, dimension):
    """A CSV heading: 'objective [J]' where the case states a unit, else the bare name (a
    column is never labelled with a guessed unit). Wall-clock seconds are always s."""
    if dimension == "wall":
        return f"{name} [s]"
    unit = units.of(dimension)
    return f"{name} [{unit}]" if unit and units.stated else name


def read_history(path):
    """history.csv as DictReader rows keyed by the bare column names ('objective' for
    'objective [J]'): what readers of older and newer files ask for alike."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    if not rows:
        return []
    keys = [_UNIT_SUFFIX.sub("", k) for k in rows[0]]
    return [dict(zip(keys, r)) for r in rows[1:]]


def simulation_dimension(sim):
    """What a simulation's objective measures (units.OBJECTIVE_DIMENSIONS)."""
    return OBJECTIVE_DIMENSIONS.get(sim.objective, "none")


def units_entry(model, sim_names):
    """result.json's `units`: the system and the unit of each quantity the file holds ('' a
    pure number)."""
    u, sims = case_units(model), {s.name: s for s in model.simulations}
    return {"system": u.describe(), "objective": u.of(objective_dimension(model.simulations)),
            "simulations": {n: u.of(simulation_dimension(sims[n])) for n in sim_names},
            "seconds": "s", "length": u.of("length"), "force": u.of("force"),
            "stress": u.of("stress", model.dim), "volume_fraction": "", "grey_level": ""}


def lattice_text(model):
    """The case's particles in words: 'hex2d 135 x 45' or 'particles from FILE'."""
    g = model.case.geometry if model.case is not None else None
    if g is None:
        return f"{model.dim}D particles"
    if g.file is not None:
        return f"particles from {Path(g.file).name}"
    cells = [g.nelx, g.nely] + ([g.nelz] if g.lattice == "hcp3d" else [])
    return f"{g.lattice} {' x '.join(map(str, cells))}"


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
