"""Granular design: a bonded body driven through a bed of grains (real LIGGGHTS and LAMMPS
runs), its case keys, the flow energy against an energy balance, and the engines against each
other."""
import copy

import numpy as np
import pytest
from scipy.spatial import cKDTree

from deto_engines.inputs.case import parse_case
from deto_engines.common.errors import CaseError, UnsupportedCase
from deto_engines.physics.granular import settle
from deto_engines.inputs.model import Model
from deto_engines.optimisation.optimiser import Optimiser
from deto_backends.lammps import LammpsEngine
from deto_backends.liggghts import LiggghtsEngine
from deto_backends.reference import ReferenceEngine

needs_liggghts = pytest.mark.engine("liggghts")
needs_both = pytest.mark.engine("liggghts", "lammps")
D = 2.0e-3


def paddle(steps=1500, friction=0.5, restitution=0.5, gravity=(0.0, -9.81), speed=0.25,
           **granular):
    """A 3 x 8 paddle (20 particles, its top row driven) in a loose bed of 1.6-2 mm grains,
    30 x 16 mm."""
    top = float(7 * D * np.sqrt(3) / 2 - 0.1 * D)
    return {
        "name": "paddle",
        "engine": "liggghts",
        "geometry": {"lattice": "hex2d", "nelx": 3, "nely": 8, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 2000.0, "density": 2500.0},
        "design": {"volume_fraction": 0.5, "chi_min": 1e-3, "chi_map": {"levels": 11},
                   "fixed": [{"select": {"box": [[None, None], [top, None]]}, "chi": 1.0}]},
        "filter": {"radius": 1.5 * D},
        "granular": {"bed": {"box": [[-0.012, 0.018], [-0.008, 0.008]],
                             "diameter": [1.6e-3, 2.0e-3], "seed": 3},
                     "container": [[-0.012, 0.018], [-0.008, 0.02]], "young": 5e6,
                     "poisson": 0.3, "restitution": restitution, "friction": friction,
                     "gravity": list(gravity), **granular},
        "simulations": [{"name": "stir", "type": "dynamic", "objective": "flow_energy",
                         "maximise": True, "timestep": 5e-6, "steps": steps,
                         "record_every": 100,
                         "loads": [{"select": {"box": [[None, None], [top, None]]},
                                    "motion": [speed, 0.0]}]}],
        "optimiser": {"max_iterations": 3, "move_limit": 0.2},
    }


def run(engine, model, chi):
    with engine:
        engine.setup(model)
        return engine.simulate("stir", chi)


def test_case_keys_are_checked():
    data = paddle()
    parse_case(data)
    bad = copy.deepcopy(data)
    del bad["granular"]
    with pytest.raises(CaseError, match="granular section"):
        parse_case(bad)
    bad = copy.deepcopy(data)
    bad["design"]["chi_map"] = {"kind": "continuous"}
    with pytest.raises(CaseError, match="design.chi_map"):
        parse_case(bad)
    bad = copy.deepcopy(data)
    bad["simulations"][0]["record_every"] = 7
    with pytest.raises(CaseError, match="record_every"):
        parse_case(bad)
    bad = copy.deepcopy(data)
    bad["granular"]["container"] = [[0.0, -1.0], [0.0, 1.0]]
    with pytest.raises(CaseError, match="granular.container"):
        parse_case(bad)
    bad = copy.deepcopy(data)
    bad["granular"]["bed"]["box"] = [[-0.05, 0.018], [-0.008, 0.008]]
    with pytest.raises(CaseError, match="granular.bed"):
        Model.from_case(parse_case(bad))
    bad = copy.deepcopy(data)
    bad["simulations"][0]["type"] = "static"
    del bad["simulations"][0]["timestep"], bad["simulations"][0]["steps"]
    del bad["simulations"][0]["record_every"]
    with pytest.raises(CaseError):
        parse_case(bad)


def test_the_model_holds_body_grains_and_walls():
    m = Model.from_case(parse_case(paddle()))
    g = m.granular
    body = m.body
    assert body.sum() == 20 and g.grains.sum() > 100 and g.walls.sum() > 30
    assert (m.bonds < body.sum()).all()                    # bonds only within the body
    assert m.supported[g.walls].all() and not m.supported[~g.walls].any()
    assert not m.design_mask[~body].any() and (m.initial_design()[~body] == 1.0).all()
    # no grain overlaps the body or another grain at the start
    x, r = m.positions, m.diameters / 2
    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
    gap = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1) - r[pairs].sum(1)
    involves_grain = g.grains[pairs].any(1)
    assert gap[involves_grain].min() > -1e-12
    sim = m.simulations[0]
    top = np.isclose(m.positions[:, 1], m.positions[body, 1].max()) & body
    assert np.array_equal(sim.driven, top) and (sim.motion[top] == [0.25, 0.0]).all()


