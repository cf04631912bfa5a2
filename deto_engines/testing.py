"""Conformance kit for engine backends: a pytest suite any engine package runs against itself.

    from deto_engines.testing import EngineConformance

    class TestMyEngine(EngineConformance):
        engine_name = "my-engine"          # as registered in the entry-point group
        engine_options = {}                # optional

The suite checks evaluation against the reference engine (random designs, 2D and, where
declared, 3D), that it follows a reference optimisation iterate by iterate on generated cases
(2D and 3D, tip displacements from 1e-6 D to 1e-2 D, a particle file 1e3 diameters from the
origin in plain units, continuous chi and levels), that capability declarations are honoured
(an unsupported case fails before any solve), the lifecycle (context manager, no leaked
processes), caching and determinism.
"""
import copy
import os
from pathlib import Path

import numpy as np
import pytest

from .inputs.case import parse_case
from .protocol.engine import Capabilities, Engine, Evaluation, static_result
from .common.errors import UnsupportedCase
from .common.geometry import hcp3d, hex2d
from .inputs.model import Model
from .optimisation.objectives import combine
from .optimisation.optimiser import Optimiser
from .protocol.registry import create_engine, engine_class

OBJECTIVE_REL = 1e-4
SENSITIVITY_REL = 1e-3
TRAJECTORY_ITERATIONS = 6


def beam_dict(nelx=20, nely=6, force=-1.0, D=1.0e-3, k0=1.0e8, **over):
    """A small simply supported hex beam as a case mapping (SI units): a pin at the bottom
    left, a roller at the bottom right, a point load at the top middle. `over` replaces
    whole sections."""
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
    data.update(over)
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


def small_case(dim=2, potential="harmonic", chi_map="continuous", force=-1.0):
    """A small static case (the 16 x 6 beam or the 5 x 4 x 3 block) at a load in the linear
    range, under `potential` (a = 4e5 /m for the saturating laws) and `chi_map`."""
    data = beam_dict(16, 6, force) if dim == 2 else block_dict(force=force)
    data.pop("optimiser", None)
    data["name"] = f"conformance-{dim}d"
    data["interaction"].update(potential=potential, a=4e5)
    data["design"]["chi_map"] = chi_map
    return data


def engine_params(*names):
    """pytest parameters, one per engine, each marked engine(name): this project's
    tests/conftest.py skips a test where its engine is missing (fails it under CI=true)."""
    return [pytest.param(n, marks=pytest.mark.engine(n), id=n) for n in names]


def model_of(data):
    """The Model of a case mapping (the mapping is left as it was)."""
    return Model.from_case(parse_case(copy.deepcopy(data)))


def random_design(model, seed=0, lo=0.05, hi=1.0):
    return np.random.default_rng(seed).uniform(lo, hi, model.n)


def rel(a, b):
    """Relative difference |a - b| / |b| (2-norm)."""
    return np.linalg.norm(np.subtract(a, b)) / np.linalg.norm(b)


def evaluate(engine, model, chi):
    """(evaluation, (J, dJ, values)) of one design on `engine`, which is closed after."""
    with engine:
        engine.setup(model)
        ev = engine.evaluate(chi)
        return ev, combine(model, ev)


def agree(engine, data, chi_seed=0):
    """(objective error, sensitivity error, u_max) of `engine` against the reference engine
    on a random design of the case `data`."""
    m = model_of(data)
    chi = random_design(m, chi_seed)
    ev_r, (Jr, dr, _) = evaluate(create_engine("reference"), m, chi)
    _, (J, d, _) = evaluate(engine, m, chi)
    u_r = next(iter(ev_r.results.values())).displacement
    return abs(J - Jr) / abs(Jr), rel(d, dr), np.abs(u_r).max()


def same_topology(a, b, volume_fraction):
    """Fraction of particles classified alike (solid = the top volume_fraction of chi)."""
    solid_a = a >= np.quantile(a, 1 - volume_fraction)
    solid_b = b >= np.quantile(b, 1 - volume_fraction)
    return float((solid_a == solid_b).mean())


