"""`deto import-deto`: a DETO_3D input deck (or a DETO_2D one, deto2d_deck.py) turned into a
case file.

The deck's geometry is built by running its `lammps` lines (lattice, region, create_box,
create_atoms, group, set, ...) in LAMMPS itself, so `$(...)` expressions, lattices and regions
mean exactly what they mean to DETO_3D. What the deck says about the optimisation becomes case
keys:

    fix ID G setforce 0 0 0          supports (a 0 holds that axis, NULL leaves it free)
    simulation S run repeat no       a simulation S; `minimize` among its attributes: static
    add_attribute S fix F G addforce a load on G: the force per atom times the atoms of G
    add_objective S cN V             one case simulation per translated objective (S, or S_cN
                                     where S has several); V's formula:
                                       ebond             compliance (U* = F.u - U = ebond at a
                                                         linear equilibrium under dead load)
                                       pe                expression `strain - work` (U - F.u:
                                                         the bond energy and the load's energy
                                                         of `fix_modify F energy yes`), or
                                                         `strain` without it
                                       [-](y[i]+y[j])    displacement of atoms i, j along y,
                                                         minimised or maximised, weighed by
                                                         their number (a sum of positions)
    objective_function a*v_c1 + ...  the simulations' weights, term by term
    opt_type MOVE VOL METHOD...      OC, move limit, volume fraction; the k-th method is the
                                     k-th simulation's: gradient_descent (direct sensitivities)
                                     or pertibation (DETO's spelling; also perturbation): finite
                                     differences
    opt_constraint M avgchi scale V  material M's volume fraction (scale/shift are DETO's ways
                                     of meeting it; OC meets it with its own multiplier)
    opt_constraint M local_avgchi scale V R   material M's local volume limit (MMA)
    opt_map_chi / read_potentials    the chi map (copied) and the law of the potential file
    subcomm N                        optimiser.workers, at most this machine's cores

Particles whose type is in the chi map are design particles (of that type's material, starting
at its chi); the others keep the chi their bonds in the potential file give them. Every deck
line ends translated or listed with why, and every value the deck does not give is listed with
its reason: both head the case file and are printed.

A deck is data (docs/trust.md): LAMMPS runs only the geometry commands below, each word
checked (no quotes, comments, `${...}` substitutions or shell characters; `$(...)` formulas
are LAMMPS's own), `read_data`, `include` and `lammps file` only of plain-named files inside
the deck's folder, and nothing that writes a file or runs a program; such a line ends the
import with exit status 2 naming the file, the line and the command. Files the deck names are
looked up beside it, and the case it makes never overwrites one of them.
"""
import copy
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy.spatial import cKDTree

from .case import parse_case
from .chimap import read_materials, write_materials
from .deto2d_deck import deto2d_case, is_deto2d
from ..common.errors import CaseError, DetoError
from .potfile import match_law, read_potfile
from ..common.trust import (beside, checked_number, cores, engine_path, engine_text, max_workers,
                    read_input)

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
#: opt_type methods: finite differences or not (DETO_3D's update.cpp spells it pertibation)
METHODS = {"gradient_descent": False, "pertibation": True, "perturbation": True}
#: DETO_3D's optimisation loop runs this many design steps (optimize.cpp)
DETO_STEPS = 500
AXES = "xyz"


@dataclass
class Imported:
    """What an import made: the case mapping; the deck lines it did not translate, or only in
    part, (line, text, why); the values the deck does not give, (key, value, why); what each
    translated line became; and every line it read, (line, text). The second and third head
    the case file."""
    data: dict
    untranslated: list
    defaults: list
    translated: dict
    lines: list


