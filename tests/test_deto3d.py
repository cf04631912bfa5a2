"""Coming from DETO_3D: its chi maps, potential files and input decks (tests/data/deto3d) give
one verdict on every engine, and several materials optimise alike on the reference engine and
LAMMPS."""
import copy
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

import deto_engines as deto
from deto_engines import CaseError
from deto_engines.apps.cli import main
from deto_engines.inputs.deto_deck import import_deck
from deto_engines.inputs.potfile import match_law, read_potfile
from deto_engines.protocol.registry import engine_class
from deto_engines.common.trust import cores
from deto_engines.testing import beam_dict, evaluate

DATA = Path(__file__).parent / "data" / "deto3d"
ROOT = Path(__file__).parent.parent
ENGINES = ["reference", "lammps", "yade", "liggghts"]


def objectives_on_engines(data, engines=ENGINES):
    out = {}
    for name in engines:
        case = deto.parse_case(copy.deepcopy(data), DATA / "case.yaml")
        model = deto.Model.from_case(case)
        out[name] = evaluate(deto.create_engine(name, {}), model, model.initial_design())[1][0]
    return out, case


@pytest.mark.parametrize("chimap, warning", [
    ("chimap_11.dat", "level 0 is read as design.chi_min"),       # DETO's standard 0.0 .. 1.0
    ("chimap_21.dat", "level 0 is read as design.chi_min"),       # its chimap_pert.dat
    ("chimap_sparse.dat", "the start 0.5 is no level: the design starts from the level above"),
    ("chimap_appendix_a.dat", "per-level columns ['mass'] are not used"),
])
def test_deto_chi_maps_run_alike_on_every_engine(chimap, warning):
    data = beam_dict()
    data["design"]["chi_map"] = {"file": chimap}
    J, case = objectives_on_engines(data)
    assert any(warning in w for w in case.warnings), case.warnings
    ref = J["reference"]
    assert all(abs(v - ref) <= 1e-6 * ref for v in J.values()), J


def test_a_chi_map_of_two_materials_needs_their_particles():
    data = beam_dict()
    data["design"]["chi_map"] = {"file": "chimap_two.dat"}
    with pytest.raises(CaseError, match=r"design.materials'.*\['alpha', 'beta'\]"):
        deto.Model.from_case(deto.parse_case(data, DATA / "case.yaml"))
    data["design"]["materials"] = [{"name": "alpha", "select": {"box": [[None, 0.0095], [None, None]]}},
                                   {"name": "beta", "k0": 5.0e7}]
    data["design"]["initial"] = 1.0
    J, _ = objectives_on_engines(data)
    assert all(abs(v - J["reference"]) <= 1e-6 * J["reference"] for v in J.values()), J


def two_material_beam(method="oc", local=None, levels=False):
    data = beam_dict(nelx=30, nely=10)
    data["design"]["materials"] = [
        {"name": "alpha", "select": {"box": [[None, 0.0145], [None, None]]},
         "volume_fraction": 0.6},
        {"name": "beta", "volume_fraction": 0.3, "k0": 5.0e7, **({"local": local} if local else {})}]
    if levels:
        data["design"]["chi_map"] = {"levels": 11}
    data["optimiser"] = {"method": method, "max_iterations": 25, "threshold": False}
    return data


def optimise(data, engine):
    case = deto.parse_case(copy.deepcopy(data))
    model = deto.Model.from_case(case)
    with deto.engine_for_case(case, engine) as eng:
        eng.setup(model)
        return model, deto.Optimiser(model, eng, case.optimiser).run()


@pytest.mark.parametrize("method, levels", [("oc", False), ("mma", False), ("oc", True)])
def test_two_materials_optimise_to_the_same_design_on_reference_and_lammps(method, levels):
    data = two_material_beam(method, levels=levels)
    model, ref = optimise(data, "reference")
    _, lmp = optimise(data, "lammps")
    for g in model.groups:     # each material holds its own volume (OC: =, MMA: <=)
        over = ref.chi[g.mask].mean() - g.fraction
        assert over < 2e-3 and (method == "mma" or over > -2e-3), (g.name, over)
    assert np.abs(ref.chi - lmp.chi).max() < 1e-4
    assert abs(ref.final_objective - lmp.final_objective) < 1e-6 * ref.final_objective
    assert ref.final_objective < 0.5 * ref.history[0]["objective"]
    # bonds of alpha, of beta and between them (two half-bonds in series)
    assert sorted(np.unique(model.bond_k0)) == pytest.approx([5e7, 2 * 1e8 * 5e7 / 1.5e8, 1e8])


def test_a_local_volume_limit_spreads_a_material():
    from deto_engines.optimisation.local_volume import LocalVolume
    local = {"radius": 2.6e-3, "max": 0.45}
    model, free = optimise(two_material_beam("mma"), "reference")
    _, held = optimise(two_material_beam("mma", local), "reference")
    g = model.groups[1]
    lv = LocalVolume(model.positions, g.mask, local["radius"], local["max"])
    assert lv.largest(free.chi) > 1.3                 # unconstrained: solid clusters
    assert lv.largest(held.chi) < 1.01                # held (measured 0.999 at 25 iterations)
    assert abs(held.chi[g.mask].mean() - g.fraction) < 5e-3
    assert held.final_objective > free.final_objective    # a constraint costs stiffness


