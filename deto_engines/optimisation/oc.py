"""Optimality-Criteria update (Eq. 2.5 / 3.8) with bisection on the volume multiplier."""
import numpy as np


def oc_update(chi, dc, design, volume_fraction, move, chi_min, volume=None):
    """New design: chi * sqrt(-dc / lambda), clamped to the move limit and [chi_min, 1].

    Only design particles change; lambda is found by bisection (in log space) so that the
    volume of the design particles' values, volume(x) (default their mean; a density filter
    or projection measures it after mapping), equals volume_fraction to ~1e-12.
    """
    volume = volume or np.mean
    x, g = chi[design], np.maximum(-dc[design], 0.0)
    if not g.any():
        g = np.ones_like(g)
    g = np.maximum(g, g.max() * 1e-30)
    lo_b, hi_b = np.maximum(chi_min, x - move), np.minimum(1.0, x + move)

    def trial(lam):
        return np.clip(x * np.sqrt(g / lam), lo_b, hi_b)

    if volume(lo_b) >= volume_fraction:      # infeasible within the move limit: closest design
        new = lo_b
    elif volume(hi_b) <= volume_fraction:
        new = hi_b
    else:
        l1, l2 = np.log(g.min()) - 70.0, np.log(g.max()) + 70.0   # all at upper / lower bound
        while l2 - l1 > 1e-14 * max(1.0, abs(l1)):
            mid = 0.5 * (l1 + l2)
            if volume(trial(np.exp(mid))) > volume_fraction:
                l1 = mid
            else:
                l2 = mid
        new = trial(np.exp(0.5 * (l1 + l2)))
    out = chi.copy()
    out[design] = new
    return out