def test_engines_without_granular_runs_refuse_the_case():
    m = Model.from_case(parse_case(paddle()))
    with pytest.raises(UnsupportedCase, match="granular"):
        ReferenceEngine().setup(m)


def hertz_energy(model, chi, x):
    """Elastic energy of every overlapping pair: 8/15 E* sqrt(R*) delta^2.5, with E_t =
    young chi^p per particle and 1/E* = (1 - nu^2) (1/E_a + 1/E_b)."""
    g = model.granular
    young = g.young * model.chi_map.quantise(chi) ** model.penalty
    r = model.diameters / 2
    pairs = cKDTree(x).query_pairs(2 * r.max(), output_type="ndarray")
    a, b = pairs.T
    delta = r[a] + r[b] - np.linalg.norm(x[a] - x[b], axis=1)
    on = delta > 0
    a, b, delta = a[on], b[on], delta[on]
    e_star = 1.0 / ((1 - g.poisson ** 2) * (1 / young[a] + 1 / young[b]))
    r_star = r[a] * r[b] / (r[a] + r[b])
    return float(np.sum(8 / 15 * e_star * np.sqrt(r_star) * delta ** 2.5))


@needs_both
@pytest.mark.parametrize("engine", [LiggghtsEngine, LammpsEngine], ids=["liggghts", "lammps"])
def test_flow_energy_balances_the_energy_the_run_stores(engine):
    """Elastic contacts (restitution 1), no friction, no gravity: the motion's work is the
    kinetic, bond and Hertz energy the run gains, formed here from the recorded positions and
    velocities (the Hertz part with the per-type modulus law)."""
    m = Model.from_case(parse_case(paddle(steps=2000, friction=0.0, restitution=1.0,
                                          gravity=(0.0, 0.0), speed=1.0)))
    chi = m.initial_design()
    body = m.body
    chi[np.flatnonzero(body)[::3]] = 1.0                  # several levels in contact
    r = run(engine(), m, chi)
    s = r.series
    x_end = m.positions + r.displacement
    stored = (s["kinetic"][-1] - s["kinetic"][0] + s["strain"][-1] - s["strain"][0]
              + hertz_energy(m, chi, x_end) - hertz_energy(m, chi, m.positions))
    assert s["flow"][-1] > 0
    assert abs(s["flow"][-1] - stored) < 2e-3 * s["flow"][-1]


@needs_both
def test_liggghts_and_lammps_agree_on_a_granular_run():
    """Without friction the two engines run the same Hertz law with the same damping and
    moduli mixing: the same trajectory to round-off growth. With friction the tangential
    models differ in how they slip, and the chaotic bed then spreads the two runs: their flow
    energies stay within 5 % over this horizon (1,500 steps, 7.5 mm of travel; measured:
    3.2e-7 without friction, 2.9 % with)."""
    for friction, tolerance in ((0.0, 1e-6), (0.5, 5e-2)):
        m = Model.from_case(parse_case(paddle(friction=friction, speed=1.0)))
        chi = m.initial_design()
        chi[np.flatnonzero(m.design_mask)[::2]] = 0.1
        a, b = run(LiggghtsEngine(), m, chi), run(LammpsEngine(), m, chi)
        fa, fb = a.series["flow"], b.series["flow"]
        assert fa[-1] > 0
        assert np.abs(fa - fb).max() < tolerance * fa[-1], friction