def test_local_limits_need_mma():
    data = two_material_beam("oc", {"radius": 2.6e-3, "max": 0.45})
    with pytest.raises(CaseError, match="optimiser.method.*mma"):
        deto.parse_case(data)


def test_potential_files_are_matched_against_the_law(tmp_path):
    pot = read_potfile(DATA / "potfile_11.dat")
    homo = {t + 1: ("homo", t / 10) for t in range(11)}
    law = match_law(pot, homo)
    assert law.k0 == {"homo": pytest.approx(200.0)} and law.penalty == pytest.approx(2.0, abs=1e-3)
    assert law.fixed_chi == {12: 1.0} and law.misfit < 2e-3
    off = (DATA / "potfile_11.dat").read_text().replace("bond_coeff 66 100 1",
                                                        "bond_coeff 66 50 1")
    (tmp_path / "off.dat").write_text(off)
    with pytest.raises(ValueError, match="a table of its own"):
        match_law(read_potfile(tmp_path / "off.dat"), homo)
    (tmp_path / "granular.dat").write_text("pair_style granular\npair_coeff * * hertz 1 0\n"
                                           "bond_style harmonic\n")
    with pytest.raises(ValueError, match="pair_style granular"):
        match_law(read_potfile(tmp_path / "granular.dat"), {1: ("homo", 1.0)})


def optimise_file(path, engine, iterations):
    """(model, result) of `iterations` optimiser steps of case file `path` on `engine`."""
    case = deto.load_case(path, overrides={"optimiser": {"max_iterations": iterations,
                                                         "threshold": False}})
    model = deto.Model.from_case(case)
    with deto.engine_for_case(case, engine) as eng:
        eng.setup(model)
        return model, deto.Optimiser(model, eng, case.optimiser).run()


def imported(tmp_path, deck, text=None, data=DATA):
    """What importing `deck` (a copy of the folder `data`, the deck's text replaced by `text`)
    made, its case written to tmp_path/case/DECK.yaml."""
    src = tmp_path / "deck"
    shutil.copytree(data, src)
    if text:
        (src / deck).write_text(text)
    return import_deck(src / deck, tmp_path / "case" / (Path(deck).stem + ".yaml"),
                       engine_class("lammps").run_script)


def test_the_l_shape_deck_imports_and_optimises_alike(tmp_path):
    imp = imported(tmp_path, "lshape.dat")
    data = imp.data
    assert {no for no, *_ in imp.untranslated} == {"in.lshape_lmp:10", "in.lshape_lmp:24",
                                               "in.lshape_lmp:32", "lshape.dat:6"}
    assert data["optimiser"]["move_limit"] == 0.1 and data["design"]["volume_fraction"] == 0.5
    assert data["interaction"]["k0"] == pytest.approx(200.0)
    assert data["simulations"][0]["loads"][0]["force"] == [0.0, pytest.approx(-0.3)]
    path = tmp_path / "case" / "lshape.yaml"
    (model, a), (_, b) = (optimise_file(path, e, 5) for e in ("reference", "lammps"))
    x = model.positions               # the deck's regions: top rows held, a pad loaded
    held, pad = x[:, 1] >= 19, (x[:, 0] >= 19) & (x[:, 1] >= 3.2) & (x[:, 1] <= 4.8)
    assert model.supported[:, 1].sum() == held.sum() > 0 and pad.sum() == 3
    assert np.array_equal(~model.design_mask, held | pad)     # type 12: not designed
    assert not ((x[:, 0] > 8 + 1e-9) & (x[:, 1] > 8 + 1e-9)).any()   # the cut corner
    assert a.final_objective < a.history[0]["objective"]
    assert np.abs(a.chi - b.chi).max() < 1e-6


def test_the_sample_deck_lists_what_it_cannot_translate(tmp_path):
    """Sim1's objectives are pe (translated: U - F.u, the load's energy counted) and press
    (listed); its other simulations are a load search and a repeat table, listed."""
    imp = imported(tmp_path, "sample_beam.dat")
    data, untranslated = imp.data, imp.untranslated
    lines = {}
    for no, _, why in untranslated:
        lines[no] = lines.get(no, "") + why + "; "
    assert "genetic" not in str(data) and "gradient_descent" in lines["sample_beam.dat:6"]
    assert "cstgs" in lines["sample_beam.dat:56"]
    assert "repeat" in lines["sample_beam.dat:62"]
    assert "no material steel" in lines["sample_beam.dat:43"]
    assert "press" in lines["sample_beam.dat:54"] and "sample_beam.dat:53" not in lines
    assert "-F.x0" in lines["sample_beam.dat:47"]          # the constant pe holds, left out
    assert [(s["name"], s["objective"], s["expression"], s["sensitivity"])
            for s in data["simulations"]] == [("Sim1", "expression", "strain - work",
                                               "finite_difference")]
    assert data["optimiser"].get("workers", 1) == min(4, cores())
    text = (tmp_path / "case" / "sample_beam.yaml").read_text()
    assert text.count("# not translated:") == len(untranslated)
    assert text.count("# default:") == len(imp.defaults)
    case = deto.load_case(tmp_path / "case" / "sample_beam.yaml")
    model = deto.Model.from_case(case)
    J = {e: objective(e, model, model.initial_design()) for e in ("reference", "lammps")}
    assert J["lammps"] == pytest.approx(J["reference"], rel=1e-6)


