import numpy as np

from deto_engines.inputs.chimap import ChiMap


def test_uniform_levels_and_nearest_level():
    cm = ChiMap.uniform(11, 1e-3)
    assert np.allclose(cm.levels, [1e-3, .1, .2, .3, .4, .5, .6, .7, .8, .9, 1.0])
    assert cm.n_pairs == 66
    chi = np.array([0.0, 0.04, 0.06, 0.149, 0.151, 0.96, 1.0])
    assert np.allclose(cm.quantise(chi), [1e-3, 1e-3, 0.1, 0.1, 0.2, 1.0, 1.0])


def test_pair_index_is_a_bijection():
    cm = ChiMap.uniform(20, 1e-3)
    ti, tj = np.meshgrid(np.arange(20), np.arange(20))
    idx = cm.pair_index(ti.ravel(), tj.ravel())
    assert np.array_equal(idx, cm.pair_index(tj.ravel(), ti.ravel()))     # order-free
    assert set(idx) == set(range(cm.n_pairs)) and cm.n_pairs == 210


def test_deto_chimap_file_round_trip(tmp_path):
    # the thesis's Appendix A format
    text = "num_mat 1\nPROPERTIES: chi material type mass\n" + "".join(
        f"{c:g} homo {t} {c * 1e-7:g}\n" for t, c in enumerate(np.arange(1, 21) * 0.05, start=2))
    (tmp_path / "chimap.dat").write_text(text)
    cm = ChiMap.read(tmp_path / "chimap.dat")
    assert np.allclose(cm.levels, np.arange(1, 21) * 0.05)
    assert np.allclose(cm.properties["mass"], cm.levels * 1e-7)
    cm.write(tmp_path / "out.dat")
    again = ChiMap.read(tmp_path / "out.dat")
    assert np.allclose(again.levels, cm.levels)
    assert np.allclose(again.properties["mass"], cm.properties["mass"])


def test_sparse_levels_start_from_the_level_above_and_say_so(tmp_path, caplog):
    import logging
    from deto_engines.inputs.case import parse_case
    from deto_engines.inputs.model import Model
    from deto_engines.testing import beam_dict
    data = beam_dict()
    (tmp_path / "chimap_sparse.dat").write_text(     # DETO_3D's test map: void and solid
        "num_mat 1\nPROPERTIES: chi material type\n0.001 homo 1\n1.0 homo 2\n")
    data["design"]["chi_map"] = {"file": "chimap_sparse.dat"}
    case = parse_case(data, tmp_path / "c.yaml")
    with caplog.at_level(logging.WARNING, logger="deto_engines"):
        Model.from_case(case)
    assert len(case.warnings) == 1 and "starts from the level above it, volume 1" in \
        case.warnings[0]
    start = Model.from_case(parse_case(data, tmp_path / "c.yaml")).initial_design()
    assert set(start) == {1.0}             # solid, not void: a structure that holds the load
    data["design"]["chi_map"] = {"levels": 11}          # 0.5 is (near) a level: no warning
    case = parse_case(data, tmp_path / "c.yaml")
    Model.from_case(case)
    assert case.warnings == []


def test_per_level_property_columns_of_a_static_case_are_reported(tmp_path):
    """DETO_3D's Appendix A map carries a mass column: kept with a warning for static cases
    (dynamic ones: the next test)."""
    from deto_engines.inputs.case import parse_case
    from deto_engines.inputs.model import Model
    from deto_engines.testing import beam_dict
    text = "num_mat 1\nPROPERTIES: chi material type mass\n" + "".join(
        f"{c:g} homo {t} {c * 1e-7:g}\n" for t, c in enumerate([0.001, 0.5, 1.0], start=1))
    (tmp_path / "chimap.dat").write_text(text)
    data = beam_dict()
    data["design"]["chi_map"] = {"file": "chimap.dat"}
    case = parse_case(data, tmp_path / "c.yaml")
    Model.from_case(case)
    assert any("per-level columns ['mass'] are not used" in w for w in case.warnings)


def test_per_level_masses_are_applied_by_lammps_and_refused_elsewhere(tmp_path):
    """A dynamic run with a chi map's mass column: LAMMPS gives each particle its level's mass
    (velocity Verlet depends on dt^2 / m only, so doubled masses at dt equal the plain masses
    at dt / sqrt 2, record by record); an engine without per-level columns refuses the case."""
    import pytest
    from deto_engines import create_engine
    from deto_engines.inputs.case import parse_case
    from deto_engines.common.errors import UnsupportedCase
    from deto_engines.inputs.model import Model
    from deto_engines.testing import beam_dict
    D, rho = 1.0e-3, 2500.0
    m = rho * np.pi / 6 * D ** 3                   # the density's sphere
    levels = [0.001, 0.5, 1.0]

    def model(mass_factor, dt):
        rows = "".join(f"{c:g} homo {t} {mass_factor * m:.17g}\n" for t, c in
                       enumerate(levels, start=1))
        (tmp_path / "chimap.dat").write_text("num_mat 1\nPROPERTIES: chi material type mass\n"
                                             + rows)
        data = beam_dict()
        data["design"].update(chi_map={"file": "chimap.dat"}, initial=1.0)
        data["interaction"]["density"] = rho
        data["simulations"][0].update(type="dynamic", timestep=dt, steps=400, record_every=50,
                                      objective="kinetic_energy")
        return Model.from_case(parse_case(data, tmp_path / "c.yaml"))

    def run(mod):
        with create_engine("lammps", {}) as eng:
            eng.setup(mod)
            return eng.evaluate(mod.initial_design()).results["load"]

    dt = 2.0e-8
    heavy, light = run(model(2.0, dt)), run(model(1.0, dt / np.sqrt(2.0)))
    assert np.abs(heavy.series["strain"]).max() > 0
    assert np.allclose(heavy.series["strain"], light.series["strain"], rtol=1e-9, atol=0)
    assert np.allclose(heavy.series["kinetic"], light.series["kinetic"], rtol=1e-9, atol=0)
    with pytest.raises(UnsupportedCase, match=r"per-level chi map columns \['mass'\]"):
        with create_engine("reference", {}) as eng:
            eng.setup(model(1.0, dt))
