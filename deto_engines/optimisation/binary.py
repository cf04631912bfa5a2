"""The 0-1 design a run ends with: the final chi thresholded at the volume fraction and
evaluated again, so a grey optimum is reported beside the manufacturable design it stands for.
"""
import numpy as np

from ..common.errors import DetoError
from .objectives import combine


def grey_level(model, chi):
    """Mean of 4 chi (1 - chi) over the design particles: 0 for a 0-1 design, 1 all grey."""
    c = np.asarray(chi)[model.design_mask]
    return float(np.mean(4.0 * c * (1.0 - c)))


def solid(model, chi):
    """Design particles classified solid: in each volume group (material) the round(f N) with
    the largest chi (ties broken by particle order, so exactly that many)."""
    chi = np.asarray(chi)
    out = np.zeros(model.n, dtype=bool)
    for g in model.groups:
        idx = np.flatnonzero(g.mask)
        n_solid = int(round(g.fraction * len(idx)))
        out[idx[np.argsort(-chi[idx], kind="stable")[:n_solid]]] = True
    return out[model.design_mask]


def threshold(model, chi):
    """The 0-1 design of chi: solid design particles at 1, the others at chi_min; non-design
    particles keep their chi."""
    out = np.array(chi, dtype=float)
    out[model.design_mask] = np.where(solid(model, chi), 1.0, model.chi_min)
    return out


def evaluate_threshold(model, engine, chi, names):
    """evaluate_binary of chi's thresholded design."""
    return evaluate_binary(model, engine, threshold(model, chi), names)


def evaluate_binary(model, engine, binary, names=None):
    """{'chi', 'objective', 'simulations', 'volume_fraction', 'grey_level'} of the 0-1 design
    `binary` on `engine` (simulations `names`, default all), or {'error': ...} where the engine
    cannot carry it (a 0-1 design may cut the load path that grey particles kept)."""
    out = {"volume_fraction": float(binary[model.design_mask].mean()),
           "grey_level": grey_level(model, binary), "chi": binary}
    try:
        ev = engine.evaluate(binary, names)
        J, _, values = combine(model, ev, sensitivities=False)
    except DetoError as e:
        return {**out, "error": str(e).splitlines()[0]}
    return {**out, "objective": J, "simulations": values, "evaluation": ev}
