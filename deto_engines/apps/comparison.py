"""Cross-engine studies: the same case on several engines, with a verdict on agreement."""
import json
import time
from itertools import combinations
from pathlib import Path

import numpy as np

from ..optimisation.binary import evaluate_binary, solid, threshold
from ..common.errors import DetoError, UnsupportedCase
from ..optimisation.finite_difference import fd_gradients
from ..optimisation.objectives import combine
from ..optimisation.optimiser import Optimiser
from ..outputs.output import case_units, draw_design, pyplot, quantity
from ..outputs.run_writer import RunWriter
from ..outputs.progress import Progress
from ..protocol.registry import engine_class, engine_for_case, engine_names
from ..common.units import objective_dimension

# agreement thresholds of the verdict (the cross-engine tests use the same)
SAME_CLASS = 0.95
OBJECTIVE_REL = 0.02
INITIAL_OBJECTIVE_REL = 1e-3
INITIAL_SENSITIVITY_REL = 1e-2
BINARY_OBJECTIVE_REL = 1e-3     # the first engine's 0-1 design, as the initial design's J


def run_engine(name, case, model, evaluate_only, max_iterations=None, binary=None,
               options=None, progress=False, folder=None):
    """One engine's results, or {'available': False, 'reason': ...}. `binary`: a 0-1 design
    (another engine's thresholded optimum) this engine evaluates too; default its own.
    `options`: engine options, those this engine declares are used; `progress`: show the
    optimisation's progress on stderr; `folder`: where its optimisation writes what `deto run`
    writes (its page included)."""
    known = engine_class(name).default_options
    try:
        engine = engine_for_case(case, name, {k: v for k, v in (options or {}).items()
                                              if k in known})
    except DetoError as e:
        return {"available": False, "reason": str(e)}
    out = {"available": True}
    t0 = time.perf_counter()
    try:
        with engine:
            engine.setup(model)
            chi0 = model.initial_design()
            ev = engine.evaluate(chi0)
            J0, dJ0, _ = combine(model, ev, fd_gradients(engine, model, ev,
                                                         case.optimiser.workers, ev.results))
            out.update(initial_objective=J0, initial_sensitivity=dJ0)
            if not evaluate_only:
                observers = [] if folder is None else [RunWriter(
                    folder, model, name, case.output.dump_every,
                    {"engine_version": type(engine).availability()[1]},
                    case.optimiser.constraints)]
                observers += [Progress(f"{model.name} on {name}", case.optimiser)] \
                    if progress else []
                res = Optimiser(model, engine, case.optimiser,
                                observers=observers).run(max_iterations)
                out.update(final_objective=res.final_objective, iterations=res.iterations,
                           stopped_by=res.stopped_by, chi=res.chi,
                           history=[r["objective"] for r in res.history])
                binary = threshold(model, res.chi) if binary is None else binary
                found = evaluate_binary(model, engine, binary)
                out["binary"] = binary
                if "objective" in found:
                    out["binary_objective"] = found["objective"]
                else:
                    out["binary_refused"] = found["error"]
    except DetoError as e:
        return {"available": True, "failed": True, "reason": str(e)}
    out["wall_seconds"] = time.perf_counter() - t0
    return out


def _binary_agreement(a, b):
    """The relative difference of two engines' objectives of one 0-1 design: 0 where both
    refuse it, inf where one does."""
    if "binary_objective" not in a or "binary_objective" not in b:
        return 0.0 if "binary_objective" not in a and "binary_objective" not in b else np.inf
    return abs(a["binary_objective"] - b["binary_objective"]) / abs(a["binary_objective"])


