"""Finite-difference sensitivities (Eq. 2.7) for objectives without an analytic gradient.

Each design particle's chi is stepped, the simulation re-run and its objective differenced:
forward  dC/dchi_i = (C(chi + h e_i) - C(chi)) / h, stepping down instead where chi_i + h > 1;
central  dC/dchi_i = (C(chi + h e_i) - C(chi - h e_i)) / 2h, one-sided at the bounds.
With a chi map of levels the step is one level, so every perturbed design is one the engine can
represent.

Default steps. A static objective is a smooth function of chi computed to near round-off (the
compliance is stationary at equilibrium, so solver errors enter it squared); its default is a
central difference with a step relative to chi, h_i = 1e-3 chi_i: the truncation error is
~(h/chi)^2 for every particle, void or solid. A fixed step h = 0.01 errs like p h / chi at low
chi: 18 % in norm on a cantilever with chi in [0.05, 1] (forward), where the default is within
0.01 %. A dynamic objective carries the noise of a chaotic trajectory, so its default is the
thesis's forward difference with h = 0.01 (set fd_step from the noise measured: a step whose
change of C stands well above the change between two nearby steps). `fd_step`, when given, is
an absolute step, as in the thesis.

A static simulation's perturbed runs continue the base design's equilibrium (its caller's
evaluation): the difference is taken along the branch the design is on. Started from rest
instead, a perturbed design at large strain can reach another equilibrium of the loading path,
and the difference measures the jump, not a slope (measured on a 45 x 15 pinned beam at 20 kN,
57 % bond strain: 1073 against the exact -1.29 for one particle out of ten), at 200 times the
cost of the continuation. The perturbed runs are independent: a pools.PerturbationPool runs
them on the ranks of an mpirun launch or on local worker processes, each with its own engine,
every run from rest or from the same base state, so the gradient has the same bits for any
number of workers.
"""
import numpy as np

DEFAULT_STEP = 0.01             # absolute, dynamic simulations (the thesis's delta)
RELATIVE_STEP = 1e-3            # h_i / chi_i, static simulations


def step_bounds(model, sim, chi):
    """(down, up): the two chi values differenced for every particle (equal to chi on the side
    a forward difference does not move)."""
    cm, chi_min = model.chi_map, model.chi_min
    if cm.levels is not None:
        idx = cm.level_index(chi)
        first, top = cm.level_range(idx)          # a particle moves within its material's levels
        up = cm.levels[np.minimum(idx + 1, top)]
        down = cm.levels[np.maximum(idx - 1, first)]
        base = cm.levels[idx]
        if sim.fd_scheme == "forward":
            down = np.where(idx < top, base, down)
            up = np.where(idx < top, up, base)
        return down, up
    if sim.fd_step is not None:
        h = sim.fd_step
    else:
        h = DEFAULT_STEP if sim.type == "dynamic" else RELATIVE_STEP * chi
    if sim.fd_scheme == "forward":
        over = chi + h > 1.0
        return np.where(over, chi - h, chi), np.where(over, chi, chi + h)
    return np.maximum(chi - h, min(chi_min, 1.0)), np.minimum(chi + h, 1.0)


def fd_gradient(pool, model, sim, chi, base=None):
    """dC_s/dchi on the design particles (zero elsewhere) by finite differences; `base`: the
    Evaluation of chi, whose equilibrium a static simulation's perturbed runs continue."""
    chi = model.chi_map.quantise(chi)
    down, up = step_bounds(model, sim, chi)
    design = np.flatnonzero(model.design_mask)
    designs, keys = [chi], {}
    for i in design:
        for v in (down[i], up[i]):
            if v != chi[i] and (i, v) not in keys:
                keys[(i, v)] = len(designs)
                d = chi.copy()
                d[i] = v
                designs.append(d)
    start = base.results[sim.name].displacement \
        if base is not None and sim.type == "static" and sim.name in base.results else None
    C = pool.values(sim, designs, start)
    grad = np.zeros(model.n)
    for i in design:
        c_up = C[keys[(i, up[i])]] if up[i] != chi[i] else C[0]
        c_down = C[keys[(i, down[i])]] if down[i] != chi[i] else C[0]
        grad[i] = (c_up - c_down) / (up[i] - down[i])
    return grad, len(designs)


def fd_gradients(engine, model, evaluation, workers=1, names=None):
    """{simulation: dC/dchi} at the design of `evaluation` (engine.evaluate's) of every
    simulation that asks for finite differences (those in `names` if given), its runs on a
    PerturbationPool of `workers` instances of `engine`'s kind and options."""
    from .pools import PerturbationPool
    fd = [s for s in model.simulations if s.sensitivity == "finite_difference"
          and (names is None or s.name in names)]
    if not fd:
        return {}
    with PerturbationPool(engine.name, engine.options, model, workers) as pool:
        return {s.name: fd_gradient(pool, model, s, evaluation.chi, evaluation)[0] for s in fd}
