import numpy as np

from deto_engines.common.geometry import find_bonds, hcp3d, hex2d, select

from deto_engines.testing import beam_dict, model_of


def test_hex2d_counts_match_method():
    # (nelx - 1/2) nely disks for even nely; the 135 x 45 beam has 6,053 disks, 17,800 bonds
    for nelx, nely in [(20, 6), (75, 24), (60, 20)]:
        assert len(hex2d(nelx, nely, 1.0)) == (nelx - 0.5) * nely
    pos = hex2d(135, 45, 1e-3)
    assert len(pos) == 6053
    bonds, r0 = find_bonds(pos, np.full(len(pos), 1e-3), 1.01)
    assert len(bonds) == 17800
    assert np.allclose(r0, 1e-3, rtol=1e-12)


def test_hex2d_domain():
    pos = hex2d(135, 45, 1e-3)
    assert np.isclose(pos[:, 0].min(), 0.5e-3) and np.isclose(pos[:, 0].max(), 134.5e-3)
    assert np.isclose(pos[:, 1].max(), 44 * np.sqrt(3) / 2 * 1e-3)


def test_hcp3d_is_close_packed():
    pos = hcp3d(8, 8, 6, 1.0)
    assert len(pos) == 7.5 * 8 * 6
    bonds, r0 = find_bonds(pos, np.ones(len(pos)), 1.01)
    assert np.allclose(r0, 1.0, rtol=1e-12)
    coordination = np.bincount(bonds.ravel(), minlength=len(pos))
    assert coordination.max() == 12           # bulk HCP
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    assert d[np.triu_indices(len(pos), 1)].min() > 0.999   # no overlaps


def test_selections():
    pos = hex2d(10, 4, 1.0)
    assert select(pos, {"nearest": [0, 0]}, 1.0).tolist() == [0]
    box = select(pos, {"box": [[None, 1.0], [None, None]]}, 1.0)
    assert set(box) == set(np.flatnonzero(pos[:, 0] <= 1.0 + 1e-9))
    assert select(pos, {"ids": [1, 3]}, 1.0).tolist() == [0, 2]


def test_cut_out_and_loads_shared():
    data = beam_dict(nelx=20, nely=6)
    data["geometry"]["remove"] = [{"box": [[0.008, 0.012], [0.0, 0.002]]}]
    data["simulations"][0]["loads"] = [{"select": {"box": [[0.0, 0.003], [0.004, None]]},
                                        "force": [0.0, -6.0]}]
    m = model_of(data)
    assert m.n < 19.5 * 6
    loaded = np.flatnonzero(m.simulations[0].force[:, 1])
    assert len(loaded) > 1
    assert np.isclose(m.simulations[0].force.sum(), -6.0)   # the total, shared equally
    assert np.allclose(m.simulations[0].force[loaded, 1], -6.0 / len(loaded))
