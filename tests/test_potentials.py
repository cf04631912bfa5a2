import numpy as np
import pytest

from deto_engines.physics.potentials import POTENTIALS, LinearWhere, make_potential

A = 4.0e5   # 1/m, Table 4.3's 400 mm^-1


@pytest.mark.parametrize("name", sorted(POTENTIALS))
def test_force_and_stiffness_are_derivatives(name):
    pot = make_potential(name, A)
    s = np.linspace(-3e-6, 3e-6, 13) + 1e-9
    h = 1e-11
    fd_force = (pot.energy(s + h) - pot.energy(s - h)) / (2 * h)
    fd_stiff = (pot.force(s + h) - pot.force(s - h)) / (2 * h)
    assert np.allclose(pot.force(s), fd_force, rtol=1e-6, atol=1e-20)
    assert np.allclose(pot.stiffness(s), fd_stiff, rtol=1e-5)
    assert np.allclose(pot.energy(0.0), 0.0) and np.allclose(pot.force(0.0), 0.0)
    assert np.isclose(pot.stiffness(0.0), 1.0)      # all start with stiffness k


def test_table_4_3_values():
    s = np.array([-2e-6, 5e-7, 3e-6])
    x = A * s
    assert np.allclose(make_potential("weak", A).energy(s), np.log(np.cosh(x)) / A**2, rtol=1e-12)
    assert np.allclose(make_potential("weak", A).force(s), np.tanh(x) / A, rtol=1e-12)
    assert np.allclose(make_potential("weak-t", A).energy(s), (np.exp(-x) / A + s) / A - 1 / A**2,
                       rtol=1e-9)
    assert np.allclose(make_potential("weak-t", A).force(s), (1 - np.exp(-x)) / A, rtol=1e-12)
    assert np.allclose(make_potential("weak-c", A).energy(s), (np.exp(x) / A - s) / A - 1 / A**2,
                       rtol=1e-9)
    assert np.allclose(make_potential("weak-c", A).force(s), (np.exp(x) - 1) / A, rtol=1e-12)
    assert np.allclose(make_potential("harmonic").energy(s), 0.5 * s**2)


def test_small_stretch_precision():
    # no cancellation at stretches far below the softening length 1/a
    s = 1e-14
    for name in ("weak", "weak-t", "weak-c"):
        assert np.isclose(make_potential(name, A).energy(s), 0.5 * s * s, rtol=1e-6)


@pytest.mark.parametrize("name", ["weak", "weak-t", "weak-c"])
def test_linear_where_follows_lin_on_its_bonds_only(name):
    # interaction.linear_below: the masked bonds are harmonic at any stretch, the others keep
    # the law; both sides have the rest stiffness 1, and force / stiffness stay derivatives
    pot = make_potential(name, A)
    s = np.array([-50.0, -3.0, 0.5, 3.0, 50.0]) / A
    linear = np.array([True, False, True, False, True])
    law = LinearWhere(pot, linear)
    assert law.name == name and law.a == A
    lin = make_potential("harmonic")
    for f in ("energy", "force", "stiffness"):
        got, want_law, want_lin = getattr(law, f)(s), getattr(pot, f)(s), getattr(lin, f)(s)
        assert np.allclose(got[linear], want_lin[linear], rtol=1e-12)
        assert np.allclose(got[~linear], want_law[~linear], rtol=1e-12)
    h = 1e-11
    assert np.allclose(law.force(s), (law.energy(s + h) - law.energy(s - h)) / (2 * h),
                       rtol=1e-5)
    assert np.allclose(law.stiffness(np.zeros(5)), 1.0)