def test_the_appendix_a_deck_imports_at_full_size(tmp_path):
    imp = imported(tmp_path, "appendix_a.dat")
    data = imp.data
    assert all("output" in why or "diagnostic" in why or "own runs" in why
               or "time step" in why or "sensitivit" in why
               for _, _, why in imp.untranslated), imp.untranslated
    n = sum(1 for _ in open(tmp_path / "case" / "appendix_a_particles.csv")) - 1
    assert n == 82_925                            # the thesis: "about 82,000 particles"
    load = data["simulations"][0]["loads"][0]
    assert len(load["select"]["ids"]) == 16 and load["force"] == [0.0, pytest.approx(1.6), 0.0]
    assert len(data["supports"][0]["select"]["ids"]) == 1676
    d = data["design"]
    assert (d["volume_fraction"], d["chi_min"], d["initial"]) == (0.3, 0.05, 0.4)
    assert data["optimiser"]["move_limit"] == 0.1
    # cases/cantilever_3d.yaml is this deck: the same particles, bonds, supports, loads, law,
    # volume, chi levels and move limit (its regions written as boxes)
    ours = deto.Model.from_case(deto.load_case(ROOT / "cases/cantilever_3d.yaml"))
    deck = deto.Model.from_case(deto.load_case(tmp_path / "case" / "appendix_a.yaml"))
    assert np.array_equal(ours.positions, deck.positions)

    def pairs(model):
        return {tuple(sorted(b)) for b in model.bonds.tolist()}
    assert pairs(ours) == pairs(deck)
    assert np.array_equal(ours.supported, deck.supported)
    assert np.array_equal(ours.simulations[0].force, deck.simulations[0].force)
    assert ours.k0 == deck.k0 and ours.penalty == deck.penalty and ours.chi_min == deck.chi_min
    assert np.array_equal(ours.chi_map.levels, deck.chi_map.levels)
    case = deto.load_case(ROOT / "cases/cantilever_3d.yaml")
    assert (case.design.volume_fraction, case.optimiser.move_limit) == (0.3, 0.1)


@pytest.mark.slow
def test_the_appendix_a_deck_at_reduced_size_optimises_alike(tmp_path):
    text = (DATA / "appendix_a.dat").read_text()
    for name, full, small in (("nelx", 75, 16), ("nely", 45, 9), ("nelz", 25, 7)):
        text = text.replace(f"variable      {name} equal {full}", f"variable      {name} "
                            f"equal {small}")
    imported(tmp_path, "appendix_a.dat", text)
    chi = {}
    for engine in ("reference", "lammps"):
        _, res = optimise_file(tmp_path / "case" / "appendix_a.yaml", engine, 4)
        chi[engine] = res.chi
        assert res.final_objective < res.history[0]["objective"]
    assert np.mean(chi["reference"] == chi["lammps"]) > 0.99 or \
        np.abs(chi["reference"] - chi["lammps"]).max() < 1e-6


def test_a_two_material_deck_imports_with_its_constraints_and_optimises_alike(tmp_path):
    """avgchi per material, local_avgchi on one, materials' K0 from the potential file; the
    quantised designs (what the engines run) come out the same on both engines."""
    imp = imported(tmp_path, "two_materials.dat")
    data = imp.data
    assert imp.untranslated == []
    alpha, beta = data["design"]["materials"]
    assert (alpha["k0"], beta["k0"]) == (pytest.approx(200.0), pytest.approx(100.0))
    assert (alpha["volume_fraction"], beta["volume_fraction"]) == (0.5, 0.3)
    assert beta["local"] == {"radius": 2.6, "max": 0.45} and data["optimiser"]["method"] == "mma"
    (model, a), (_, b) = (optimise_file(tmp_path / "case" / "two_materials.yaml", e, 20)
                          for e in ("reference", "lammps"))
    assert np.array_equal(model.chi_map.quantise(a.chi), model.chi_map.quantise(b.chi))
    assert b.final_objective == pytest.approx(a.final_objective, rel=1e-9)
    assert a.final_objective < 0.6 * a.history[0]["objective"]
    g = model.groups[1]
    from deto_engines.optimisation.local_volume import LocalVolume
    assert LocalVolume(model.positions, g.mask, 2.6, 0.45).largest(a.chi) < 1.01


