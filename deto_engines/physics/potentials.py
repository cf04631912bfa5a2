"""Bond potentials of the thesis (Table 4.3) as functions of the stretch s = r - r0.

Each potential is U(s) = k * g(s) with the penalised intensity k = k0 chi_i^p chi_j^p;
`energy`, `force` (dU/ds, positive in tension) and `stiffness` (d2U/ds2) return g, g', g''.
"""
import numpy as np

_LN2 = np.log(2.0)


def _exp_minus_linear(x):
    """exp(x) - 1 - x without cancellation for small |x|."""
    x = np.asarray(x, dtype=float)
    small = np.abs(x) < 1e-3
    xs = np.where(small, x, 0.0)
    series = xs * xs * (0.5 + xs * (1 / 6 + xs * (1 / 24 + xs / 120)))
    return np.where(small, series, np.expm1(np.where(small, 0.0, x)) - x)


def _log_cosh(x):
    """ln cosh(x), stable for small and large |x|."""
    x = np.abs(np.asarray(x, dtype=float))
    small = x < 1e-3
    xs = np.where(small, x, 0.0)
    x2 = xs * xs
    series = x2 * (0.5 - x2 * (1 / 12 - x2 / 45))
    return np.where(small, series, x + np.log1p(np.exp(-2 * x)) - _LN2)


class Potential:
    """A bond law g(s); subclasses define energy/force/stiffness per unit intensity."""

    name = ""
    needs_a = False

    def __init__(self, a=None):
        self.a = a

    def energy(self, s):
        raise NotImplementedError

    def force(self, s):
        raise NotImplementedError

    def stiffness(self, s):
        raise NotImplementedError

    def __repr__(self):
        return f"{type(self).__name__}(a={self.a})" if self.needs_a else f"{type(self).__name__}()"


class Harmonic(Potential):
    """Lin: U = k/2 s^2."""
    name = "harmonic"

    def energy(self, s):
        return 0.5 * np.square(s)

    def force(self, s):
        return np.asarray(s, dtype=float)

    def stiffness(self, s):
        return np.ones_like(np.asarray(s, dtype=float))


class Weak(Potential):
    """Weak: U = k/a^2 ln cosh(a s), softening in tension and compression."""
    name, needs_a = "weak", True

    def energy(self, s):
        return _log_cosh(self.a * s) / self.a ** 2

    def force(self, s):
        return np.tanh(self.a * s) / self.a

    def stiffness(self, s):
        # sech^2 without overflow: cosh(350)^2 ~ 1e304 is still finite, sech^2(350) ~ 0
        return 1.0 / np.cosh(np.minimum(np.abs(self.a * s), 350.0)) ** 2


class WeakT(Potential):
    """Weak-T: U = k/a^2 (exp(-a s) - 1 + a s), softening in tension only."""
    name, needs_a = "weak-t", True

    def energy(self, s):
        return _exp_minus_linear(-self.a * s) / self.a ** 2

    def force(self, s):
        return -np.expm1(-self.a * s) / self.a

    def stiffness(self, s):
        return np.exp(-self.a * s)


class WeakC(Potential):
    """Weak-C: U = k/a^2 (exp(a s) - 1 - a s), softening in compression only."""
    name, needs_a = "weak-c", True

    def energy(self, s):
        return _exp_minus_linear(self.a * s) / self.a ** 2

    def force(self, s):
        return np.expm1(self.a * s) / self.a

    def stiffness(self, s):
        return np.exp(self.a * s)


POTENTIALS = {cls.name: cls for cls in (Harmonic, Weak, WeakT, WeakC)}


class LinearWhere(Potential):
    """A potential whose bonds in `linear` (a mask over the bonds) follow Lin instead: the
    near-void bonds of a saturating law (interaction.linear_below). Every law here has g''(0)
    = 1, so the switch keeps each bond's small-strain stiffness k."""

    def __init__(self, potential, linear):
        super().__init__(potential.a)
        self.name, self.needs_a = potential.name, potential.needs_a
        self.potential, self.linear = potential, linear

    def energy(self, s):
        return np.where(self.linear, 0.5 * np.square(s), self.potential.energy(s))

    def force(self, s):
        return np.where(self.linear, s, self.potential.force(s))

    def stiffness(self, s):
        return np.where(self.linear, 1.0, self.potential.stiffness(s))


def make_potential(name, a=None):
    return POTENTIALS[name](a)
