"""report.html: one page per run that a browser opens, with everything a reader asks first.

A run's page is built from its folder alone (run.json, result.json, history.csv, the dumps,
checkpoint.npz and the pictures), so that `deto report RUN` makes it for any run, an
interrupted one or one killed outright included; pictures missing or older than the history
are drawn again from the newest dump. The page is one self-contained HTML file (pictures
embedded, no script): it can be mailed or archived alone. Beside it the run's dumps become a
ParaView time series (design.pvd of per-dump VTU files) and an animation (evolution.gif).
`deto compare` and `deto study` write a page of the same kind linking their runs' pages.
Everything a case names is data: every string on a page is escaped.
"""
import base64
import html
import json
import logging
from pathlib import Path

import numpy as np

from ..common.errors import DetoError
from .output import (SOLVER_KEYS, atomic_write_text, case_units, design_title, draw_design,
                     plot_convergence, plot_design, plot_stress_fields, pyplot, read_history)
from ..common.units import Units

log = logging.getLogger(__name__)

EMBED_LIMIT = 4_000_000      # bytes: larger pictures are linked, not embedded
MAX_FRAMES = 40              # animation frames (the dumps evenly spread, the last kept)
MAX_TABLE_ROWS = 400         # convergence-table rows shown (first and last halves)
STYLE = ("body{font-family:sans-serif;max-width:72em;margin:1em auto;padding:0 1em;"
         "color:#222}table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;"
         "padding:2px 6px;text-align:left;font-size:90%}th{background:#f3f3f3}"
         "img{max-width:100%;display:block}figure{margin:1em 0}figcaption{color:#555;font-size:90%}.warn{color:#a40}"
         "code{background:#f3f3f3;padding:0 3px}.pairs td:first-child{color:#555}")


# ---- HTML pieces: every text goes through html.escape -------------------------------------

def esc(value):
    """A value as escaped text (floats to 6 significant digits)."""
    if isinstance(value, float):
        value = format(value, ".6g")
    return html.escape("" if value is None else str(value))


def link(text, href):
    """A cell that links (table() leaves it as it is)."""
    return _Html(f'<a href="{html.escape(str(href), quote=True)}">{esc(text)}</a>')


class _Html(str):
    """Markup already escaped."""


def cell(value):
    """A table cell's markup: links as they are, anything else escaped."""
    return value if isinstance(value, _Html) else esc(value)


def table(header, rows, cls=None):
    """An HTML table of escaped cells (links kept); header None: none."""
    head = "" if header is None else \
        "<tr>" + "".join(f"<th>{cell(h)}</th>" for h in header) + "</tr>"
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r) + "</tr>" for r in rows)
    attr = f' class="{cls}"' if cls else ""
    return f"<table{attr}>{head}{body}</table>"


def pairs(rows):
    """A two-column table of (name, value), rows whose value is None left out."""
    return table(None, [(k, v) for k, v in rows if v is not None], "pairs")


def image(path, alt):
    """A captioned <img> of a picture in the page's folder: embedded (base64) up to
    EMBED_LIMIT bytes, so the page travels alone; linked beyond it; '' when there is no such
    picture."""
    path = Path(path)
    if not path.is_file():
        return ""
    kind = {".png": "image/png", ".gif": "image/gif"}[path.suffix]
    src = html.escape(path.name, quote=True) if path.stat().st_size > EMBED_LIMIT else \
        f"data:{kind};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"
    return (f'<figure><img src="{src}" alt="{html.escape(alt, quote=True)}">'
            f"<figcaption>{esc(alt)} ({esc(path.name)})</figcaption></figure>")


def page(title, sections):
    """The page: a title and (heading, html) sections, those with no html left out."""
    body = "".join(f"<h2>{esc(h)}</h2>{content}" for h, content in sections if content)
    return (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8"><title>{esc(title)}'
            f'</title><style>{STYLE}</style></head><body><h1>{esc(title)}</h1>{body}'
            "</body></html>\n")


def bullets(items, cls=""):
    """An escaped list ('' for none)."""
    if not items:
        return ""
    attr = f' class="{cls}"' if cls else ""
    return f"<ul{attr}>" + "".join(f"<li>{esc(i)}</li>" for i in items) + "</ul>"


# ---- what a run folder holds ---------------------------------------------------------------

def read_json(path):
    """A JSON file's content, or None when missing or unreadable (a page still gets made)."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def read_dump(path):
    """(timestep, {column: values}) of one frame written by output.write_dump."""
    with open(path) as fh:
        head = [next(fh) for _ in range(9)]
        table_ = np.loadtxt(fh, ndmin=2)
    names = head[8].split()[2:]
    return int(head[1]), {n: table_[:, k] for k, n in enumerate(names)}


def dumps(directory):
    """The run's dumps, by iteration."""
    out = {}
    for path in (Path(directory) / "dumps").glob("design.*.lammpstrj"):
        try:
            out[int(path.name.split(".")[1])] = path
        except ValueError:
            continue
    return dict(sorted(out.items()))


