"""The `deto` command line: run, evaluate, compare, study, engines."""
import argparse
import json
import logging
import os
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

from . import mpi, pools
from .case import load_case, load_yaml
from .errors import DetoError
from .model import Model
from .objectives import combine
from .optimiser import Optimiser
from .output import RunWriter, output_lock, result_warnings
from .registry import (ALLOW_PROGRAMS, describe_engines, engine_class, engine_for_case,
                       engine_names)
from .trust import input_file, max_workers


def _engine_for(case, args):
    name = args.engine or case.engine
    options = {}
    for kv in args.engine_option or []:
        key, _, value = kv.partition("=")
        options[key] = load_yaml(value, None, f"--engine-option {kv[:60]}",   # 1e-6: a number
                                 "KEY=VALUE with VALUE in YAML")
    return name, engine_for_case(case, name, options)


class _Progress:
    def on_start(self, model, history, max_iterations):
        from tqdm import tqdm
        # iterations 0..max: max + 1 evaluations; no bar when stderr is not a terminal
        self.bar = tqdm(total=max_iterations + 1, initial=len(history), unit="it",
                        desc=model.name, file=sys.stderr, mininterval=0.5, disable=None)

    def on_iteration(self, it, chi, evaluation, row):
        self.bar.set_postfix(J=f"{row['objective']:.5g}", change=f"{row['change']:.3g}")
        self.bar.update(1)

    def on_finish(self, result):
        self.bar.close()


def provenance(case, engine):
    """Where a result came from: versions, the case file, the engine and its options."""
    from . import __version__
    return {"deto_version": __version__, "case_path": str(case.path) if case.path else None,
            "engine_version": type(engine).availability()[1],
            "engine_options": {k: v for k, v in engine.options.items()
                               if isinstance(v, (bool, int, float, str, list, type(None)))}}


def cmd_run(args):
    case = load_case(args.case, {"output": {"directory": args.out}} if args.out else None)
    model = Model.from_case(case)
    name, engine = _engine_for(case, args)
    out = case.output.directory
    with output_lock(out), engine:
        writer = RunWriter(out, model, name, case.output.dump_every, provenance(case, engine))
        engine.setup(model)
        opt = Optimiser(model, engine, case.optimiser, checkpoint=out / "checkpoint.npz",
                        observers=[writer] + ([] if args.quiet else [_Progress()]))
        writer.provenance["fingerprint"] = opt.fingerprint()
        try:
            result = opt.run(max_iterations=args.max_iter, resume=args.resume)
        except KeyboardInterrupt:
            print(f"\ninterrupted: continue with  deto run {args.case} --resume"
                  + (f" --out {args.out}" if args.out else ""), file=sys.stderr)
            return 130
    t = result.thresholded or {}
    binary = (f"; 0-1 design {t['objective']:.6g}" if "objective" in t else
              f"; 0-1 design not carried: {t['error']}" if "error" in t else "")
    print(f"{case.name} on {name}: {result.iterations} iterations, stopped by "
          f"{result.stopped_by}, objective {result.final_objective:.6g}{binary}, "
          f"{result.wall_seconds:.1f} s -> {out}")
    for w in result_warnings(result.evaluation) + [f"0-1 design: {w}" for w in
                                                   result_warnings(t.get("evaluation"))]:
        print(f"warning: {w}", file=sys.stderr)
    return 0


def _read_design(path, model):
    """A design from a .npy file: n values in [chi_min, 1], or a clear error."""
    input_file(path, None, "--chi", "a .npy file of chi values")
    try:
        with open(path, "rb") as fh:         # the header's shape, before any array is read
            fmt = np.lib.format
            header = {(1, 0): fmt.read_array_header_1_0,
                      (2, 0): fmt.read_array_header_2_0}.get(fmt.read_magic(fh))
            shape = header(fh)[0] if header else "unknown (an .npy format version 1 or 2)"
            if shape != (model.n,):
                raise DetoError(f"{path}: expected {model.n} chi values, got shape {shape}")
            fh.seek(0)
            chi = np.asarray(np.load(fh, allow_pickle=False), dtype=float)
    except (OSError, ValueError, EOFError, TypeError) as e:
        raise DetoError(f"{path}: not a readable .npy array of chi values ({e})") from None
    bad = ~np.isfinite(chi) | (chi < model.chi_min) | (chi > 1.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DetoError(f"{path}: chi values must lie in [chi_min = {model.chi_min:g}, 1]; "
                        f"{int(bad.sum())} do not (particle id {i + 1}: {chi[i]!r})")
    return chi


def _whole(lo, hi=None):
    """argparse type: a whole number in [lo, hi] (hi a number or a function giving it)."""
    def parse(text):
        top = hi() if callable(hi) else hi
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < lo or (top is not None and value > top):
            raise argparse.ArgumentTypeError(
                f"a whole number {f'in [{lo}, {top}]' if top is not None else f'>= {lo}'}, "
                f"got {text!r}")
        return value
    return parse


def _iterations(text):
    """--iterations: comma-separated whole numbers >= 0."""
    try:
        return [_whole(0)(x) for x in text.split(",")]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"comma-separated whole numbers >= 0, got "
                                         f"{text!r}") from None


