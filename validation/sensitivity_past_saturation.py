"""The Weak-law strain energy's sensitivity past saturation: direct against finite differences.

    python validation/sensitivity_past_saturation.py [DESIGN.npy | blend ...]

On cases/three_supports_30x15.yaml under the Weak law, at each design (default: the final
Lin, Weak and "Weak, OC" designs of studies/material_nonlinearity_30x15.yaml, and "blend", the
Lin design mixed half and half with the uniform start), for 12 design particles with
chi > 0.05 drawn with a fixed seed: the direct sensitivity, and forward and backward
differences with a step of 1e-3 chi_i, each perturbed design solved from rest. Where the two
one-sided differences disagree, the perturbed equilibrium has jumped to another branch: the
strain energy is only piecewise smooth there, which is what OC's steps stumble on
(docs/validation.md). Writes validation/results/three_supports_30x15_sensitivity.json.
"""
import copy
import json
import sys
from pathlib import Path

import numpy as np

from deto_engines.inputs.case import parse_case, read_yaml
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import combine
from deto_engines.protocol.registry import engine_for_case

CASE = Path("cases/three_supports_30x15.yaml")
RUNS = Path("validation/material-nonlinearity-30x15")


def check(eng, model, chi, picks):
    """Direct, forward, backward and central sensitivities at `picks`."""
    J, dJ, _ = combine(model, eng.evaluate(chi))
    rows = []
    for i in picks:
        h = 1e-3 * chi[i]
        up, down = chi.copy(), chi.copy()
        up[i] += h
        down[i] -= h
        J_up, J_down = combine(model, eng.evaluate(up))[0], combine(model, eng.evaluate(down))[0]
        rows.append({"particle": int(i), "chi": float(chi[i]), "direct": float(dJ[i]),
                     "forward": (J_up - J) / h, "backward": (J - J_down) / h,
                     "central": (J_up - J_down) / (2 * h)})
    return J, rows


def main(*designs):
    designs = designs or [str(RUNS / d / "chi.npy") for d in ("Lin", "Weak", "Weak_OC")] + ["blend"]
    data = read_yaml(CASE, "a case")
    data["interaction"]["potential"] = "weak"
    case = parse_case(copy.deepcopy(data), CASE)
    model = Model.from_case(case)
    rng = np.random.default_rng(0)
    summary = {"case": str(CASE), "potential": "weak", "step": "1e-3 chi_i", "designs": {}}
    with engine_for_case(case, None, {"warm_start": False}) as eng:
        eng.setup(model)
        for design in designs:
            if design == "blend":         # a grey design on the way: the Lin design mixed
                lin = np.load(RUNS / "Lin/chi.npy")       # half and half with the uniform start
                chi = np.where(model.design_mask, 0.5 * (lin + case.design.volume_fraction), lin)
            else:
                chi = np.load(design)
            # particles whose change of U stands above its round-off (voids' ~1e-11 do not)
            candidates = np.flatnonzero(model.design_mask & (chi > 0.05))
            J, rows = check(eng, model, chi, rng.choice(candidates, 12, replace=False))
            smooth = [abs(r["central"] - r["direct"]) <= 1e-3 * abs(r["direct"]) for r in rows]
            jumps = [max(abs(r["forward"]), abs(r["backward"])) >
                     2 * min(abs(r["forward"]), abs(r["backward"])) for r in rows]
            summary["designs"][design] = {"objective": J, "particles": len(rows),
                                          "central_within_1e-3_of_direct": int(sum(smooth)),
                                          "one_sided_differ_by_over_2x": int(sum(jumps)),
                                          "rows": rows}
            print(design, {k: v for k, v in summary["designs"][design].items() if k != "rows"},
                  flush=True)
    Path("validation/results/three_supports_30x15_sensitivity.json").write_text(
        json.dumps(summary, indent=2) + "\n")


if __name__ == "__main__":
    main(*sys.argv[1:])
