"""The docs are held to the code: the annotated case example is a case, every engine option is
documented, and keys that do nothing are reported."""
import json
import logging
import re
from pathlib import Path

import pytest
import yaml

from deto_engines import CaseError
from deto_engines.inputs.case import load_case, parse_case, read_yaml
from deto_engines.inputs.model import Model
from deto_engines.protocol.registry import engine_class
from deto_engines.apps.study import load_study

from deto_engines.testing import beam_dict

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def test_annotated_case_example_is_a_valid_case(tmp_path):
    text = (DOCS / "case-format.md").read_text()
    (tmp_path / "example.yaml").write_text(re.search(r"```yaml\n(name: .*?)```", text,
                                                    re.S).group(1))
    case = load_case(tmp_path / "example.yaml")
    assert case.warnings == []
    assert [s.type for s in case.simulations] == ["static", "dynamic"]
    model = Model.from_case(case)
    assert model.n > 1000 and model.design_mask.sum() < model.n


def test_annotated_case_example_runs_on_its_own_engine(tmp_path, monkeypatch):
    """Its weight-0 dynamic simulation is not run by the optimisation, so the reference
    engine (static only) optimises it; asked for that simulation, it says why not."""
    from deto_engines.apps import api
    from deto_engines.common.errors import UnsupportedCase
    text = (DOCS / "case-format.md").read_text()
    (tmp_path / "example.yaml").write_text(re.search(r"```yaml\n(name: .*?)```", text,
                                                    re.S).group(1))
    data = read_yaml(tmp_path / "example.yaml", "the annotated example")
    # its 1000 N strain a 0-1 design thresholded after one iteration past the bond model:
    # the 0-1 evaluation would take minutes to refuse it (a run's own concern, not the docs')
    data["optimiser"]["threshold"] = False
    monkeypatch.chdir(tmp_path)
    result = api.run(data, out=tmp_path / "run", max_iterations=1)
    assert result.iterations == 1 and (tmp_path / "run" / "result.json").is_file()
    with pytest.raises(UnsupportedCase, match="dynamic simulation 'drop'"):
        api.evaluate(data, sensitivity=False)


@pytest.mark.parametrize("name", ["reference", "lammps", "yade", "liggghts"])
def test_every_engine_option_is_documented(name):
    rows = [line.split("|") for line in (DOCS / "case-format.md").read_text().splitlines()
            if line.startswith("| ") and line.count("|") >= 5]
    documented = set()
    for row in rows:
        engines = {e.strip() for e in row[1].split(",")}
        if name in engines:
            documented |= {o.strip() for o in row[2].split(",")}
    missing = set(engine_class(name).default_options) - documented
    assert not missing, f"{name} options missing from docs/case-format.md: {sorted(missing)}"


def test_keys_that_do_nothing_are_reported(tmp_path, caplog):
    data = beam_dict()
    data["interaction"]["a"] = 4.0e5                 # harmonic: no a
    data["geometry"]["nelz"] = 3                     # hex2d: 2D
    with caplog.at_level(logging.WARNING, logger="deto_engines"):
        case = parse_case(data, tmp_path / "c.yaml")
    assert len(case.warnings) == 2
    assert any("interaction.a is ignored" in w and "harmonic" in w for w in case.warnings)
    assert any("geometry.nelz is ignored" in w for w in case.warnings)
    assert all(str(tmp_path / "c.yaml") in w for w in case.warnings)
    assert len(caplog.records) == 2
    data["interaction"]["potential"] = "weak"        # now a is the weak law's parameter
    del data["geometry"]["nelz"]
    assert parse_case(data, tmp_path / "c.yaml").warnings == []


def test_study_unknown_key_is_an_error(tmp_path):
    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump(beam_dict()))
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump({"case": "case.yaml", "parameter": "filter.radius",
                                     "values": [0.0], "fitt": "exponential"}))
    with pytest.raises(CaseError, match=r"s\.yaml.*fitt.*known keys"):
        load_study(study)