def _factors(text):
    """--load-factors: comma-separated positive numbers."""
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated numbers, got {text!r}") from None
    if not values or not all(np.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"positive finite numbers, got {text!r}")
    return values


def cmd_evaluate(args):
    case = load_case(args.case)
    model = Model.from_case(case)
    name, engine = _engine_for(case, args)
    chi = _read_design(args.chi, model) if args.chi else model.initial_design()
    with engine:
        engine.setup(model)
        ev = engine.evaluate(chi)
        gradients = {}
        if not args.no_sensitivity:
            from .finite_difference import fd_gradients
            gradients = fd_gradients(engine, model, chi, args.workers)
        J, dJ, values = combine(model, ev, gradients, not args.no_sensitivity)
    out = {"engine": name, "objective": J, "simulations": values,
           "sensitivity": None if dJ is None else dJ.tolist(),
           "positions": model.positions.tolist(), "n_particles": model.n,
           "info": {k: r.info for k, r in ev.results.items()}}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{case.name} on {name}: objective {J:.10g}")
        for k, v in values.items():
            print(f"  {k}: {v:.10g}  {ev.results[k].info}")
        for w in result_warnings(ev):
            print(f"warning: {w}", file=sys.stderr)
    return 0


def cmd_curve(args):
    from .curve import load_path
    from .output import write_curve
    case = load_case(args.case)
    model = Model.from_case(case)
    static = [s.name for s in model.simulations if s.type == "static"]
    name = args.simulation or (static[0] if static else model.simulations[0].name)
    if name not in {s.name for s in model.simulations}:
        raise DetoError(f"{case.path}: no simulation '{name}' (simulations: "
                        f"{[s.name for s in model.simulations]})")
    if not (args.to > 0 and np.isfinite(args.to)):
        raise DetoError(f"--to: expected a positive finite number, got {args.to}")
    chi = _read_design(args.chi, model) if args.chi else model.initial_design()
    engine_name, engine = _engine_for(case, args)
    out = Path(args.out) if args.out else case.output.directory / "curve"

    def progress(k, n, row):
        print(f"step {k}/{n}: drive {row['drive']:.6g}, response {row['response']:.6g}",
              file=sys.stderr)
    with output_lock(out), engine:
        engine.setup(model)
        curve = load_path(engine, model, name, chi, args.steps, args.to, progress)
        write_curve(out, f"{case.name} ({engine_name}), {name}", curve)
    print(f"{case.name} on {engine_name}, '{name}': stiffness {curve['stiffness']:.6g}, "
          f"maximum force {curve['max_force']:.6g}, work {curve['work']:.6g}, strain energy at "
          f"the end {curve['strain_energy']:.6g} -> {out}")
    return 0


def cmd_settle(args):
    from .granular import settle, write_bed
    case = load_case(args.case)
    model = Model.from_case(case)
    if model.granular is None or not any(s.driven is not None for s in model.simulations):
        raise DetoError(f"{case.path}: no granular section with a motion load to settle")
    engine_name, engine = _engine_for(case, args)
    with engine:
        x, d, speed = settle(engine, model, args.steps)
    write_bed(args.out, x, d)
    print(f"{len(x)} grains settled on {engine_name} for {args.steps} steps (rms speed at the "
          f"end {speed:.3g}) -> {args.out}")
    return 0


def cmd_compare(args):
    from .compare import compare
    case = load_case(args.case)
    model = Model.from_case(case)
    engines = [e.strip() for e in (args.engines or "").split(",") if e.strip()]
    if args.engines is not None and not set(engines) & set(engine_names()):
        raise DetoError(f"--engines: expected comma-separated names, at least one of the "
                        f"registered engines {engine_names()}, got {args.engines!r}")
    out = Path(args.out) if args.out else case.output.directory / "compare"
    with output_lock(out):
        report = compare(case, model, engines, out, args.evaluate_only, args.max_iter)
    print((out / "compare.md").read_text())
    return 0 if report["all_agree"] else 1


def cmd_study(args):
    from .study import run_study
    rows, out = run_study(args.study, args.out, args.engine, args.max_iter,
                          None if args.quiet else _Progress(), args.resume)
    print((out / "summary.md").read_text())
    print(f"-> {out}")
    for row in rows:                  # the others ran on; say which did not, where it shows
        if "error" in row:
            print(f"warning: variant '{row['variant']}' failed: {row['error']}", file=sys.stderr)
    return 0


