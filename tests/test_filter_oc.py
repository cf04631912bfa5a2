import numpy as np

from deto_engines.optimisation.filter import SensitivityFilter
from deto_engines.common.geometry import hex2d
from deto_engines.optimisation.oc import oc_update


def test_filter_weights():
    pos = hex2d(10, 6, 1.0)
    f = SensitivityFilter(pos, 1.5)
    W = f.weights.toarray()
    assert np.allclose(np.diag(W), 1.0)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    near = (d > 0) & (d < 1.5)
    assert np.allclose(W[near], 1 - d[near] / 1.5)
    assert np.all(W[(d >= 1.5)] == 0)
    # a uniform field of chi and dc is left unchanged; Eq. 3.10 on a random one
    chi = np.full(len(pos), 0.4)
    assert np.allclose(f(chi, np.full(len(pos), -2.0)), -2.0)
    rng = np.random.default_rng(1)
    chi, dc = rng.uniform(0.1, 1, len(pos)), -rng.uniform(0, 1, len(pos))
    expect = (W @ (chi * dc)) / (chi * W.sum(1))
    assert np.allclose(f(chi, dc), expect, rtol=1e-13)


def test_no_filter_is_identity():
    pos = hex2d(6, 4, 1.0)
    chi, dc = np.linspace(0.1, 1, len(pos)), -np.linspace(1, 2, len(pos))
    assert np.allclose(SensitivityFilter(pos, 0.0)(chi, dc), dc)
    assert np.allclose(SensitivityFilter(pos, 0.9)(chi, dc), dc)   # r_min <= D: no neighbour


def test_oc_volume_move_limit_bounds():
    rng = np.random.default_rng(2)
    n = 500
    design = np.ones(n, bool)
    design[:20] = False
    for trial in range(20):
        chi = rng.uniform(0.001, 1, n)
        chi[~design] = 1.0
        f = rng.uniform(0.2, 0.8)
        chi[design] *= f / chi[design].mean()
        chi = np.clip(chi, 1e-3, 1)
        dc = -rng.lognormal(0, 2, n)
        new = oc_update(chi, dc, design, f, 0.2, 1e-3)
        assert abs(new[design].mean() - f) < 1e-9
        assert np.all(np.abs(new - chi) <= 0.2 + 1e-15)
        assert new.min() >= 1e-3 and new.max() <= 1.0
        assert np.array_equal(new[~design], chi[~design])
