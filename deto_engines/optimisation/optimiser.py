"""The one generic optimiser: OC or MMA on a filtered sensitivity, checkpointed every step.

It talks to an Engine only through `evaluate(chi)` and never knows which engine it is.
OC (Eq. 2.5 / 3.8) handles the volume constraint; MMA (deto_engines.optimisation.mma) the volume and any
`constraints` on simulations' objectives (C_s <= max), with J scaled by its first value.
Iteration k evaluates design chi_k; its history row holds J(chi_k), the design's volume and the
change max |chi_k - chi_(k-1)| that produced it. Stop rules (any may be enabled):
  change    — max change <= tolerance (the strict rule),
  window    — the design averaged over the last `window` iterations moves by <= tolerance
              against the previous window (oscillating boundary particles average out),
  objective — (max - min) of J over the last `window` iterations <= objective_tolerance |J|.
"""
import contextlib
import dataclasses
import functools
import hashlib
import json
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .binary import evaluate_threshold
from .design_map import DesignMap
from ..common.errors import DetoError, EngineError
from .filter import SensitivityFilter
from ..common.trust import MAX_ARRAY_VALUES
from .finite_difference import fd_gradient
from .local_volume import LocalVolume
from .mma import MmaState, mma_update
from .oc import oc_update
from .objectives import combine, simulation_sensitivity, simulations_run
from .pools import PerturbationPool

log = logging.getLogger(__name__)


@dataclass
class OptimisationResult:
    chi: np.ndarray
    iterations: int
    converged: bool
    stopped_by: str
    final_objective: float
    history: list
    wall_seconds: float
    evaluation: object = field(repr=False, default=None)
    thresholded: dict = field(repr=False, default=None)   # the 0-1 design, evaluated (binary)


# case keys a later version added, at the value that computes what older versions did: an
# older checkpoint without them resumes only where the case has that value
ADDED_CASE_KEYS = {"interaction.linear_below": "0.0"}


def _file_identity(value):
    """A file the case reads (chi map, start design, particles) by its content, so that a
    checkout elsewhere resumes the same problem; anything else as text."""
    path = Path(value)
    if path.is_absolute() and path.is_file():
        return "sha1:" + hashlib.sha1(path.read_bytes()).hexdigest()
    return str(value)


def _flatten(data, prefix=""):
    """{'a.b[0].c': value} of a nested mapping, values as text, for naming what changed."""
    out = {}
    items = data.items() if isinstance(data, dict) else enumerate(data)
    for k, v in items:
        key = f"{prefix}[{k}]" if isinstance(data, list) else (f"{prefix}.{k}" if prefix else k)
        if isinstance(v, (dict, list)) and v:
            out.update(_flatten(v, key))
        else:
            out[key] = json.dumps(v)
    return out


def _with(x, design, values):
    """x with its design entries replaced."""
    out = x.copy()
    out[design] = values
    return out


HISTORY_KEYS = {"iteration", "objective", "volume_fraction", "change", "seconds", "simulations"}


def _history_row(row):
    """A history row as a run writes it: its keys, numbers where numbers go, every
    simulation's value a number, and the change to the next design."""
    def number(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)
    return isinstance(row, dict) and HISTORY_KEYS | {"next_change"} <= set(row) and \
        all(number(row[k]) for k in ("iteration", "objective", "volume_fraction", "change",
                                     "seconds", "next_change")) and \
        isinstance(row["simulations"], dict) and all(number(v) for v in row["simulations"].values())