def test_a_resumed_run_with_a_local_limit_matches_the_uninterrupted_one(tmp_path):
    """The local limit's damped normalisation is state: it goes into the checkpoint."""
    data = two_material_beam("mma", {"radius": 2.6e-3, "max": 0.45})
    data["optimiser"]["max_iterations"] = 12
    ck = tmp_path / "ck.npz"

    def run(**kw):                 # a fresh engine each time: no warm start carried over
        case = deto.parse_case(copy.deepcopy(data))
        model = deto.Model.from_case(case)
        with deto.engine_for_case(case, "reference") as eng:
            eng.setup(model)
            return deto.Optimiser(model, eng, case.optimiser, checkpoint=ck).run(**kw)

    whole = run()
    ck.unlink()
    run(max_iterations=5)
    resumed = run(resume=True)
    assert resumed.iterations == whole.iterations
    # the resumed run's first solve starts from rest, not warm: 1e-12 in J, 4e-6 in chi after
    # 7 MMA iterations (measured); resumed without the normalisation it differs by 0.11
    assert np.abs(whole.chi - resumed.chi).max() < 1e-4


def test_axes_a_2d_particle_file_does_not_have_are_refused(tmp_path):
    """A particle file's dimension is known only when it is read: a z support on 2D particles
    is refused then, naming the key (it was an IndexError)."""
    (tmp_path / "p.csv").write_text("x,y\n0,0\n1,0\n0.5,0.866\n")
    data = beam_dict()
    data["geometry"] = {"lattice": "file", "file": "p.csv", "diameter": 1.0}
    data["supports"] = [{"select": {"ids": [1]}, "fix": ["y", "z"]}]
    data["simulations"][0]["loads"] = [{"select": {"ids": [3]}, "force": [0.0, -1.0]}]
    with pytest.raises(CaseError, match=r"supports\[0\].fix.*axes of a 2D model"):
        deto.Model.from_case(deto.parse_case(data, tmp_path / "c.yaml"))


def test_materials_are_checked_when_read():
    data = two_material_beam()
    data["design"]["initial"] = 0.7
    case = deto.parse_case(copy.deepcopy(data))
    assert any("design.initial is ignored" in w for w in case.warnings)
    bad = copy.deepcopy(data)
    bad["design"]["materials"][1]["select"] = {"box": [[0.0140, None], [None, None]]}
    with pytest.raises(CaseError, match=r"materials\[1\].select.*no other material selects"):
        deto.Model.from_case(deto.parse_case(bad))
    for change, key in ((lambda m: m.pop(1), "two or more materials"),
                        (lambda m: m[1].update(name="alpha"), "distinct names"),
                        (lambda m: m[0].pop("select"), "a select for every material but")):
        bad = copy.deepcopy(data)
        change(bad["design"]["materials"])
        with pytest.raises(CaseError, match=key):
            deto.parse_case(bad)
    model = deto.Model.from_case(deto.parse_case(copy.deepcopy(data)))
    start = model.initial_design()
    assert [float(start[g.mask].mean()) for g in model.groups] == [0.6, 0.3]


@pytest.mark.slow
def test_a_potential_file_that_is_no_law_runs_as_given_on_every_engine(tmp_path):
    """Weakest-link bonds, K = 100 min(chi_a, chi_b)^2: no k0 chi_a^p chi_b^p. The import
    keeps the file as interaction.table with finite differences; every engine runs its
    coefficients, and an optimisation step is the same on the reference engine and LAMMPS."""
    imp = imported(tmp_path, "lshape_table.dat")
    data = imp.data
    assert data["interaction"]["table"] == "lshape_table_potfile.dat"
    assert all(s["sensitivity"] == "finite_difference" for s in data["simulations"])
    assert any("run as given" in why for *_, why in imp.untranslated)
    path = tmp_path / "case" / "lshape_table.yaml"
    case = deto.load_case(path)
    model = deto.Model.from_case(case)
    chi = model.initial_design()                  # 0.5 (type 6) and solid non-design (12)
    k = model.bond_stiffness(chi)
    design = model.design_mask[model.bonds]
    expect = np.where(design.all(1) | design.any(1), 2 * 100 * 0.5 ** 2, 2 * 100.0)
    assert np.allclose(k, expect)                 # the product law would give 12.5 inside
    J = {}
    for e in ENGINES:
        with deto.create_engine(e, {}) as eng:
            eng.setup(model)
            J[e] = deto.combine(model, eng.evaluate(chi), sensitivities=False)[0]
    assert all(v == pytest.approx(J["reference"], rel=1e-6) for v in J.values()), J
    (_, a), (_, b) = (optimise_file(path, e, 1) for e in ("reference", "lammps"))
    assert np.abs(a.chi - b.chi).max() < 1e-6 and a.history[0]["objective"] > 0


def test_a_potential_table_needs_finite_differences_and_a_typed_chi_map(tmp_path):
    shutil.copy(DATA / "potfile_11.dat", tmp_path / "pot.dat")
    data = beam_dict()
    data["interaction"]["table"] = "pot.dat"
    data["design"]["chi_map"] = {"levels": 11}
    data["simulations"][0]["sensitivity"] = "finite_difference"
    with pytest.raises(CaseError, match="design.chi_map.*particle types"):
        deto.parse_case(copy.deepcopy(data), tmp_path / "c.yaml")
    shutil.copy(DATA / "chimap_11.dat", tmp_path / "chimap.dat")
    data["design"]["chi_map"] = {"file": "chimap.dat"}
    data["simulations"][0]["sensitivity"] = "direct"
    with pytest.raises(CaseError, match="sensitivity.*finite_difference"):
        deto.parse_case(copy.deepcopy(data), tmp_path / "c.yaml")