@dataclass
class _Deck:
    path: Path
    lines: list = field(default_factory=list)           # (line, text) of every logical line
    lammps: list = field(default_factory=list)          # (line, command) to run
    supports: list = field(default_factory=list)        # (line, group, axes)
    sims: dict = field(default_factory=dict)            # name -> _Simulation
    n_sims: int = 0                                     # simulation lines, translated or not
    objectives: dict = field(default_factory=dict)      # cN -> (simulation, variable, line)
    objective_function: tuple | None = None             # (line, expression)
    opt: dict = field(default_factory=dict)
    methods: list = field(default_factory=list)         # opt_type's per-simulation methods
    constraints: list = field(default_factory=list)     # (line, material, kind, value, radius)
    chimap: Path | None = None
    potfile: Path | None = None
    workers: tuple | None = None                        # (line, subcomm N)
    untranslated: list = field(default_factory=list)    # (line, text, why)
    held: dict = field(default_factory=dict)            # line -> (text, why) unless used
    used: dict = field(default_factory=dict)            # line -> what it became
    defaults: list = field(default_factory=list)        # (key, value, why)
    inputs: set = field(default_factory=set)            # every file read (resolved)
    reading: list = field(default_factory=list)         # the files being read, outermost first

    def skip(self, no, text, why):
        """Line `no` is not translated (or only in part): listed with why."""
        self.untranslated.append((no, text, why))

    def hold(self, no, text, why):
        """Line `no` is listed with why unless the translation uses it."""
        self.held[no] = (text, why)

    def use(self, no, what):
        self.used[no] = f"{self.used[no]}; {what}" if no in self.used else what

    def default(self, key, value, why):
        """A case value the deck does not give: listed with why."""
        self.defaults.append((key, value, why))

    def listed(self):
        """Every line not translated: skipped ones and held ones the translation left."""
        left = [(no, text, why) for no, (text, why) in self.held.items() if no not in self.used]
        return self.untranslated + left


@dataclass
class _Simulation:
    line: str
    index: int                                          # its place among the deck's simulations
    loads: list = field(default_factory=list)           # (line, fix ID, group, force per atom)
    static: list = field(default_factory=list)          # lines of its minimize attributes
    energy: set = field(default_factory=set)            # fix IDs with fix_modify energy yes
    parts: dict = field(default_factory=dict)           # fix ID -> lines of its fix_modify/unfix
    variables: dict = field(default_factory=dict)       # name -> (formula, line)


def case_name(path):
    """The case name of a deck file: NAME for LAMMPS's in.NAME convention, else its stem."""
    name = Path(path).name
    return name[3:] if name.startswith("in.") and len(name) > 3 else Path(path).stem


def _logical_lines(deck, path):
    """(line label, text) of a deck file with comments dropped and continued lines (& or \\)
    joined; the file checked as an input (a regular file, bounded, UTF-8 text)."""
    raw_bytes = read_input(path, deck.path, "(file)", "a DETO input file")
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
    if pending.strip():           # the file ends inside a continued line: LAMMPS would run it
        out.append((f"{Path(path).name}:{start}", pending.strip()))
    deck.lines += out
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
    return checked_number(deck.path, f"{no}: {text}", word, lo, hi, integer)


def _group(deck, no, text, name):
    """A group ID the deck names for loads or supports: a plain LAMMPS word, since it reaches
    LAMMPS's command line (gmask)."""
    if not re.fullmatch(r"[A-Za-z0-9_]{1,64}", name):
        raise CaseError(deck.path, f"{no}: {text}", "a LAMMPS group ID (letters, digits, _)",
                        name)
    return name


