"""`deto import-deto`: a DETO_3D input deck turned into a case file.

The deck's geometry is built by running its `lammps` lines (lattice, region, create_box,
create_atoms, group, set, ...) in LAMMPS itself, so `$(...)` expressions, lattices and regions
mean exactly what they mean to DETO_3D. What the deck says about the optimisation becomes case
keys:

    fix ID G setforce 0 0 0          supports (a 0 holds that axis, NULL leaves it free)
    simulation S run repeat no       a simulation S; `minimize` among its attributes: static
    add_attribute S fix F G addforce a load on G: the force per atom times the atoms of G
    add_objective S cN V             V = ebond: objective compliance (U* = F.u - U = ebond at a
                                     linear equilibrium under dead load, as DETO_3D minimises)
    objective_function a*v_c1 + ...  simulation weights
    opt_type MOVE VOL gradient_descent   OC, move limit, volume fraction (perturbation: finite
                                     differences)
    opt_constraint M avgchi scale V  material M's volume fraction (scale/shift are DETO's ways
                                     of meeting it; OC meets it with its own multiplier)
    opt_constraint M local_avgchi scale V R   material M's local volume limit (MMA)
    opt_map_chi / read_potentials    the chi map (copied) and the law of the potential file
    subcomm N                        optimiser.workers (finite-difference runs in parallel)

Particles whose type is in the chi map are design particles (of that type's material, starting
at its chi); the others keep the chi their bonds in the potential file give them. Every line
that is not translated is reported with its line number and why.

A deck is data (docs/trust.md): LAMMPS runs only the geometry commands below, each word
checked (no quotes, comments, `${...}` substitutions or shell characters; `$(...)` formulas
are LAMMPS's own), `read_data`, `include` and `lammps file` only of plain-named files inside
the deck's folder, and nothing that writes a file or runs a program; such a line ends the
import with exit status 2 naming the file, the line and the command. Files the deck names are
looked up beside it, and the case it makes never overwrites one of them.
"""
import copy
import math
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial import cKDTree

from .case import parse_case
from .chimap import read_materials, write_materials
from .errors import CaseError, DetoError
from .potfile import match_law, read_potfile
from .trust import beside, engine_path, engine_text, max_workers, read_input

#: LAMMPS commands that build or describe the particles: run, their words checked
GEOMETRY = {"dimension", "units", "boundary", "atom_style", "atom_modify", "lattice", "region",
            "create_box", "create_atoms", "read_data", "mass", "variable", "group", "set",
            "delete_atoms", "displace_atoms", "special_bonds", "newton", "comm_modify",
            "neighbor", "neigh_modify"}
#: variable styles that only compute (others read files, the environment or run Python)
VARIABLE_STYLES = {"equal", "atom", "vector", "index", "string", "delete"}
#: LAMMPS commands that run programs or write files: a deck holding one is refused
REFUSED = {"shell": "runs a program", "python": "runs Python code", "print": "may write a file",
           "fix print": "may write a file", "label": "jumps in the input", "jump": "jumps in "
           "the input", "next": "advances variables that may read files", "clear": "resets "
           "LAMMPS", "molecule": "reads a molecule file", "plugin": "loads a library",
           "package": "configures accelerators", "restart": "writes files",
           "read_restart": "reads a restart file", "read_dump": "reads a dump file"}
#: LAMMPS commands that only matter to DETO_3D's own runs or outputs
NOT_NEEDED = {"compute": "a diagnostic (the run writes its own per-particle fields)",
              "dump": "output (the run writes its own dumps, CSV and PNG)",
              "thermo": "output", "thermo_style": "output", "thermo_modify": "output",
              "timestep": "the time step of dynamic runs (static solves have none)",
              "write_restart": "output", "write_plog": "output", "write_lmp_log": "output",
              "write_dump": "output", "write_data": "output", "log": "output",
              "processors": "the parallel layout of DETO_3D's runs (the import runs on one "
              "process)"}
