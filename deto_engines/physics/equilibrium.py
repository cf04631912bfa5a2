"""Static equilibrium: one solver for every engine, one loading path, one verdict.

An engine contributes only its net force at given displacements (`net_force(u)`: the reference
engine's numpy force model, or LAMMPS's, YADE's, LIGGGHTS's own forces at positions the core
sends); everything else is decided here, the same way for every engine:

- a design whose load provably cannot reach a support within 100 % bond strain (load_path:
  a bound from the bond capacities, no solve) is refused at once.
- the answer is the stable equilibrium reached along the loading path from rest. The ladder
  tries from rest in 1, 4, 16, 64 and max_load_steps load steps (each started from the
  tangent's predictor), then damped (Levenberg-Marquardt) steps along 4 and 64 load steps,
  with L-BFGS relaxation where they stall; where every path ends on a saddle (a bifurcation),
  a step along the unstable direction and a descent to a stable state. The first rung that
  reaches a stable equilibrium answers.
- a warm start (the previous design's equilibrium) is only a shortcut to that answer: it is
  kept when it lands on a stable state below the undeformed potential, with no saturated bond
  and bond strains within `warm_strain` (where the equilibrium near the loading path is unique);
  otherwise the design is solved from rest. The same design at another load level continues
  its own path (a curve).
- the stopping rule is what the optimiser needs: the Newton correction du = K^-1 r at the
  engine's residual r estimates the displacement error; a solve stops when it is below
  `accuracy`, or stops contracting below `max_error` (round-off), and refuses otherwise.
- every answer is certified stable (tangent.stability) and the certificate goes into `info`.

Why not the engines' minimisers: FIRE, CG and damped relaxation converge at a rate set by the
design's stiffness contrast (1e-12 at chi_min 1e-3) and stall at the round-off of positions;
Newton with the exact tangent reaches that floor in a few force evaluations.
"""
import logging
import time
from dataclasses import dataclass, fields

import numpy as np
import scipy.sparse as sp
from scipy.optimize import minimize

from ..common.errors import ConvergenceError, EngineError, MechanismError, UnsupportedCase
from .load_path import STRAIN, unreachable_load
from .mechanics import bond_energy, internal_force, max_bond_strain, saddle
from .scaling import jacobi_masses
from .tangent import (AMG_TOLERANCE, LinearSolveFailed, Tangent, descent_direction, forcing,
                      predict, saturated, stability)

log = logging.getLogger(__name__)
EPS = np.finfo(float).eps
TINY = np.finfo(float).tiny
FLOOR_FACTOR = 10.0       # how far above eps |x| / |u| the displacement error can be pushed
DAMPING_AFTER_HALVINGS = 3   # line-search halvings after which damped steps take over
DAMPING_START = 1e-2      # the first damped step's shift, in units of each DOF's stiffness
DAMPING_END = 1e-8        # below this shift the steps are Newton's again
DAMPING_TRIES = 40        # shifts tried (x4 each) before a damped step gives up
RELAX_HANDOVER = 1e-6     # L-BFGS hands over to Newton at this relative force residual
RELAX_CHECK = 10          # L-BFGS iterations between two looks at the residual
RELAX_FROM = 0.5          # damped steps that stalled with less than half the force balanced
                          # (relative residual) are far from any equilibrium (a 0-1 design
                          # that cut its load path): no relaxation
SADDLE_STEP = 1e-2        # the first step off a saddle, in diameters
SADDLE_ESCAPES = 4        # saddles left one after another before a solve gives up