def parse_deck(deck, lines):
    """Sort every line of a DETO_3D deck into what it says or why not."""
    for no, text in lines:
        words = text.split()
        cmd, args = words[0], words[1:]
        if cmd == "lammps":
            _lammps_line(deck, no, " ".join(args))
        elif cmd in ("opt_map_chi", "read_potentials"):
            if not args:
                raise CaseError(deck.path, f"{no}: {text}", "a file name")
            setattr(deck, "chimap" if cmd == "opt_map_chi" else "potfile",
                    _file_beside(deck, no, text, args[0]))
            deck.use(no, "design.chi_map" if cmd == "opt_map_chi" else "interaction")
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
            deck.skip(no, text, "DETO_3D's own per-particle sensitivity: the case's are "
                      "computed here")
        elif cmd in ("opt_constraint", "add_constraint"):
            _constraint(deck, no, text, args)
        elif cmd == "subcomm" and args:
            deck.workers = (no, _number(deck, no, text, args[0], 1, max_workers(), True))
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
        deck.use(no, f"geometry: the lines of {words[1]}")
        for sub_no, text in _logical_lines(deck, target):
            _lammps_line(deck, sub_no, text)
        deck.reading.pop()
    elif cmd == "read_data":
        if len(words) < 2:
            raise CaseError(deck.path, key, "read_data FILE [keywords]")
        target = engine_path(_file_beside(deck, no, command, words[1]), deck.path, key)
        deck.lammps.append((no, " ".join(["read_data", str(target)] + words[2:])))
        deck.use(no, "geometry (run in LAMMPS)")
    elif cmd == "variable" and (len(words) < 3 or words[2] not in VARIABLE_STYLES):
        raise CaseError(deck.path, key, f"a variable of style {sorted(VARIABLE_STYLES)} (others "
                        "read files, the environment or run Python)", command)
    elif cmd == "processors" and "file" in words:
        raise CaseError(deck.path, key, "no command that writes files (a deck is data)",
                        "processors ... file")
    elif cmd in GEOMETRY:
        deck.lammps.append((no, command))
        deck.use(no, "geometry (run in LAMMPS)")
    elif cmd == "fix" and len(words) >= 7 and words[3] == "setforce":
        bad = [v for v in words[4:7] if v not in ("0", "0.0", "NULL")]
        if bad:
            deck.skip(no, "lammps " + command, "setforce to a non-zero force")
        else:
            deck.supports.append((no, _group(deck, no, command, words[2]),
                                  [AXES[k] for k, v in enumerate(words[4:7]) if v != "NULL"]))
    elif cmd == "fix" and len(words) >= 4 and words[3] in ("nve", "property/atom"):
        deck.skip(no, "lammps " + command, "time integration / per-atom storage of DETO_3D's "
                  "own runs")
    elif cmd in NOT_NEEDED:
        deck.skip(no, "lammps " + command, NOT_NEEDED[cmd])
    else:
        deck.skip(no, "lammps " + command, "a LAMMPS command outside geometry and supports")


def _opt_type(deck, no, text, args):
    """opt_type MOVE VOL METHOD...: DETO_3D reads two numbers, then one method per simulation."""
    methods = args[2:]
    if len(args) >= 3 and all(_is_number(a) for a in args[:2]) and \
            all(m in METHODS for m in methods):
        deck.opt = {"move_limit": _number(deck, no, text, args[0], 0.0, 1.0),
                    "volume_fraction": _number(deck, no, text, args[1], 0.0, 1.0)}
        deck.methods = [METHODS[m] for m in methods]
        deck.use(no, "optimiser.move_limit, design.volume_fraction, sensitivities")
    else:
        deck.skip(no, text, "only opt_type MOVE VOL METHOD..., each METHOD gradient_descent or "
                  "pertibation (perturbation), is translated (to OC)")


def _simulation(deck, no, text, args):
    """simulation S run|cstgs ... repeat yes|no: every one takes its place in opt_type's list
    of methods, whether translated or not."""
    name, index = (args[0] if args else None), deck.n_sims
    deck.n_sims += 1
    if len(args) < 2 or args[1] != "run":
        deck.skip(no, text, "only 'run' simulations (cstgs searches a load level: not offered)")
        return
    if "repeat" in args and args[args.index("repeat") + 1:args.index("repeat") + 2] == ["yes"]:
        deck.skip(no, text, "repeat tables: the simulation runs once, with the deck's values")
    deck.sims[name] = _Simulation(no, index)