AXES = "xyz"


@dataclass
class _Deck:
    path: Path
    lammps: list = field(default_factory=list)          # (line, command) to run
    supports: list = field(default_factory=list)        # (line, group, axes)
    sims: dict = field(default_factory=dict)            # name -> {loads, static, variables}
    objectives: dict = field(default_factory=dict)      # cN -> (simulation, variable)
    objective_function: tuple | None = None             # (line, expression)
    opt: dict = field(default_factory=dict)
    constraints: list = field(default_factory=list)     # (line, material, kind, value, radius)
    chimap: Path | None = None
    potfile: Path | None = None
    workers: int = 1
    untranslated: list = field(default_factory=list)    # (line, text, why)
    inputs: set = field(default_factory=set)            # every file read (resolved)
    reading: list = field(default_factory=list)         # the files being read, outermost first

    def skip(self, no, text, why):
        self.untranslated.append((no, text, why))


def _logical_lines(deck, path):
    """(line label, text) of a deck file with comments dropped and continued lines (& or \\)
    joined; the file checked as an input (a regular file, bounded, UTF-8 text)."""
    raw_bytes = read_input(path, deck.path, "(file)", "a DETO_3D input file")
    deck.inputs.add(Path(path).resolve())
    try:
        lines = raw_bytes.decode("utf-8").splitlines()
    except UnicodeDecodeError as e:
        raise CaseError(path, "(file)", "a text file in UTF-8", f"byte {e.start}") from None
    out, pending, start = [], "", None
    for no, raw in enumerate(lines, start=1):
        text = _without_comment(raw).rstrip()
        if start is None:
            start = no
        cont = text.endswith("&") or text.endswith("\\")
        pending += " " + text.rstrip("&\\").strip()
        if cont:
            continue
        if pending.strip():
            out.append((f"{Path(path).name}:{start}", pending.strip()))
        pending, start = "", None
    return out


def _without_comment(line):
    quote = None
    for k, c in enumerate(line):
        if c in "'\"":
            quote = None if quote == c else (quote or c)
        elif c == "#" and quote is None:
            return line[:k]
    return line


def _file_beside(deck, no, text, name):
    """A file a deck line names: inside the deck's folder, a regular file."""
    found = beside(name, deck.path.parent, deck.path, f"{no}: {text}",
                   "a file inside the deck's folder")
    deck.inputs.add(found)
    return found


def _number(deck, no, text, word, lo=None, hi=None, integer=False):
    """A deck's number: finite, in [lo, hi], whole if asked, or a CaseError naming the line."""
    try:
        value = int(word) if integer else float(word)
    except (TypeError, ValueError):
        value = None
    if value is None or not math.isfinite(value) or (lo is not None and value < lo) or \
            (hi is not None and value > hi):
        kind = "a whole number" if integer else "a finite number"
        bounds = f" in [{lo}, {hi}]" if lo is not None or hi is not None else ""
        raise CaseError(deck.path, f"{no}: {text}", kind + bounds, word)
    return value


def parse_deck(path):
    """_Deck of a DETO_3D input file: every line sorted into what it says or why not."""
    path = Path(path)
    deck = _Deck(path)
    for no, text in _logical_lines(deck, path):
        words = text.split()
        cmd, args = words[0], words[1:]
        if cmd == "lammps":
            _lammps_line(deck, no, " ".join(args))
        elif cmd in ("opt_map_chi", "read_potentials"):
            if not args:
                raise CaseError(path, f"{no}: {text}", "a file name")
            setattr(deck, "chimap" if cmd == "opt_map_chi" else "potfile",
                    _file_beside(deck, no, text, args[0]))
        elif cmd == "opt_type":
            _opt_type(deck, no, text, args)
        elif cmd == "objective_function":
            deck.objective_function = (no, " ".join(args))
        elif cmd == "simulation":
            _simulation(deck, no, text, args)
        elif cmd == "add_attribute":
            _attribute(deck, no, text, args)
        elif cmd == "add_objective" and len(args) == 3:
            deck.objectives[args[1]] = (args[0], args[2], no)
        elif cmd == "add_sensitivity":
            pass     # DETO's bond-energy sensitivity: the analytic one here
        elif cmd in ("opt_constraint", "add_constraint"):
            _constraint(deck, no, text, args)
        elif cmd == "subcomm" and args:
            deck.workers = _number(deck, no, text, args[0], 1, max_workers(), True)
        elif cmd in NOT_NEEDED:
            deck.skip(no, text, NOT_NEEDED[cmd])
        else:
            deck.skip(no, text, "not a DETO_3D command this import knows")
    return deck


