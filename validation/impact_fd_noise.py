"""How smooth the 45 x 15 impact's fracture energy is at one-level steps: forward and backward
one-level differences of U_frac at the uniform start design, for 24 design particles drawn
with a fixed seed (cases/impact_fracture_45x15.yaml, LAMMPS). Where U_frac is differentiable
the two agree; where a step flips whether bonds break, they do not.

    python validation/impact_fd_noise.py            # one impact at the case's 2 m/s
    python validation/impact_fd_noise.py averaged   # the mean over impacts at 1.8 .. 2.2 m/s

write validation/results/impact_45x15_fd_noise.json and impact_45x15_fd_noise_averaged.json.
The second asks whether a fracture measure averaged over several impacts (a smoother
objective, five runs per evaluation) has differences that agree where one impact's do not.
"""
import contextlib
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from deto_engines.inputs.case import load_case
from deto_engines.inputs.model import Model
from deto_engines.optimisation.objectives import objective_of
from deto_engines.protocol.registry import create_engine

ROOT = Path(__file__).resolve().parents[1]


SPEEDS = (0.9, 0.95, 1.0, 1.05, 1.1)     # of the case's impact velocity: averaged


def main(kind="single", count=24, seed=0):
    case = load_case(ROOT / "cases/impact_fracture_45x15.yaml")
    model = Model.from_case(case)
    sim = next(s for s in model.simulations if s.name == "impact")
    objective = objective_of(sim)
    chi = model.chi_map.quantise(np.full(model.n, case.design.volume_fraction))
    factors = SPEEDS if kind == "averaged" else (1.0,)
    out_json = "validation/results/impact_45x15_fd_noise" + \
        ("_averaged.json" if kind == "averaged" else ".json")
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        engines = []
        for f in factors:          # one engine per impact speed, each with its own model
            faster = replace(sim, velocity=f * sim.velocity)
            engine = stack.enter_context(create_engine("lammps", dict(case.engine_options,
                                                                      warm_start=False)))
            engine.setup(replace(model, simulations=[faster if s is sim else s
                                                     for s in model.simulations]))
            engines.append(engine)

        def fracture(c):
            return float(np.mean([objective.value(e.simulate("impact", c), sim.statistic)
                                  for e in engines]))
        base = fracture(chi)
        picks = np.random.default_rng(seed).choice(np.flatnonzero(model.design_mask), count,
                                                   replace=False)
        diffs = {}
        for h in (0.1, -0.1):                      # one level of the case's 11
            rows = []
            for i in picks:
                c = chi.copy()
                c[i] = round(c[i] + h, 10)
                rows.append((fracture(c) - base) / h)
            diffs[h] = np.array(rows)
    fw, bw = diffs[0.1], diffs[-0.1]
    large = np.abs(fw) + np.abs(bw) > 1e-7
    summary = {
        "case": "cases/impact_fracture_45x15.yaml",
        "command": "python validation/impact_fd_noise.py" + (" averaged" if kind == "averaged"
                                                             else ""),
        "impact_speed_factors": list(factors),
        "design": "uniform start", "fracture_energy": base, "particles": picks.tolist(),
        "forward": fw.tolist(), "backward": bw.tolist(),
        "sign_agreement": float(np.mean(np.sign(fw) == np.sign(bw))),
        "large": {"threshold": 1e-7, "count": int(large.sum()),
                  "sign_agreement": float(np.mean(np.sign(fw[large]) == np.sign(bw[large])))},
        "small_rel_mismatch": float(np.median(np.abs(fw[~large] - bw[~large])
                                              / np.abs(fw[~large] + bw[~large]) * 2)),
        "seconds": time.perf_counter() - t0}
    (ROOT / out_json).write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main(*sys.argv[1:])