def optimisation_agreement(engine_name, nelx, nely, force=-1000.0, max_iterations=60):
    """(fraction classified alike, relative final-J difference) of whole optimisations of a
    simply supported beam (f = 0.5) on `engine_name` and on the reference engine."""
    data = beam_dict(nelx=nelx, nely=nely, force=force)
    data["optimiser"] = {"max_iterations": max_iterations, "stop": ["change", "objective"]}
    results = []
    for name in ("reference", engine_name):
        case = parse_case(copy.deepcopy(data))
        model = Model.from_case(case)
        with create_engine(name) as eng:
            eng.setup(model)
            results.append(Optimiser(model, eng, case.optimiser).run())
    a, b = results
    return (same_topology(a.chi, b.chi, 0.5),
            abs(a.final_objective - b.final_objective) / a.final_objective)


def scale_case(data, length, force):
    """The same case in other units: lengths x length, forces x force (k0 x force / length)."""
    d = copy.deepcopy(data)

    def points(sel):
        kind, val = next(iter(sel.items()))
        if kind == "nearest":
            sel[kind] = [c * length for c in val]
        elif kind == "box":
            sel[kind] = [[None if c is None else c * length for c in ax] for ax in val]

    d["geometry"]["diameter"] *= length
    d["filter"]["radius"] *= length
    d["interaction"]["k0"] *= force / length
    if "a" in d["interaction"]:
        d["interaction"]["a"] /= length
    for s in d.get("supports", []):
        points(s["select"])
    for sim in d["simulations"]:
        for ld in sim["loads"]:
            points(ld["select"])
            for kind, unit in (("force", force), ("displacement", length)):
                if kind in ld:
                    ld[kind] = [None if c is None else c * unit for c in ld[kind]]
    return d


def trajectory_case(folder, kind, tip_over_d, chi_map):
    """A generated cantilever of `kind` ('2d', '2d-file-far', '3d') whose tip moves by about
    tip_over_d diameters under the uniform start design. '2d-file-far' reads its particles from
    a file in `folder`, 1e3 diameters from the origin, in plain numbers (D 2, k0 50)."""
    D, k0 = (2.0, 50.0) if kind == "2d-file-far" else (1e-3, 1e8)
    x = hcp3d(6, 4, 3, D) if kind == "3d" else hex2d(14, 5, D)
    if kind == "2d-file-far":
        x = x + np.array([1e3, -1e3]) * D
    path = Path(folder) / f"{kind}.csv"
    np.savetxt(path, x, delimiter=",", header=",".join("xyz"[:x.shape[1]]), comments="")
    dim = x.shape[1]
    left = [[None, float(x[:, 0].min()) + 0.6 * D]] + [[None, None]] * (dim - 1)
    tip = [[float(x[:, 0].max()) - 0.1 * D, None]] + [[None, None]] * (dim - 1)
    data = {"name": f"trajectory-{kind}",
            "geometry": {"lattice": "file", "file": str(path), "diameter": D},
            "interaction": {"potential": "harmonic", "k0": k0},
            "design": {"volume_fraction": 0.5, "chi_min": 1e-3, "chi_map": chi_map},
            "filter": {"radius": 1.5 * D},
            "supports": [{"select": {"box": left}, "fix": list("xyz"[:dim])}],
            "simulations": [{"name": "tip", "loads": [{"select": {"box": tip},
                                                        "force": [0.0, -1.0, 0.0][:dim]}]}],
            "optimiser": {"move_limit": 0.2}}
    # scale the load to the tip displacement asked for (linear estimate on the start design)
    model = Model.from_case(parse_case(copy.deepcopy(data)))
    with create_engine("reference") as ref:
        ref.setup(model)
        u = ref.evaluate(model.initial_design()).results["tip"].displacement
    force = -tip_over_d * D / np.abs(u).max()
    data["simulations"][0]["loads"][0]["force"] = [0.0, force, 0.0][:dim]
    return data