def _lammps_line(deck, no, command):
    words = command.split()
    cmd = words[0] if words else ""
    key = f"{no}: lammps {command}"
    if not words:
        raise CaseError(deck.path, key, "a LAMMPS command after 'lammps'")
    engine_text(command, deck.path, key, formula=True)
    two = " ".join(words[:4:3]) if cmd == "fix" else cmd        # fix ID group STYLE
    if cmd in REFUSED or two in REFUSED:
        raise CaseError(deck.path, key, "no command that writes files or runs programs (a "
                        "deck is data)", f"{cmd}: {REFUSED.get(cmd) or REFUSED[two]}")
    if cmd in ("file", "include"):
        if len(words) != 2:
            raise CaseError(deck.path, key, f"{cmd} FILE")
        target = _file_beside(deck, no, command, words[1])
        if target in deck.reading:
            raise CaseError(deck.path, key, "a file that does not include itself",
                            " -> ".join(p.name for p in deck.reading + [target]))
        deck.reading.append(target)
        for sub_no, text in _logical_lines(deck, target):
            _lammps_line(deck, sub_no, text)
        deck.reading.pop()
    elif cmd == "read_data":
        if len(words) < 2:
            raise CaseError(deck.path, key, "read_data FILE [keywords]")
        target = engine_path(_file_beside(deck, no, command, words[1]), deck.path, key)
        deck.lammps.append((no, " ".join(["read_data", str(target)] + words[2:])))
    elif cmd == "variable" and (len(words) < 3 or words[2] not in VARIABLE_STYLES):
        raise CaseError(deck.path, key, f"a variable of style {sorted(VARIABLE_STYLES)} (others "
                        "read files, the environment or run Python)", command)
    elif cmd == "processors" and "file" in words:
        raise CaseError(deck.path, key, "no command that writes files (a deck is data)",
                        "processors ... file")
    elif cmd in GEOMETRY:
        deck.lammps.append((no, command))
    elif cmd == "fix" and len(words) >= 7 and words[3] == "setforce":
        bad = [v for v in words[4:7] if v not in ("0", "0.0", "NULL")]
        if bad:
            deck.skip(no, "lammps " + command, "setforce to a non-zero force")
        else:
            deck.supports.append((no, words[2], [AXES[k] for k, v in enumerate(words[4:7])
                                                 if v != "NULL"]))
    elif cmd == "fix" and len(words) >= 4 and words[3] in ("nve", "property/atom"):
        deck.skip(no, "lammps " + command, "time integration / per-atom storage of DETO_3D's "
                  "own runs")
    elif cmd in NOT_NEEDED:
        deck.skip(no, "lammps " + command, NOT_NEEDED[cmd])
    else:
        deck.skip(no, "lammps " + command, "a LAMMPS command outside geometry and supports")


def _opt_type(deck, no, text, args):
    methods = [a for a in args if not _is_number(a)]
    numbers = [float(a) for a in args if _is_number(a)]
    if methods[:1] in (["gradient_descent"], ["perturbation"]) and len(numbers) >= 2:
        deck.opt = {"move_limit": _number(deck, no, text, numbers[0], 0.0, 1.0),
                    "volume_fraction": _number(deck, no, text, numbers[1], 0.0, 1.0),
                    "finite_difference": "perturbation" in methods}
    else:
        deck.skip(no, text, "only gradient_descent and perturbation (OC) are offered; the case "
                  "uses OC with move limit 0.2")