@dataclass(frozen=True)
class SolverOptions:
    """The static solver's settings; every engine takes them as engine options."""
    accuracy: float = 1e-10       # relative displacement error to stop at
    max_error: float = 1e-6       # the least accuracy a result may have (else it is refused)
    newton_iterations: int = 60   # Newton corrections per load step
    min_load_steps: int = 1       # load steps of the first path from rest (> 1: bistable cases)
    max_load_steps: int = 256     # the finest path from rest
    damped_steps: str = "last"    # last | first: damped paths before the plain ones
    relax_iterations: int = 5000  # L-BFGS iterations per load step where damped steps stall
    warm_strain: float = 0.05     # largest bond strain at which a warm start is kept
    linear_solver: str = "auto"   # auto | superlu | pardiso | amg (tangent.TangentSolver)
    max_step: float = 1.0         # largest move of a particle per correction, in diameters

    CHOICES = {"linear_solver": {"auto", "superlu", "pardiso", "amg"},
               "damped_steps": {"last", "first"}}

    def __post_init__(self):
        for key, low in (("newton_iterations", 1), ("min_load_steps", 1)):
            if getattr(self, key) < low:
                raise UnsupportedCase(f"engine option {key}: expected a whole number >= {low}, "
                                      f"got {getattr(self, key)!r}")
        if self.max_load_steps < self.min_load_steps:
            raise UnsupportedCase(f"engine option max_load_steps: expected at least "
                                  f"min_load_steps ({self.min_load_steps}), got "
                                  f"{self.max_load_steps!r}")
        for key in ("accuracy", "max_error", "warm_strain", "max_step"):
            if not getattr(self, key) > 0:
                raise UnsupportedCase(f"engine option {key}: expected a number > 0, got "
                                      f"{getattr(self, key)!r}")

    @classmethod
    def engine_options(cls):
        """The engine options these settings are (name -> default), max_step aside: it is
        what the engines' boxes and neighbour lists are built to follow, not a choice."""
        return {f.name: f.default for f in fields(cls) if f.name != "max_step"}

    @classmethod
    def from_engine_options(cls, options):
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in options.items() if k in names})


@dataclass(frozen=True)
class _Path:
    """One rung of the ladder: a start (None: rest), its load steps, damped or plain."""
    start: np.ndarray | None
    steps: int
    damped: bool


class _LoadStep:
    """The problem at load fraction lam: the residual on the free DOFs (the engine's net force,
    which carries the full load, less (1 - lam) of it) and the total potential of the core's
    bond model, the merit of line searches and damped steps."""

    strain_limit = None     # a bond strain beyond which corrections give up (warm starts)

    def __init__(self, sim, k, net_force, lam, free, model):
        self.sim, self.k, self.free, self.model = sim, k, free, model
        self._net_force = net_force
        self.load = lam * sim.force.ravel()[free]
        self._rest = (1.0 - lam) * sim.force.ravel()[free]

    def residual(self, u):
        return self._net_force(u).ravel()[self.free] - self._rest

    def potential(self, u):
        with np.errstate(over="ignore", invalid="ignore"):
            return float(bond_energy(self.model, self.k, u).sum()) - \
                float(self.load @ u.ravel()[self.free])