def cmd_sensitivity_check(args):
    from .sensitivity_check import check
    case = load_case(args.case)
    out = Path(args.out) if args.out else case.output.directory / "sensitivity-check"
    with output_lock(out):
        check(case, args.engine or case.engine, args.load_factors,
              args.iterations, out, args.workers, args.scheme)
    print((out / "check.md").read_text())
    print(f"-> {out}")
    return 0


def cmd_report(args):
    from .report import write_report
    print(f"-> {write_report(args.folder)}")
    return 0


def _add_report(sub):
    r = sub.add_parser("report", help="write the HTML page of a run folder (also interrupted "
                       "ones), a compare folder or a study folder")
    r.add_argument("folder", type=Path, help="the folder a run, compare or study wrote")
    r.set_defaults(func=cmd_report)


def cmd_engines(args):
    rows = describe_engines()
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    for r in rows:
        state = "available" if r["available"] else "NOT available"
        print(f"{r['name']:<12} {state:<14} {r['version'] or ''}")
        if r["reason"]:
            print(f"{'':<12} {r['reason']}")
    return 0


def cmd_import_deto(args):
    from .deto_deck import import_deck
    out = Path(args.out or Path(args.deck).with_suffix(".yaml").name)
    data, untranslated = import_deck(args.deck, out, engine_class("lammps").run_script)
    for no, text, why in untranslated:
        print(f"not translated: {no}: {text}\n    ({why})")
    print(f"-> {out} ({len(untranslated)} line(s) not translated, listed at its top)")
    return 0


def _add_import_deto(sub):
    i = sub.add_parser("import-deto", help="turn a DETO_3D input deck into a case file (its "
                       "geometry built by LAMMPS)")
    i.add_argument("deck", help="DETO_3D input file")
    i.add_argument("-o", "--out", help="case file to write (default: DECK.yaml here); its "
                   "particle file and chi map are written beside it")
    i.set_defaults(func=cmd_import_deto)


def _engine_args(sp):
    sp.add_argument("case", help="case file (YAML)")
    sp.add_argument("--engine", help="engine name (overrides the case's engine)")
    sp.add_argument("--engine-option", action="append", metavar="KEY=VALUE",
                    help="engine option (repeatable; VALUE parsed as YAML)")


def _add_run(sub):
    r = sub.add_parser("run", help="optimise a case")
    _engine_args(r)
    r.add_argument("--out", help="output directory (default: the case's output.directory)")
    r.add_argument("--max-iter", type=_whole(0), help="override optimiser.max_iterations")
    r.add_argument("--resume", action="store_true", help="continue from the last checkpoint")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)


def _add_evaluate(sub):
    e = sub.add_parser("evaluate", help="evaluate one design")
    _engine_args(e)
    e.add_argument("--chi", help="design as a .npy array (default: the initial design)")
    e.add_argument("--json", action="store_true", help="print one JSON object")
    e.add_argument("--no-sensitivity", action="store_true",
                   help="objectives only (skips finite-difference runs)")
    e.add_argument("--workers", type=_whole(1, max_workers), default=1,
                   help="processes for finite differences (at most 4 per core)")
    e.set_defaults(func=cmd_evaluate)


def _add_compare(sub):
    c = sub.add_parser("compare", help="run a case on several engines and compare them")
    c.add_argument("case", help="case file (YAML)")
    c.add_argument("--engines", help="comma-separated engine names (default: every registered "
                   "engine; those not installed are reported as missing)")
    c.add_argument("--out", help="output directory (default: <output.directory>/compare)")
    c.add_argument("--evaluate-only", action="store_true",
                   help="compare one evaluation of the initial design, no optimisation")
    c.add_argument("--max-iter", type=_whole(0), help="override optimiser.max_iterations")
    c.set_defaults(func=cmd_compare)


def _add_study(sub):
    s = sub.add_parser("study", help="run a parametric study (a sweep of case keys)")
    s.add_argument("study", help="study file (YAML)")
    s.add_argument("--engine", help="engine for every variant (overrides the study and cases)")
    s.add_argument("--out", help="output directory (default: the study's output)")
    s.add_argument("--max-iter", type=_whole(0), help="override optimiser.max_iterations")
    s.add_argument("--resume", action="store_true",
                   help="continue each variant from its checkpoint")
    s.add_argument("--quiet", action="store_true", help="no progress bars")
    s.set_defaults(func=cmd_study)