def in_mm_far_away(data, body, shift, folder):
    """The paddle case in (mm, ms, g) units with its body as a particle file, every position
    moved by `shift` (m): forces in N, energies in mJ, speeds unchanged (m/s = mm/ms)."""
    d, L = copy.deepcopy(data), 1e3

    def box(b):
        return [[None if v is None else (v + s) * L for v in axis] for axis, s in zip(b, shift)]
    path = folder / "body.csv"
    np.savetxt(path, (body + shift) * L, delimiter=",", header="x,y", comments="")
    d["geometry"] = {"lattice": "file", "file": str(path), "diameter": D * L}
    d["interaction"].update(k0=data["interaction"]["k0"] / L,              # N/mm
                            density=data["interaction"]["density"] / L ** 2)   # g/mm^3
    d["design"]["fixed"][0]["select"]["box"] = box(data["design"]["fixed"][0]["select"]["box"])
    d["filter"]["radius"] *= L
    g = d["granular"]
    g["bed"].update(box=box(g["bed"]["box"]), diameter=[v * L for v in g["bed"]["diameter"]])
    g.update(container=box(g["container"]), young=g["young"] / L ** 2,    # N/mm^2
             gravity=[v / L for v in g["gravity"]])                       # mm/ms^2
    s = d["simulations"][0]
    s["timestep"] *= L                                                    # ms
    s["loads"][0]["select"]["box"] = box(s["loads"][0]["select"]["box"])
    return d


@needs_both
@pytest.mark.parametrize("engine", [LiggghtsEngine, LammpsEngine], ids=["liggghts", "lammps"])
def test_units_and_the_origin_do_not_change_a_granular_run(engine, tmp_path):
    """The paddle with friction and gravity in SI at the origin, and as a particle file in
    (mm, ms, g) 37 m away: the same bed and the same flow energy (in mJ there) to round-off
    growth (measured 4e-7 .. 1e-6)."""
    data = paddle(speed=1.0)
    m = Model.from_case(parse_case(data))
    body = m.body
    far = Model.from_case(parse_case(in_mm_far_away(data, m.positions[body],
                                                    np.array([37.0, -12.0]), tmp_path)))
    assert far.n == m.n and np.array_equal(far.design_mask, m.design_mask)
    assert np.allclose(far.positions / 1e3 - [37.0, -12.0], m.positions, rtol=0, atol=1e-12)
    chi = m.initial_design()
    chi[np.flatnonzero(m.design_mask)[::2]] = 0.1
    a = run(engine(), m, chi).series["flow"]
    b = run(engine(), far, chi).series["flow"] / 1e3
    assert a[-1] > 0 and np.abs(a - b).max() < 1e-5 * a[-1]

def paddle_3d(steps=1000, restitution=1.0, gravity=(0.0, 0.0, 0.0)):
    """A 3 x 2 x 6 HCP blade (30 particles, its top layer driven along x) in a loose 3D bed of
    1.6-2 mm grains, 22 x 16 x 10 mm; the floor across z, walls at both ends of x and y."""
    top = 0.0065
    up = [[None, None], [None, None], [top, None]]
    return {
        "name": "paddle-3d",
        "engine": "liggghts",
        "geometry": {"lattice": "hcp3d", "nelx": 3, "nely": 2, "nelz": 6, "diameter": D},
        "interaction": {"potential": "harmonic", "k0": 2000.0, "density": 2500.0},
        "design": {"volume_fraction": 0.5, "chi_min": 1e-3, "chi_map": {"levels": 11},
                   "fixed": [{"select": {"box": up}, "chi": 1.0}]},
        "filter": {"radius": 1.5 * D},
        "granular": {"bed": {"box": [[-0.008, 0.014], [-0.006, 0.01], [-0.006, 0.004]],
                             "diameter": [1.6e-3, 2.0e-3], "seed": 3},
                     "container": [[-0.008, 0.014], [-0.006, 0.01], [-0.006, 0.02]],
                     "young": 5e6, "poisson": 0.3, "restitution": restitution,
                     "friction": 0.0, "gravity": list(gravity)},
        "simulations": [{"name": "stir", "type": "dynamic", "objective": "flow_energy",
                         "maximise": True, "timestep": 5e-6, "steps": steps,
                         "record_every": 100,
                         "loads": [{"select": {"box": up}, "motion": [1.0, 0.0, 0.0]}]}],
    }


