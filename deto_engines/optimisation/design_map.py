"""From the optimiser's design variables x to the chi an engine evaluates: a density filter,
Heaviside projection and penalty continuation, each with its chain rule. OC and MMA update x;
the engine never sees anything but a chi in [chi_min, 1].

    x  --density filter-->  x~ = W x / sum W          (filter: {type: density})
       --projection---->    chi = chi_min + (1 - chi_min) H_beta((x~ - chi_min) / (1 - chi_min))
       --continuation-->    chi_engine = chi^(p_k / p)

H_beta(t) = (tanh(beta eta) + tanh(beta (t - eta))) / (tanh(beta eta) + tanh(beta (1 - eta)))
pushes grey values to 0 or 1 as beta grows (Wang, Lazarov and Sigmund 2011). Penalty
continuation runs the case's pair penalty p at a smaller p_k: since k = k0 (chi_i chi_j)^p,
the engine given chi^(p_k / p) computes k0 (chi_i chi_j)^(p_k) exactly, on any engine, without
rebuilding it. The volume is that of chi (material), before the continuation's power.
Schedules step every `every` iterations; stop rules wait for the last step.
"""

import numpy as np
import scipy.sparse as sp


class DesignMap:
    """x -> chi for one model and optimiser settings (identity when nothing is asked for)."""

    def __init__(self, model, density_weights=None, projection=None, penalty=None, eta=0.5):
        self.model, self.design = model, model.design_mask
        self.projection, self.penalty, self.eta = projection, penalty, eta
        self.W = None
        if density_weights is not None:
            d = np.flatnonzero(self.design)
            w = density_weights[d][:, d]
            self.W = sp.diags(1.0 / np.asarray(w.sum(axis=1)).ravel()) @ w

    @property
    def identity(self):
        return self.W is None and self.projection is None and self.penalty is None

    def settled(self, iteration):
        return all(s is None or s.settled(iteration) for s in (self.projection, self.penalty))

    def _stages(self, x, iteration):
        """(material chi, projection slope dchi/dx~, continuation exponent q) on the design."""
        lo = self.model.chi_min
        xt = x[self.design] if self.W is None else self.W @ x[self.design]
        slope = np.ones_like(xt)
        if self.projection is not None:
            beta, eta = self.projection.at(iteration), self.eta
            t = (xt - lo) / (1.0 - lo)
            den = np.tanh(beta * eta) + np.tanh(beta * (1.0 - eta))
            xt = lo + (1.0 - lo) * (np.tanh(beta * eta) + np.tanh(beta * (t - eta))) / den
            slope = beta * (1.0 - np.tanh(beta * (t - eta)) ** 2) / den
        q = 1.0 if self.penalty is None else self.penalty.at(iteration) / self.model.penalty
        return np.clip(xt, lo, 1.0), slope, q

    def material(self, x, iteration):
        """chi before the continuation's power: what the volume counts."""
        if self.identity:
            return x
        out = x.copy()
        out[self.design] = self._stages(x, iteration)[0]
        return out

    def chi(self, x, iteration):
        """The chi the engine evaluates."""
        if self.identity:
            return x
        out = x.copy()
        m, _, q = self._stages(x, iteration)
        out[self.design] = m ** q
        return out

    def pullback(self, x, gradient, iteration, through_penalty=True):
        """dF/dx (n,) from dF/dchi (n,), chi the engine's (or, through_penalty=False, the
        material chi of the volume)."""
        if self.identity:
            return gradient
        m, slope, q = self._stages(x, iteration)
        g = gradient[self.design] * (q * m ** (q - 1.0) if through_penalty else 1.0) * slope
        out = np.zeros_like(gradient)
        out[self.design] = g if self.W is None else self.W.T @ g
        return out
