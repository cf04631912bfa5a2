"""The `deto` command line: each subcommand reads its arguments (deto_engines.apps.arguments),
calls the API (deto_engines.apps.api) or the module that does the work, and prints the outcome;
errors become exit statuses (README: 2 bad input or engine failure, 130 interrupted, 1 a
defect)."""
import json
import logging
import os
import sys
import tempfile
import traceback
from pathlib import Path

import numpy as np

from . import api

from ..parallel import mpi

from ..optimisation import pools
from .arguments import build_parser
from ..inputs.case import load_case, load_yaml
from ..common.errors import DetoError
from ..inputs.model import Model
from ..outputs.output import output_lock, result_warnings
from ..protocol.registry import ALLOW_PROGRAMS, describe_engines, engine_class, engine_for_case, \
    engine_names, script_runner
from ..common.trust import input_file
from ..common.units import objective_dimension


def _engine_options(args):
    """--engine-option KEY=VALUE pairs as {key: value}, each value read as YAML."""
    options = {}
    for kv in getattr(args, "engine_option", None) or []:
        key, _, value = kv.partition("=")
        options[key] = load_yaml(value, None, f"--engine-option {kv[:60]}",   # 1e-6: a number
                                 "KEY=VALUE with VALUE in YAML")
    return options


def _engine_for(case, args):
    name = args.engine or case.engine
    return name, engine_for_case(case, name, _engine_options(args))


def cmd_run(args):
    case = api.as_case(args.case, args.out)
    engine = args.engine or case.engine
    try:
        result = api.run(case, engine, _engine_options(args), None, args.max_iter, args.resume,
                         progress=not args.quiet)
    except KeyboardInterrupt:
        print(f"interrupted: continue with  deto run {args.case} --resume"
              + (f" --out {args.out}" if args.out else ""), file=sys.stderr)
        return 130
    t = result.thresholded or {}
    binary = (f"; 0-1 design {t['objective']:.6g}" if "objective" in t else
              f"; 0-1 design not carried: {t['error']}" if "error" in t else "")
    print(f"{case.name} on {engine}: {result.iterations} iterations, stopped by "
          f"{result.stopped_by}, objective {result.final_objective:.6g}{binary}, "
          f"{result.wall_seconds:.1f} s -> {case.output.directory}")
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


def cmd_evaluate(args):
    case = api.as_case(args.case)
    chi = _read_design(args.chi, Model.from_case(case)) if args.chi else None
    found = api.evaluate(case, chi, args.engine, _engine_options(args),
                         not args.no_sensitivity, args.workers)
    model, ev, dJ = found["model"], found["evaluation"], found["sensitivity"]
    if args.json:
        print(json.dumps({"engine": found["engine"], "objective": found["objective"],
                          "simulations": found["simulations"],
                          "sensitivity": None if dJ is None else dJ.tolist(),
                          "positions": model.positions.tolist(), "n_particles": model.n,
                          "units": case.units.describe(), "info": found["info"]},
                         default=_plain))
        return 0
    units, dims = case.units, {s.name: s for s in case.simulations}
    print(f"{case.name} on {found['engine']}: J = {found['objective']:.10g} "
          f"{units.of(objective_dimension(case.simulations))}".rstrip())
    for k, v in found["simulations"].items():
        print(f"  {k}: {v:.10g} {units.of(objective_dimension([dims[k]]))}".rstrip())
        print(f"    {_solver_line(found['info'][k])}")
    if dJ is not None:
        d = dJ[model.design_mask]
        print(f"  dJ/dchi over {d.size} design particles: min {d.min():.4g}, max {d.max():.4g},"
              f" mean {d.mean():.4g} (--json for every value)")
    for w in result_warnings(ev):
        print(f"warning: {w}", file=sys.stderr)
    return 0


def _plain(value):
    """json.dumps default: numpy scalars and arrays as Python numbers and lists."""
    return value.tolist() if hasattr(value, "tolist") else str(value)