def _simulation(deck, no, text, args):
    name = args[0] if args else None
    if len(args) < 2 or args[1] != "run":
        deck.skip(no, text, "only 'run' simulations (cstgs searches a load level: not offered)")
        return
    if "repeat" in args and args[args.index("repeat") + 1:args.index("repeat") + 2] == ["yes"]:
        deck.skip(no, text, "repeat tables: the simulation runs once, with the deck's values")
    deck.sims[name] = {"line": no, "loads": [], "static": False, "variables": {}}


def _attribute(deck, no, text, args):
    if len(args) < 2 or args[0] not in deck.sims:
        deck.skip(no, text, "an attribute of a simulation that is not translated")
        return
    sim, words = deck.sims[args[0]], args[1:]
    if words[0] == "fix" and len(words) >= 7 and words[3] == "addforce":
        if not all(_is_number(v) for v in words[4:7]):
            deck.skip(no, text, "addforce with variables")
        else:
            sim["loads"].append((no, words[2], [_number(deck, no, text, v)
                                                for v in words[4:7]]))
    elif words[0] == "minimize":
        sim["static"] = True
    elif words[0] == "variable" and len(words) >= 4 and words[2] == "equal":
        sim["variables"][words[1]] = " ".join(words[3:])
    elif words[0] in ("fix_modify", "unfix") or (words[0] == "python"):
        pass   # the load's energy term, its removal, DETO's sensitivity helper
    else:
        deck.skip(no, text, "a simulation attribute outside loads, minimize and variables")


def _constraint(deck, no, text, args):
    try:
        material, kind, method, value = args[0], args[1], args[2], float(args[3])
        radius = float(args[4]) if kind == "local_avgchi" else None
    except (IndexError, ValueError):
        deck.skip(no, text, "expected MATERIAL avgchi|local_avgchi scale|shift VALUE [RADIUS]")
        return
    if kind not in ("avgchi", "local_avgchi") or method not in ("scale", "shift"):
        deck.skip(no, text, "expected avgchi or local_avgchi, scale or shift")
        return
    value = _number(deck, no, text, value, 0.0, 1.0)
    radius = None if radius is None else _number(deck, no, text, radius, 0.0)
    deck.constraints.append((no, material, kind, value, radius))


def _is_number(s):
    try:
        float(s)
        return True
    except ValueError:
        return False


def _weights(deck):
    """{simulation: weight} from objective_function (a sum of [a*]v_cN terms)."""
    if deck.objective_function is None:
        return {}
    no, expr = deck.objective_function
    terms = re.findall(r"([+-]?)\s*(?:([0-9.eE+-]+)\s*\*\s*)?v_(\w+)", expr)
    if not terms or re.sub(r"[+-]?\s*(?:[0-9.eE+-]+\s*\*\s*)?v_\w+", "", expr).strip():
        deck.skip(no, "objective_function " + expr, "not a weighted sum of v_cN terms: equal "
                  "weights used")
        return {}
    out = {}
    for sign, coef, name in terms:
        if name not in deck.objectives:
            deck.skip(no, "objective_function " + expr, f"v_{name} is no add_objective")
            continue
        sim = deck.objectives[name][0]
        out[sim] = out.get(sim, 0.0) + (-1.0 if sign == "-" else 1.0) * float(coef or 1.0)
    return out