def _stale(target, *sources):
    """True when `target` is missing or older than any existing source."""
    target = Path(target)
    if not target.is_file():
        return True
    mtime = target.stat().st_mtime
    return any(Path(s).is_file() and Path(s).stat().st_mtime > mtime for s in sources)


def run_model(directory, run, result):
    """The run's model, rebuilt from the case run.json holds (or result.json's case file);
    None when neither can be read (the page then says so)."""
    from ..inputs.case import load_case, parse_case
    from ..inputs.model import Model
    info = run or result or {}
    try:
        if "case_data" in info:
            path = info.get("case_path")
            case = parse_case(info["case_data"], Path(path) if path else None,
                              {"output": {"directory": str(directory)}})
        elif info.get("case_path"):
            case = load_case(info["case_path"], {"output": {"directory": str(directory)}})
        else:
            return None
        return Model.from_case(case)
    except (DetoError, OSError) as e:
        log.warning("%s: no model for the pictures: %s", directory, e)
        return None


def _history_rows(history):
    """history.csv rows as the figures want them (numbers, change nan where empty)."""
    def num(v):
        return float(v) if v not in ("", None) else float("nan")
    return [{"iteration": int(r["iteration"]), "objective": num(r["objective"]),
             "change": num(r["change"])} for r in history]


def redraw(directory, model, history, engine_name):
    """design.png, stress.png and convergence.png again from the newest dump and the history
    (a run killed before it could draw them)."""
    d, found = Path(directory), dumps(directory)
    if found:
        it, cols = read_dump(list(found.values())[-1])
        if len(cols["chi"]) == model.n:
            J = next((float(r["objective"]) for r in history
                      if int(r["iteration"]) == it), float("nan"))
            plot_design(d / "design.png", model, cols["chi"],
                        design_title(model, engine_name, J, f"iteration {it} (last dump)"))
            plot_stress_fields(d / "stress.png", model, cols["chi"],
                               {k[5:]: v for k, v in cols.items() if k.startswith("shyd_")})
    if history:
        from ..common.units import objective_dimension
        plot_convergence(d / "convergence.png", _history_rows(history), case_units(model),
                         objective_dimension(model.simulations))


def write_pvd(directory):
    """design.pvd: the dumps as a ParaView time series (one VTU per dump, in dumps/, made
    where missing or older than its dump); its path, or None without dumps."""
    import meshio
    d, found = Path(directory), dumps(directory)
    if not found:
        return None
    entries = []
    for it, path in found.items():
        vtu = path.with_suffix(".vtu")
        if _stale(vtu, path):
            _, cols = read_dump(path)
            meshio.write(str(vtu), meshio.Mesh(
                np.column_stack([cols["x"], cols["y"], cols["z"]]),
                [("vertex", np.arange(len(cols["x"])).reshape(-1, 1))],
                point_data=dump_fields(cols)))
        entries.append(f'    <DataSet timestep="{it}" part="0" file="dumps/{vtu.name}"/>')
    text = ('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1">\n'
            "  <Collection>\n" + "\n".join(entries) + "\n  </Collection>\n</VTKFile>\n")
    atomic_write_text(d / "design.pvd", text)
    return d / "design.pvd"


def dump_fields(cols):
    """A dump's columns as VTU point data: displacements as vectors (u_<simulation>)."""
    out = {}
    for name, values in cols.items():
        if name in ("id", "x", "y", "z") or name.startswith(("uy_", "uz_")):
            continue
        if name.startswith("ux_"):
            tag = name[3:]
            out[f"u_{tag}"] = np.column_stack([values, cols[f"uy_{tag}"], cols[f"uz_{tag}"]])
        else:
            out[name] = values
    return out


def write_animation(directory, model):
    """evolution.gif: the design at each dump (at most MAX_FRAMES), made where missing or
    older than the newest dump; its path, or None without two dumps or pillow."""
    from matplotlib.animation import PillowWriter
    d, found = Path(directory), dumps(directory)
    target = d / "evolution.gif"
    if len(found) < 2 or not PillowWriter.isAvailable():
        return None
    if not _stale(target, *found.values()):
        return target
    keys = list(found)
    keys = [keys[i] for i in sorted(set(np.linspace(0, len(keys) - 1, MAX_FRAMES)
                                        .round().astype(int)))]
    plt = pyplot()
    span = np.ptp(model.positions, axis=0) + np.median(model.diameters)
    fig = plt.figure(figsize=(6, max(2.0, 6 * span[1] / span[0])) if model.dim == 2
                     else (6, 5))
    writer = PillowWriter(fps=3)
    with writer.saving(fig, str(target), dpi=80):
        for it in keys:
            _, cols = read_dump(found[it])
            if len(cols["chi"]) != model.n:
                continue
            fig.clear()
            ax = fig.add_subplot(111, **({"projection": "3d"} if model.dim == 3 else {}))
            draw_design(fig, ax, model, cols["chi"])
            ax.set_title(f"{model.name}: iteration {it}", fontsize=9)
            writer.grab_frame()
    plt.close(fig)
    return target