def test_a_3d_bed_has_a_floor_across_z_and_four_walls(tmp_path):
    data = paddle_3d()
    m = Model.from_case(parse_case(data))
    g = m.granular
    body = m.body
    assert body.sum() == 30 and g.grains.sum() > 300
    w, r = m.positions[g.walls], 0.5 * D
    assert np.isclose(w[:, 2].min(), -0.006 - r) and w[:, 2].max() <= 0.02
    for axis, (lo, hi) in enumerate([(-0.008, 0.014), (-0.006, 0.01)]):
        assert np.isclose(w[:, axis].min(), lo - r) and np.isclose(w[:, axis].max(), hi + r)
    assert len(np.unique(w, axis=0)) == len(w)             # the walls' shared edges once
    assert (m.positions[g.grains, 2] > -0.006).all()
    bad = copy.deepcopy(data)
    bad["granular"]["container"] = bad["granular"]["container"][:2]
    with pytest.raises(CaseError, match="granular.container"):
        parse_case(bad)
    bad = copy.deepcopy(data)
    bad["granular"]["gravity"] = [0.0, -9.81]
    with pytest.raises(CaseError, match="granular.gravity"):
        parse_case(bad)
    plane = tmp_path / "plane.csv"                  # a plane particle file in a 3D container
    layer = body & np.isclose(m.positions[:, 2], m.positions[body, 2].min())    # one layer
    np.savetxt(plane, m.positions[layer, :2], delimiter=",", header="x,y", comments="")
    bad = copy.deepcopy(data)
    bad["geometry"] = {"lattice": "file", "file": str(plane), "diameter": D}
    bad["design"]["fixed"][0]["select"] = {"ids": [1]}
    bad["simulations"][0]["loads"][0] = {"select": {"ids": [1]}, "motion": [1.0, 0.0]}
    with pytest.raises(CaseError, match=r"granular.container.*2 \[lo, hi\] pairs"):
        Model.from_case(parse_case(bad))


@needs_both
def test_a_3d_run_balances_its_flow_energy_on_both_engines_and_they_agree():
    """The 3D blade through a 3D bed, elastic contacts, no friction or gravity: on each engine
    the flow energy is the kinetic, bond and Hertz energy gained (measured 9e-4 with 2,000
    steps, the Hertz part most of it), and the two engines' flow energies agree to round-off
    growth."""
    m = Model.from_case(parse_case(paddle_3d()))
    chi = m.initial_design()
    body = m.body
    chi[np.flatnonzero(body)[::3]] = 1.0
    flows = []
    for engine in (LiggghtsEngine, LammpsEngine):
        r = run(engine(), m, chi)
        s = r.series
        stored = (s["kinetic"][-1] - s["kinetic"][0] + s["strain"][-1] - s["strain"][0]
                  + hertz_energy(m, chi, m.positions + r.displacement)
                  - hertz_energy(m, chi, m.positions))
        assert s["flow"][-1] > 0
        assert abs(s["flow"][-1] - stored) < 2e-3 * s["flow"][-1], engine.name
        flows.append(s["flow"])
    assert np.abs(flows[0] - flows[1]).max() < 1e-6 * flows[0][-1]

@needs_liggghts
def test_runs_repeat_exactly_and_a_level_step_changes_them():
    """Finite differences need the run to be a function of chi: the same design twice gives
    the same flow energy bit for bit; a one-level step of one particle changes it."""
    m = Model.from_case(parse_case(paddle()))
    chi = m.initial_design()
    with LiggghtsEngine() as e:
        e.setup(m)
        a, b = e.simulate("stir", chi), e.simulate("stir", chi)
        up = chi.copy()
        up[np.flatnonzero(m.design_mask)[0]] += 0.1
        c = e.simulate("stir", up)
    assert np.array_equal(a.series["flow"], b.series["flow"])
    assert c.series["flow"][-1] != a.series["flow"][-1]


@needs_liggghts
def test_a_settled_bed_is_at_rest_and_keeps_its_grains(tmp_path):
    m = Model.from_case(parse_case(paddle()))
    with LiggghtsEngine() as e:
        x, d, speed = settle(e, m, 20000)
    g = m.granular.grains
    assert len(x) == g.sum() and np.array_equal(d, m.diameters[g])
    assert speed < 0.01                        # 1 cm/s after 0.1 s; it fell ~0.5 mm
    assert x[:, 1].min() > -0.008 - 0.5 * D and x[:, 1].mean() < m.positions[g, 1].mean()


@pytest.mark.slow
@needs_liggghts
def test_a_paddle_optimisation_raises_the_flow_energy():
    """Three OC iterations with finite differences over the 18 design particles: the flow
    energy (maximised) rises above the uniform design's by more than the run-to-run spread of
    single-level perturbations."""
    case = parse_case(paddle())
    m = Model.from_case(case)
    with LiggghtsEngine() as e:
        e.setup(m)
        result = Optimiser(m, e, case.optimiser).run()
    flows = [-h["objective"] for h in result.history]
    assert flows[-1] > 1.05 * flows[0], flows