class Checkpoint:
    """Atomic checkpoint file: written to a temporary name, then renamed over the old one."""

    def __init__(self, path):
        self.path = Path(path)

    def save(self, **state):
        tmp = self.path.with_name(self.path.name + ".tmp.npz")
        # compressed: the 83,825-particle cantilever's checkpoint is 5.6 MB instead of 14
        np.savez_compressed(tmp, **{k: (np.asarray(json.dumps(v)) if k in ("history", "meta")
                                        else v) for k, v in state.items()})
        os.replace(tmp, self.path)

    def load(self, n):
        """The state saved, checked against a model of n particles: chi, iteration, history
        and recent designs of the sizes and ranges a run writes, or a DetoError naming the
        field."""
        try:
            with np.load(self.path) as z:
                size = sum(i.file_size for i in z.zip.infolist())
                if size > 8 * MAX_ARRAY_VALUES:
                    raise ValueError(f"{size:,} bytes unpacked, more than a run writes")
                state = {k: z[k] for k in z.files}
            for k in ("history", "meta"):
                state[k] = json.loads(str(state[k]))
            missing = {"chi", "iteration", "recent"} - set(state)
            if missing:
                raise KeyError(f"no {sorted(missing)}")
        except Exception as e:       # truncated, empty, foreign: zip, pickle or json errors
            raise DetoError(f"{self.path}: not a readable deto checkpoint ({type(e).__name__}: "
                            f"{e}); delete it to start afresh") from None
        self._check(state, n)
        return state

    def _check(self, state, n):
        chi, it, recent = state["chi"], state["iteration"], state["recent"]
        why = None
        if chi.shape != (n,) or not np.issubdtype(chi.dtype, np.floating):
            why = f"chi of {n} values, got shape {chi.shape}"
        elif not (np.isfinite(chi).all() and chi.min() >= 0.0 and chi.max() <= 1.0):
            why = "chi values in [0, 1]"
        elif it.shape != () or not np.issubdtype(it.dtype, np.integer) or int(it) < 0:
            why = f"an iteration >= 0, got {it!r}"
        elif not isinstance(state["history"], list) or len(state["history"]) != int(it) or \
                not all(_history_row(r) for r in state["history"]):
            why = f"a history of {int(it)} iterations of numbers"
        elif recent.ndim != 2 or recent.shape[1] != n or not np.isfinite(recent).all() or \
                (recent.size and (recent.min() < 0 or recent.max() > 1)):
            why = f"recent designs of {n} values each in [0, 1]"
        elif not isinstance(state["meta"], dict) or \
                not isinstance(state["meta"].get("problem"), dict) or \
                not all(isinstance(v, str) for v in state["meta"]["problem"].values()):
            why = "the problem it belongs to (meta)"
        elif set(k[4:] for k in state if k.startswith("mma_")) - set(vars(MmaState())) or \
                len({state[k].shape for k in state if k.startswith("mma_")}) > 1 or \
                any(state[k].ndim != 1 or len(state[k]) > n or
                    not np.issubdtype(state[k].dtype, np.floating) or
                    not np.isfinite(state[k]).all() for k in state if k.startswith("mma_")):
            why = f"MMA's state: arrays {sorted(vars(MmaState()))} of one length, at most {n}"
        if why:
            raise DetoError(f"{self.path}: not a checkpoint of this run: expected {why}; "
                            "delete it to start afresh")

    def exists(self):
        return self.path.is_file()