def _attribute(deck, no, text, args):
    """add_attribute S ...: loads, minimize, the loads' energy terms and removal, variables;
    held until the simulation (and, for a variable, an objective reading it) is translated."""
    if len(args) < 2 or args[0] not in deck.sims:
        deck.skip(no, text, "an attribute of a simulation that is not translated")
        return
    sim, words = deck.sims[args[0]], args[1:]
    part_of = f"an attribute of simulation {args[0]}, which is not translated"
    if words[0] == "fix" and len(words) >= 7 and words[3] == "addforce":
        if not all(_is_number(v) for v in words[4:7]):
            deck.skip(no, text, "addforce with variables")
        else:
            sim.loads.append((no, words[1], _group(deck, no, text, words[2]),
                              [_number(deck, no, text, v) for v in words[4:7]]))
            deck.hold(no, text, part_of)
    elif words[0] == "minimize":
        sim.static.append(no)
        deck.hold(no, text, part_of)
    elif (words[0] == "fix_modify" and len(words) >= 2) or (words[0] == "unfix" and
                                                             len(words) == 2):
        if words[0] == "fix_modify" and words[2:4] == ["energy", "yes"]:
            sim.energy.add(words[1])
        sim.parts.setdefault(words[1], []).append(no)
        deck.hold(no, text, "belongs to a load that is not translated")
    elif words[0] == "variable" and len(words) >= 4 and words[2] == "equal":
        sim.variables[words[1]] = (" ".join(words[3:]), no)
        deck.hold(no, text, "a variable no translated objective reads")
    elif words[0] == "python":
        deck.skip(no, text, "DETO_3D's own sensitivity script: not run (the case's "
                  "sensitivities are computed here)")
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


def _objective(sim, formula, dim, index):
    """(case keys, scale, note) of an objective variable's formula, or (None, why, None).
    scale: what J's weight is multiplied by (a sum of n positions is n times their mean)."""
    f = formula.replace(" ", "")
    if f in ("ebond", "c_ebond"):
        return {"objective": "compliance"}, 1, None
    if f == "pe":
        loads = {fix for _, fix, _, _ in sim.loads}
        if loads <= sim.energy:
            return ({"objective": "expression", "expression": "strain - work"}, 1,
                    "pe = U - F.x: the constant -F.x0 of the start positions is left out of J")
        if not loads & sim.energy:
            return {"objective": "expression", "expression": "strain"}, 1, None
        return None, "pe with the energy of some loads only (fix_modify energy yes)", None
    found = _position_sum(f)
    if found is None:
        return None, (f"{formula}: not ebond, pe or a sum of one coordinate of atoms "
                      "([-](y[i]+y[j]+...))"), None
    sign, axis, ids = found
    missing = [i for i in ids if i not in index]
    if missing or AXES.index(axis) >= dim:
        return None, (f"no atom with id {missing[:5]}" if missing else
                      f"{axis}: not an axis of a {dim}D model"), None
    direction = [1.0 if a == axis else 0.0 for a in AXES[:dim]]
    keys = {"objective": "displacement", "maximise": sign < 0,
            "output": {"select": {"ids": [index[i] for i in ids]}, "direction": direction}}
    return keys, len(ids), ("a sum of positions: the constant sum of their start positions is "
                            "left out of J")


def _position_sum(f):
    """(sign, axis, atom ids) of [-](a[i]+a[j]+...) or [-]a[i], a one of x y z, or None."""
    sign = -1 if f.startswith("-") else 1
    f = f[1:] if sign < 0 else f
    if f.startswith("(") and f.endswith(")"):
        f = f[1:-1]
    elif sign < 0 and "+" in f:
        return None                       # -a+b: not one sign over every term
    terms = [re.fullmatch(r"([xyz])\[(\d+)\]", t) for t in f.split("+")]
    if not all(terms) or len({t.group(1) for t in terms}) != 1:
        return None
    ids = [int(t.group(2)) for t in terms]
    return (sign, terms[0].group(1), ids) if len(set(ids)) == len(ids) else None


def _negated(keys):
    """The keys of -C: a minimised objective maximised and back (compliance has no maximise:
    it becomes the expression `compliance`, maximised)."""
    if keys["objective"] == "compliance":
        return {"objective": "expression", "expression": "compliance", "maximise": True}
    return {**keys, "maximise": not keys.get("maximise", False)}