def test_a_potential_table_must_cover_every_bonded_type_pair(tmp_path):
    """A table without the bond between two levels a lattice bond can join is refused when
    the model is built, naming the pair (DETO_3D would silently create no bond there)."""
    text = (DATA / "potfile_11.dat").read_text().replace("create_bonds many 3 4 23 0.9 1.1\n",
                                                         "")
    (tmp_path / "pot.dat").write_text(text)
    shutil.copy(DATA / "chimap_11.dat", tmp_path / "chimap.dat")
    data = beam_dict()
    data["interaction"]["table"] = "pot.dat"
    data["design"]["chi_map"] = {"file": "chimap.dat"}
    data["simulations"][0]["sensitivity"] = "finite_difference"
    with pytest.raises(CaseError, match=r"interaction.table.*none for \[\(3, 4\)\]"):
        deto.Model.from_case(deto.parse_case(data, tmp_path / "c.yaml"))
    data["interaction"]["table"] = str(DATA / "potfile_11.dat")
    model = deto.Model.from_case(deto.parse_case(data, tmp_path / "c.yaml"))
    chi = model.chi_map.quantise(np.full(model.n, 0.5))
    assert np.allclose(model.bond_stiffness(chi), 2 * 100 * 0.5 ** 4)   # the law, as listed


ORIGINAL = Path(__file__).parent / "data" / "deto3d_original"
DETO2D = Path(__file__).parent / "data" / "deto2d"
LSHAPE = (DATA / "lshape.dat").read_text()
SIM = """simulation      {name} run    repeat no
add_attribute {name}  fix         {fix} force_group addforce {force}
add_attribute {name}  fix_modify  {fix} energy yes
add_attribute {name}  minimize    1.0e-12 1.0e-12 1000000 20000000
"""


def lshape_with(objective_function, *sims):
    """The L-shape deck with its objective_function and simulations replaced: each sim
    (name, fix, force, {cN: (variable, formula)})."""
    head = LSHAPE.split("simulation")[0].replace("objective_function v_c1",
                                                 objective_function)
    body = ""
    for name, fix, force, objectives in sims:
        body += SIM.format(name=name, fix=fix, force=force)
        for c, (var, formula) in objectives.items():
            body += f"add_attribute {name} variable {var} equal {formula}\n"
            body += f"add_objective {name} {c} {var}\n"
    return head + body


def why(imp, line):
    """Every reason the import lists for deck line `line`."""
    return "; ".join(w for no, _, w in imp.untranslated if no == line)


def line_of(text, start, name="lshape.dat"):
    """The label of the first line of deck `text` that starts with `start`."""
    n = next(k for k, line in enumerate(text.splitlines(), 1) if line.startswith(start))
    return f"{name}:{n}"


@pytest.mark.parametrize("spelling", ["pertibation", "perturbation"])
def test_detos_spelling_of_perturbation_keeps_move_limit_and_finite_differences(tmp_path,
                                                                                spelling):
    """update.cpp compares with "pertibation": that spelling and the correct one are the same
    method; opt_type's k-th method is the k-th simulation's."""
    text = LSHAPE.replace("opt_type 0.1 0.5 gradient_descent",
                          f"opt_type 0.1 0.5 {spelling}")
    imp = imported(tmp_path, "lshape.dat", text)
    assert why(imp, "lshape.dat:2") == "" and "lshape.dat:2" in imp.translated
    assert imp.data["optimiser"]["move_limit"] == 0.1
    assert imp.data["design"]["volume_fraction"] == 0.5
    assert imp.data["simulations"][0]["sensitivity"] == "finite_difference"
    two = lshape_with("objective_function v_c1 + v_c2",
                      ("Sim1", "force", "0 -0.1 0", {"c1": ("e1", "ebond")}),
                      ("Sim2", "push", "0.05 0 0", {"c2": ("e2", "ebond")}))
    two = two.replace("opt_type 0.1 0.5 gradient_descent",
                      f"opt_type 0.1 0.5 gradient_descent {spelling}")
    sims = imported(tmp_path / "two", "lshape.dat", two).data["simulations"]
    assert [s.get("sensitivity", "direct") for s in sims] == ["direct", "finite_difference"]