def _add_sensitivity_check(sub):
    k = sub.add_parser("sensitivity-check",
                       help="full (finite-difference) vs partial (direct) sensitivities, Eq. 4.2")
    k.add_argument("case", help="case file (YAML)")
    k.add_argument("--engine", help="engine name (overrides the case's engine)")
    k.add_argument("--load-factors", type=_factors, default=[0.2, 2.0, 20.0],
                   help="comma-separated factors on the case's forces (default 0.2,2,20)")
    k.add_argument("--iterations", type=_iterations, default=[0, 10],
                   help="compare on the designs after these optimisation iterations")
    k.add_argument("--workers", type=_whole(1, max_workers), default=1,
                   help="processes for finite differences (at most 4 per core)")
    k.add_argument("--scheme", choices=("forward", "central"),
                   help="finite-difference scheme (default: the case's fd_scheme)")
    k.add_argument("--out", help="output directory")
    k.set_defaults(func=cmd_sensitivity_check)


def _add_curve(sub):
    c = sub.add_parser("curve", help="load-path curve of one design: force against imposed "
                       "displacement (or displacement against force), step by step")
    _engine_args(c)
    c.add_argument("--chi", help="design as a .npy array (default: the initial design)")
    c.add_argument("--simulation", help="static simulation to follow (default: the first)")
    c.add_argument("--steps", type=_whole(1), default=20, help="load increments (default 20)")
    c.add_argument("--to", type=float, default=1.0,
                   help="final load as a multiple of the case's (default 1)")
    c.add_argument("--out", help="output directory (default: <output.directory>/curve)")
    c.set_defaults(func=cmd_curve)


def _add_engines(sub):
    b = sub.add_parser("settle", help="settle a granular case's bed under gravity and write it "
                       "as a bed file (granular.bed.file)")
    b.add_argument("case")
    b.add_argument("--engine", help="engine to settle on (default: the case's)")
    b.add_argument("--engine-option", action="append", metavar="KEY=VALUE")
    b.add_argument("--steps", type=_whole(1), default=20000,
                   help="steps of the case's timestep")
    b.add_argument("-o", "--out", required=True, help="CSV to write: x, y, diameter")
    b.set_defaults(func=cmd_settle)

    g = sub.add_parser("engines", help="list registered engines")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    g.set_defaults(func=cmd_engines)


def build_parser():
    p = argparse.ArgumentParser(prog="deto", description="Discrete Element Topology Optimisation")
    from . import __version__
    p.add_argument("--version", action="version", version=f"deto-engines {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0,
                   help="log what the optimiser and the engines' solvers do on stderr "
                   "(-v each iteration and solve, -vv every solver iteration)")
    p.add_argument("--ranks-per-engine", type=_whole(1), default=1, metavar="R",
                   help="under mpirun: R ranks hold each LAMMPS instance together (LAMMPS's "
                   "domain decomposition); the groups' first ranks share finite differences")
    p.add_argument("--allow-engine-programs", action="store_true",
                   help="let case files set engine options that run programs or raw engine "
                   "commands (commands, executable, python, yade_path) or a keep_directory "
                   "outside the output folder: such a case is code (docs/trust.md)")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (_add_run, _add_evaluate, _add_compare, _add_study, _add_sensitivity_check,
                _add_curve, _add_engines, _add_import_deto, _add_report):
        add(sub)
    return p


def main(argv=None):
    """Under `mpirun -n K`, rank 0 runs the command and the other ranks serve its
    finite-difference runs (deto_engines.pools)."""
    args = build_parser().parse_args(argv)
    if args.verbose:
        logging.basicConfig(format="%(name)s: %(message)s", stream=sys.stderr)
        logging.getLogger("deto_engines").setLevel(logging.DEBUG if args.verbose > 1
                                                   else logging.INFO)
    if args.allow_engine_programs:
        os.environ[ALLOW_PROGRAMS] = "1"          # also for worker processes
    try:
        group, _ = mpi.use_groups(args.ranks_per_engine)
        comm = mpi.pool_communicator()
    except RuntimeError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if group is not None and group.rank > 0:      # runs its leader's LAMMPS with it
        return engine_class("lammps").follow(group)
    if comm is not None and comm.rank > 0:
        try:
            return pools.serve(comm)
        finally:
            engine_class("lammps").stop_followers(group)
    try:
        return args.func(args)
    except DetoError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except OSError as e:                           # disk full, an --out that is a file, ...
        where = f"{e.filename}: " if e.filename else ""
        print(f"error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except Exception as e:                         # a defect: one line, the traceback in a file
        fd, log = tempfile.mkstemp(prefix="deto-error-", suffix=".log")
        with os.fdopen(fd, "w") as fh:
            traceback.print_exc(file=fh)
        print(f"internal error: {type(e).__name__}: {str(e)[:300]} (traceback in {log}; "
              "please report it)", file=sys.stderr)
        return 1
    finally:
        if comm is not None:
            pools.stop_workers(comm)
        if group is not None:
            engine_class("lammps").stop_followers(group)

