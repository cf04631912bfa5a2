"""Full (finite-difference) against partial (direct) sensitivities on the same designs, Eq. 4.2.

For each load factor the case is optimised for a few iterations with direct sensitivities; on
the designs reached, both sensitivities of every simulation are computed and compared per
particle as e_i = |full_i - partial_i| / mean_j |full_j| (Ch. 4.3.1). Outputs: check.json,
check.md, a histogram and a map of e per load factor and iteration.
"""
import copy
import json
from pathlib import Path

import numpy as np

from ..inputs.case import parse_case
from ..common.errors import DetoError
from ..optimisation.finite_difference import fd_gradient
from ..optimisation.pools import PerturbationPool
from ..inputs.model import Model
from ..optimisation.objectives import energy_sensitivity, objective_of
from ..optimisation.optimiser import Optimiser
from ..outputs.output import draw_design, pyplot
from ..protocol.registry import engine_for_case
from ..common.trust import folder_name


def scaled(case_data, factor):
    data = copy.deepcopy(case_data)
    for sim in data["simulations"]:
        for ld in sim["loads"]:
            if "force" in ld:
                ld["force"] = [None if c is None else c * factor for c in ld["force"]]
    return data


def check(case, engine_name, factors, iterations, out, workers=1, scheme=None, options=None):
    plt = pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with engine_for_case(case, engine_name, options):    # its name and options, checked once:
        pass                                             # a load factor's failure is a row
    rows = []
    for factor in factors:
        data = scaled(case.raw, factor)
        for sim in data["simulations"]:
            sim["sensitivity"] = "direct"
            if scheme:
                sim["fd_scheme"] = scheme
        c = parse_case(data, case.path)
        model = Model.from_case(c)
        try:
            rows += _compare(model, c, (engine_name, options), workers, factor, iterations,
                             out, plt)
        except DetoError as e:       # e.g. no equilibrium at this load: reported, not hidden
            rows.append({"load_factor": factor, "error": str(e).splitlines()[0]})
    (out / "check.json").write_text(json.dumps(rows, indent=2))
    keys = list(dict.fromkeys(k for r in rows for k in r))
    md = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    md += ["| " + " | ".join(f"{r[k]:.3g}" if isinstance(r.get(k), float) else str(r.get(k, ""))
                             for k in keys) + " |" for r in rows]
    (out / "check.md").write_text("\n".join(md) + "\n")
    return rows


def _compare(model, c, engine, workers, factor, iterations, out, plt):
    """One load factor's rows; `engine`: (name, options)."""
    rows = []
    engine_name, options = engine
    with engine_for_case(c, engine_name, options) as eng, \
            PerturbationPool(engine_name, eng.options, model, workers) as pool:
        eng.setup(model)
        for it in iterations:
            chi = Optimiser(model, eng, c.optimiser).run(it).chi if it else \
                model.initial_design()
            ev = eng.evaluate(chi)
            for sim in model.simulations:
                obj = objective_of(sim)
                partial = -obj.sense * energy_sensitivity(model, ev.chi,
                                                          ev.results[sim.name].bond_energy)
                full, runs = fd_gradient(pool, model, sim, chi, ev)
                d = model.design_mask
                e = np.abs(full[d] - partial[d]) / np.abs(full[d]).mean()
                tag = folder_name(f"x{factor:g}-it{it}-{sim.name}")
                rows.append({"load_factor": factor, "iteration": it, "simulation": sim.name,
                             "runs": runs, "mean_e": float(e.mean()),
                             "median_e": float(np.median(e)), "max_e": float(e.max()),
                             "relative_norm": float(np.linalg.norm(full[d] - partial[d])
                                                    / np.linalg.norm(full[d]))})
                fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 3.2))
                a1.hist(100 * e, bins=50)
                a1.set_xlabel("e_i (%) = |full - partial| / mean |full|")
                a1.set_ylabel("particles")
                emap = np.zeros(model.n)
                emap[d] = e
                draw_design(fig, a2, model, emap / max(e.max(), 1e-300))
                a2.set_title(f"e_i (black = max {100 * e.max():.3g} %)", fontsize=9)
                fig.suptitle(f"load x{factor:g}, iteration {it}", fontsize=10)
                fig.tight_layout()
                fig.savefig(out / f"eq4.2-{tag}.png", dpi=110)
                plt.close(fig)
    return rows