def _weights(deck, translated):
    """{cN: coefficient in J} of the translated objectives, from objective_function (a sum of
    [a*]v_cN terms); terms and objectives left out are listed."""
    if deck.objective_function is None:
        deck.default("simulations[*].weight", 1.0, "no objective_function line: each translated "
                     "objective enters J once")
        return {c: 1.0 for c in translated}
    no, expr = deck.objective_function
    text = "objective_function " + expr
    term = r"([+-]?)\s*(?:([0-9.eE+-]+)\s*\*\s*)?v_(\w+)"
    terms = re.findall(term, expr)
    if not terms or re.sub(term, "", expr).strip():
        deck.skip(no, text, "not a weighted sum of v_cN terms")
        deck.default("simulations[*].weight", 1.0, f"objective_function {expr} is not "
                     "translated: each translated objective enters J once")
        return {c: 1.0 for c in translated}
    out = {}
    for sign, coef, name in terms:
        if name not in deck.objectives:
            deck.skip(no, text, f"v_{name} is no add_objective")
        elif name not in translated:
            deck.skip(no, text, f"v_{name} is left out of J: objective {name} is not translated")
        else:
            a = (-1.0 if sign == "-" else 1.0) * _number(deck, no, text, coef or 1.0)
            out[name] = out.get(name, 0.0) + a
    if out:
        deck.use(no, "simulations' weights")
    return out


def import_deck(path, out, run_script):
    """Write the case of deck `path` to `out` (YAML, with its particle file and chi map beside
    it; a DETO_2D deck: deto2d_deck.py) and return what the import made (Imported).
    run_script(commands, groups) builds a DETO_3D deck's geometry (LAMMPS's,
    engines/lammps/script.py)."""
    path, out = Path(path), Path(out)
    deck = _Deck(path)
    lines = _logical_lines(deck, path)
    if is_deto2d(lines):
        data, untranslated, defaults, used = deto2d_case(path, lines, case_name(path), out.stem)
        imported = Imported(data, _in_deck_order(untranslated, lines), defaults, used, lines)
        _write(path, out, imported, [], "a DETO_2D deck", deck.inputs)
        return imported
    parse_deck(deck, lines)
    data, written = _case(deck, path, out, run_script)
    imported = Imported(data, _in_deck_order(deck.listed(), deck.lines), deck.defaults,
                        deck.used, deck.lines)
    _write(path, out, imported, written, "a DETO_3D deck", deck.inputs)
    return imported


def _in_deck_order(listed, lines):
    """Listed lines in the order the deck has them, each with its own text (entries that are
    no deck line, e.g. a potential file's, last)."""
    order = {no: (k, text) for k, (no, text) in enumerate(lines)}
    found = sorted(listed, key=lambda e: order.get(e[0], (len(order),))[0])
    return [(no, order[no][1] if no in order else text, why) for no, text, why in found]