def pair_metrics(model, a, b):
    m = {"initial_objective_rel": abs(a["initial_objective"] - b["initial_objective"])
         / abs(a["initial_objective"]),
         "initial_sensitivity_rel": float(np.linalg.norm(a["initial_sensitivity"] -
                                                         b["initial_sensitivity"])
                                          / np.linalg.norm(a["initial_sensitivity"]))}
    if "chi" in a and "chi" in b:
        ha, hb = np.array(a["history"]), np.array(b["history"])
        n = min(len(ha), len(hb))
        m.update(same_classification=float((solid(model, a["chi"]) == solid(model, b["chi"])).mean()),
                 chi_correlation=float(np.corrcoef(a["chi"], b["chi"])[0, 1]),
                 final_objective_rel=abs(a["final_objective"] - b["final_objective"])
                 / abs(a["final_objective"]),
                 history_max_rel=float(np.max(np.abs(ha[:n] - hb[:n]) / np.abs(ha[:n]))),
                 binary_objective_rel=_binary_agreement(a, b))
    ok = m["initial_objective_rel"] <= INITIAL_OBJECTIVE_REL and \
        m["initial_sensitivity_rel"] <= INITIAL_SENSITIVITY_REL
    if "same_classification" in m:
        ok = ok and m["same_classification"] >= SAME_CLASS and \
            m["final_objective_rel"] <= OBJECTIVE_REL and \
            m["binary_objective_rel"] <= BINARY_OBJECTIVE_REL
    m["agree"] = bool(ok)
    return m


