"""Parametric studies: one case, a sweep of case keys, one summary table and figure.

    name: penalty-study
    case: ../cases/penalty_75x25.yaml      # relative to this file
    engine: reference                      # optional: overrides the case's engine
    parameter: design.penalty              # a dotted case key, list items as name[i]
    values: [1, 2, 3]
    # or instead of parameter/values, named variants setting several keys:
    # variants: [{label: pinned, set: {"supports[1].fix": [x, y]}}, ...]
    fit: exponential                       # optional: c(n) = k1 + k2 exp(-n / k3) (Table 4.2)
    output: runs/studies/penalty           # optional

Each variant is a full optimisation written like `deto run` (its own folder, with its
checkpoint: `deto study --resume` continues an interrupted study); the study adds summary.csv,
summary.md, designs.png and convergence.png.
"""
import copy
import json
import re
from pathlib import Path

import numpy as np

from ..inputs.case import CaseError, parse_case, read_yaml
from ..common.errors import DetoError
from ..inputs.model import Model
from ..optimisation.optimiser import Optimiser
from ..outputs.output import (case_units, draw_design, output_lock, pyplot, quantity,
                               write_rows)
from ..outputs.run_writer import RunWriter
from ..outputs.progress import Progress
from ..protocol.registry import engine_for_case
from ..common.trust import folder_name, output_folder
from ..common.units import objective_dimension

STUDY_KEYS = {"name", "case", "engine", "output", "parameter", "values", "variants", "fit"}
_ITEM = re.compile(r"^(\w+)\[(\d+)\]$")


def set_key(data, dotted, value, path=None):
    """Set a dotted key ('design.penalty', 'supports[1].fix') in a case mapping."""
    node, parts = data, dotted.split(".")
    for i, part in enumerate(parts):
        m = _ITEM.match(part)
        key, index = (m.group(1), int(m.group(2))) if m else (part, None)
        last = i == len(parts) - 1
        if not isinstance(node, dict) or (key not in node and (index is not None or not last)):
            raise CaseError(path, dotted, f"a key present in the case ('{key}' is missing)")
        if index is None:
            if last:
                node[key] = value
                return
            node = node[key]
        else:
            items = node[key]
            if not isinstance(items, list) or index >= len(items):
                raise CaseError(path, dotted, f"an index below {len(items)} in '{key}'")
            if last:
                items[index] = value
                return
            node = items[index]


def fit_exponential(history):
    """(k1, k2, k3) of c(n) = k1 + k2 exp(-n / k3) fitted to an objective history."""
    from scipy.optimize import curve_fit
    c = np.asarray(history, dtype=float)
    n = np.arange(len(c), dtype=float)
    p0 = (c[-1], c[0] - c[-1], max(len(c) / 5.0, 1.0))
    (k1, k2, k3), _ = curve_fit(lambda x, a, b, t: a + b * np.exp(-x / t), n, c, p0=p0,
                                maxfev=20000)
    return float(k1), float(k2), float(k3)


def load_study(path):
    path = Path(path)
    data = read_yaml(path, "a readable YAML study file")
    if not isinstance(data, dict) or "case" not in data:
        raise CaseError(path, "case", "the path of the base case file")
    unknown = sorted(set(data) - STUDY_KEYS, key=str)
    if unknown:
        raise CaseError(path, str(unknown[0]), f"one of the known keys {sorted(STUDY_KEYS)}",
                        "unknown key")
    for key in ("case", "name", "engine", "parameter"):
        if key in data and not (isinstance(data[key], str) and data[key].strip()):
            raise CaseError(path, key, "a non-empty string", data[key])
    if "output" in data:
        output_folder(data["output"], path, "output")
    if "variants" in data:
        variants = data["variants"]
        if not isinstance(variants, list) or not variants or not all(
                isinstance(v, dict) and "label" in v and isinstance(v.get("set"), dict)
                and all(isinstance(k, str) and k for k in v["set"]) for v in variants):
            raise CaseError(path, "variants", "a non-empty list of {label: ..., set: {key: "
                            "value}} with dotted case keys")
    elif "parameter" in data and isinstance(data.get("values"), list) and data["values"]:
        variants = [{"label": f"{data['parameter']}={v}", "set": {data["parameter"]: v}}
                    for v in data["values"]]
    else:
        raise CaseError(path, "parameter", "parameter with a non-empty list of values, or "
                        "variants")
    folders = {}
    for i, v in enumerate(variants):
        folder = folder_name(v["label"])
        if folder in folders:
            raise CaseError(path, f"variants[{i}].label", "labels that make distinct folder "
                            f"names (letters, digits, _ . = + -): '{v['label']}' and "
                            f"'{folders[folder]}' both make '{folder}'", v["label"])
        folders[folder] = v["label"]
    if data.get("fit") not in (None, "exponential"):
        raise CaseError(path, "fit", "'exponential' or nothing", data.get("fit"))
    base_path = (path.parent / data["case"]).resolve()
    base = read_yaml(base_path, "a readable YAML case file (the study's base case)")
    if not isinstance(base, dict):
        raise CaseError(base_path, "(file)", "a mapping of case keys (the study's base case)",
                        type(base).__name__)
    return data, base_path, base, variants


