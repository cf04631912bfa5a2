"""The `deto` command line's grammar: its subcommands, their arguments and the value checks.

Conventions every subcommand follows: the global options (-v, --ranks-per-engine,
--allow-engine-programs) are accepted before or after the subcommand; a command that writes a
folder takes -o/--out; one that prints progress takes -q/--quiet; one that runs an engine
takes --engine and --engine-option KEY=VALUE (repeatable).
"""
import argparse
from pathlib import Path

from ..common.trust import max_workers


def whole(lo, hi=None):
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


def iterations(text):
    """--iterations: comma-separated whole numbers >= 0."""
    try:
        return [whole(0)(x) for x in text.split(",")]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"comma-separated whole numbers >= 0, got "
                                         f"{text!r}") from None


def factors(text):
    """--load-factors: comma-separated positive finite numbers."""
    import math
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"positive finite numbers, got {text!r}")
    return values


def _global_options(parser, defaults):
    """The options of every command; `defaults` False: given after the subcommand, they
    override the ones before it only when present."""
    unset = (lambda value: value) if defaults else (lambda value: argparse.SUPPRESS)
    parser.add_argument("-v", "--verbose", action="count", default=unset(0),
                        help="log what the optimiser and the engines' solvers do on stderr "
                        "(-v each iteration and solve, -vv every solver iteration)")
    parser.add_argument("--ranks-per-engine", type=whole(1), default=unset(1), metavar="R",
                        help="under mpirun: R ranks hold each LAMMPS instance together "
                        "(LAMMPS's domain decomposition); the groups' first ranks share "
                        "finite differences")
    parser.add_argument("--allow-engine-programs", action="store_true", default=unset(False),
                        help="let case files set engine options that run programs or raw "
                        "engine commands (commands, executable, python, yade_path) or a "
                        "keep_directory outside the output folder: such a case is code "
                        "(docs/trust.md)")


def _case(sp):
    sp.add_argument("case", help="case file (YAML)")


def name(text):
    """argparse type: a name (of an engine, a simulation): not empty."""
    if not text.strip():
        raise argparse.ArgumentTypeError("a name, got an empty one")
    return text


def _engine(sp, what="the engine to run on (default: the case's engine)"):
    sp.add_argument("--engine", type=name, help=what)
    sp.add_argument("--engine-option", action="append", metavar="KEY=VALUE",
                    help="engine option (repeatable; VALUE parsed as YAML, e.g. accuracy=1e-8)")


def path(text):
    """argparse type: a path (no NUL character, which no file system takes)."""
    if not text or "\x00" in text:
        raise argparse.ArgumentTypeError(f"a path, got {text!r}")
    return text


def _out(sp, default):
    sp.add_argument("-o", "--out", type=path, help=f"output folder (default: {default})")


def _quiet(sp, what="no progress on stderr"):
    sp.add_argument("-q", "--quiet", action="store_true", help=what)


def _max_iter(sp):
    sp.add_argument("--max-iter", type=whole(0), metavar="N",
                    help="stop after N iterations (overrides optimiser.max_iterations)")


def _chi(sp):
    sp.add_argument("--chi", metavar="FILE.npy",
                    help="the design, one chi value per particle (default: the initial design)")


def _workers(sp):
    sp.add_argument("--workers", type=whole(1, max_workers), default=1, metavar="N",
                    help="processes for finite differences (at most 4 per core; default 1)")


def _run(sub):
    r = sub.add_parser("run", help="optimise a case")
    _case(r)
    _engine(r)
    _out(r, "the case's output.directory")
    _max_iter(r)
    r.add_argument("--resume", action="store_true",
                   help="continue from the output folder's checkpoint")
    _quiet(r)
    return r


def _evaluate(sub):
    e = sub.add_parser("evaluate", help="evaluate one design: objectives and sensitivities")
    _case(e)
    _engine(e)
    _chi(e)
    e.add_argument("--json", action="store_true",
                   help="print one JSON object (with positions and sensitivities)")
    e.add_argument("--no-sensitivity", action="store_true",
                   help="objectives only (skips the finite-difference runs)")
    _workers(e)
    return e