def import_deck(path, out, run_script):
    """Write the case of deck `path` to `out` (YAML, with its particle file and chi map beside
    it) and return (case mapping, untranslated lines). run_script(commands, groups) builds the
    geometry (LAMMPS's, engines/lammps/script.py)."""
    deck = parse_deck(path)
    out = Path(out)
    stem = out.stem
    if deck.chimap is None:
        raise DetoError(f"{path}: no opt_map_chi line: the design types are not known")
    try:
        maps = read_materials(deck.chimap)
        pot = None if deck.potfile is None else read_potfile(deck.potfile)
    except (ValueError, IndexError, UnicodeDecodeError) as e:
        raise DetoError(f"{path}: {e}") from None
    type_of = {int(t): (name, float(chi)) for name, m in maps.items()
               for t, chi in zip(m.properties["type"], m.levels)}
    groups = sorted({g for _, g, _ in deck.supports} |
                    {g for s in deck.sims.values() for _, g, _ in s["loads"]})
    x, types, masks, dim, _ = run_script(deck.lammps, groups)
    nn = float(np.min(cKDTree(x).query(x, k=2)[0][:, 1]))
    data = {"name": stem, "engine": "lammps",
            "geometry": {"lattice": "file", "file": f"{stem}_particles.csv",
                         "diameter": float(f"{nn:.10g}")}}
    law, interaction = None, {"potential": "harmonic", "k0": 1.0}
    if pot is not None:
        deck.untranslated += [(f"{deck.potfile.name}:{no}", t, why) for no, t, why in pot.unread]
        try:
            law = match_law(pot, type_of)
            interaction["k0"] = max(law.k0.values())
            deck.untranslated += [(deck.potfile.name, "read_potentials", n) for n in law.notes]
        except ValueError as e:          # run as given: a table, finite differences
            deck.skip(deck.potfile.name, "read_potentials", f"{e}: run as given "
                      "(interaction.table, finite-difference sensitivities)")
            interaction["table"] = f"{stem}_potfile.dat"
            interaction["k0"] = 2.0 * max(k for k, _ in pot.bond_coeffs.values())
        if pot.cutoff:
            interaction["bond_cutoff"] = round(pot.cutoff[1] / nn, 6)
    data["interaction"] = interaction
    data["design"] = _design(deck, maps, type_of, types, law, stem)
    data["filter"] = {"radius": 0.0}       # DETO_3D has no filter
    held = [(g, [a for a in axes if AXES.index(a) < dim]) for _, g, axes in deck.supports]
    data["supports"] = [{"select": {"ids": _ids(masks[g])}, "fix": axes} for g, axes in held
                        if axes]
    data["simulations"] = _simulations(deck, masks, dim, "table" in interaction)
    data["optimiser"] = _optimiser(deck, data["design"])
    data["output"] = {"directory": f"runs/{stem}", "dump_every": 10}
    written = [out.parent / f"{stem}_particles.csv", out.parent / f"{stem}_chimap.dat"]
    written += [out.parent / interaction["table"]] if "table" in interaction else []
    clash = next((w for w in [out] + written if w.resolve() in deck.inputs), None)
    if clash is not None:
        raise DetoError(f"{path}: the case would overwrite {clash}, which the deck reads: "
                        "name another case file with -o")
    out.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(written[0], x, delimiter=",", fmt="%.12g", header=",".join(AXES[:dim]),
               comments="")
    write_materials(written[1], maps)
    if "table" in interaction:
        shutil.copy(deck.potfile, written[2])
    try:                                # a case deto would refuse is not written
        parse_case(copy.deepcopy(data), out)
    except CaseError as e:
        for w in written:
            w.unlink(missing_ok=True)
        raise DetoError(f"{path}: the deck makes a case deto refuses ({e}); check its "
                        "opt_type, opt_constraint and addforce lines") from None
    header = [f"# imported from {Path(path).name} by deto import-deto"]
    header += [f"# not translated: {no}: {t}  ({why})" for no, t, why in deck.untranslated]
    out.write_text("\n".join(header) + "\n" + yaml.safe_dump(data, sort_keys=False,
                                                             default_flow_style=None, width=100))
    return data, deck.untranslated


def _ids(mask):
    return (np.flatnonzero(mask) + 1).tolist()