def _case(deck, path, out, run_script):
    """The case mapping of a parsed DETO_3D deck and the files to write beside it
    [(path, writer)]; the geometry built by run_script."""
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
                    {g for s in deck.sims.values() for _, _, g, _ in s.loads})
    x, types, masks, dim, ids = run_script(deck.lammps, groups)
    nn = float(np.min(cKDTree(x).query(x, k=2)[0][:, 1]))
    data = {"name": case_name(path), "engine": "lammps",
            "geometry": {"lattice": "file", "file": f"{stem}_particles.csv",
                         "diameter": float(f"{nn:.10g}")}}
    law, interaction = None, {"potential": "harmonic", "k0": 1.0}
    if pot is None:
        deck.default("interaction.k0", 1.0, "no read_potentials line")
    else:
        deck.untranslated += [(f"{deck.potfile.name}:{no}", t, why) for no, t, why in pot.unread]
        try:
            law = match_law(pot, type_of)
            interaction["k0"] = max(law.k0.values())
            deck.untranslated += [(deck.potfile.name, "read_potentials", n) for n in law.notes]
        except ValueError as e:          # run as given: a table, finite differences
            deck.skip(deck.potfile.name, "read_potentials", f"{e}: run as given "
                      "(interaction.table, finite-difference sensitivities)")
            if not pot.bond_coeffs:
                raise CaseError(deck.path, "read_potentials", "a potential file with bond_coeff "
                                f"lines (bonded particles): {e}", deck.potfile.name) from None
            interaction["table"] = f"{stem}_potfile.dat"
            interaction["k0"] = 2.0 * max(k for k, _ in pot.bond_coeffs.values())
        if pot.cutoff:
            interaction["bond_cutoff"] = round(pot.cutoff[1] / nn, 6)
    data["interaction"] = interaction
    data["design"] = _design(deck, maps, type_of, types, law, stem)
    data["filter"] = {"radius": 0.0}
    deck.default("filter.radius", 0.0, "a DETO_3D deck names no filter; its latest "
                 "gradient_descent smooths sensitivities over bonded neighbours, r_min 1.5 bond "
                 "lengths: 1.5 x geometry.diameter follows that")
    data["supports"] = _supports(deck, masks, dim)
    index = {int(i): k + 1 for k, i in enumerate(ids)}
    data["simulations"] = _simulations(deck, masks, dim, "table" in interaction, index)
    data["optimiser"] = _optimiser(deck, data["design"])
    data["output"] = {"directory": f"runs/{stem}", "dump_every": 10}
    deck.default("output", data["output"], "the deck's dumps are DETO_3D's own outputs")
    written = [(out.parent / f"{stem}_particles.csv",
                lambda p: np.savetxt(p, x, delimiter=",", fmt="%.12g",
                                     header=",".join(AXES[:dim]), comments="")),
               (out.parent / f"{stem}_chimap.dat", lambda p: write_materials(p, maps))]
    if "table" in interaction:
        written.append((out.parent / interaction["table"],
                        lambda p: shutil.copy(deck.potfile, p)))
    return data, written


def _write(path, out, imported, written, kind, inputs):
    """Write the case (and the files beside it) unless deto would refuse it or it would
    overwrite a file the deck reads; its header lists what was not translated and the values
    the deck does not give."""
    clash = next((w for w in [out] + [p for p, _ in written] if w.resolve() in inputs), None)
    if clash is not None:
        raise DetoError(f"{path}: the case would overwrite {clash}, which the deck reads: "
                        "name another case file with -o")
    out.parent.mkdir(parents=True, exist_ok=True)
    for p, write in written:
        write(p)
    try:                                # a case deto would refuse is not written
        parse_case(copy.deepcopy(imported.data), out)
    except CaseError as e:
        for p, _ in written:
            p.unlink(missing_ok=True)
        raise DetoError(f"{path}: the deck makes a case deto refuses ({e}); check its "
                        "opt_type, opt_constraint and addforce lines") from None
    header = [f"# imported from {path.name} ({kind}) by deto import-deto"]
    header += [f"# not translated: {no}: {t}  ({why})" for no, t, why in imported.untranslated]
    header += [f"# default: {key}: {flow(v)}  ({why})" for key, v, why in imported.defaults]
    out.write_text("\n".join(header) + "\n" + yaml.safe_dump(imported.data, sort_keys=False,
                                                             default_flow_style=None, width=100))


def flow(value):
    """A value on one line, as the case file writes it."""
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).strip().removesuffix(
        "\n...").strip()


def _ids(mask):
    return (np.flatnonzero(mask) + 1).tolist()


def _supports(deck, masks, dim):
    """supports of the setforce lines: the axes of the model's dimension each holds."""
    out = []
    for no, g, axes in deck.supports:
        held = [a for a in axes if AXES.index(a) < dim]
        if held:
            out.append({"select": {"ids": _ids(masks[g])}, "fix": held})
            deck.use(no, "supports")
        else:
            deck.skip(no, f"setforce on {g}", f"holds no axis of a {dim}D model")
    return out


