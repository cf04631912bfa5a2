"""Hard designs on every engine: the verdicts docs/validation.md quotes.

    python validation/one_equilibrium.py [--out validation/results/one_equilibrium.json]
    python validation/one_equilibrium.py --markdown validation/results/one_equilibrium.json

Evaluates, on each built-in engine, DETO's L-shape tutorial after 20 LAMMPS iterations,
thresholded (tests/data/l_shape_deto_01.npy), as the end of a run does: the engine has just
solved the grey design it comes from (tests/data/l_shape_deto_grey.npy), whose equilibrium is
the warm start; and the initial designs of DETO_3D's own
test decks sample_input.dat and sparse_input.dat as imported (tests/data/deto3d_original), and
records per engine the objective or the refusal, the largest bond strain, the stability
certificate, the warnings and the seconds of the solve. `--markdown` prints the table the
docs show.
"""
import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENGINES = ("reference", "lammps", "yade", "liggghts")


def designs(work):
    """[(label, model, chi, the design solved just before or None)] of the hard designs."""
    import numpy as np
    import deto_engines as deto
    from deto_engines.inputs.deto_deck import import_deck
    from deto_engines.protocol.registry import engine_class
    out = []
    model = deto.Model.from_case(deto.load_case(ROOT / "cases" / "l_shape_deto.yaml"))
    out.append(("0-1 L-shape (DETO tutorial)", model,
                np.load(ROOT / "tests/data/l_shape_deto_01.npy"),
                np.load(ROOT / "tests/data/l_shape_deto_grey.npy")))
    shutil.copytree(ROOT / "tests/data/deto3d_original", work / "deck")
    for deck in ("sample_input.dat", "sparse_input.dat"):
        case = work / "case" / (Path(deck).stem + ".yaml")
        import_deck(work / "deck" / deck, case, engine_class("lammps").run_script)
        model = deto.Model.from_case(deto.load_case(case))
        out.append((f"DETO_3D {deck}", model, model.initial_design(), None))
    return out


def verdict(name, model, chi, before):
    import deto_engines as deto
    from deto_engines.optimisation.objectives import combine
    try:
        with deto.create_engine(name, {}) as eng:
            eng.setup(model)
            if before is not None:
                eng.evaluate(before)
            t0 = time.perf_counter()
            ev = eng.evaluate(chi)
            info = next(iter(ev.results.values())).info
            return {"objective": combine(model, ev, sensitivities=False)[0],
                    "max_bond_strain": info.get("max_bond_strain"),
                    "stability": info.get("stability"), "warnings": info.get("warnings", []),
                    "seconds": time.perf_counter() - t0}
    except deto.DetoError as e:
        return {"refused": str(e).splitlines()[0]}


def markdown(results):
    rows = ["| design | engine | objective | largest bond strain | stability | seconds |",
            "|---|---|---|---|---|---|"]
    for label, engines in results["designs"].items():
        for name, v in engines.items():
            if "refused" in v:
                rows.append(f"| {label} | {name} | refused | | | |")
            else:
                rows.append(f"| {label} | {name} | {v['objective']:.10g} | "
                            f"{v['max_bond_strain']:.1%} | {v['stability'] or '-'} | "
                            f"{v['seconds']:.1f} |")
    return "\n".join(rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "validation/results/one_equilibrium.json"))
    ap.add_argument("--markdown", help="print the table of a results file")
    args = ap.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(Path(args.markdown).read_text())))
        return 0
    results = {"designs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        for label, model, chi, before in designs(Path(tmp)):
            results["designs"][label] = {}
            for name in ENGINES:
                results["designs"][label][name] = v = verdict(name, model, chi, before)
                print(label, name, v, file=sys.stderr)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