def test_weights_follow_exactly_what_was_translated(tmp_path):
    """objective_function 2*v_c1 - 0.5*v_c2 + v_c3: c1 (ebond) weighs 2; c2 (pe) 0.5,
    maximised (its coefficient is negative); c3 (press) is not translated and is listed, not
    folded into another simulation's weight."""
    text = lshape_with("objective_function 2*v_c1 - 0.5*v_c2 + v_c3",
                       ("Sim1", "force", "0 -0.1 0", {"c1": ("e1", "ebond"),
                                                      "c3": ("p", "press")}),
                       ("Sim2", "push", "0.05 0 0", {"c2": ("e2", "pe")}))
    imp = imported(tmp_path, "lshape.dat", text)
    sims = {s["name"]: s for s in imp.data["simulations"]}
    assert (sims["Sim1"]["objective"], sims["Sim1"]["weight"]) == ("compliance", 2.0)
    assert (sims["Sim2"]["expression"], sims["Sim2"]["weight"], sims["Sim2"]["maximise"]) == \
        ("strain - work", 0.5, True)
    assert "v_c3 is left out of J" in why(imp, "lshape.dat:3")
    assert "press" in why(imp, line_of(text, "add_objective Sim1 c3"))
    J = {e: objective(e, *_model_and_start(tmp_path)) for e in ("reference", "lammps")}
    assert J["lammps"] == pytest.approx(J["reference"], rel=1e-6)
    # DETO_3D's sparse_input.dat: v_c1 + v_c2, c2 untranslated: c1's weight alone, 3 positions
    sparse = imported(tmp_path / "sparse", "sparse_input.dat", data=ORIGINAL)
    (sim,) = sparse.data["simulations"]
    assert sim["weight"] == 3.0 and "v_c2 is left out of J" in why(sparse,
                                                                   "sparse_input.dat:9")


def objective(engine, model, chi):
    """J of design chi on a fresh engine (no sensitivities: some objectives need finite
    differences)."""
    with deto.create_engine(engine, {}) as eng:
        eng.setup(model)
        return deto.combine(model, eng.evaluate(chi), sensitivities=False)[0]


def _model_and_start(tmp_path, name="lshape"):
    model = deto.Model.from_case(deto.load_case(tmp_path / "case" / f"{name}.yaml"))
    return model, model.initial_design()


def test_every_line_ends_translated_or_listed_and_every_default_is_listed(tmp_path):
    for folder, deck in [(DATA, "lshape.dat"), (DATA, "sample_beam.dat"),
                         (DATA, "two_materials.dat"), (ORIGINAL, "sample_input.dat"),
                         (ORIGINAL, "sparse_input.dat"), (DETO2D, "beam.dat")]:
        imp = imported(tmp_path / deck, deck, data=folder)
        listed = {no for no, *_ in imp.untranslated}
        assert [no for no, _ in imp.lines if no not in listed and no not in imp.translated] \
            == [], deck
        text = (tmp_path / deck / "case" / (Path(deck).stem + ".yaml")).read_text()
        head = [line for line in text.splitlines() if line.startswith("#")]
        assert sum(line.startswith("# default: ") for line in head) == len(imp.defaults)
        assert all(f"# default: {key}: " in text for key, _, _ in imp.defaults)
    defaults = {key: (v, why) for key, v, why in imported(tmp_path / "s", "sample_beam.dat")
                .defaults}
    assert defaults["design.volume_fraction"][0] == 0.5 and "opt_type" in \
        defaults["design.volume_fraction"][1]
    assert defaults["filter.radius"][0] == 0.0 and "optimiser.max_iterations" in defaults