def _design(deck, maps, type_of, types, law, stem):
    in_map = np.array([t in type_of for t in types])
    levels = np.concatenate([m.levels for m in maps.values()])
    lowest = float(levels.min())
    design = {"volume_fraction": deck.opt.get("volume_fraction", 0.5),
              "penalty": round(law.penalty, 6) if law else 2.0,
              "chi_min": lowest if lowest > 0 else 1e-3,
              "chi_map": {"file": f"{stem}_chimap.dat"}}
    if law is None:
        deck.default("design.penalty", 2.0, "no potential law read: the thesis's p")
    if lowest <= 0:
        deck.default("design.chi_min", 1e-3, "the chi map's lowest level is 0: a particle "
                     "needs a stiffness above 0 here (DETO_3D's potential files floor it too)")
    start = {type_of[t][1] for t in set(types[in_map])}
    if len(start) == 1:
        design["initial"] = max(start.pop(), design["chi_min"])
    design["fixed"] = [_fixed(deck, types, t, law, design["chi_min"])
                       for t in sorted(set(types[~in_map]))]
    limits = {m: (v, r) for _, m, kind, v, r in deck.constraints if kind == "local_avgchi"}
    fractions = {m: v for _, m, kind, v, _ in deck.constraints if kind == "avgchi"}
    for no, m, kind, *_ in deck.constraints:
        if m not in maps:
            deck.skip(no, f"constraint on {m}", f"no material {m} in the chi map {sorted(maps)}")
        elif kind == "local_avgchi" and len(maps) == 1:
            deck.skip(no, f"local_avgchi on {m}", "local limits need design.materials (two or "
                      "more); not applied")
        else:
            deck.use(no, f"design: material {m}")
    if len(maps) == 1:
        _one_material(deck, design, next(iter(maps)), fractions, len(start) > 1)
        return design
    if "volume_fraction" not in deck.opt:
        deck.default("design.volume_fraction", 0.5, "no opt_type volume fraction: for the "
                     "materials without an avgchi constraint")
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


def _one_material(deck, design, name, fractions, several_starts):
    """The volume fraction and start of a one-material design, and what the deck leaves out."""
    if name in fractions:
        design["volume_fraction"] = fractions[name]
    elif "volume_fraction" not in deck.opt:
        deck.default("design.volume_fraction", 0.5, "no opt_type volume fraction and no avgchi "
                     "constraint")
    if several_starts:
        deck.default("design.initial", design["volume_fraction"], "the design particles start "
                     "at several chi map levels: the case starts them at the volume fraction")


def _fixed(deck, types, t, law, chi_min):
    """design.fixed entry of the non-design particles of type t."""
    chi = law.fixed_chi.get(int(t)) if law else None
    if chi is None:
        deck.default(f"design.fixed[type {int(t)}].chi", 1.0, "type not in the chi map and no "
                     "bond of it to solid in the potential file")
    return {"select": {"ids": _ids(types == t)}, "chi": max(1.0 if chi is None else chi,
                                                              chi_min), "type": int(t)}