def independent_equilibrium(model, chi, sim, linear=False):
    """Displacements (n, dim) at equilibrium of a harmonic spring network under forces, by
    Newton's method with a dense tangent, both written here from the bond law alone (no engine,
    no solver of the package), from the linear solution; linear=True returns that (free DOFs
    only). Dense: for the kit's small models."""
    if model.potential.name != "harmonic" or sim.imposed.any():
        raise ValueError("the independent solution covers harmonic bonds under forces")
    b, x0, k, dim = model.bonds, model.positions, model.bond_stiffness(chi), model.dim
    free = ~(model.supported | sim.imposed).ravel()
    d0 = x0[b[:, 1]] - x0[b[:, 0]]
    r0 = np.linalg.norm(d0, axis=1)
    F = sim.force.ravel()[free]

    def state(q):
        """(balance of the free DOFs, dense tangent on them) at free displacements q."""
        u = np.zeros(x0.size)
        u[free] = q
        u = u.reshape(x0.shape)
        du = u[b[:, 1]] - u[b[:, 0]]
        d = d0 + du
        r = np.linalg.norm(d, axis=1)
        stretch = (2 * np.einsum("ij,ij->i", d0, du) + np.einsum("ij,ij->i", du, du)) / (r + r0)
        n = d / r[:, None]
        t = k * stretch
        f = np.zeros_like(u)
        np.add.at(f, b[:, 0], t[:, None] * n)
        np.add.at(f, b[:, 1], -t[:, None] * n)
        nn = n[:, :, None] * n[:, None, :]
        kb = k[:, None, None] * nn + (t / r)[:, None, None] * (np.eye(dim) - nn)
        K = np.zeros((x0.size, x0.size))
        for m, (i, j) in enumerate(b):
            for p, q_, sign in ((i, i, 1), (j, j, 1), (i, j, -1), (j, i, -1)):
                K[dim * p:dim * p + dim, dim * q_:dim * q_ + dim] += sign * kb[m]
        return f.ravel()[free] + F, K[np.ix_(free, free)]

    q = np.linalg.solve(state(np.zeros(int(free.sum())))[1], F)
    if linear:
        return q
    for _ in range(100):
        R, K = state(q)
        if np.abs(R).max() <= 1e-12 * np.abs(F).max():
            break
        step, alpha = np.linalg.solve(K, R), 1.0
        while alpha > 1e-6 and np.abs(state(q + alpha * step)[0]).max() >= np.abs(R).max():
            alpha *= 0.5
        q = q + alpha * step
    else:
        raise RuntimeError("independent equilibrium not found in 100 Newton steps")
    u = np.zeros(x0.size)
    u[free] = q
    return u.reshape(x0.shape)


def _children():
    """PIDs of this process's children (Linux /proc), to catch leaked subprocesses."""
    me, out = os.getpid(), set()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if int(fh.read().rsplit(")", 1)[1].split()[1]) == me:
                    out.add(int(pid))
        except (OSError, IndexError, ValueError):
            continue
    return out