def compare(case, model, engines, out_dir, evaluate_only=False, max_iterations=None,
            options=None, progress=False):
    """Run every engine (default: every registered one, the reference first), write
    compare.json / compare.md / designs.png; return the report. `options` (engine options)
    go to every engine that declares them; one that none declares is refused."""
    engines = engines or sorted(engine_names(), key=lambda n: (n != "reference", n))
    declared = set().union(*(engine_class(n).default_options for n in engines
                             if n in engine_names()))
    unknown = sorted(set(options or {}) - declared)
    if unknown:
        raise UnsupportedCase(f"engine option {unknown[0]!r}: none of the compared engines "
                              f"{engines} has it (deto engines lists their options in "
                              "docs/case-format.md)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    known = set(engine_names())
    runs, binary = {}, None      # every engine evaluates the first one's 0-1 design too
    for name in engines:
        if name not in known:
            runs[name] = {"available": False, "reason": f"no engine named '{name}' is registered"}
        else:
            runs[name] = run_engine(name, case, model, evaluate_only, max_iterations, binary,
                                    options, progress,
                                    folder=None if evaluate_only else out_dir / name)
            binary = runs[name].get("binary", binary)
    ok = [n for n, r in runs.items() if r.get("available") and not r.get("failed")]
    pairs = {f"{a}/{b}": pair_metrics(model, runs[a], runs[b]) for a, b in combinations(ok, 2)}
    report = {"case": case.name, "evaluate_only": evaluate_only, "n_particles": model.n,
              "objective_unit": case.units.of(objective_dimension(model.simulations)),
              "engines": {n: {k: v for k, v in r.items()
                              if k not in ("chi", "initial_sensitivity", "history", "binary")}
                          for n, r in runs.items()},
              "pairs": pairs, "all_agree": bool(pairs) and all(p["agree"] for p in pairs.values())}
    (out_dir / "compare.json").write_text(json.dumps(report, indent=2, default=float) + "\n")
    if not evaluate_only and ok:
        _plot_designs(out_dir / "designs.png", model, {n: runs[n] for n in ok})
    _write_markdown(out_dir / "compare.md", report, picture=not evaluate_only and bool(ok))
    write_compare_page(out_dir, report)
    for n in ok:
        if "chi" in runs[n]:
            np.save(out_dir / f"chi_{n}.npy", runs[n]["chi"])
    return report


def _plot_designs(path, model, runs):
    plt = pyplot()
    fig = plt.figure(figsize=(8, 3 * len(runs)))
    for i, (name, r) in enumerate(runs.items()):
        ax = fig.add_subplot(len(runs), 1, i + 1, **({"projection": "3d"} if model.dim == 3 else {}))
        draw_design(fig, ax, model, r["chi"])
        J = quantity(r["final_objective"], case_units(model),
                     objective_dimension(model.simulations), fmt=".5g")
        ax.set_title(f"{name}: J = {J}, {r['iterations']} iterations")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _write_markdown(path, report, picture):
    lines = [f"# Cross-engine comparison: {report['case']}", "",
             f"{report['n_particles']} particles; "
             + ("initial design only" if report["evaluate_only"] else "full optimisation") + ".",
             "", "| engine | status | initial J | final J | iterations | wall s |",
             "|---|---|---|---|---|---|"]
    for n, r in report["engines"].items():
        if not r.get("available") or r.get("failed"):
            status = ("failed: " if r.get("failed") else "not available: ") + \
                r["reason"].splitlines()[0]
            lines.append(f"| {n} | {status} | | | | |")
            continue
        fj = f"{r['final_objective']:.6g}" if "final_objective" in r else ""
        lines.append(f"| {n} | ok | {r['initial_objective']:.8g} | {fj} | "
                     f"{r.get('iterations', '')} | {r['wall_seconds']:.1f} |")
    lines += ["", "| pair | initial J rel. diff | initial dJ rel. diff | same class | chi corr. "
              "| final J rel. diff | max history rel. diff | 0-1 J rel. diff | agree |",
              "|---|---|---|---|---|---|---|---|---|"]
    for p, m in report["pairs"].items():
        f = lambda k, fmt=".2e": format(m[k], fmt) if k in m else ""  # noqa: E731
        lines.append(f"| {p} | {f('initial_objective_rel')} | {f('initial_sensitivity_rel')} | "
                     f"{f('same_classification', '.3f')} | {f('chi_correlation', '.4f')} | "
                     f"{f('final_objective_rel')} | {f('history_max_rel')} | "
                     f"{f('binary_objective_rel')} | "
                     f"{'yes' if m['agree'] else 'NO'} |")
    lines += ["", f"Verdict: {'all engines agree' if report['all_agree'] else 'engines DISAGREE'} "
              f"(same class >= {SAME_CLASS:.0%}, final J within {OBJECTIVE_REL:.0%}, initial J "
              f"within {INITIAL_OBJECTIVE_REL:g}, initial sensitivity within "
              f"{INITIAL_SENSITIVITY_REL:g}, the first engine's 0-1 design within "
              f"{BINARY_OBJECTIVE_REL:g})."]
    if picture:
        lines += ["", "![final designs](designs.png)"]
    path.write_text("\n".join(lines) + "\n")


def write_compare_page(out_dir, report):
    """compare.html: the comparison's tables, each engine's run page linked."""
    from ..outputs.report import run_link, write_index_page
    out_dir, unit = Path(out_dir), report.get("objective_unit", "")
    J = f"J [{unit}]" if unit else "J"
    engines = []
    for n, r in report.get("engines", {}).items():
        status = "ok" if r.get("available") and not r.get("failed") else \
            ("failed: " if r.get("failed") else "not available: ") + \
            str(r.get("reason", "")).splitlines()[0]
        engines.append([run_link(out_dir / n, out_dir), status, r.get("initial_objective"),
                        r.get("final_objective"), r.get("binary_objective",
                                                        r.get("binary_refused")),
                        r.get("iterations"), r.get("wall_seconds")])
    keys = ["initial_objective_rel", "initial_sensitivity_rel", "same_classification",
            "chi_correlation", "final_objective_rel", "history_max_rel", "binary_objective_rel"]
    pairs = [[p] + [m.get(k) for k in keys] + ["yes" if m.get("agree") else "NO"]
             for p, m in report.get("pairs", {}).items()]
    names = ["initial J rel. diff", "initial dJ rel. diff", "same class", "chi corr.",
             "final J rel. diff", "max history rel. diff", "0-1 J rel. diff"]
    verdict = "all engines agree" if report.get("all_agree") else "engines DISAGREE"
    intro = [f"{report.get('n_particles')} particles; " + ("initial design only" if report.get(
        "evaluate_only") else "full optimisation") + f". Verdict: {verdict} (compare.md states "
        "the thresholds)."]
    return write_index_page(out_dir / "compare.html", f"Cross-engine comparison: "
                            f"{report.get('case')}", intro,
                            [(["engine", "status", f"initial {J}", f"final {J}", f"0-1 {J}",
                               "iterations", "wall [s]"], engines),
                             (["pair"] + names + ["agree"], pairs)],
                            [("designs.png", "final designs")])