def picture_01(directory, model):
    """design_thresholded.png: the 0-1 design the run ended by evaluating."""
    d = Path(directory)
    chi_path = d / "chi_thresholded.npy"
    if chi_path.is_file() and _stale(d / "design_thresholded.png", chi_path):
        chi = np.load(chi_path)
        if len(chi) == model.n:
            plot_design(d / "design_thresholded.png", model, chi,
                        f"{model.name}: the 0-1 design (thresholded)")


# ---- the run's page ------------------------------------------------------------------------

def _units(info):
    """The units entry of run.json / result.json (or one saying none is known)."""
    return (info or {}).get("units") or {"system": Units().describe(), "objective": "",
                                         "simulations": {}}


def _value(value, unit):
    """A number with its unit for a page ('' unit: a pure number)."""
    if value is None:
        return None
    text = format(value, ".6g") if isinstance(value, (int, float)) else str(value)
    return f"{text} {unit}" if unit else text


def _status(d, run, result, history, finished):
    """A paragraph: finished (how it stopped) or interrupted (where, and how to go on)."""
    if finished:
        return (f"<p>Finished: {esc(result['iterations'])} iterations, stopped by "
                f"<code>{esc(result['stopped_by'])}</code>"
                f"{' (converged)' if result.get('converged') else ''}, "
                f"{esc(round(result['wall_seconds'], 1))} s.</p>")
    at = history[-1]["iteration"] if history else "-"
    state = _json_checkpoint(d / "checkpoint.npz")
    case = (run or {}).get("case_path") or "CASE"
    resume = f" <code>deto run {esc(case)} --resume --out {esc(d)}</code> continues it from " \
        f"its checkpoint (iteration {esc(state)})." if state is not None else ""
    return (f'<p class="warn">Not finished: interrupted, or still running, after iteration '
            f"{esc(at)}; the pictures show the last design evaluated or dumped.{resume}</p>")


def _json_checkpoint(path):
    """The iteration a checkpoint resumes at, or None."""
    try:
        with np.load(path) as z:
            return int(z["iteration"])
    except (OSError, ValueError, KeyError):
        return None


def _summary(run, result):
    """The case-summary table."""
    info = {**(run or {}), **(result or {})}
    return pairs([("case", info.get("case")), ("case file", info.get("case_path")),
                  ("lattice", info.get("lattice")), ("particles", info.get("n_particles")),
                  ("bonds", info.get("n_bonds")), ("engine", info.get("engine")),
                  ("engine version", info.get("engine_version")),
                  ("deto version", info.get("deto_version")),
                  ("units", _units(info)["system"]), ("fingerprint", info.get("fingerprint")),
                  ("started", info.get("started")), ("finished", info.get("finished"))])


def _results(result, units):
    """The final design's and the 0-1 design's figures, each with its unit."""
    if result is None:
        return ""
    sims = units.get("simulations", {})
    rows = [("objective J", _value(result["final_objective"], units["objective"]))]
    rows += [(f"simulation {k}", _value(v, sims.get(k, "")))
             for k, v in result.get("final_simulations", {}).items()]
    rows += [("volume fraction", _value(result.get("volume_fraction"), "")),
             ("grey level", _value(result.get("grey_level"), ""))]
    rows += [(f"constraint {c['simulation']} <= {c['max']:g}",
              _value(c["value"], sims.get(c["simulation"], ""))) for c in result.get(
                  "constraints", [])]
    t = result.get("thresholded")
    if t:
        rows += [("0-1 design: objective J", _value(t.get("objective"), units["objective"])
                  if "objective" in t else f"not carried: {t.get('error')}"),
                 ("0-1 design: volume fraction", _value(t.get("volume_fraction"), "")),
                 ("0-1 design: evaluation time", _value(t.get("seconds"), "s"))]
    return pairs(rows)