def test_a_simulation_whose_objectives_do_not_translate_gets_no_stand_in(tmp_path, capsys):
    """press is no objective here: its simulation is left out and listed; where no simulation
    is left, the import is refused (exit status 2), one line naming the deck."""
    text = lshape_with("objective_function v_c1 + v_c2",
                       ("Sim1", "force", "0 -0.1 0", {"c1": ("e1", "ebond")}),
                       ("Sim2", "push", "0.05 0 0", {"c2": ("p", "press")}))
    imp = imported(tmp_path, "lshape.dat", text)
    assert [s["name"] for s in imp.data["simulations"]] == ["Sim1"]
    assert "none of its objectives is translated" in why(imp, line_of(text, "simulation "
                                                                      "     Sim2"))
    only = lshape_with("objective_function v_c1", ("Sim1", "force", "0 -0.1 0",
                                                   {"c1": ("p", "press")}))
    src = tmp_path / "only"
    shutil.copytree(DATA, src)
    (src / "lshape.dat").write_text(only)
    assert main(["import-deto", str(src / "lshape.dat"), "-o", str(tmp_path / "o.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "lshape.dat" in err[0] and "no simulation" in err[0]
    assert not (tmp_path / "o.yaml").exists()


def test_subcomm_is_capped_by_the_cores_and_said_so(tmp_path, monkeypatch):
    import deto_engines.inputs.deto_deck as deck_module
    monkeypatch.setattr(deck_module, "cores", lambda: 2)
    imp = imported(tmp_path, "sample_beam.dat")             # subcomm 4
    assert imp.data["optimiser"]["workers"] == 2
    (key, value, reason), = [d for d in imp.defaults if d[0] == "optimiser.workers"]
    assert value == 2 and "subcomm 4" in reason and "2 cores" in reason


def test_a_deck_named_in_dot_name_makes_a_case_named_name(tmp_path, monkeypatch, capsys):
    """LAMMPS's convention names inputs in.NAME: the case (and its default file) is NAME."""
    src = tmp_path / "deck"
    shutil.copytree(DATA, src)
    (src / "lshape.dat").rename(src / "in.Lshape")
    monkeypatch.chdir(tmp_path)
    assert main(["import-deto", str(src / "in.Lshape")]) == 0, capsys.readouterr().err
    assert yaml.safe_load((tmp_path / "Lshape.yaml").read_text())["name"] == "Lshape"


def test_a_sum_of_positions_is_a_displacement_objective_on_the_right_particles(tmp_path):
    """-(y[i] + y[j]): the mean y displacement of atoms i, j maximised, weight 2. The atoms are
    read from a data file with ids out of order and with gaps: each id names its own atom."""
    rng = np.random.default_rng(3)
    from deto_engines.common.geometry import hex2d
    x = hex2d(10, 4, 1.0)
    ids = rng.permutation(np.arange(1, 400, 7))[:len(x)]           # gaps, shuffled
    atoms = "\n".join(f"{i} {12 if p[0] < 1 else 6} {p[0]:.6f} {p[1]:.6f} 0.0"
                      for i, p in zip(ids, x))
    src = tmp_path / "deck"
    shutil.copytree(DATA, src)
    (src / "grid.data").write_text(f"grid\n\n{len(x)} atoms\n12 atom types\n\n-1 11 xlo xhi\n"
                                   f"-1 5 ylo yhi\n-0.5 0.5 zlo zhi\n\nMasses\n\n" +
                                   "\n".join(f"{t} 1" for t in range(1, 13)) +
                                   f"\n\nAtoms # atomic\n\n{atoms}\n")
    a, b = int(ids[-1]), int(ids[-3])               # the top row's last atoms
    deck = f"""opt_type 0.2 0.5 gradient_descent
objective_function v_c1
lammps dimension 2
lammps units si
lammps boundary s s p
lammps atom_style atomic
lammps read_data grid.data
lammps region wall block INF 0.9 INF INF INF INF
lammps group wall region wall
lammps fix wall wall setforce 0 0 0
lammps region tip block 9.4 INF INF INF INF INF
lammps group tip region tip
opt_map_chi chimap_11.dat
read_potentials potfile_11.dat
simulation Sim1 run repeat no
add_attribute Sim1 fix force tip addforce 0 -0.001 0
add_attribute Sim1 fix_modify force energy yes
add_attribute Sim1 minimize 1e-12 1e-12 1000 10000
add_attribute Sim1 variable tipy equal -(y[{a}] + y[{b}])
add_objective Sim1 c1 tipy
"""
    (src / "tip.dat").write_text(deck)
    imp = import_deck(src / "tip.dat", tmp_path / "case" / "tip.yaml",
                      engine_class("lammps").run_script)
    (sim,) = imp.data["simulations"]
    assert (sim["objective"], sim["maximise"], sim["weight"]) == ("displacement", True, 2.0)
    assert sim["output"]["direction"] == [0.0, 1.0]
    model, chi = _model_and_start(tmp_path, "tip")
    rows = np.array(sim["output"]["select"]["ids"]) - 1
    assert np.allclose(model.positions[rows], x[[len(x) - 1, len(x) - 3]], atol=1e-6)
    with deto.create_engine("reference", {}) as eng:
        eng.setup(model)
        ev = eng.evaluate(chi)
    J = deto.combine(model, ev, sensitivities=False)[0]
    u = ev.results["Sim1"].displacement           # DETO_3D's J less its constant: -(u_a + u_b)
    assert J == pytest.approx(-u[rows, 1].sum(), rel=1e-9) and J > 0
    missing = deck.replace(f"y[{a}]", "y[100000]")
    (src / "tip.dat").write_text(missing)
    with pytest.raises(deto.DetoError, match="no simulation"):
        import_deck(src / "tip.dat", tmp_path / "case" / "tip2.yaml",
                    engine_class("lammps").run_script)


def test_a_deto2d_deck_becomes_its_case(tmp_path):
    """DETO_2D's own format (tests/data/deto2d/beam.dat): the same hex rows in the same order
    (its particle I is case id I + 1), supports, the load, filter, penalty, bounds and OC."""
    imp = imported(tmp_path, "beam.dat", data=DETO2D)
    d = imp.data
    assert d["geometry"] == {"lattice": "hex2d", "nelx": 30, "nely": 10, "diameter": 1.0}
    assert d["interaction"] == {"potential": "harmonic", "k0": 100.0}
    assert d["design"] == {"volume_fraction": 0.5, "penalty": 2.0, "chi_min": 0.001,
                           "initial": 0.5}
    assert d["filter"] == {"radius": 1.5}
    assert d["supports"] == [{"select": {"ids": [1]}, "fix": ["x", "y"]},
                             {"select": {"ids": [30]}, "fix": ["y"]}]
    (sim,) = d["simulations"]
    assert sim["loads"] == [{"select": {"ids": [281]}, "force": [0.0, -0.01]}]
    assert sim["objective"] == "compliance"
    assert (d["optimiser"]["move_limit"], d["optimiser"]["tolerance"]) == (0.2, 0.01)
    model, _ = _model_and_start(tmp_path, "beam")
    top = model.positions[:, 1].max()
    assert model.positions[280, 1] == pytest.approx(top)            # DETO_2D's particle 280
    assert model.positions[280, 0] == pytest.approx(model.positions[:, 0].mean())
    assert {no for no, *_ in imp.untranslated} == {"beam.dat:6", "beam.dat:22", "beam.dat:31",
                                                   "beam.dat:32"}     # mass, quickmin, thermo


@pytest.mark.parametrize("old, new, key", [
    ("interaction lin 100", "interaction sinh 100 40", "sinh"),
    ("geometry 30 10 1 1", "", "no geometry"),
    ("setforce y 280 -0.01", "", "no setforce or setdisp load"),
    ("setforce y 280 -0.01", "setforce y 300 -0.01", "particle 300"),
    ("ppow 2", "ppow two", "ppow"),
    ("quickmin 5e-9 10 0.01 0.01 10000", "minimize 1 2", "minimize"),
])
def test_a_deto2d_deck_is_refused_naming_what_is_missing(tmp_path, monkeypatch, capsys, old,
                                                         new, key):
    deck = tmp_path / "beam.dat"
    deck.write_text((DETO2D / "beam.dat").read_text().replace(old, new))
    assert main(["import-deto", str(deck), "-o", str(tmp_path / "case.yaml")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "beam.dat" in err[0] and key in err[0], err
    assert not (tmp_path / "case.yaml").exists()


def test_a_deto2d_imposed_displacement_maximises_the_strain_energy(tmp_path):
    """DETO_2D's cant.dat style: setdisp on a particle, no force: its -dU/dchi sensitivity
    stiffens the structure, the case's strain_energy objective (maximised)."""
    text = (DETO2D / "beam.dat").read_text().replace("setforce y 280 -0.01",
                                                     "setdisp y 280 -0.05 1e-4")
    imp = imported(tmp_path, "beam.dat", text, data=DETO2D)
    (sim,) = imp.data["simulations"]
    assert sim["objective"] == "strain_energy"
    assert sim["loads"] == [{"select": {"ids": [281]}, "displacement": [None, -0.05]}]
    assert "RATE" in why(imp, line_of(text, "setdisp", "beam.dat"))


@pytest.mark.parametrize("folder, deck, run", [
    (ORIGINAL, "sample_input.dat", False),      # DETO_3D's test/sample_input.dat
    (ORIGINAL, "sparse_input.dat", False),      # DETO_3D's test/sparse_input.dat
    (DATA, "lshape.dat", True),                 # the L-shape tutorial's deck
    (DETO2D, "beam.dat", True),                 # a DETO_2D deck
])
def test_imported_example_decks_run(tmp_path, monkeypatch, capsys, folder, deck, run):
    """`deto import-deto` and then `deto evaluate` (and a short `deto run`) on the case."""
    shutil.copytree(folder, tmp_path / "deck")
    monkeypatch.chdir(tmp_path)
    assert main(["import-deto", f"deck/{deck}", "-o", "case.yaml"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "case.yaml", "--no-sensitivity", "--json"]) == 0
    J = yaml.safe_load(capsys.readouterr().out)["objective"]
    assert np.isfinite(J) and J != 0
    if run:
        assert main(["run", "case.yaml", "--max-iter", "2", "--out", "run", "--quiet"]) == 0
        assert (tmp_path / "run" / "result.json").is_file()


def test_a_deto2d_beam_on_rollers_is_held_against_drift_alone(tmp_path):
    """DETO_2D's own test_cases/beam.dat rests on two rollers (fix y only): its damped dynamics
    stand still, a static solve has no unique answer. One particle holds x (listed with its
    reason), which changes nothing else: the reaction along x is 0."""
    text = (DETO2D / "beam.dat").read_text().replace("fix x 0\n", "")
    imp = imported(tmp_path, "beam.dat", text, data=DETO2D)
    assert imp.data["supports"][-1] == {"select": {"ids": [1]}, "fix": ["x"]}
    assert any(key == "supports[1]" and "drift" in why for key, _, why in imp.defaults)
    model, chi = _model_and_start(tmp_path, "beam")
    with deto.create_engine("reference", {}) as eng:
        eng.setup(model)
        ev = eng.evaluate(chi)
    pinned = imported(tmp_path / "pinned", "beam.dat", data=DETO2D)      # x held at 1 anyway
    assert pinned.data["supports"][0]["fix"] == ["x", "y"]
    res = ev.results["load"]
    assert res.reaction is None or abs(res.reaction[0, 0]) < 1e-9 * 0.01
    assert deto.combine(model, ev, sensitivities=False)[0] > 0


def test_a_continued_last_line_is_not_lost(tmp_path):
    """A deck that ends inside a continued line (a trailing &) keeps that line: translated or
    listed, like every other."""
    text = (DATA / "lshape.dat").read_text().rstrip("\n") + "\nopt_constraint nosuch avgchi &\n"
    imp = imported(tmp_path, "lshape.dat", text)
    last = len(text.splitlines())
    assert any(no == f"lshape.dat:{last}" and "nosuch" in t for no, t, _ in imp.untranslated)
