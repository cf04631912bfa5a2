"""One call per task: `run`, `evaluate` and `compare` take a case (a file's path, a mapping
or a Case), pick its engine and write what the `deto` command writes; the command line is a
thin layer over them.

A script that needs more control (its own observers, several evaluations on one open engine)
uses the pieces these are made of: Model.from_case, engine_for_case, Optimiser, RunWriter.
"""
import dataclasses
from pathlib import Path

from ..inputs.case import Case, load_case, parse_case
from ..common.errors import DetoError
from ..inputs.model import Model
from ..optimisation.objectives import combine
from ..optimisation.optimiser import Optimiser
from ..outputs.output import output_lock
from ..outputs.run_writer import RunWriter
from ..protocol.registry import engine_for_case


def as_case(case, out=None):
    """A Case from a path, a mapping or a Case; `out` replaces its output folder."""
    over = {"output": {"directory": str(out)}} if out is not None else None
    if isinstance(case, Case):
        if out is None:
            return case
        return dataclasses.replace(case, output=dataclasses.replace(case.output,
                                                                    directory=Path(out)))
    if isinstance(case, dict):
        return parse_case(case, None, over)
    if isinstance(case, (str, Path)):
        return load_case(case, over)
    raise DetoError(f"a case is a file's path, a mapping or a Case, not {type(case).__name__}")


def provenance(case, engine):
    """Where a result came from: versions, the case file, the engine and its options."""
    from .. import __version__
    return {"deto_version": __version__, "case_path": str(case.path) if case.path else None,
            "engine_version": type(engine).availability()[1],
            "engine_options": {k: v for k, v in engine.options.items()
                               if isinstance(v, (bool, int, float, str, list, type(None)))}}


def run(case, engine=None, options=None, out=None, max_iterations=None, resume=False,
        progress=False):
    """Optimise `case` on `engine` (default: the case's) with engine `options` over the case's,
    writing history.csv, result.json, pictures, dumps and the checkpoint into `out` (default
    the case's output.directory), as `deto run` does. `progress`: True (stderr) or an
    observer. Returns the OptimisationResult; Ctrl-C leaves the checkpoint for resume=True."""
    from ..outputs.progress import Progress
    case = as_case(case, out)
    model = Model.from_case(case)
    name = engine or case.engine
    folder = case.output.directory
    shown = Progress(model.name, case.optimiser) if progress is True else progress or None
    with output_lock(folder), engine_for_case(case, name, options) as eng:
        writer = RunWriter(folder, model, name, case.output.dump_every, provenance(case, eng),
                           case.optimiser.constraints)
        if shown is not None:
            shown.say("set-up (the engine reads the model)")
        eng.setup(model)
        opt = Optimiser(model, eng, case.optimiser, checkpoint=folder / "checkpoint.npz",
                        observers=[writer] + ([shown] if shown else []))
        writer.provenance["fingerprint"] = opt.fingerprint()
        try:
            return opt.run(max_iterations=max_iterations, resume=resume)
        finally:
            if shown is not None:
                shown.close()


def evaluate(case, chi=None, engine=None, options=None, sensitivity=True, workers=1):
    """One design of `case` (default its initial design) on `engine`: a dict with the
    objective J, each simulation's value, the sensitivity dJ/dchi (None without
    `sensitivity`; finite differences where a simulation asks for them) and each simulation's
    solver figures and warnings."""
    from ..optimisation.finite_difference import fd_gradients
    case = as_case(case)
    model = Model.from_case(case)
    chi = model.initial_design() if chi is None else chi
    name = engine or case.engine
    with engine_for_case(case, name, options) as eng:
        eng.setup(model)
        ev = eng.evaluate(chi)
        gradients = fd_gradients(eng, model, ev, workers) if sensitivity else {}
        J, dJ, values = combine(model, ev, gradients, sensitivity)
    return {"engine": name, "objective": J, "simulations": values, "sensitivity": dJ,
            "info": {k: r.info for k, r in ev.results.items()}, "evaluation": ev,
            "model": model}


def compare(case, engines=None, out=None, evaluate_only=False, max_iterations=None,
            options=None, progress=False):
    """`case` on several `engines` (default every registered one), as `deto compare`: writes
    compare.json / .md and the designs into `out` (default <output.directory>/compare);
    returns the report (its `all_agree` is the verdict). `options` go to every engine that
    has them."""
    from . import comparison
    case = as_case(case)
    model = Model.from_case(case)
    folder = Path(out) if out is not None else case.output.directory / "compare"
    with output_lock(folder):
        return comparison.compare(case, model, engines, folder, evaluate_only, max_iterations,
                                  options, progress)