def _solver(result):
    """Per simulation, what its last solve reported (the final design's and the 0-1 one's)."""
    if result is None:
        return ""
    rows = [(f"{k}", v) for k, v in (result.get("solver") or {}).items()]
    rows += [(f"{k} (0-1 design)", v) for k, v in
             ((result.get("thresholded") or {}).get("solver") or {}).items()]
    keys = [k for k in SOLVER_KEYS if any(k in v for _, v in rows)]
    return table(["simulation"] + keys, [[n] + [v.get(k, "") for k in keys] for n, v in rows]) \
        if rows else ""


def _history_table(history, headers):
    """The convergence table (the first and last MAX_TABLE_ROWS / 2 rows of a long run)."""
    if not history:
        return ""
    half = MAX_TABLE_ROWS // 2
    shown = history if len(history) <= MAX_TABLE_ROWS else history[:half] + history[-half:]
    note = "" if shown is history else \
        f"<p>{len(history) - len(shown)} rows in between left out (history.csv has all).</p>"
    return "<details><summary>every iteration</summary>" + \
        table(headers, [list(r.values()) for r in shown]) + note + "</details>"


FILES = ("history.csv", "result.json", "run.json", "chi.npy", "chi_thresholded.npy",
         "final.vtu", "design.pvd", "final.lammpstrj", "evolution.gif", "checkpoint.npz")


def _files(d):
    """Links to the run's files beside the page."""
    return "<ul>" + "".join(f"<li>{link(f, f)}</li>" for f in FILES
                            if (d / f).is_file()) + "</ul>"


def _headers(path):
    """history.csv's headings as written (with their units)."""
    try:
        with open(path) as fh:
            return next(iter(fh), "").strip().split(",")
    except OSError:
        return []


def write_run_report(directory, model=None, series=True):
    """report.html of a run folder (finished, interrupted or killed), with any picture the
    run could not draw and (series) design.pvd and evolution.gif; returns its path. `model`:
    the run's, when at hand (else rebuilt from run.json; without it the page has what is on
    disk). series=False keeps an interrupted run's exit quick (`deto report` adds them)."""
    d = Path(directory)
    run, result = read_json(d / "run.json"), read_json(d / "result.json")
    history = read_history(d / "history.csv") if (d / "history.csv").is_file() else []
    finished = result is not None and bool(history) and \
        int(history[-1]["iteration"]) == result.get("iterations")
    model = model if model is not None else run_model(d, run, result)
    engine = (run or result or {}).get("engine", "")
    notes = []
    if model is not None:
        if history and any(_stale(d / f, d / "history.csv") for f in ("design.png",
                                                                        "convergence.png")):
            redraw(d, model, history, engine)
        picture_01(d, model)
        if series:
            write_animation(d, model)
    else:
        notes.append("The case could not be read again: pictures are those on disk.")
    if series:
        write_pvd(d)
    else:
        notes.append(f"deto report {d} adds the animation and the ParaView series "
                     "(design.pvd) of the dumps.")
    units = _units(run or result)
    figures = "".join(image(d / f, alt) for f, alt in (
        ("design.png", "design"), ("design_thresholded.png", "0-1 design"),
        ("stress.png", "hydrostatic stress"), ("evolution.gif", "evolution of the design")))
    warnings = (result or {}).get("warnings", []) + [
        f"0-1 design: {w}" for w in ((result or {}).get("thresholded") or {}).get("warnings", [])]
    title = f"{(run or result or {}).get('case', d.name)} on {engine}"
    text = page(title, [
        ("Status", _status(d, run, result, history, finished) + bullets(notes)),
        ("Case", _summary(run, result)),
        ("Result", _results(result, units) if finished else ""),
        ("Warnings", bullets(warnings, "warn") or ("<p>none</p>" if finished else "")),
        ("Design", figures),
        ("Convergence", image(d / "convergence.png", "convergence")
         + _history_table(history, _headers(d / "history.csv"))),
        ("Solver", _solver(result) if finished else ""),
        ("Files", _files(d))])
    atomic_write_text(d / "report.html", text)
    return d / "report.html"


# ---- pages of several runs -------------------------------------------------------------------

def write_index_page(path, title, intro, tables, pictures=()):
    """A page of several runs (compare.html, summary.html): an intro, tables [(header, rows)]
    whose cells may link to the runs' pages, and pictures of the page's folder."""
    path = Path(path)
    figures = "".join(image(path.parent / f, alt) for f, alt in pictures)
    summary = "".join(f"<p>{esc(p)}</p>" for p in intro) + \
        "".join(table(header, rows) for header, rows in tables)
    atomic_write_text(path, page(title, [("Summary", summary), ("Pictures", figures)]))
    return path


def run_link(folder, base, text=None):
    """A link to a run's page relative to `base`, or the text (the folder's name) without
    one."""
    folder = Path(folder)
    text = folder.name if text is None else text
    return link(text, (folder / "report.html").relative_to(base)) \
        if (folder / "report.html").is_file() else text
