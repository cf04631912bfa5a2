import copy

import numpy as np

from deto_engines import Model
from deto_engines.case import parse_case


def beam_dict(nelx=20, nely=6, force=-1.0, D=1.0e-3, k0=1.0e8, **over):
    """A small simply supported hex beam as a case mapping (SI units)."""
    w, h = nelx * D, float((nely - 1) * np.sqrt(3) / 2 * D)
    data = {
        "name": "test-beam",
        "geometry": {"lattice": "hex2d", "nelx": nelx, "nely": nely, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": k0},
        "design": {"volume_fraction": 0.5, "penalty": 2, "chi_min": 1e-3},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"nearest": [0.0, 0.0]}, "fix": ["x", "y"]},
                     {"select": {"nearest": [w, 0.0]}, "fix": ["y"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"nearest": [w / 2, h]}, "force": [0.0, force]}]}],
        "optimiser": {"max_iterations": 10},
    }
    for k, v in over.items():
        data[k] = v
    return data


def block_dict(nelx=5, nely=4, nelz=3, force=-1.0, D=1.0e-3, k0=1.0e8):
    """A small 3D HCP cantilever block: one face fully fixed, a load at the far top edge."""
    return {
        "name": "test-block",
        "geometry": {"lattice": "hcp3d", "nelx": nelx, "nely": nely, "nelz": nelz, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": k0},
        "design": {"volume_fraction": 0.5},
        "filter": {"radius": 1.5 * D},
        "supports": [{"select": {"box": [[None, 0.6 * D], [None, None], [None, None]]},
                      "fix": ["x", "y", "z"]}],
        "simulations": [{"name": "load", "loads": [
            {"select": {"box": [[(nelx - 1) * D, None], [None, None], [None, None]]},
             "force": [0.0, force, 0.0]}]}],
    }


def model_of(data):
    return Model.from_case(parse_case(copy.deepcopy(data)))


def random_design(model, seed=0, lo=0.05, hi=1.0):
    return np.random.default_rng(seed).uniform(lo, hi, model.n)


def evaluate(engine, model, chi):
    """(evaluation, (J, dJ, values)) of one design on a fresh engine."""
    from deto_engines.objectives import combine
    with engine:
        engine.setup(model)
        ev = engine.evaluate(chi)
        return ev, combine(model, ev)


def rel(a, b):
    return np.linalg.norm(np.subtract(a, b)) / np.linalg.norm(b)


def agree(engine, data, chi_seed=0):
    """(objective error, sensitivity error, u_max) of `engine` against the reference engine on a
    random design of the case `data`."""
    from deto_backends.reference import ReferenceEngine
    m = model_of(data)
    chi = random_design(m, chi_seed)
    ev_r, (Jr, dr, _) = evaluate(ReferenceEngine(), m, chi)
    _, (J, d, _) = evaluate(engine, m, chi)
    u_r = next(iter(ev_r.results.values())).displacement
    return abs(J - Jr) / abs(Jr), rel(d, dr), np.abs(u_r).max()


def same_topology(a, b, volume_fraction):
    """Fraction of particles classified alike (solid = the top volume_fraction of chi)."""
    solid_a = a >= np.quantile(a, 1 - volume_fraction)
    solid_b = b >= np.quantile(b, 1 - volume_fraction)
    return float((solid_a == solid_b).mean())


def optimisation_agreement(engine_cls, nelx, nely, force=-1000.0, max_iterations=60):
    """(fraction classified alike, relative final-J difference) of full optimisations of a
    simply supported beam (f = 0.5) on `engine_cls` and on the reference engine."""
    from deto_engines.case import parse_case
    from deto_engines.optimiser import Optimiser
    from deto_backends.reference import ReferenceEngine
    data = beam_dict(nelx=nelx, nely=nely, force=force)
    data["optimiser"] = {"max_iterations": max_iterations, "stop": ["change", "objective"]}
    results = []
    for cls in (ReferenceEngine, engine_cls):
        case = parse_case(copy.deepcopy(data))
        model = Model.from_case(case)
        with cls() as eng:
            eng.setup(model)
            results.append(Optimiser(model, eng, case.optimiser).run())
    a, b = results
    return (same_topology(a.chi, b.chi, 0.5),
            abs(a.final_objective - b.final_objective) / a.final_objective)


def pytest_terminal_summary(terminalreporter):
    """How many generated inputs the fuzz suite tried (tests/test_fuzz_cases.py)."""
    import sys
    fuzz = sys.modules.get("test_fuzz_cases")
    if fuzz is not None and fuzz.TRIED:
        terminalreporter.write_line("fuzz inputs tried (each ended cleanly or failed a test): "
                                    + ", ".join(f"{k} {v}" for k, v in sorted(fuzz.TRIED.items())))