def test_validation_tables_are_the_committed_summaries():
    """docs/validation.md shows what validation/results holds: the OC / MMA table is the one
    bench/oc_vs_mma.py makes from its CSV, and the geometric-nonlinearity figures are those of
    its summary file."""
    import csv
    import importlib.util
    import json
    root = DOCS.parent
    spec = importlib.util.spec_from_file_location("oc_vs_mma", root / "bench/oc_vs_mma.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    text = (DOCS / "validation.md").read_text()
    rows = list(csv.DictReader(open(root / "validation/results/oc_vs_mma.csv")))
    assert bench.markdown(rows) in text
    gnl = json.loads((root / "validation/results/geometric_nonlinearity.json").read_text())
    for value in (*gnl["final_objective_J"].values(), *gnl["cross_evaluation_J"].values()):
        assert f"{value:.3f}" in text or f"{value:.4g}" in text, value
    inverter = json.loads((root / "validation/results/force_inverter.json").read_text())

    def short(v):                                  # 3.67e-5 as the docs write it
        return f"{v:.3g}".replace("e-0", "e-")
    assert f"{short(-inverter['output_displacement_mm'])} mm" in text
    assert f"{short(-inverter['thresholded']['objective'])} mm" in text
    assert f"{short(inverter['input_displacement_mm'])} mm" in text
    granular = json.loads((root / "validation/results/granular_paddle.json").read_text())
    for name, run in granular["runs"].items():
        assert f"{1e6 * run['final_flow_energy']:.2f} uJ (+{100 * run['gain']:.1f} %)" in text
        assert f"{1e6 * run['thresholded_flow_energy']:.2f} uJ" in text
        assert f"{run['iterations']} ({run['stopped_by']}), {run['wall_seconds']:.0f} s" in text
        for value in run["on_engines"].values():
            assert f"{1e6 * value:.2f} uJ" in text
    assert f"grey level {granular['runs']['liggghts']['grey_level']:.2f}" in text
    assert f"{100 * granular['same_class']:.0f} % of the design particles" in text
    noise = granular["fd_noise"]
    assert f"correlate {noise['correlation_raw']:.2f} raw and {noise['correlation_filtered']:.2f}" \
        in text
    gaps = " / ".join(f"{100 * r:.1f}" for r in granular["start_design_engines"]["rel_difference"])
    assert f"differs by {gaps} %" in text
    halves = " / ".join(f"{1e6 * granular['half_solid_paddles'][k]['flow_energy']:.1f}"
                        for k in ("front", "middle", "back"))
    assert f"gives {halves} uJ" in text
    blade = json.loads((root / "validation/results/granular_blade_3d.json").read_text())
    assert f"{blade['particles']['total']:,} particles" in text
    assert f"{blade['particles']['grains']:,} grains" in text
    for name in ("liggghts", "lammps"):
        run = blade["engines"][name]
        assert f"| {run['seconds_per_run']:.1f} s" in text or f"{run['seconds_per_run']:.1f} s |" \
            in text
        assert f"{1e6 * run['flow_energy']:.2f} uJ" in text
        assert f"{run['seconds_per_iteration_one_core'] / 3600:.1f} h" in text
    gaps = " / ".join(f"{100 * r:.1f}" for r in blade["start_design_engines"]["rel_difference"])
    assert f"differ by {gaps} %" in text
    noise = json.loads((root / "validation/results/impact_45x15_fd_noise.json").read_text())
    large = noise["large"]
    assert f"{large['count']} of them" in text and f"for {len(noise['particles'])} particles" \
        in text
    assert f"Of those {large['count']}, only {round(large['sign_agreement'] * large['count'])}" \
        in text
    assert f"The other {len(noise['particles']) - large['count']}" in text
    assert f"median {100 * noise['small_rel_mismatch']:.0f} %" in text
    cantilever = json.loads((root / "validation/results/cantilever_3d.json").read_text())
    reference, coarse = cantilever["runs"][0], cantilever["coarse"]
    assert f"**{reference['final_objective']:.6f} J**" in text
    assert f"its 0-1 design {reference['thresholded_objective']:.6f} J" in text
    assert f"{coarse['iterations']} coarse + {reference['iterations']} (stopped by " \
        f"{reference['stopped_by']})" in text
    assert f"{coarse['wall_seconds']:,.0f} s + {reference['wall_seconds']:,.0f} s" in text
    assert f"median {reference['seconds_per_iteration']['median']:.1f}" in text
    measured = cantilever["measured"]
    assert f"{measured['fine_peak_rss_gb']:.2f} GB" in text
    for key in ("coarse_elapsed_s", "fine_elapsed_s"):
        assert _minutes(measured[key]) in text
    assert _minutes(measured["coarse_elapsed_s"] + measured["fine_elapsed_s"]) + \
        " elapsed for both commands" in text
    assert f"({cantilever['solid_particles_in_vtu']:,} points" in text
    lammps = cantilever["runs"][1]
    assert f"{lammps['iterations']} iterations, stopped by the {lammps['stopped_by']} rule" in text
    assert f"**{lammps['final_objective']:.6f} J**" in text
    assert f"{100 * cantilever['objective_rel_difference']:.4f} % from the reference" in text
    assert f"0-1 design\n  gives {lammps['thresholded_objective']:.6f} J" in text
    assert f"**{100 * cantilever['same_class']:.2f} % of the particles" in text
    on_reference = cantilever["second_design_on_first_engine"]
    assert f"{on_reference['objective']:.8f} J, {on_reference['rel_difference']:.1e}" in text
    assert f"{lammps['wall_seconds']:,.0f} s optimising" in text
    assert f"median {lammps['seconds_per_iteration']['median']:.1f} s per iteration; peak " \
        f"memory {measured['lammps_peak_rss_gb']:.2f} GB" in text
    assert _minutes(measured["lammps_elapsed_s"]) + " elapsed" in text
    assert f"starts at {reference['first_objective']:.6f} J" in text
    old = json.loads((root / "validation/results/cantilever_3d_uniform_start.json").read_text())
    assert f"{old['runs'][0]['iterations']} iterations in {old['runs'][0]['wall_seconds']:,.0f} s" \
        f", final J = {old['runs'][0]['final_objective']:.6f} J; its 0-1 design " \
        f"{old['runs'][0]['thresholded_objective']:.6f} J" in text
    lammps = old["runs"][1]
    assert f"{lammps['final_objective']:.6f} J" in text
    assert f"{lammps['thresholded_objective']:.6f} J" in text
    assert f"{lammps['wall_seconds']:,.0f} s" in text
    assert f"{100 * old['same_class']:.1f} %" in text
    assert f"{100 * old['objective_rel_difference']:.2f} %" in text
    on_reference = old["second_design_on_first_engine"]
    assert f"{on_reference['objective']:.8f} J" in text
    assert f"{on_reference['rel_difference']:.1e}" in text


def _minutes(seconds):
    """Seconds as the docs write an elapsed time: '25 min 22 s'."""
    m, s = divmod(round(seconds), 60)
    return f"{m} min {s} s"


def _row(text, start):
    """The docs' table row that starts with `start`."""
    rows = [line for line in text.splitlines() if line.startswith(f"| {start}")]
    assert len(rows) == 1, start
    return rows[0]


def test_chapter_4_table_is_the_committed_study_and_run_summaries():
    """The Chapter 4 table of docs/validation.md quotes the studies' summary.json and the
    runs' result.json that `make validate` copies to validation/results (versions, engine,
    options and figures in each)."""
    import json
    results = DOCS.parent / "validation/results"
    text = (DOCS / "validation.md").read_text().split("## Thesis Chapter 4 problems")[1]

    def rows(study):
        return json.loads((results / f"study-{study}.json").read_text())["rows"]

    def run(name):
        return json.loads((results / f"run-{name}.json").read_text())

    def g4(v):
        return f"{v:.4g}"
    penalty = rows("penalty")
    line = _row(text, "penalty p = 1 / 2 / 3")
    assert " / ".join(g4(r["final_objective"]) for r in penalty) + " J" in line
    assert " / ".join(str(r["iterations"]) for r in penalty) + " it." in line
    fits = "; ".join(f"p{p}: {r['k1']:.4g}, {r['k2']:.3g}, {r['k3']:.3g}"
                     for p, r in zip((1, 2, 3), penalty))
    assert fits in _row(text, "Table 4.2 fits")
    line = _row(text, "filter r_min off")
    labels = ["off", "1.1 D", "1.5 D", "2 D", "2.5 D", "3 D"]
    for label, r in zip(labels, rows("filter")):
        assert f"{label} {g4(r['final_objective'])}" in line, label
    line = _row(text, "volume fraction 0.5 .. 0.7")
    assert ", ".join(g4(r["final_objective"]) for r in rows("volume-fraction")) + " J" in line
    line = _row(text, "mesh, r_min 1.5 mm")
    for r in rows("mesh"):
        assert f"{g4(r['final_objective'])} J" in line, r["variant"]
    for start, name, digits in (("simply supported beam", "simply-supported-beam", 5),
                                ("pinned beam", "pinned-beam", 4),
                                ("two-load cantilever", "two-load-cantilever", 4)):
        r = run(name)
        shown = f"{r['final_objective']:.{digits}g} J, {r['iterations']} it."
        assert shown in _row(text, start), name
        assert r["engine_version"] and r["deto_version"]
    assert f"{run('l-shape')['final_objective']:#.3g} J" in _row(text, "L-shape")


def test_material_nonlinearity_table_is_the_committed_summaries():
    """The three-support table (reference column, Lin stiffness, U under Weak, the curves'
    initial slope, maximum force and final U) quotes
    validation/results/study-material-nonlinearity.json and its cross-material table."""
    import json
    results = DOCS.parent / "validation/results"
    full = (DOCS / "validation.md").read_text()
    text = full[full.index("#### On a 60 x 30 lattice"):
                full.index("### Settlement of the mid support")]
    rows = {r["variant"].split("=")[1]: r for r in json.loads(
        (results / "study-material-nonlinearity.json").read_text())["rows"]}
    cross = json.loads((results / "cross-material-material-nonlinearity.json").read_text())
    for label, potential in (("Lin", "harmonic"), ("Weak", "weak"), ("Weak-C", "weak-c"),
                             ("Weak-T", "weak-t")):
        line = _row(text, f"{label} | ")
        cells = [c.strip() for c in line.strip("|").split("|")]
        assert cells[1] == f"{-rows[potential]['final_objective']:.5g} J", label
        assert cells[3].startswith(
            f"{cross[f'Lin from {label}']['stiffness_N_per_m'] / 1e6:.4g} kN/mm"), label
        assert cells[4] == f"{cross[f'Weak from {label}']['strain_energy_J']:.5g} J", label
        lin, weak = cross[f"Lin from {label}"]["curve"], cross[f"Weak from {label}"]["curve"]
        assert cells[5].startswith(f"{lin['stiffness_N_per_m'] / 1e6:.4g} kN/mm"), label
        assert cells[6].startswith(f"{weak['max_force_N'] / 1e3:.4g} kN"), label
        assert cells[7].startswith(f"{weak['final_strain_energy_J']:.4g} J"), label
    weak_loss = 1 - cross["Weak from Lin"]["strain_energy_J"] / cross["Weak from Weak"][
        "strain_energy_J"]
    assert f"0.0 % / {100 * weak_loss:.1f} % (strain energy under Weak)" in full


def test_three_supports_30x15_table_is_the_committed_summaries():
    """The 30 x 15 three-support table (iterations, U, the curves' initial slope under Lin,
    maximum force and final U under Weak) and its two losses quote
    validation/results/study-material-nonlinearity-30x15.json and its cross-material table."""
    import json
    results = DOCS.parent / "validation/results"
    full = (DOCS / "validation.md").read_text()
    text = full[full.index("#### On the thesis's 30 x 15 lattice"):
                full.index("#### On a 60 x 30 lattice")]
    rows = {r["variant"]: r for r in json.loads(
        (results / "study-material-nonlinearity-30x15.json").read_text())["rows"]}
    cross = json.loads((results / "cross-material-material-nonlinearity-30x15.json").read_text())
    assert len(rows) == 5
    for label, r in rows.items():
        cells = [c.strip().strip("*") for c in _row(text, f"{label} | ").strip("|").split("|")]
        assert cells[2] == str(r["iterations"]), label
        assert cells[3] == f"{-r['final_objective']:.5g} J", label
        lin, weak = cross[f"Lin from {label}"]["curve"], cross[f"Weak from {label}"]["curve"]
        assert cells[4].startswith(f"{lin['stiffness_N_per_m'] / 1e6:.4g} kN/mm"), label
        assert cells[5].startswith(f"{weak['max_force_N'] / 1e3:.4g} kN"), label
        assert cells[6].startswith(f"{weak['final_strain_energy_J']:.4g} J"), label
    s, flat = cross["summary"], " ".join(text.split())
    assert f"initial slope {100 * s['lin_from_weak_initial_slope_loss']:.1f} % (thesis 11 %)" in flat
    assert f"maximum force {100 * s['weak_from_lin_max_force_loss']:.1f} % (thesis 22 %)" in flat
    assert 0.055 < s["lin_from_weak_initial_slope_loss"] < 0.22       # the thesis's, factor 2
    assert 0.11 < s["weak_from_lin_max_force_loss"] < 0.44


@pytest.mark.parametrize("study, start, end", [
    ("impact_fracture", "## Fracture under impact", "### At the thesis's scale: 45 x 15"),
    ("impact_fracture_45x15", "### At the thesis's scale: 45 x 15",
     "How smooth the fracture energy is")])
def test_impact_tables_are_the_committed_summaries(study, start, end):
    """The impact tables, 15 x 5 and 45 x 15 (iterations, fracture energy, broken bonds,
    static compliance, equal-weights objective), quote validation/results/<study>.json, and
    every optimisation ran at least its 20 iterations."""
    import json
    designs = json.loads((DOCS.parent / f"validation/results/{study}.json").read_text())["designs"]
    full = (DOCS / "validation.md").read_text()
    text = full[full.index(start):full.index(end)]
    for label, d in designs.items():
        cells = [c.strip().strip("*") for c in _row(text, f"{label} | ").strip("|").split("|")]
        assert cells[1] == str(d["iterations"]), label
        assert cells[2] == f"{d['fracture_energy_J']:.3g} J", label
        assert cells[3] == str(d["broken_bonds"]), label
        if "static_compliance_J" in d:
            assert cells[4] == f"{d['static_compliance_J']:.3g} J", label
            assert cells[5] == f"{d['equal_weights_objective']:.3f}", label
        else:
            assert cells[4].startswith("no equilibrium"), label
    assert all(d["iterations"] >= 20 for k, d in designs.items() if k != "uniform start")


def test_doubly_fixed_tables_are_the_committed_results():
    """The doubly fixed beam's tables: each material's run (iterations, U, 0-1 design, grey
    level) from its result.json, every design under every material (U at 0.6 mm, the curves'
    slope and maximum forces) from validation/results/cross-material-doubly-fixed-beam.json."""
    import json
    root = DOCS.parent
    text = (DOCS / "validation.md").read_text()
    section = text[text.index("### Doubly fixed beam (Fig. 4.26-4.29)"):
                   text.index("## Several materials")]
    cross = json.loads((root / "validation/results/cross-material-doubly-fixed-beam.json")
                       .read_text())
    materials = ("Lin", "Weak", "Weak-T", "Weak-C")
    for material in materials:
        r = json.loads((root / f"validation/doubly-fixed-beam/{material}/result.json").read_text())
        assert r["stopped_by"] == "objective", material
        shown = (f"| {material} | {r['iterations']} | {-r['final_objective']:.6f} | "
                 f"{-r['thresholded']['objective']:.5f} | {r['grey_level']:.3f} | ")
        assert shown in section, shown
        row = next(line for line in section.splitlines()
                   if line.startswith(f"| {material} design |"))
        cells = [c.strip().strip("*") for c in row.strip("|").split("|")[1:]]
        assert cells == [f"{cross[f'{m} from {material}']['strain_energy_J']:.4f}"
                         for m in materials], material
        rows = [line for line in section.splitlines() if line.startswith(f"| {material} design |")]
        curve = [c.strip().strip("*") for c in rows[1].strip("|").split("|")[1:]]
        assert curve[0] == f"{cross[f'Lin from {material}']['curve']['stiffness_N_per_m'] / 1e6:.4g}"
        assert curve[1:] == [f"{cross[f'{m} from {material}']['curve']['max_force_N']:.4g}"
                             for m in materials[1:]], material
    flat, summary = " ".join(section.split()), cross["summary"]
    assert (f"Lin-from-Weak stiffness loss is {100 * summary['lin_from_weak_stiffness_loss']:.1f} %"
            in flat)
    assert (f"Lin-from-Weak loss of initial slope is "
            f"{100 * summary['lin_from_weak_initial_slope_loss']:.1f} % and the "
            f"Weak-from-Lin strength loss {100 * summary['weak_from_lin_max_force_loss']:.1f} %"
            in flat)


def test_the_summary_table_is_made_from_the_committed_results():
    """docs/validation.md opens with the table validation/summary_table.py makes from the
    committed result files: a number edited by hand, or a result file changed without the
    table, fails here."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("summary_table",
                                                  ROOT / "validation" / "summary_table.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    text = (DOCS / "validation.md").read_text()
    shown = text.split(module.BEGIN)[1].split(module.END)[0].strip()
    assert shown == module.table(), "run python validation/summary_table.py"
    assert text.index(module.BEGIN) < text.index("\n## ")       # at the top of the page
    for name, make in module.TABLES.items():
        assert text.count(module.begin(name)) == 1, name
        shown = text.split(module.begin(name))[1].split(module.end(name))[0].strip()
        assert shown == make(), f"table {name}: run python validation/summary_table.py"


def test_the_geometric_nonlinearity_picture_is_the_committed_study():
    """docs/img/validation/geometric_nonlinearity.png is the study's designs.png
    (validation/geometric-nonlinearity), whose runs end where geometric_nonlinearity.json says."""
    folder = ROOT / "validation" / "geometric-nonlinearity"
    assert (folder / "designs.png").read_bytes() == \
        (DOCS / "img" / "validation" / "geometric_nonlinearity.png").read_bytes()
    runs = {r["variant"]: r["final_objective"]
            for r in json.loads((folder / "summary.json").read_text())["rows"]}
    quoted = json.loads((ROOT / "validation/results/geometric_nonlinearity.json").read_text())
    for variant, key in (("rollers", "rollers, OC"), ("pins", "pins, OC"), (
            "pins-continuation", "pins, OC with penalty continuation 1/1.5/2 every 15")):
        assert abs(runs[variant] - quoted["final_objective_J"][key]) <= 1e-6 * runs[variant]


def test_impact_fd_noise_figures_are_the_committed_results():
    """The 45 x 15 impact's one-level differences, one impact and the mean of five, as
    docs/validation.md quotes them."""
    import numpy as np
    text = " ".join((DOCS / "validation.md").read_text().split())
    got = {}
    for kind in ("", "_averaged"):
        d = json.loads((ROOT / f"validation/results/impact_45x15_fd_noise{kind}.json").read_text())
        fw, bw = np.array(d["forward"]), np.array(d["backward"])
        large = d["large"]
        got[kind] = (round(large["sign_agreement"] * large["count"]), large["count"],
                     f"{np.corrcoef(fw, bw)[0, 1]:.2f}")
    assert (f"{got['_averaged'][0]} of its {got['_averaged'][1]} large differences of the same "
            f"sign forward and backward ({got[''][0]} of {got[''][1]} for one impact)") in text
    assert (f"correlate at {got['_averaged'][2]} ({got[''][2]} for one impact)") in text


def test_settlement_with_mma_is_the_committed_study():
    """The settlement case's MMA runs (validation/settlement-mma): each saturating law's design
    stores more under it than the Lin design, as docs/validation.md quotes."""
    folder = ROOT / "validation" / "settlement-mma"
    cross = json.loads((folder / "cross_material.json").read_text())
    text = " ".join((DOCS / "validation.md").read_text().split())
    for law in ("Weak", "Weak-T", "Weak-C"):
        own, lin = (cross[f"{law} from {d}"]["strain_energy_J"] for d in (law, "Lin"))
        force = (cross[f"{law} from {d}"]["curve"]["max_force_N"] for d in (law, "Lin"))
        assert own > lin, law
        assert f"{law} {own:.6f} against {lin:.6f} J (+{100 * (own / lin - 1):.1f} %)" in text
        assert f"{100 * (next(force) / next(force) - 1):.1f} %" in text
    runs = {r["variant"]: r for r in json.loads((folder / "summary.json").read_text())["rows"]}
    assert all(abs(runs[k]["final_objective"] + cross[f"{k} from {k}"]["strain_energy_J"])
               <= 1e-9 for k in runs)


def test_settlement_tables_are_the_committed_cross_material_summary():
    """Both settlement tables (U at 0.1 mm; initial slope and maximum forces along the
    curves to 0.5 mm) quote validation/results/cross-material-settlement.json."""
    import json
    cross = json.loads((DOCS.parent / "validation/results/cross-material-settlement.json")
                       .read_text())
    text = (DOCS / "validation.md").read_text()
    section = text[text.index("### Settlement of the mid support"):
                   text.index("### Doubly fixed beam")]
    materials = ("Lin", "Weak", "Weak-T", "Weak-C")
    for design in materials:
        rows = [line for line in section.splitlines() if line.startswith(f"| {design} design |")]
        assert len(rows) == 2, design
        energies = [c.strip().strip("*") for c in rows[0].strip("|").split("|")[1:]]
        assert energies == [f"{cross[f'{m} from {design}']['strain_energy_J']:#.4g}"
                            for m in materials], design
        curve = [c.strip().strip("*") for c in rows[1].strip("|").split("|")[1:]]
        assert curve[0] == f"{cross[f'Lin from {design}']['curve']['stiffness_N_per_m'] / 1e6:.4g}"
        assert curve[1:] == [f"{cross[f'{m} from {design}']['curve']['max_force_N']:.4g}"
                             for m in materials[1:]], design
    s = cross["summary"]
    assert f"Lin-from-Weak stiffness loss {100 * s['lin_from_weak_stiffness_loss']:.1f} %" in section
    assert f"Weak {100 * s['weak_from_lin_max_force_loss']:.1f} % (the" in section


def test_the_hard_design_table_is_the_committed_result():
    """docs/validation.md's hard-design table is what validation/one_equilibrium.py makes of
    its committed results, and the figure quoted from before the one solver is that file's."""
    import importlib.util
    import json
    root = DOCS.parent
    spec = importlib.util.spec_from_file_location("one_equilibrium",
                                                  root / "validation/one_equilibrium.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    results = root / "validation/results"
    text = (DOCS / "validation.md").read_text()
    assert script.markdown(json.loads((results / "one_equilibrium.json").read_text())) in text
    before = json.loads((results / "one_equilibrium_before.json").read_text())
    assert (results / "iteration_time_one_solver.md").read_text() in text
    sample = before["designs"]["DETO_3D sample_input.dat"]["reference"]
    assert f"{sample['objective']:.2f} J at {100 * sample['max_bond_strain']:.0f} % bond strain" \
        in text


def test_the_main_jobs_times_are_the_committed_runs():
    """README's and docs/validation.md's wall times of the simply supported beam are those of
    the committed run results (make validate regenerates them)."""
    results = DOCS.parent / "validation" / "results"
    ref = json.loads((results / "run-simply-supported-beam.json").read_text())
    lmp = json.loads((results / "run-simply-supported-beam-lammps.json").read_text())
    assert ref["engine"] == "reference" and lmp["engine"] == "lammps"
    readme = (DOCS.parent / "README.md").read_text()
    assert f"took {lmp['wall_seconds']:.1f} s" in readme
    assert f"| {ref['wall_seconds']:.1f} s | {lmp['wall_seconds']:.1f} s |" in \
        (DOCS / "validation.md").read_text()
    assert lmp["final_objective"] == pytest.approx(ref["final_objective"], rel=1e-9)


def test_the_method_page_quotes_the_defaults():
    """docs/method.md's defaults are the case reader's and the solvers' own."""
    from deto_engines.physics.equilibrium import SolverOptions
    from deto_engines.optimisation.finite_difference import DEFAULT_STEP, RELATIVE_STEP
    text = (DOCS / "method.md").read_text()
    data = beam_dict(nelx=6, nely=3)
    for key in ("penalty", "chi_min"):
        data["design"].pop(key, None)
    data.pop("optimiser", None)
    case = parse_case(data)
    quoted = [f"`design.chi_min`, default {case.design.chi_min:g}",
              f"(p: design.penalty, default {case.design.penalty:g})",
              f"(`optimiser.move_limit`, default {case.optimiser.move_limit:g})",
              f"`optimiser.tolerance` (default {case.optimiser.tolerance:g})",
              f"a step of {RELATIVE_STEP:g} chi_i", f"forward with {DEFAULT_STEP:g}",
              f"error of {SolverOptions().accuracy:g}"]
    flat = " ".join(text.split())
    missing = [q for q in quoted if " ".join(q.split()) not in flat]
    assert not missing, missing


def test_run_tail_figures_are_the_committed_bench_results():
    """docs/validation.md's figures of a 4-iteration 3D run's tail quote
    validation/results/run_tail.json (bench/run_tail.py)."""
    text = (DOCS / "validation.md").read_text()
    rows = json.loads((DOCS.parent / "validation/results/run_tail.json").read_text())
    assert rows
    for row in rows:
        line = _row(text, f"{row['engine']} | {row['particles']:,}")
        its = row["iteration_seconds"]
        assert f"| {row['seconds']:.1f} |" in line
        assert f"| {min(its):.1f}-{max(its):.1f} |" in line
        assert f"| {row['phases_after_last_iteration']['writing results']:.1f} |" in line
        assert f"| {row['after_last_iteration_seconds']:.1f} " \
            f"({100 * row['after_last_iteration_fraction']:.0f} %) |" in line
        assert "cannot reach a support" in row["zero_one_design"]
        assert row["phases_after_last_iteration"][
            "0-1 evaluation (the design thresholded at its volume)"] < 1.0
    large = [r for r in rows if r["particles"] > 50_000]
    small = [r for r in rows if r["particles"] <= 50_000]
    assert large and all(r["after_last_iteration_fraction"] < 0.10 for r in large)
    assert "At 84k particles the tail is under 10 % of the run" in text
    shares = sorted(round(100 * r["after_last_iteration_fraction"]) for r in small)
    assert f"~3 s of pictures and files are {shares[0]}-{shares[-1]} % of it" in text
    assert all(round(r["phases_after_last_iteration"]["writing results"]) == 3 for r in small)
    its = [s for r in small for s in r["iteration_seconds"]]
    assert f"whose iterations take {int(min(its))}-{round(max(its))} s" in text