class Optimiser:
    def __init__(self, model, engine, settings, checkpoint=None, observers=(), workers=None):
        self.model, self.engine, self.settings = model, engine, settings
        self.workers = workers or settings.workers
        self.filter = SensitivityFilter(model.positions, model.filter_radius, model.filter_groups,
                                        model.source)
        self.local = [(g, LocalVolume(model.positions, g.mask, g.local_radius, g.local_max))
                      for g in model.groups if g.local_radius is not None]
        density = model.filter_type == "density"
        self.map = DesignMap(model, self.filter.weights if density else None,
                             settings.projection, settings.continuation, settings.eta)
        if density:                  # the filter acts on x; sensitivities go through its chain
            self.filter = lambda chi, dc: dc
        self.checkpoint = Checkpoint(checkpoint) if checkpoint else None
        self.observers = list(observers)

    def _notify(self, event, *args):
        for o in self.observers:
            getattr(o, event, lambda *a: None)(*args)

    @functools.cached_property
    def _meta(self):
        """What a checkpoint belongs to (found once; every checkpoint carries it): the case as
        read (less what a resumed run may change: its output folder, iteration limit, workers,
        the final 0-1 evaluation, and the read-time warnings, which name the file), the
        particles and the engine."""
        problem = {}
        case = self.model.case
        if case is not None:
            data = dataclasses.asdict(case)
            for k in ("path", "raw", "output", "engine", "engine_options", "warnings"):
                data.pop(k, None)
            for k in ("max_iterations", "workers", "threshold"):
                data["optimiser"].pop(k, None)
            problem = _flatten(json.loads(json.dumps(data, default=_file_identity)))
        problem["particles"] = hashlib.sha1(np.ascontiguousarray(self.model.positions)).hexdigest()
        problem["engine"] = self.engine.name
        problem.update({f"engine.options.{k}": repr(v) for k, v in self.engine.options.items()
                        if k != "keep_directory"})
        return {"case": self.model.name, "n": self.model.n, "problem": problem}

    def fingerprint(self):
        """A short hash of what a run of this optimiser computes (case, particles, engine)."""
        return hashlib.sha1(json.dumps(self._meta, sort_keys=True).encode()).hexdigest()[:16]

    def _check_resumable(self, meta):
        mine = self._meta
        if meta.get("case") != mine["case"] or meta.get("n") != mine["n"]:
            raise DetoError(f"checkpoint {self.checkpoint.path} belongs to case "
                            f"'{meta.get('case')}' with {meta.get('n')} particles, not to "
                            f"'{mine['case']}' with {mine['n']}; use another --out")
        old, new = meta.get("problem", {}), mine["problem"]
        # older checkpoints name a file by its path
        old = {k: (json.dumps(_file_identity(json.loads(v)))
                   if v.startswith('"/') else v) for k, v in old.items()}
        # a key one side lacks at an empty value (a case key a later version added, at its
        # default) or an engine option a later version added, at its default, is the same
        # problem: checkpoints of older versions still resume
        empty = ("null", "[]", "{}")
        defaults = {f"engine.options.{k}": repr(v)
                    for k, v in type(self.engine).default_options.items()}
        defaults.update(ADDED_CASE_KEYS)
        changed = [f"{k}: {old.get(k, '(unset)')} -> {new.get(k, '(unset)')}"
                   for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)
                   and not (old.get(k, "null") in empty and new.get(k, "null") in empty)
                   and not (k not in old and k in defaults and new[k] == defaults[k])]
        if changed:
            raise DetoError(f"checkpoint {self.checkpoint.path} was written for a different "
                            "problem; --resume continues only the same one. Changed: "
                            + "; ".join(changed[:8]) + (" ..." if len(changed) > 8 else "")
                            + ". Delete the checkpoint or use another --out")

    def run(self, max_iterations=None, resume=False):
        """Optimise to a stop rule; on Ctrl-C or SIGTERM before the result is handed out,
        observers hear `on_interrupt` (their files of the last design) and the interrupt goes
        on."""
        fd_sims = [s for s in self.model.simulations
                   if s.sensitivity == "finite_difference" and s.name in self._simulations_run]
        self._finishing = False
        try:
            if not fd_sims:
                return self._run(max_iterations, resume, None, [])
            with PerturbationPool(self.engine.name, self.engine.options, self.model,
                                  self.workers) as pool:
                return self._run(max_iterations, resume, pool, fd_sims)
        except KeyboardInterrupt:
            if not self._finishing:
                self._interrupted()
            raise

    def _interrupted(self):
        """Each observer's on_interrupt; one that fails is logged, so that the run still ends
        as interrupted (exit 130, the checkpoint kept)."""
        for o in self.observers:
            try:
                getattr(o, "on_interrupt", lambda: None)()
            except Exception as e:            # noqa: BLE001 - the interrupt must go on
                log.error("%s: writing the interrupted run's files failed: %s",
                          self.model.name, e, exc_info=True)

    @functools.cached_property
    def _simulations_run(self):
        return simulations_run(self.model, self.settings.constraints)

    def _run(self, max_iterations, resume, pool, fd_sims):
        model, st = self.model, self.settings
        max_it = st.max_iterations if max_iterations is None else max_iterations
        design = model.design_mask
        x, it, history, recent = model.initial_design(), 0, [], np.zeros((0, model.n))
        self._mma = MmaState()
        for _, local in self.local:
            local.scale = None
        if resume and self.checkpoint and self.checkpoint.exists():
            state = self.checkpoint.load(model.n)
            self._check_resumable(state["meta"])
            x, it, history, recent = state["chi"], int(state["iteration"]), state["history"], \
                state["recent"]
            self._mma = MmaState(**{k[4:]: state[k] for k in state if k.startswith("mma_")})
            for (_, local), scale in zip(self.local, state.get("local_scale", [])):
                local.scale = float(scale)
        self._notify("on_start", model, history, max_it)
        t_start = time.perf_counter()
        wall0 = sum(r["seconds"] for r in history)
        change = history[-1]["next_change"] if history else np.nan
        while True:
            t0 = time.perf_counter()
            # the engine evaluates chi(x) (x itself unless a density filter, projection or
            # continuation is asked for)
            chi, material = self.map.chi(x, it), self.map.material(x, it)
            with _at_iteration(it):
                ev = self.engine.evaluate(chi, self._simulations_run)
                gradients = {s.name: fd_gradient(pool, model, s, chi, ev)[0] for s in fd_sims}
            J, dJ, values = combine(model, ev, gradients)
            recent = np.vstack([recent, material[None]])[-2 * st.window:]
            row = {"iteration": it, "objective": J,
                   "volume_fraction": float(material[design].mean()),
                   "change": float(change), "seconds": 0.0, "simulations": values}
            history.append(row)
            stopped_by = (self._stop_rule(history, recent) if self.map.settled(it) else None) \
                or ("max_iterations" if it >= max_it else None)
            if stopped_by is None:
                new = self._update(x, it, dJ, ev, gradients, history)
                change = float(np.abs(new - x).max())
                row["next_change"] = change
            row["seconds"] = time.perf_counter() - t0
            log.info("%s iteration %d: J %.6g, volume fraction %.4f, change %.3g, %.2f s",
                     model.name, it, J, row["volume_fraction"], row["change"], row["seconds"])
            self._notify("on_iteration", it, material, ev, row)
            if stopped_by is not None:
                break
            x, it = new, it + 1
            if self.checkpoint:
                self.checkpoint.save(chi=x, iteration=it, history=history, recent=recent,
                                     meta=self._meta, **self._method_state())
        if st.threshold:
            self._notify("on_phase", "0-1 evaluation (the design thresholded at its volume)")
        thresholded = self._threshold(material) if st.threshold else None
        result = OptimisationResult(material, it, stopped_by != "max_iterations", stopped_by, J,
                                    history, wall0 + time.perf_counter() - t_start, ev,
                                    thresholded)
        self._finishing = True            # an interrupt now stops the writing, nothing else
        self._notify("on_phase", "writing results")
        self._notify("on_finish", result)
        return result

    def _threshold(self, material):
        """The run's last step: its 0-1 design evaluated on the same engine, logged and timed
        (the run's reported time includes it)."""
        model = self.model
        log.info("%s: evaluating the 0-1 design (threshold at the volume fraction)", model.name)
        t0 = time.perf_counter()
        out = evaluate_threshold(model, self.engine, material, self._simulations_run)
        out["seconds"] = time.perf_counter() - t0
        log.info("%s: 0-1 design %s, %.2f s", model.name,
                 f"J {out['objective']:.6g}" if "objective" in out else f"failed: {out['error']}",
                 out["seconds"])
        return out

    def _method_state(self):
        """MMA's asymptotes and the local limits' normalisations, for the checkpoint."""
        state = {f"mma_{k}": v for k, v in self._mma.arrays().items()}
        if self.local and self.local[0][1].scale is not None:
            state["local_scale"] = np.array([lv.scale for _, lv in self.local])
        return state

    def _update(self, x, it, dJ, ev, gradients, history):
        """The next design variables from the filtered sensitivities, pulled back to x: OC, or
        MMA with the volume and the case's constraints (each C_s / max - 1 <= 0, J over |J| of
        iteration 0)."""
        model, st, design, dmap = self.model, self.settings, self.model.design_mask, self.map
        dJx = self.filter(x, dmap.pullback(x, dJ, it))
        if st.method == "oc":       # one multiplier per volume group (material)
            for g in model.groups:
                volume = None if dmap.identity else \
                    (lambda xg, g=g: dmap.material(_with(x, g.mask, xg), it)[g.mask].mean())
                x = oc_update(x, dJx, g.mask, g.fraction, st.move_limit, model.chi_min, volume)
            return x
        xd = x[design]
        material = dmap.material(x, it)
        fc, dfc = [], []
        for g in model.groups:
            fc.append(material[g.mask].mean() / g.fraction - 1.0)
            dfc.append(dmap.pullback(x, g.mask / (g.fraction * g.mask.sum()), it,
                                     through_penalty=False)[design])
        for g, local in self.local:
            G, dG = local.constraint(material)
            fc.append(G)
            dfc.append(dmap.pullback(x, dG, it, through_penalty=False)[design])
        sims = {s.name: s for s in model.simulations}
        for c in st.constraints:
            grad = simulation_sensitivity(model, sims[c.simulation], ev, gradients)
            fc.append(history[-1]["simulations"][c.simulation] / c.max - 1.0)
            dfc.append(self.filter(x, dmap.pullback(x, grad, it))[design] / c.max)
        scale = max(abs(history[0]["objective"]), np.finfo(float).tiny)
        return _with(x, design, mma_update(self._mma, xd, dJx[design] / scale, np.array(fc),
                                           np.array(dfc), np.full(len(xd), model.chi_min),
                                           np.ones(len(xd)), st.move_limit))

    def _stop_rule(self, history, recent):
        st, it = self.settings, len(history) - 1
        if it == 0:
            return None
        if "change" in st.stop and history[-1]["change"] <= st.tolerance:
            return "change"
        w = st.window
        if "window" in st.stop and len(recent) >= 2 * w:
            if np.abs(recent[-w:].mean(0) - recent[:w].mean(0)).max() <= st.tolerance:
                return "window"
        if "objective" in st.stop and len(history) > w:
            J = np.array([r["objective"] for r in history[-w:]])
            if J.max() - J.min() <= st.objective_tolerance * np.abs(J).max():
                return "objective"
        return None


@contextlib.contextmanager
def _at_iteration(it):
    """Engine failures inside an optimisation name the iteration they happened at."""
    try:
        yield
    except EngineError as e:
        raise type(e)(e.engine, f"iteration {it} of the optimisation: {e.message}",
                      e.hint) from None