class StaticSolver:
    """Drives an engine's `net_force(u)` (n, dim, case units) to the defined equilibrium.
    Built once per engine and model; the tangent's pattern and solvers are reused."""

    def __init__(self, engine, model, options=SolverOptions()):
        self.engine, self.model, self.options = engine, model, options
        self.tangent = Tangent(model)

    # --- the ladder ---------------------------------------------------------------------------
    def solve(self, sim, k, net_force, extent, start=None, same_design=False):
        """(u, info): the equilibrium displacements (n, dim) of simulation `sim` with bond
        stiffness k (what the engine solves with), from `start` (a previous equilibrium)
        or from rest. `extent` is the largest |coordinate| the engine stores (case units),
        which sets the round-off floor."""
        model, t0 = self.model, time.perf_counter()
        self._check_finite(sim, k)
        fixed = (model.supported | sim.imposed).ravel()
        self._free, self._free_map = ~fixed, Tangent.free_map(fixed)
        self._extent = extent
        self._evaluations, self._relaxed, escapes = 0, 0, 0
        last, on_saddle, at_saddle = {"why": "no path tried"}, False, None
        for path in self._ladder(start):
            if on_saddle and not path.damped:
                continue        # plain Newton from rest reached a saddle: damped steps descend
            u, ok, last = self._follow(sim, k, net_force, path,
                                       None if same_design else self.options.warm_strain)
            if ok and path.start is not None:
                why = self._off_branch(sim, k, u, same_design)
                if why:
                    last = {**last, "why": why}
                    continue
            certificate = stability(self.tangent, k, u, self._free_map) if ok else None
            if certificate == "saddle":
                ok, on_saddle = False, on_saddle or path.start is None
                last = {**last, "why": f"a saddle of the potential after {path.steps} load "
                        "step" + ("s" if path.steps > 1 else "")}
                if path.start is None or same_design:      # a saddle on this design's path
                    at_saddle = (u, path, last)
                log.info("%s: '%s' %s", self.engine, sim.name, last["why"])
                continue
            if ok:
                break
        else:
            ok = False
            if at_saddle is not None:
                u, path, last = at_saddle
                ok, last, escapes, certificate = self._leave_saddle(
                    _LoadStep(sim, k, net_force, 1.0, self._free, model), u, last)
            if not ok:
                self._refuse(sim, last)
        log.info("%s: '%s' in equilibrium after %d force evaluations (%d load step%s%s), "
                 "displacement error %.1e, %s", self.engine, sim.name, self._evaluations,
                 path.steps, "" if path.steps == 1 else "s", ", damped" if path.damped else "",
                 last["error"], certificate)
        return u, {"solver": "newton", "iterations": self._evaluations,
                   "load_steps": path.steps, "damped": path.damped, "relaxed": self._relaxed,
                   "saddles_left": escapes, "residual": last["residual"],
                   "displacement_error": last["error"],
                   "objective_error": last["objective_error"], "floor": last["floor"],
                   "stability": certificate, "warm_start": path.start is not None,
                   "seconds": time.perf_counter() - t0}

    def _check_finite(self, sim, k):
        if not np.all(np.isfinite(k)):
            raise EngineError(self.engine, f"simulation '{sim.name}' of case "
                              f"'{self.model.name}': bond stiffnesses are not finite",
                              "the design holds a chi that is not a finite number")

    def check_load_path(self, sim, k):
        """Refuse at once a design whose stiffnesses are not finite, or whose load cannot
        reach a support (load_path), before either static solver (this one, or an engine's own
        minimiser) or the engine itself spends its time on it."""
        self._check_finite(sim, k)
        strain = max(STRAIN, self.model.max_strain)
        cut = unreachable_load(self.model, sim, k, strain)
        if cut is not None:
            load, carried, part = cut
            raise MechanismError(
                self.engine, f"simulation '{sim.name}' of case '{self.model.name}': the load "
                f"cannot reach a support: the bonds joining {len(part)} particle"
                f"{'s' * (len(part) > 1)} (ids {(part[:10] + 1).tolist()}"
                f"{' ...' if len(part) > 10 else ''}) to the rest carry at most {carried:.4g} "
                f"within {strain:.0%} strain, and their load is {load:.4g}",
                "the design has cut its load path (as a 0-1 design thresholded from a grey one "
                "can): keep material between the loads and the supports; where strains "
                "beyond 100 % are meant, raise interaction.max_strain")

    def _ladder(self, start):
        """The paths tried, in order: the warm start, then from rest plain and damped."""
        opt, first = self.options, self.options.min_load_steps
        counts = [n for n in (first, 4 * first, 16 * first, 64 * first, opt.max_load_steps)
                  if n <= opt.max_load_steps]
        plain = [_Path(None, n, False) for n in dict.fromkeys(counts)]
        damped = [_Path(None, n, True) for n in dict.fromkeys((4 * first, 64 * first))
                  if n <= opt.max_load_steps]
        damped_first = opt.damped_steps == "first"
        warm = [_Path(start, 1, damped_first)] if start is not None else []
        return warm + (damped + plain if damped_first else plain + damped)

    def _follow(self, sim, k, net_force, path, warm_strain=None):
        """(u, converged, state) along one path's load steps, each from the predictor. A warm
        start from another design is given up as soon as a correction strains a bond beyond
        `warm_strain`, where its end would be refused anyway (_off_branch): inexact AMG-CG
        corrections can throw near-void clusters a diameter (measured on a grey 18k-particle
        cantilever: 90-128 % strains, then an indefinite tangent after 7.6 s of corrections)."""
        model = self.model
        fixed = ~self._free
        target = np.where(sim.imposed, sim.displacement, 0.0)
        u = np.zeros((model.n, model.dim)) if path.start is None else path.start.copy()
        state = {"why": ""}
        for step in range(1, path.steps + 1):
            lam = step / path.steps
            predict(self.tangent, self._solver(sim), k, u, lam * target, fixed, self._free_map)
            problem = _LoadStep(sim, k, net_force, lam, self._free, model)
            if path.start is not None:
                problem.strain_limit = warm_strain
            ok, state = self._correct(problem, u, path.damped)
            if not ok and path.damped and self._relaxable(state):
                ok, state = self._relax(problem, u)
            if not ok:
                state["why"] += f" (load step {step}/{path.steps}" + \
                    (", damped" if path.damped else "") + ")"
                log.info("%s: '%s' %s", self.engine, sim.name, state["why"])
                return u, False, state
        return u, True, state

    def _off_branch(self, sim, k, u, same_design):
        """Why a warm start's equilibrium is not the loading path's (None: it is kept)."""
        if saddle(self.model, sim, k, u):
            return "the warm start reached a state above the undeformed potential"
        if same_design:
            return None
        if saturated(self.model, k, u):
            return "the warm start from another design saturated bonds"
        strain = max_bond_strain(self.model, u)
        if strain > self.options.warm_strain:
            return (f"the warm start from another design strained bonds by {strain:.1%}, "
                    f"beyond warm_strain {self.options.warm_strain:.1%}")
        return None

    def _refuse(self, sim, last):
        figures = [f"{label} {last[key]:{fmt}}" for key, label, fmt in (
            ("error", "estimated relative displacement error", ".2e"),
            ("floor", "round-off floor", ".1e"), ("residual", "relative force residual", ".2e"))
            if np.isfinite(last.get(key, np.inf)) and last.get(key, np.inf) < 1e100]
        raise ConvergenceError(
            self.engine, f"simulation '{sim.name}' of case '{self.model.name}': no stable "
            f"equilibrium reached ({'; '.join([last['why']] + figures)}; "
            f"{self._evaluations} force evaluations)",
            "the design may be close to a mechanism or the load beyond what the potential "
            "carries; lower the load, or raise engine option max_load_steps")

    def _solver(self, sim):
        return self.tangent.solver(self.engine, sim.name, self.options.linear_solver,
                                   self._free_map)

    # --- Newton corrections -------------------------------------------------------------------
    def _correct(self, problem, u, damped, mu=0.0):
        """Newton corrections of u in place; (converged, state). Damped: where the Newton
        direction overshoots (saturating bonds) or climbs (compressed bonds' negative geometric
        stiffness), damped steps (_damped_step) take over until their shift falls below
        DAMPING_END. mu: a shift to begin with (0: Newton steps first)."""
        model, opt, free = self.model, self.options, self._free
        kdiag = np.repeat(jacobi_masses(model, problem.k), model.dim)[free]
        # position round-off eps |x| in every bond: force noise kdiag eps |x| per DOF
        noise = EPS * max(self._extent, TINY) * float(np.linalg.norm(kdiag))
        state = {"why": "", "error": np.inf, "objective_error": np.inf, "residual": np.inf,
                 "floor": np.inf}
        r = self._evaluate(problem, u)
        lu, previous, eta = None, np.inf, None
        for _ in range(opt.newton_iterations + 1):
            if mu > 0.0:
                found = self._damped_step(problem, u, r, mu, kdiag)
                if found is None:       # at a minimum to round-off, or stuck: Newton judges
                    damped, mu = False, 0.0
                else:
                    u[...], r, mu = found
                lu, previous = None, np.inf
                continue
            fresh = lu is None
            lu, du = self._direction(problem, u, r, lu, eta, state)
            if du is None:
                return False, state
            self._estimate(problem, u, du, state)
            verdict = self._verdict(state["error"], previous, fresh, state["floor"],
                                    np.abs(u).max())
            if verdict is not None:
                self._report(problem, u, r, du, state)
                state["why"] = verdict[1]
                return verdict[0], state
            previous, best = state["error"], float(np.linalg.norm(r))
            pi = problem.potential(u)
            found = self._line_search(problem, u, du, best, noise,
                                      lambda uu, a: problem.potential(uu) <
                                      pi - 1e-4 * a * abs(r @ du), state)
            if found is None:
                if not fresh:
                    lu = None      # a stale tangent: once more with a fresh one
                    continue
                if damped:
                    mu = DAMPING_START
                    continue
                self._report(problem, u, r, du, state)
                return state["error"] <= opt.max_error, state
            trial, r_trial, norm, alpha, halvings = found
            u[...], r = trial, r_trial
            if self._beyond_limit(problem, u, state):
                return False, state
            damp_next = damped and halvings >= DAMPING_AFTER_HALVINGS
            if damp_next:
                mu = DAMPING_START     # this step is kept, the next ones are damped
            lu, eta = self._next_solve(problem, u, du, lu, eta, alpha, norm / max(best, TINY),
                                       damp_next)
        self._report(problem, u, r, None, state)
        state["why"] = f"{opt.newton_iterations} corrections"
        return False, state

    def _beyond_limit(self, problem, u, state):
        """Whether u strains a bond beyond the problem's strain limit (state['why'] says so)."""
        if problem.strain_limit is None:
            return False
        strain = max_bond_strain(self.model, u)
        if strain > problem.strain_limit:
            state["why"] = (f"a correction from the warm start strained bonds by {strain:.1%}, "
                            f"beyond warm_strain {problem.strain_limit:.1%}")
        return strain > problem.strain_limit

    def _direction(self, problem, u, r, lu, eta, state):
        """(solver, Newton correction K^-1 r) with the tangent at u (factored anew when lu is
        None), the linear solve to relative tolerance eta (None: the solver's own); (lu, None)
        with state['why'] set where the tangent is singular or the solve fails."""
        try:
            if lu is None:
                lu = self._solver(problem.sim).factor(
                    self.tangent.matrix(problem.k, u, self._free_map))
            du = lu.solve(r, eta)
        except (MechanismError, LinearSolveFailed) as e:
            state["why"] = e.message
            return lu, None
        if not np.all(np.isfinite(du)):
            state["why"] = "the tangent solve gave non-finite corrections"
            return lu, None
        return lu, du

    def _next_solve(self, problem, u, du, lu, eta, alpha, contraction, damping_next):
        """(solver, tolerance) for the next correction after a step alpha du that contracted
        the residual by `contraction`: the tangent kept, updated or dropped for a fresh
        factorisation, and the linear tolerance the error left needs."""
        used, eta = eta or AMG_TOLERANCE, None
        if not damping_next and alpha == 1.0 and contraction <= 10 * used:
            # the linear solve limited the step: the error left is about the step times
            # the contraction (taken 10 times); the next solve brings it below accuracy
            left = alpha * np.abs(du).max() * 10 * contraction / max(np.abs(u).max(), TINY)
            eta = forcing(self.options.accuracy, left)
        if hasattr(lu, "with_matrix") and contraction > 10 * AMG_TOLERANCE:
            # an iterative solver takes the current tangent, preconditioned by the
            # hierarchy it has: full Newton steps without building a hierarchy
            lu = lu.with_matrix(self.tangent.matrix(problem.k, u, self._free_map))
        elif alpha < 1.0 or contraction > 0.1:
            lu = None          # the tangent no longer contracts fast: refactor
        return lu, eta

    def _evaluate(self, problem, u):
        self._evaluations += 1
        return problem.residual(u)

    def _estimate(self, problem, u, du, state):
        """The displacement error estimate of the Newton correction du at u, and its round-off
        floor, into state."""
        u_scale = max(np.abs(u).max(), TINY)
        with np.errstate(over="ignore"):     # at rest every relative measure is infinite
            state.update(error=float(np.abs(du).max()) / u_scale,
                         floor=FLOOR_FACTOR * EPS * self._extent / u_scale)
        log.debug("%s: '%s' correction %d: displacement error %.2e", self.engine,
                  problem.sim.name, self._evaluations, state["error"])

    def _report(self, problem, u, r, du, state):
        """The figures of a settled solve into state: the relative force residual and, with
        the last Newton correction du, the estimated relative error of the objective,
        |F.du| + |du.r| over 2 U."""
        f_int, energy = internal_force(self.model, problem.k, u)
        state["residual"] = float(np.linalg.norm(r)) / max(float(np.linalg.norm(f_int)), TINY)
        if du is not None:
            strain = max(2.0 * float(energy.sum()), TINY)
            state["objective_error"] = (abs(float(problem.load @ du)) +
                                        abs(float(du @ r))) / strain

    def _verdict(self, error, previous, fresh, floor, u_scale):
        """(converged, why) once the estimated displacement error settles the solve, else None:
        at `accuracy`; or no longer contracting (round-off is what is left), accepted up to
        `max_error` and refused, with the reason, when a fresh tangent cannot beat the
        positions' round-off floor."""
        opt = self.options
        if error <= opt.accuracy:
            return True, ""
        if error > 0.5 * previous:
            if error <= opt.max_error:
                return True, "round-off floor reached"
            if fresh and error <= 100 * floor:
                return False, (f"the positions' round-off (eps x {self._extent:.3g} of "
                               f"extent) limits the displacements (largest {u_scale:.3g}) to "
                               f"a relative error near {error:.1e} > {opt.max_error:.0e}: "
                               "the loads are too small for double precision at this size")
        return None

    def _line_search(self, problem, u, du, best, noise, descends, state):
        """Backtracking along du from u (steps capped at `max_step` diameters): the first trial
        that lowers the residual norm below `best`, reaches the force noise, or passes
        `descends(trial, alpha)` (an Armijo test on the potential). Returns (trial, r_trial,
        |r_trial|, alpha, halvings), or None when no trial is accepted (the engine's refusal
        of the last trial, e.g. past a tabulated law's range, goes into state['why'])."""
        free = self._free
        alpha = min(1.0, self.options.max_step * self.model.length_scale /
                    max(np.abs(du).max(), TINY))
        state["why"] = "no correction lowers the engine's force residual"
        for halvings in range(12):
            trial = u.copy()
            trial.ravel()[free] += alpha * du
            try:
                with np.errstate(over="ignore", invalid="ignore"):
                    r_trial = self._evaluate(problem, trial)
            except EngineError as e:      # a shorter step may stay inside the engine's range
                state["why"] = ("no correction lowers the engine's force residual (the engine "
                                f"refused the last trial: {e.message})")
                alpha *= 0.5
                continue
            norm = float(np.linalg.norm(r_trial))
            if np.isfinite(norm) and (norm < best or norm <= 10 * noise or
                                      descends(trial, alpha)):
                return trial, r_trial, norm, alpha, halvings
            alpha *= 0.5
        return None

    # --- globalisation: damped steps, relaxation, saddles -------------------------------------
    def _damped_step(self, problem, u, r, mu, stiffness):
        """A Levenberg-Marquardt step (K + mu M) du = r, M each free DOF's undeformed stiffness:
        mu grows until the potential falls by at least a quarter of the fall its quadratic
        model predicts, and shrinks after each success (Nielsen's update). Returns (trial,
        residual(trial), next mu; 0 below DAMPING_END) or None."""
        K = self.tangent.matrix(problem.k, u, self._free_map)
        M = np.maximum(stiffness, 1e-12 * stiffness.max())
        solver, pi = self._solver(problem.sim), problem.potential(u)
        for _ in range(DAMPING_TRIES):
            try:
                du = solver.factor(K + sp.diags(mu * M, format="csc")).solve(r, AMG_TOLERANCE)
            except (MechanismError, LinearSolveFailed):    # still indefinite: more damping
                du = np.full_like(r, np.nan)
            model_fall = -(r @ du) + 0.5 * du @ (K @ du)
            if np.all(np.isfinite(du)) and model_fall < 0:
                trial = u.copy()
                trial.ravel()[self._free] += du
                try:
                    with np.errstate(over="ignore", invalid="ignore"):
                        r_trial = self._evaluate(problem, trial)
                    rho = (problem.potential(trial) - pi) / model_fall
                except EngineError:
                    rho = np.nan
                if np.isfinite(rho) and rho >= 0.25 and np.all(np.isfinite(r_trial)):
                    mu *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    return trial, r_trial, (mu if mu >= DAMPING_END else 0.0)
            mu *= 4.0
        return None

    def _relaxable(self, state):
        """Whether a stalled damped solve goes on to relaxation: it is asked for, and the
        damped steps came close (a creeping saturated region), not far from any equilibrium."""
        return bool(self.options.relax_iterations) and state.get("residual", np.inf) <= RELAX_FROM

    def _relax(self, problem, u):
        """Minimise the total potential from u in place by L-BFGS on Jacobi-scaled DOFs, in
        rounds, each handed over to damped Newton at RELAX_HANDOVER; (converged, state).
        Where a saturated region of a Weak-law design moves far at a constant force, the
        equilibrium lies hundreds of particle steps away, which damped steps only creep
        towards (the doubly fixed beam's 9th Weak design: damped Newton held at 7.4e-7 at
        load step 11/16; 1,600 L-BFGS iterations took it to 1.6e-8, two Newton iterations
        to 2.5e-14, measured)."""
        model, opt, free = self.model, self.options, self._free
        sqrt_m = np.sqrt(np.maximum(np.repeat(jacobi_masses(model, problem.k), model.dim)[free],
                                    1e-12 * problem.k.max()))
        scale = max(float(np.linalg.norm(problem.load)), TINY)

        def potential(x):
            trial = u.copy()
            trial.ravel()[free] = x / sqrt_m
            try:
                with np.errstate(over="ignore", invalid="ignore"):
                    r = self._evaluate(problem, trial)
            except EngineError:
                return np.inf, np.zeros_like(x)
            return problem.potential(trial), -r / sqrt_m

        def near(intermediate_result):      # every RELAX_CHECK iterations: hand over?
            seen[0] += 1
            if seen[0] % RELAX_CHECK == 0:
                trial = u.copy()
                trial.ravel()[free] = intermediate_result.x / sqrt_m
                try:
                    r = self._evaluate(problem, trial)
                except EngineError:
                    return
                f_int = internal_force(model, problem.k, trial)[0].ravel()[free]
                if np.linalg.norm(r) <= RELAX_HANDOVER * max(np.linalg.norm(f_int), scale):
                    raise StopIteration

        done, state = 0, {"why": "L-BFGS relaxation did not reach equilibrium"}
        while done < opt.relax_iterations:
            seen = [0]
            found = minimize(potential, u.ravel()[free] * sqrt_m, jac=True, method="L-BFGS-B",
                             callback=near, options={"maxiter": opt.relax_iterations - done,
                                                     "maxcor": 10, "ftol": 0.0, "gtol": 0.0})
            u.ravel()[free] = found.x / sqrt_m
            self._relaxed += found.nit
            before = self._evaluations
            previous = state.get("error", np.inf)
            ok, state = self._correct(problem, u, True)
            log.info("%s: '%s' relaxed by %d L-BFGS iterations, then Newton: displacement "
                     "error %.1e", self.engine, problem.sim.name, found.nit, state["error"])
            done += max(found.nit, 1) + self._evaluations - before
            if ok or found.nit < RELAX_CHECK or not state["error"] < 0.5 * previous:
                return ok, state      # converged, L-BFGS stopped on its own, or no progress
        return False, state

    def _leave_saddle(self, problem, u, last):
        """Leave the saddle u (in place) along a direction of negative curvature to the lowest
        potential on that line (from SADDLE_STEP diameters, doubled while the potential
        falls, halved until it falls), then descend by damped steps, which accept only steps
        that lower the potential, so the saddle cannot be reached again; up to SADDLE_ESCAPES
        times while the new equilibrium is a saddle too. What a DEM run's noise does at a
        bifurcation (a symmetric design pressed past saturation, whose stable equilibria are
        its asymmetric shear bands), this does on purpose. Returns (ok, state, escapes,
        stability certificate)."""
        L = self.model.length_scale
        for escape in range(1, SADDLE_ESCAPES + 1):
            v = descent_direction(self.tangent, problem.k, u, self._free_map)
            if v is None:
                return False, {**last, "why": last["why"] + ", and no direction of negative "
                               "curvature was found to leave it by"}, escape - 1, None

            def along(t):
                trial = u.copy()
                trial.ravel()[self._free] += t * v
                return problem.potential(trial), trial

            pi_saddle, t = problem.potential(u), SADDLE_STEP * L
            best = along(t)
            while not best[0] < pi_saddle and t > 1e-6 * L:
                t *= 0.5
                best = along(t)
            while best[0] < pi_saddle and t < L:
                farther = along(2.0 * t)
                if not farther[0] < best[0]:
                    break
                t, best = 2.0 * t, farther
            if not best[0] < pi_saddle:
                return False, {**last, "why": last["why"] + ", and the potential does not fall "
                               "along its unstable direction"}, escape, None
            trial = best[1]
            ok, last = self._correct(problem, trial, True, mu=DAMPING_START)
            if not ok and self._relaxable(last):
                ok, last = self._relax(problem, trial)
            if not ok:
                last["why"] += (f", and {escape} step{'s' if escape > 1 else ''} along the "
                                "saddle's unstable direction did not reach a stable state")
                return False, last, escape, None
            u[...] = trial
            log.info("%s: '%s' left a saddle along its unstable direction (%.2g diameters)",
                     self.engine, problem.sim.name, t / L)
            certificate = stability(self.tangent, problem.k, u, self._free_map)
            if certificate != "saddle":
                return True, last, escape, certificate
        last["why"] = f"{SADDLE_ESCAPES} saddles in a row"
        return False, last, SADDLE_ESCAPES, None
