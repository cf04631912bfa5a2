"""Finite differences against the exact (direct) sensitivity: the engines on one beam, and the
steps and schemes on a held-out cantilever (the cases of tests/test_finite_difference.py).

1. A 12 x 4 beam at 1 N, chi uniform in [0.2, 0.9] (seed 0), central differences with the
   absolute step 1e-3, on every engine: the relative difference in norm.
2. A 14 x 5 cantilever in mm / N under a linear tip load, chi uniform in [0.05, 1] with 20 % of
   the particles at 0.05 (seed 7), on the reference engine: each scheme and step, the error in
   norm and the largest error of a particle that carries load.

    python validation/fd_steps.py        # about 2 min

writes validation/results/fd_steps.json.
"""
import copy
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from deto_engines.optimisation.finite_difference import fd_gradient
from deto_engines.optimisation.objectives import energy_sensitivity
from deto_engines.optimisation.pools import PerturbationPool
from deto_engines.protocol.registry import create_engine
from deto_engines.testing import beam_dict, model_of, random_design, rel

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "validation/results/fd_steps.json"
ENGINES = ("reference", "lammps", "yade", "liggghts")
STEPS = [("forward", 0.01), ("central", 0.01), ("forward", 0.001), ("central", 0.001),
         ("forward", None), ("central", None)]          # None: 1e-3 chi, the default


def direct(model, chi):
    with create_engine("reference") as eng:
        eng.setup(model)
        ev = eng.evaluate(chi)
    return -energy_sensitivity(model, chi, ev.results[model.simulations[0].name].bond_energy), ev


def engines_on_a_beam():
    data = beam_dict(nelx=12, nely=4, force=-1.0)
    data["simulations"][0].update(sensitivity="finite_difference", fd_scheme="central",
                                  fd_step=1e-3)
    model = model_of(data)
    chi = random_design(model, 0, 0.2, 0.9)
    exact, ev = direct(model, chi)
    out = {}
    for engine in ENGINES:
        with PerturbationPool(engine, {}, model) as pool:
            grad, _ = fd_gradient(pool, model, model.simulations[0], chi, ev)
        out[engine] = float(rel(grad, exact))
        print(f"  {engine}: {out[engine]:.1e}", flush=True)
    return out


def steps_on_a_cantilever():
    D = 1.0
    data = beam_dict(nelx=14, nely=5, D=D, k0=1.0e3, force=-1.0e-3)
    data["supports"] = [{"select": {"box": [[None, 0.6 * D], [None, None]]}, "fix": ["x", "y"]}]
    data["simulations"][0]["loads"][0]["select"] = {"nearest": [13.5 * D, 0.0]}
    data["simulations"][0]["sensitivity"] = "finite_difference"
    model = model_of(copy.deepcopy(data))
    rng = np.random.default_rng(7)
    chi = rng.uniform(0.05, 1.0, model.n)
    chi[rng.random(model.n) < 0.2] = 0.05
    exact, ev = direct(model, chi)
    d = model.design_mask
    carries = d & (np.abs(exact) > 1e-12 * np.abs(exact).max())
    rows = []
    with PerturbationPool("reference", {}, model) as pool:
        for scheme, step in STEPS:
            sim = dataclasses.replace(model.simulations[0], fd_scheme=scheme, fd_step=step)
            grad, runs = fd_gradient(pool, model, sim, chi, ev)
            err = np.abs(grad[carries] - exact[carries]) / np.abs(exact[carries])
            rows.append({"scheme": scheme, "step": "1e-3 chi" if step is None else step,
                         "norm_error": float(rel(grad[d], exact[d])),
                         "largest_error": float(err.max()), "runs": runs})
            print(f"  {scheme} {rows[-1]['step']}: {rows[-1]['norm_error']:.1e}", flush=True)
    return rows


def main():
    out = {"engines_12x4_central_1e-3": engines_on_a_beam(),
           "cantilever_14x5_steps": steps_on_a_cantilever()}
    RESULT.write_text(json.dumps(out, indent=1) + "\n")
    print(f"-> {RESULT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