def resting_grains(tmp_path, d_grain=1.6e-3):
    """A row of 12 body particles held in place, chi of each pair its own level, and one
    grain resting in the gap of each pair: (case dict, grain x positions)."""
    gaps = np.arange(6) * 2 * D + D                     # between body particles 2k and 2k + 1
    y0 = np.sqrt((0.5 * (D + d_grain)) ** 2 - (0.5 * D) ** 2) + 1e-7
    bed = tmp_path / "grains.csv"
    np.savetxt(bed, np.column_stack([gaps, np.full(6, y0), np.full(6, d_grain)]),
               delimiter=",", header="x,y,diameter", comments="")
    data = paddle(steps=20000, friction=0.0)      # friction would carry part of the weight
    data["geometry"] = {"lattice": "hex2d", "nelx": 12, "nely": 1, "diameter": D}
    data["design"].pop("fixed")
    data["granular"]["bed"] = {"file": str(bed)}
    data["granular"]["container"] = [[-0.004, 0.026], [-0.004, 0.01]]
    data["simulations"][0]["loads"] = [{"select": {"box": [[None, None], [None, 0.0005]]},
                                        "motion": [0.0, 0.0]}]
    data["simulations"][0]["record_every"] = 20000
    return data, gaps


@needs_both
@pytest.mark.parametrize("engine", [LiggghtsEngine, LammpsEngine], ids=["liggghts", "lammps"])
def test_grains_rest_at_the_hertz_overlap_of_their_mixed_modulus(engine, tmp_path):
    """Each grain (chi 1) settles in a gap of two body particles of one chi level: its height
    balances its weight against two Hertz forces 4/3 E* sqrt(R*) delta^1.5 along the contact
    normals, with 1/E* = (1 - nu^2) (1/E0 + 1/(E0 chi^p)): the per-type modulus law and the
    engines' mixing (measured: 3e-12 of the overlap on both)."""
    from scipy.optimize import brentq
    data, gaps = resting_grains(tmp_path)
    m = Model.from_case(parse_case(data))
    g = m.granular
    chi = np.ones(m.n)
    levels = np.array([0.2, 0.3, 0.5, 0.7, 0.9, 1.0])
    chi[:12] = np.repeat(levels, 2)
    x = m.positions + run(engine(), m, chi).displacement
    grains = np.flatnonzero(g.grains)
    rg, rb = m.diameters[grains] / 2, D / 2
    weight = m.masses[grains] * 9.81
    e_star = 1 / ((1 - g.poisson ** 2) * (1 / g.young + 1 / (g.young * levels ** 2)))
    r_star = rg * rb / (rg + rb)

    def excess(delta, k):
        dist = rg[k] + rb - delta
        cos = np.sqrt(dist ** 2 - (D / 2) ** 2) / dist
        return 2 * 4 / 3 * e_star[k] * np.sqrt(r_star[k]) * delta ** 1.5 * cos - weight[k]
    expected = np.array([brentq(excess, 1e-15, 1e-4, args=(k,), xtol=1e-18)
                         for k in range(len(grains))])
    dist = np.hypot(x[grains, 0] - x[2 * np.arange(6), 0], x[grains, 1] - x[2 * np.arange(6), 1])
    overlap = rg + rb - dist
    assert np.allclose(x[grains, 0], gaps, atol=1e-9)
    assert np.abs(overlap / expected - 1).max() < 1e-6
    assert overlap.max() / overlap.min() > 3                   # the levels really differ


@pytest.mark.slow
@needs_both
@pytest.mark.parametrize("engine", ["liggghts", "lammps"])
def test_finite_differences_over_processes_and_mpi_ranks_have_the_serial_bits(engine, tmp_path):
    """The flow energy's finite-difference gradient, serial, on two local worker processes
    and on two mpirun ranks: the same bits (every run from the same packing, from rest)."""
    import json
    import subprocess
    import sys
    import yaml
    from test_finite_difference import _mpirun
    mpirun = _mpirun()
    case = tmp_path / "paddle.yaml"
    case.write_text(yaml.safe_dump(paddle(steps=600)))
    deto = [sys.executable, "-m", "deto_engines", "evaluate", str(case), "--engine", engine,
            "--json"]
    grads = []
    for launch, extra in (([], []), ([], ["--workers", "2"]), ([mpirun, "-n", "2"], [])):
        proc = subprocess.run(launch + deto + extra, capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        grads.append(np.array(json.loads(proc.stdout.strip().splitlines()[-1])["sensitivity"]))
    assert np.abs(grads[0]).max() > 0
    assert np.array_equal(grads[0], grads[1]) and np.array_equal(grads[0], grads[2])