def _compare(sub):
    c = sub.add_parser("compare", help="run a case on several engines and compare them")
    _case(c)
    c.add_argument("--engines", metavar="A,B,...",
                   help="comma-separated engine names (default: every registered engine; "
                   "those not installed are reported as missing)")
    c.add_argument("--engine-option", action="append", metavar="KEY=VALUE",
                   help="engine option for every compared engine that has it (repeatable; "
                   "VALUE parsed as YAML)")
    _out(c, "<output.directory>/compare")
    c.add_argument("--evaluate-only", action="store_true",
                   help="compare one evaluation of the initial design, no optimisation")
    _max_iter(c)
    _quiet(c)
    return c


def _study(sub):
    s = sub.add_parser("study", help="run a parametric study (a sweep of case keys)")
    s.add_argument("study", help="study file (YAML)")
    _engine(s, "engine for every variant (overrides the study's and the cases')")
    _out(s, "the study's output")
    _max_iter(s)
    s.add_argument("--resume", action="store_true",
                   help="continue each variant from its checkpoint")
    _quiet(s)
    return s


def _sensitivity_check(sub):
    k = sub.add_parser("sensitivity-check",
                       help="full (finite-difference) against partial (direct) sensitivities "
                       "(thesis Eq. 4.2)")
    _case(k)
    _engine(k)
    k.add_argument("--load-factors", type=factors, default=[0.2, 2.0, 20.0], metavar="F,...",
                   help="comma-separated factors on the case's forces (default 0.2,2,20)")
    k.add_argument("--iterations", type=iterations, default=[0, 10], metavar="N,...",
                   help="compare on the designs after these optimisation iterations "
                   "(default 0,10)")
    _workers(k)
    k.add_argument("--scheme", choices=("forward", "central"),
                   help="finite-difference scheme (default: the case's fd_scheme)")
    _out(k, "<output.directory>/sensitivity-check")
    return k


def _curve(sub):
    c = sub.add_parser("curve", help="load-path curve of one design: force against imposed "
                       "displacement (or displacement against force), step by step")
    _case(c)
    _engine(c)
    _chi(c)
    c.add_argument("--simulation", type=name,
                   help="static simulation to follow (default: the first)")
    c.add_argument("--steps", type=whole(1, 100_000), default=20,
                   help="load increments (default 20, at most 100000)")
    c.add_argument("--to", type=float, default=1.0,
                   help="final load as a multiple of the case's (default 1)")
    _out(c, "<output.directory>/curve")
    _quiet(c, "no line per load step on stderr")
    return c


def _settle(sub):
    b = sub.add_parser("settle", help="settle a granular case's bed under gravity and write "
                       "it as a bed file (granular.bed.file)")
    _case(b)
    _engine(b, "engine to settle on (default: the case's)")
    b.add_argument("--steps", type=whole(1), default=20000,
                   help="steps of the case's timestep (default 20000)")
    b.add_argument("-o", "--out", required=True, metavar="BED.csv", type=path,
                   help="bed file to write: x, y, diameter")
    return b


def _engines(sub):
    g = sub.add_parser("engines", help="list registered engines: available or why not")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    return g


def _import_deto(sub):
    i = sub.add_parser("import-deto", help="turn a DETO_3D input deck (its geometry built by "
                       "LAMMPS) or a DETO_2D one into a case file")
    i.add_argument("deck", help="DETO_3D or DETO_2D input file")
    i.add_argument("-o", "--out", metavar="CASE.yaml", type=path,
                   help="case file to write (default: NAME.yaml here, NAME the deck's name, "
                   "in.NAME's NAME); its particle file and chi map are written beside it")
    return i


def _report(sub):
    r = sub.add_parser("report", help="write the HTML page of a run folder (also interrupted "
                       "ones), a compare folder or a study folder")
    r.add_argument("folder", type=Path, help="the folder a run, compare or study wrote")
    return r


def _schema(sub):
    s = sub.add_parser("schema", help="print the JSON Schema of case files (for editors)")
    s.add_argument("-o", "--out", metavar="FILE.json", type=path,
                   help="write it to this file instead")
    return s


SUBCOMMANDS = (_run, _evaluate, _compare, _study, _sensitivity_check, _curve, _settle,
               _engines, _import_deto, _report, _schema)


def build_parser():
    """The parser; `args.command` names the subcommand."""
    from .. import __version__
    p = argparse.ArgumentParser(prog="deto", description="Discrete Element Topology "
                                "Optimisation on several DEM engines")
    p.add_argument("--version", action="version", version=f"deto-engines {__version__}")
    _global_options(p, defaults=True)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in SUBCOMMANDS:
        _global_options(add(sub), defaults=False)
    return p