def _simulations(deck, masks, dim, table, index):
    """One case simulation per translated objective of each static simulation with loads,
    weighted as objective_function says; a simulation none of whose objectives translates is
    left out and listed, never given a stand-in objective."""
    runnable = {name: s for name, s in deck.sims.items() if _runnable(deck, name, s)}
    translated = {}
    for c, (name, var, no) in deck.objectives.items():
        text = f"add_objective {name} {c} {var}"
        if name not in runnable:
            deck.skip(no, text, f"simulation {name} is not translated")
            continue
        s = runnable[name]
        formula, var_no = s.variables.get(var, (var, None))
        keys, scale, note = _objective(s, formula, dim, index)
        if keys is None:
            deck.skip(no, text, scale)
            continue
        translated[c] = (keys, scale)
        deck.use(no, f"simulations: {keys['objective']}")
        if var_no is not None:
            deck.use(var_no, f"objective {c}")
        if note:
            deck.skip(var_no or no, f"{var} equal {formula}", note)
    weights = _weights(deck, translated)
    out = []
    for name, s in runnable.items():
        mine = [c for c, (sim, _, _) in deck.objectives.items() if sim == name and c in translated]
        if not mine:
            deck.skip(s.line, f"simulation {name}", "none of its objectives is translated "
                      "(listed at its add_objective lines): it is left out")
            continue
        _use_parts(deck, name, s)
        loads = [{"select": {"ids": _ids(masks[g])},
                  "force": [round(f * int(masks[g].sum()), 12) for f in vec[:dim]]}
                 for _, _, g, vec in s.loads]
        for c in mine:
            out.append(_one_simulation(deck, name if len(mine) == 1 else f"{name}_{c}", s,
                                       loads, translated[c], weights.get(c), table))
            if c not in weights:
                deck.default(f"simulations[{out[-1]['name']}].weight", 0.0,
                             f"v_{c} is not in objective_function")
    if not out:
        raise DetoError(f"{deck.path}: no simulation could be translated (a 'run' simulation "
                        "with an addforce load, a minimize attribute and an objective of ebond, "
                        "pe or atom positions)")
    return out


def _runnable(deck, name, s):
    """Whether simulation `name` is static with loads; if not, listed with why."""
    if not s.static:
        deck.skip(s.line, f"simulation {name}", "no minimize attribute: dynamic DETO runs are "
                  "not translated")
    elif not s.loads:
        deck.skip(s.line, f"simulation {name}", "no addforce load")
    return bool(s.static and s.loads)


def _use_parts(deck, name, s):
    """The lines that make simulation `name`'s loads and static solve: translated."""
    deck.use(s.line, f"simulations: {name}")
    for no in s.static:
        deck.use(no, f"simulations: {name} is static")
    for no, fix, _, _ in s.loads:
        deck.use(no, f"simulations: a load of {name}")
        for part in s.parts.get(fix, []):
            deck.use(part, f"simulations: the load {fix} of {name}")


def _one_simulation(deck, name, s, loads, objective, weight, table):
    """The case simulation of one objective: its keys, weight (J's coefficient times the
    objective's scale; a negative coefficient maximises what was minimised) and sensitivity."""
    keys, scale = objective
    weight = 0.0 if weight is None else weight
    if weight < 0:
        keys, weight = _negated(keys), -weight
    sim = {"name": name, "loads": loads, **{k: v for k, v in keys.items()
                                            if k != "maximise" or v}}
    sim["weight"] = round(weight * scale, 12)
    if _finite_difference(deck, s, name) or table or keys["objective"] == "expression":
        sim["sensitivity"] = "finite_difference"
    return sim


def _finite_difference(deck, s, name):
    """Whether opt_type gives simulation s (the deck's s.index-th) finite differences."""
    if s.index < len(deck.methods):
        return deck.methods[s.index]
    if deck.methods:
        deck.default(f"simulations[{name}].sensitivity", "direct", f"opt_type names "
                     f"{len(deck.methods)} method(s) and {name} is simulation {s.index + 1} "
                     "(DETO_3D gives it no sensitivity of its own)")
    return False


def _optimiser(deck, design):
    local = any("local" in m for m in design.get("materials", []))
    opt = {"method": "mma" if local else "oc",
           "move_limit": deck.opt.get("move_limit", 0.2), "max_iterations": DETO_STEPS}
    if not deck.opt:
        deck.default("optimiser.move_limit", 0.2, "no opt_type move limit")
    deck.default("optimiser.max_iterations", DETO_STEPS, "DETO_3D's fixed number of design "
                 "steps; the case also stops at optimiser.stop (change <= tolerance)")
    if deck.workers is not None:
        no, asked = deck.workers
        opt["workers"] = min(asked, cores())
        deck.use(no, "optimiser.workers")
        if asked > opt["workers"]:
            deck.default("optimiser.workers", opt["workers"], f"subcomm {asked} asks for "
                         f"{asked} processes and this machine has {opt['workers']} cores")
        if opt["workers"] == 1:
            del opt["workers"]
    return opt
