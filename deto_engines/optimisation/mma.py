"""The Method of Moving Asymptotes (Svanberg 1987; asymptote rules of Svanberg 2007), one
iteration at a time so that the optimiser checkpoints its state like any other.

min f0(x) subject to f_j(x) <= 0 (j = 1..m), xmin <= x <= xmax. Each iteration replaces f0 and
every f_j by a convex separable approximation p/(U - x) + q/(x - L) around the current point,
with asymptotes L < x < U that widen while x moves steadily and close in when it oscillates,
and solves that subproblem through its dual: for multipliers lam >= 0 the minimiser x(lam) is
closed-form per variable, and the dual is concave in the m multipliers, so a bounded
quasi-Newton solve (scipy L-BFGS-B) finds it for any number of constraints. Elastic variables
y_j (cost c y + y^2 / 2, Svanberg's) keep the subproblem feasible when the move limit cannot
reach the constraints yet.

Why not a library: mmapy (a port of Svanberg's MATLAB code) is GPL-3, which this MIT package
cannot depend on; NLopt's MMA/CCSA owns the iteration loop (no checkpoint between iterations,
and its inner conservative iterations cost extra engine runs).
"""
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

ASYINIT, ASYINCR, ASYDECR = 0.5, 1.2, 0.7
RAA0 = 1e-5                   # keeps p, q > 0 where a derivative vanishes
ELASTIC_COST = 1e3            # c_j of the elastic variables: a constraint held unless it cannot be


@dataclass
class MmaState:
    """What MMA carries from one iteration to the next (saved in the checkpoint)."""
    xold1: np.ndarray | None = None
    xold2: np.ndarray | None = None
    low: np.ndarray | None = None
    upp: np.ndarray | None = None

    def arrays(self):
        return {k: v for k, v in vars(self).items() if v is not None}


def _asymptotes(state, x, span):
    if state.xold2 is None:
        return x - ASYINIT * span, x + ASYINIT * span
    trend = (x - state.xold1) * (state.xold1 - state.xold2)
    gamma = np.where(trend > 0, ASYINCR, np.where(trend < 0, ASYDECR, 1.0))
    low = x - gamma * (state.xold1 - state.low)
    upp = x + gamma * (state.upp - state.xold1)
    low = np.clip(low, x - 10 * span, x - 0.01 * span)
    upp = np.clip(upp, x + 0.01 * span, x + 10 * span)
    return low, upp


def _pq(df, x, low, upp, span):
    """The approximation's coefficients of a function with gradient df at x."""
    pos, neg = np.maximum(df, 0.0), np.maximum(-df, 0.0)
    p = (upp - x) ** 2 * (1.001 * pos + 0.001 * neg + RAA0 / span)
    q = (x - low) ** 2 * (0.001 * pos + 1.001 * neg + RAA0 / span)
    return p, q


def mma_update(state, x, df0, fc, dfc, xmin, xmax, move):
    """The next x (and the state updated in place).

    x, df0: design and objective gradient (the objective scaled to order one); fc (m,) and
    dfc (m, n): constraint values f_j(x) <= 0 and gradients; move: largest change of x per
    iteration as a fraction of xmax - xmin.
    """
    span = np.maximum(xmax - xmin, 1e-12)
    low, upp = _asymptotes(state, x, span)
    alpha = np.maximum.reduce([xmin, low + 0.1 * (x - low), x - move * span])
    beta = np.minimum.reduce([xmax, upp - 0.1 * (upp - x), x + move * span])
    p0, q0 = _pq(df0, x, low, upp, span)
    m = len(fc)
    P, Q = (np.zeros((m, len(x))) for _ in range(2))
    for j in range(m):
        P[j], Q[j] = _pq(dfc[j], x, low, upp, span)
    b = (P / (upp - x) + Q / (x - low)).sum(1) - fc

    def x_of(lam):
        sp, sq = np.sqrt(p0 + lam @ P), np.sqrt(q0 + lam @ Q)
        return np.clip((sp * low + sq * upp) / (sp + sq), alpha, beta)

    def negative_dual(lam):
        xl = x_of(lam)
        y = np.maximum(lam - ELASTIC_COST, 0.0)
        g = (P / (upp - xl) + Q / (xl - low)).sum(1) - b          # the approximated f_j
        w = ((p0 + lam @ P) / (upp - xl) + (q0 + lam @ Q) / (xl - low)).sum() \
            - lam @ b + ELASTIC_COST * y.sum() + 0.5 * y @ y - lam @ y
        return -w, -(g - y)

    if m:
        sol = minimize(negative_dual, np.ones(m), jac=True, method="L-BFGS-B",
                       bounds=[(0.0, None)] * m, options={"ftol": 1e-14, "gtol": 1e-12,
                                                          "maxiter": 500})
        new = x_of(sol.x)
    else:
        new = x_of(np.zeros(0))
    state.xold2, state.xold1, state.low, state.upp = state.xold1, x.copy(), low, upp
    return new