def _solver_line(info):
    """A simulation's solver figures as `key value` pairs (numbers to 4 digits; lists and
    warnings left to --json and the warning lines)."""
    parts = []
    for key, value in info.items():
        if key == "warnings" or isinstance(value, (list, tuple, dict)):
            continue
        value = value.item() if hasattr(value, "item") else value
        parts.append(f"{key} {value:.4g}" if isinstance(value, float) else f"{key} {value}")
    return ", ".join(parts)


def cmd_curve(args):
    from .curve import load_path
    from ..outputs.output import write_curve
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
        if not args.quiet:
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
    from ..physics.granular import settle, write_bed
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
    case = api.as_case(args.case)
    engines = list(dict.fromkeys(e.strip() for e in (args.engines or "").split(",") if e.strip()))
    if args.engines is not None and not set(engines) & set(engine_names()):
        raise DetoError(f"--engines: expected comma-separated names, at least one of the "
                        f"registered engines {engine_names()}, got {args.engines!r}")
    out = Path(args.out) if args.out else case.output.directory / "compare"
    report = api.compare(case, engines, out, args.evaluate_only, args.max_iter,
                         _engine_options(args), progress=not args.quiet)
    print((out / "compare.md").read_text())
    return 0 if report["all_agree"] else 3


def cmd_study(args):
    from .study import run_study
    rows, out = run_study(args.study, args.out, args.engine, args.max_iter,
                          not args.quiet, args.resume, _engine_options(args))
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
              args.iterations, out, args.workers, args.scheme, _engine_options(args))
    print((out / "check.md").read_text())
    print(f"-> {out}")
    return 0


def cmd_report(args):
    """The page of a run folder, a comparison (compare.json) or a study (summary.json), not
    while a run still writes there (its lock)."""
    from .comparison import write_compare_page
    from ..outputs.report import read_json, write_run_report
    from .study import write_study_page
    d = Path(args.folder)
    if not d.is_dir():
        raise DetoError(f"{d}: no such folder (expected a run, compare or study folder)")
    with output_lock(d):
        if (d / "compare.json").is_file():
            page = write_compare_page(d, read_json(d / "compare.json") or {})
        elif (d / "summary.json").is_file():
            page = write_study_page(d, read_json(d / "summary.json") or {})
        elif any((d / f).is_file() for f in ("history.csv", "run.json", "result.json")):
            page = write_run_report(d)
        else:
            raise DetoError(f"{d}: not a run folder (no history.csv, run.json or "
                            "result.json), nor a compare or study folder")
    print(f"-> {page}")
    return 0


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
    from ..inputs.deto_deck import case_name, flow, import_deck
    out = Path(args.out or f"{case_name(args.deck)}.yaml")
    imported = import_deck(args.deck, out, script_runner("LAMMPS input"))
    for no, text, why in imported.untranslated:
        print(f"not translated: {no}: {text}\n    ({why})")
    for key, value, why in imported.defaults:
        print(f"default: {key}: {flow(value)}\n    ({why})")
    print(f"-> {out} ({len(imported.untranslated)} line(s) not translated, "
          f"{len(imported.defaults)} default(s); both listed at its top)")
    return 0


def cmd_schema(args):
    from ..inputs.case.json_schema import case_schema
    text = json.dumps(case_schema(), indent=1) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        Path(args.out).write_text(text)
        print(f"-> {args.out}")
    return 0


COMMANDS = {"run": cmd_run, "evaluate": cmd_evaluate, "compare": cmd_compare,
            "study": cmd_study, "sensitivity-check": cmd_sensitivity_check, "curve": cmd_curve,
            "settle": cmd_settle, "engines": cmd_engines, "import-deto": cmd_import_deto,
            "report": cmd_report, "schema": cmd_schema}


def main(argv=None):
    """Under `mpirun -n K`, rank 0 runs the command and the other ranks serve its
    finite-difference runs (deto_engines.optimisation.pools)."""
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
    if group is not None and group.rank > 0:      # runs its leader's engine with it
        return mpi.wait_for_leader(group, engine_class)
    if comm is not None and comm.rank > 0:
        try:
            return pools.serve(comm)
        finally:
            mpi.stop_group(group)
    try:
        return COMMANDS[args.command](args)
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
        mpi.stop_group(group)