class EngineConformance:
    engine_name = None
    engine_options = {}
    load = -1.0     # N on a 1 mm lattice of k0 = 1e8 N/m: u/D ~ 1e-5; lower it for linear engines

    # --- helpers --------------------------------------------------------------------------
    @pytest.fixture(autouse=True)
    def _available(self):
        ok, _, reason = engine_class(self.engine_name).availability()
        if not ok:
            pytest.skip(f"engine '{self.engine_name}' is not available here: {reason}")

    def make(self):
        return create_engine(self.engine_name, copy.deepcopy(self.engine_options))

    @property
    def caps(self):
        return engine_class(self.engine_name).capabilities

    def chi_map(self):
        return "continuous" if "continuous" in self.caps.chi_maps else {"levels": 11}

    def check_against_reference(self, data, seed=0, energy_unit=1.0, reference_data=None):
        """The engine on `data` against the reference engine on `reference_data` (default the
        same case), whose energies are `energy_unit` times smaller."""
        model = Model.from_case(parse_case(data))
        ref_model = Model.from_case(parse_case(reference_data or data))
        chi = np.random.default_rng(seed).uniform(0.05, 1.0, model.n)
        J_ref, dJ_ref = self.expected(ref_model, [chi])[0]
        with self.make() as eng:
            eng.setup(model)
            J, dJ, _ = combine(model, eng.evaluate(chi))
        J, dJ = J / energy_unit, dJ / energy_unit
        assert abs(J - J_ref) <= OBJECTIVE_REL * abs(J_ref), (J, J_ref)
        assert np.linalg.norm(dJ - dJ_ref) <= SENSITIVITY_REL * np.linalg.norm(dJ_ref)

    def expected(self, model, designs):
        """[(J, dJ)] the engine under test must give for each design: the reference engine's,
        and for the reference engine itself an independent solution (independent_equilibrium)
        where that covers the case, so that it is never checked against itself."""
        if self.engine_name == "reference":
            out = []
            for chi in designs:
                chi = model.chi_map.quantise(chi)
                results = {s.name: static_result(model, s, chi,
                                                 independent_equilibrium(model, chi, s), {})
                           for s in model.simulations}
                out.append(combine(model, Evaluation(chi, results))[:2])
            return out
        with create_engine("reference") as ref:
            ref.setup(model)
            return [combine(model, ref.evaluate(chi))[:2] for chi in designs]

    # --- the suite ------------------------------------------------------------------------
    def test_declares_capabilities(self):
        cls = engine_class(self.engine_name)
        assert issubclass(cls, Engine) and isinstance(cls.capabilities, Capabilities)
        ok, version, reason = cls.availability()
        assert isinstance(ok, bool) and isinstance(reason, str)
        assert "static" in cls.capabilities.simulation_types or \
            "dynamic" in cls.capabilities.simulation_types

    def test_agrees_with_reference_2d(self):
        if 2 not in self.caps.dimensions or "static" not in self.caps.simulation_types:
            pytest.skip(f"engine '{self.engine_name}' declares no static 2D solves")
        self.check_against_reference(small_case(2, chi_map=self.chi_map(), force=self.load))

    def test_agrees_with_reference_3d(self):
        if 3 not in self.caps.dimensions or "static" not in self.caps.simulation_types:
            pytest.skip(f"engine '{self.engine_name}' declares no static 3D solves")
        self.check_against_reference(small_case(3, chi_map=self.chi_map(), force=self.load),
                                     seed=1)

    @pytest.mark.parametrize("length, force", [(1e3, 1e-3), (1.0, 1e-6), (1.0, 1e6)],
                             ids=["mm-kN", "k0-and-loads-x1e-6", "k0-and-loads-x1e6"])
    def test_results_do_not_depend_on_units(self, length, force):
        """SI against mm/kN, and k0 and loads scaled together: same relative accuracy."""
        if 2 not in self.caps.dimensions or "static" not in self.caps.simulation_types:
            pytest.skip(f"engine '{self.engine_name}' declares no static 2D solves")
        base = small_case(2, chi_map=self.chi_map(), force=self.load)
        self.check_against_reference(scale_case(base, length, force), seed=2,
                                     energy_unit=length * force, reference_data=base)

    TRAJECTORIES = [("2d-file-far", 1e-6, "continuous"), ("2d", 1e-2, {"levels": 11}),
                     ("2d-file-far", 1e-4, {"levels": 6}), ("3d", 1e-3, "continuous")]
    trajectory_tip_limit = None    # largest tip displacement / D a linear engine can be checked
                                   # at: its trajectories run at this load instead

    @pytest.mark.parametrize("kind, tip_over_d, chi_map", TRAJECTORIES,
                             ids=[f"{k}-tip-{t:.0e}D-{'levels' if isinstance(c, dict) else c}"
                                  for k, t, c in TRAJECTORIES])
    def test_follows_reference_trajectory(self, tmp_path, kind, tip_over_d, chi_map):
        """Every iterate of a reference OC run, replayed on this engine: objective and
        sensitivity within the kit's tolerances at each."""
        dim = 3 if kind == "3d" else 2
        if dim not in self.caps.dimensions or "static" not in self.caps.simulation_types:
            pytest.skip(f"engine '{self.engine_name}' declares no static {dim}D solves")
        if self.trajectory_tip_limit is not None:
            tip_over_d = min(tip_over_d, self.trajectory_tip_limit)
        kind_of_map = "continuous" if chi_map == "continuous" else "levels"
        if kind_of_map not in self.caps.chi_maps:
            chi_map = {"levels": 11}
        case = parse_case(trajectory_case(tmp_path, kind, tip_over_d, chi_map))
        model = Model.from_case(case)

        class Designs:
            chi = []

            def on_iteration(self, it, chi, evaluation, row):
                self.chi.append((chi.copy(), row["objective"]))
        designs = Designs()
        with create_engine("reference") as ref:
            ref.setup(model)
            Optimiser(model, ref, case.optimiser, observers=[designs]).run(TRAJECTORY_ITERATIONS)
        expected = self.expected(model, [chi for chi, _ in designs.chi])
        with self.make() as eng:
            eng.setup(model)
            for it, ((chi, _), (J_ref, dJ_ref)) in enumerate(zip(designs.chi, expected)):
                J, dJ, _ = combine(model, eng.evaluate(chi))
                assert abs(J - J_ref) <= OBJECTIVE_REL * abs(J_ref), (it, J, J_ref)
                assert np.linalg.norm(dJ - dJ_ref) <= SENSITIVITY_REL * np.linalg.norm(dJ_ref), it

    def test_unsupported_case_fails_before_solving(self):
        data = small_case(2)
        missing = [p for p in ("harmonic", "weak", "weak-t", "weak-c")
                   if p not in self.caps.potentials]
        if missing:
            data["interaction"]["potential"] = missing[0]
        elif "dynamic" not in self.caps.simulation_types:
            data["simulations"][0].update(type="dynamic", timestep=1e-6, steps=10)
            data["interaction"]["density"] = 2500.0
        elif 3 not in self.caps.dimensions:
            data = small_case(3)
        else:   # the engine declares everything the kit can ask for: ask for continuous chi
            data["design"]["chi_map"] = "continuous"     # from a levels-only variant of it
            restricted = type(engine_class(self.engine_name))(
                "Restricted", (engine_class(self.engine_name),),
                {"capabilities": Capabilities(**{**vars(self.caps),
                                                 "chi_maps": frozenset({"levels"})})})
            model = Model.from_case(parse_case(data))
            with restricted(**copy.deepcopy(self.engine_options)) as eng:
                with pytest.raises(UnsupportedCase, match=self.engine_name):
                    eng.setup(model)
            return
        model = Model.from_case(parse_case(data))
        with self.make() as eng:
            with pytest.raises(UnsupportedCase, match=self.engine_name):
                eng.setup(model)

    def test_lifecycle_and_no_leaked_processes(self):
        before = _children()
        model = Model.from_case(parse_case(small_case(2, chi_map=self.chi_map())))
        with self.make() as eng:
            eng.setup(model)
            eng.evaluate(model.initial_design())
        eng.close()                       # closing twice is allowed
        assert _children() - before == set()
        with pytest.raises(RuntimeError):
            self.make().evaluate(model.initial_design())   # evaluate before setup

    def test_cached_and_deterministic(self):
        model = Model.from_case(parse_case(small_case(2, chi_map=self.chi_map())))
        chi = np.random.default_rng(7).uniform(0.1, 1.0, model.n)
        values = []
        for _ in range(2):
            with self.make() as eng:
                eng.setup(model)
                ev = eng.evaluate(chi)
                assert eng.evaluate(chi.copy()) is ev
                values.append(combine(model, ev)[0])
        assert abs(values[0] - values[1]) <= 1e-10 * abs(values[0])