def _design(deck, maps, type_of, types, law, stem):
    in_map = np.array([t in type_of for t in types])
    levels = np.concatenate([m.levels for m in maps.values()])
    lowest = float(levels.min())
    design = {"volume_fraction": deck.opt.get("volume_fraction", 0.5),
              "penalty": round(law.penalty, 6) if law else 2.0,
              "chi_min": lowest if lowest > 0 else 1e-3,
              "chi_map": {"file": f"{stem}_chimap.dat"}}
    start = {type_of[t][1] for t in set(types[in_map])}
    if len(start) == 1:
        design["initial"] = max(start.pop(), design["chi_min"])
    design["fixed"] = [{"select": {"ids": _ids(types == t)},
                        "chi": max(law.fixed_chi.get(int(t), 1.0) if law else 1.0,
                                   design["chi_min"]), "type": int(t)}
                       for t in sorted(set(types[~in_map]))]
    limits = {m: (v, r) for _, m, kind, v, r in deck.constraints if kind == "local_avgchi"}
    fractions = {m: v for _, m, kind, v, _ in deck.constraints if kind == "avgchi"}
    unknown = [(no, m) for no, m, *_ in deck.constraints if m not in maps]
    for no, m in unknown:
        deck.skip(no, f"constraint on {m}", f"no material {m} in the chi map {sorted(maps)}")
    if len(maps) == 1:
        name = next(iter(maps))
        if name in fractions:
            design["volume_fraction"] = fractions[name]
        if name in limits:     # one material: still a materials entry to carry the limit
            deck.skip("-", f"local_avgchi on {name}", "local limits need design.materials "
                      "(two or more); not applied")
        return design
    material_of = np.array([type_of[t][0] if t in type_of else "" for t in types])
    design["materials"] = []
    for name in maps:
        entry = {"name": name, "select": {"ids": _ids(in_map & (material_of == name))},
                 "volume_fraction": fractions.get(name, design["volume_fraction"])}
        if law:
            entry["k0"] = law.k0[name]
        if name in limits:
            entry["local"] = {"radius": limits[name][1], "max": limits[name][0]}
        design["materials"].append(entry)
    design.pop("initial", None)      # each material starts at its volume fraction
    return design


def _simulations(deck, masks, dim, table):
    weights = _weights(deck)
    by_sim = {}
    for c, (sim, var, no) in deck.objectives.items():
        by_sim.setdefault(sim, []).append((c, var, no))
    out = []
    for name, s in deck.sims.items():
        if not s["static"]:
            deck.skip(s["line"], f"simulation {name}", "no minimize attribute: dynamic DETO "
                      "runs are not translated")
            continue
        if not s["loads"]:
            deck.skip(s["line"], f"simulation {name}", "no addforce load")
            continue
        for c, v, no in by_sim.get(name, []):
            if s["variables"].get(v, v).strip() not in ("ebond", "c_ebond"):
                deck.skip(no, f"add_objective {name} {c} {v}", f"{v} = "
                          f"{s['variables'].get(v, v)}: only ebond maps to an objective here "
                          "(compliance)")
        loads = [{"select": {"ids": _ids(masks[g])},
                  "force": [round(f * int(masks[g].sum()), 12) for f in vec[:dim]]}
                 for _, g, vec in s["loads"]]
        sim = {"name": name, "loads": loads, "objective": "compliance"}
        if name in weights:
            sim["weight"] = weights[name]
        if deck.opt.get("finite_difference") or table:
            sim["sensitivity"] = "finite_difference"
        out.append(sim)
    if not out:
        raise DetoError(f"{deck.path}: no simulation could be translated (a 'run' simulation "
                        "with an addforce load and a minimize attribute)")
    return out


def _optimiser(deck, design):
    local = any("local" in m for m in design.get("materials", []))
    opt = {"method": "mma" if local else "oc",
           "move_limit": deck.opt.get("move_limit", 0.2), "max_iterations": 200}
    if deck.workers > 1:
        opt["workers"] = deck.workers
    return opt