def run_study(path, out=None, engine=None, max_iterations=None, progress=False, resume=False,
              engine_options=None):
    """Run every variant to its end; each keeps a checkpoint in its folder, from which
    resume=True continues it (a finished variant costs one evaluation of its last design).
    `progress`: show each variant's on stderr; `engine_options` go to every variant's
    engine."""
    data, base_path, base, variants = load_study(path)
    name = data.get("name", Path(path).stem)
    out = Path(out or data.get("output") or f"runs/studies/{folder_name(name)}")
    with output_lock(out):              # one study per output folder
        rows, designs = [], []
        for v in variants:
            folder = out / folder_name(v["label"])
            eng_name = engine or data.get("engine") or ""
            try:
                case_data = copy.deepcopy(base)
                for key, value in v["set"].items():
                    set_key(case_data, key, value, path)
                case_data["name"] = f"{case_data.get('name')}-{folder.name}"
                case = parse_case(case_data, base_path, {"output": {"directory": str(folder)}})
                model = Model.from_case(case)
                eng_name = eng_name or case.engine
                with output_lock(folder), \
                        engine_for_case(case, eng_name, engine_options) as eng:
                    eng.setup(model)
                    observers = [RunWriter(folder, model, eng_name, case.output.dump_every,
                                           {"engine_version": type(eng).availability()[1]},
                                           case.optimiser.constraints)]
                    observers += [Progress(case.name, case.optimiser)] if progress else []
                    res = Optimiser(model, eng, case.optimiser, observers=observers,
                                    checkpoint=folder / "checkpoint.npz").run(max_iterations,
                                                                              resume)
            except DetoError as e:        # one failed variant is reported, the others still run
                rows.append({"variant": v["label"], "engine": eng_name,
                             "error": str(e).splitlines()[0]})
                continue
            history = [r["objective"] for r in res.history]
            row = {"variant": v["label"], "engine": eng_name,
                   "engine_version": type(eng).availability()[1],
                   "final_objective": res.final_objective,
                   "iterations": res.iterations, "stopped_by": res.stopped_by,
                   "volume_fraction": float(res.chi[model.design_mask].mean()),
                   "seconds": round(res.wall_seconds, 2)}
            row.update({f"C[{k}]": v for k, v in res.history[-1]["simulations"].items()})
            if data.get("fit") == "exponential" and len(history) >= 4:
                row.update(zip(("k1", "k2", "k3"), fit_exponential(history)))
            rows.append(row)
            designs.append((v["label"], model, res.chi, history))
        _write_summary(out, name, rows, designs, path)
    return rows, out


def _write_summary(out, name, rows, designs, path):
    """summary.csv / .md / .json (the rows with the study, its file and the version that ran
    it: the small file a result is traced to) and the designs' and histories' pictures."""
    from .. import __version__
    plt = pyplot()
    keys = write_rows(out / "summary.csv", rows)
    fmt = lambda x: f"{x:.6g}" if isinstance(x, float) else str(x)  # noqa: E731
    md = [f"# Study {name}", "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += ["| " + " | ".join(fmt(r.get(k, "")) for k in keys) + " |" for r in rows]
    (out / "summary.md").write_text("\n".join(md) + "\n")
    summary = {"study": name, "study_file": str(path), "deto_version": __version__,
               "rows": rows}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if not designs:
        write_study_page(out, summary)
        return
    ncol = min(3, len(designs))
    nrow = -(-len(designs) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.5 * ncol, 2.2 * nrow), squeeze=False)
    for ax, (label, model, chi, history) in zip(axes.ravel(), designs):
        draw_design(fig, ax, model, chi)
        J = quantity(history[-1], case_units(model), objective_dimension(model.simulations))
        ax.set_title(f"{label}: J = {J}", fontsize=9)
    for ax in axes.ravel()[len(designs):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out / "designs.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, _, _, history in designs:
        ax.plot(history, label=label)
    from matplotlib.ticker import MaxNLocator
    model = designs[0][1]
    ax.set_xlabel("iteration")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_ylabel(case_units(model).label("objective J", objective_dimension(model.simulations)))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "convergence.png", dpi=120)
    plt.close(fig)
    write_study_page(out, summary)


def write_study_page(out, summary):
    """summary.html: the study's table, each variant's run page linked, and its pictures."""
    from ..outputs.report import run_link, write_index_page
    rows = summary.get("rows", [])
    keys = list(dict.fromkeys(k for r in rows for k in r))
    table = [[run_link(out / folder_name(r["variant"]), out, r["variant"]) if k == "variant" else r.get(k)
              for k in keys] for r in rows]
    return write_index_page(out / "summary.html", f"Study {summary.get('study')}",
                            [f"Study file: {summary.get('study_file')}; deto "
                             f"{summary.get('deto_version')}."], [(keys, table)],
                            [("designs.png", "designs"), ("convergence.png", "convergence")])
