"""DETO_2D decks (the thesis's own 2D code, DETO_2D/DETO2D_C++, e.g. its test_cases/beam.dat)
as case keys, for `deto import-deto`:

    geometry NELX NELY D MASS      geometry hex2d: DETO_2D's rows (odd rows one particle short)
                                   in its order, so its particle I (0-based) is case id I + 1;
                                   the lattice sits D/2 further along x. MASS: static solves
                                   use none
    init_chi uniform V             design.initial
    target_f F                     design.volume_fraction
    ppow P / chi_min C             design.penalty / design.chi_min (DETO_2D's defaults 2, 0)
    interaction lin K              harmonic, k0 K (the bond force K chi_i^p chi_j^p s)
    interaction tanh|e-x|e+x K A   weak | weak-t | weak-c, k0 K, a A (the same force laws)
    filtering on RMIN BETA | off   filter.radius RMIN (DETO_2D weighs by chi^BETA, the case's
                                   filter by chi: BETA other than 1 is listed)
    move M / tol_chi T             optimiser.move_limit / optimiser.tolerance (DETO_2D stops at
                                   a largest chi change <= T: the change rule)
    fix x|y I                      supports
    setforce x|y I F               a force on particle I (DETO_2D cancels one on a held axis)
    setdisp x|y I U RATE           an imposed displacement (RATE: DETO_2D's ramp towards it)
    quickmin ..., add_thermo ...   DETO_2D's own relaxation and outputs: listed

DETO_2D's sensitivity is -dU/dchi: under forces the case minimises compliance, under imposed
displacements alone it maximises the strain energy. A deck is refused (exit status 2, naming
the file and what is missing) without geometry, init_chi, target_f, interaction or a load,
with a keyword DETO_2D does not know, or with its sinh law, which has no counterpart here.
"""
from ..common.errors import CaseError
from ..common.trust import checked_number

#: keywords of DETO_2D's read_input (main.cpp) and of DETO_3D's input decks
DETO2D = {"geometry", "init_chi", "tol_chi", "move", "filtering", "ppow", "interaction",
          "quickmin", "setforce", "fix", "setdisp", "chi_min", "target_f", "add_thermo"}
DETO3D = {"lammps", "opt_type", "opt_map_chi", "read_potentials", "simulation", "add_attribute",
          "add_objective", "objective_function", "subcomm", "opt_constraint", "add_constraint"}
#: DETO_2D's interaction types and the case's potentials with the same force law
LAWS = {"lin": "harmonic", "tanh": "weak", "e-x": "weak-t", "e+x": "weak-c"}
REQUIRED = ("geometry", "init_chi", "target_f", "interaction")
#: DETO_2D stops only at its chi tolerance; the case also stops after this many iterations
MAX_ITERATIONS = 500
AXES = "xy"


def is_deto2d(lines):
    """Whether a deck's commands are DETO_2D's: some of its keywords and none of DETO_3D's."""
    commands = {text.split()[0] for _, text in lines}
    return bool(commands & DETO2D) and not commands & DETO3D


class _Deck2:
    """A DETO_2D deck read line by line: its settings and boundary lines, and what each line
    became or why not."""

    def __init__(self, path):
        self.path, self.settings, self.boundary = path, {}, []
        self.untranslated, self.defaults, self.used = [], [], {}

    def number(self, no, text, word, lo=None, hi=None, integer=False):
        return checked_number(self.path, f"{no}: {text}", word, lo, hi, integer)

    def args(self, no, text, words, counts, usage):
        """The words after the keyword, refused unless there are as many as DETO_2D reads."""
        if len(words) - 1 not in counts:
            raise CaseError(self.path, f"{no}: {text}", f"'{usage}' (DETO_2D's syntax)")
        return words[1:]

    def setting(self, no, text, key, value):
        """A keyword DETO_2D keeps one value of: a later line replaces an earlier one."""
        if key in self.settings:
            earlier, earlier_text, _ = self.settings[key]
            self.untranslated.append((earlier, earlier_text, f"replaced by line {no}"))
            self.used.pop(earlier, None)
        self.settings[key] = (no, text, value)
        self.used[no] = key

    def value(self, key, case_key, default, why):
        """The deck's value of `key`, or `default` (listed as case_key's, with why)."""
        if key in self.settings:
            return self.settings[key][2]
        self.defaults.append((case_key, default, why))
        return default


def deto2d_case(path, lines, name, stem):
    """(case mapping, untranslated lines, defaults, translated lines) of a DETO_2D deck."""
    deck = _Deck2(path)
    for no, text in lines:
        _line(deck, no, text)
    missing = [k for k in REQUIRED if k not in deck.settings]
    if not any(kind != "fix" for _, kind, *_ in deck.boundary):
        missing.append("setforce or setdisp load")
    if missing:
        raise CaseError(path, "(deck)", "a DETO_2D deck with geometry, init_chi, target_f, "
                        "interaction and a load", f"no {', '.join(missing)}")
    nelx, nely, diameter = deck.settings["geometry"][2]
    _check_particles(deck, nelx * nely - nely // 2)
    data = {"name": name, "engine": "reference",
            "geometry": {"lattice": "hex2d", "nelx": nelx, "nely": nely, "diameter": diameter},
            "interaction": deck.settings["interaction"][2],
            "design": _design(deck),
            "filter": {"radius": deck.value("filtering", "filter.radius", 0.0,
                                            "DETO_2D's default: off")},
            "supports": _supports(deck),
            "simulations": [_simulation(deck)],
            "optimiser": _optimiser(deck),
            "output": {"directory": f"runs/{stem}", "dump_every": 10}}
    _hold_drift(deck, data["supports"], data["simulations"][0]["loads"])
    deck.defaults += [("engine", "reference", "DETO_2D solves with its own code: any engine "
                       "runs the case"),
                      ("output", data["output"], "DETO_2D's dump and thermo files are its own")]
    return data, deck.untranslated, deck.defaults, deck.used


def _line(deck, no, text):
    words = text.split()
    key = words[0]
    if key not in DETO2D:
        raise CaseError(deck.path, f"{no}: {text}", f"a DETO_2D keyword {sorted(DETO2D)} "
                        "(DETO_2D itself stops at any other)", key)
    if key in READERS:
        READERS[key](deck, no, text, words)
    elif key in ("tol_chi", "move", "ppow", "chi_min", "target_f"):
        lo, hi = {"ppow": (1.0, None), "tol_chi": (0.0, None)}.get(key, (0.0, 1.0))
        value = deck.args(no, text, words, (1,), f"{key} VALUE")[0]
        deck.setting(no, text, key, deck.number(no, text, value, lo, hi))
    elif key in ("fix", "setforce", "setdisp"):
        _boundary(deck, no, text, words)
    elif key == "quickmin":
        deck.untranslated.append((no, text, "DETO_2D's own damped relaxation: the engine "
                                  "solves each design to equilibrium"))
    else:
        deck.untranslated.append((no, text, "output (the run writes its own history)"))


def _geometry(deck, no, text, words):
    nelx, nely, diameter, mass = deck.args(no, text, words, (4,), "geometry NELX NELY D MASS")
    deck.setting(no, text, "geometry", (deck.number(no, text, nelx, 2, None, True),
                                        deck.number(no, text, nely, 1, None, True),
                                        deck.number(no, text, diameter, 0.0)))
    deck.number(no, text, mass, 0.0)
    deck.untranslated.append((no, text, f"the mass {mass}: a static solve uses none"))


def _init_chi(deck, no, text, words):
    args = deck.args(no, text, words, (2, 3), "init_chi uniform VALUE | init_chi file FILE STEP")
    if args[0] == "uniform" and len(args) == 2:
        deck.setting(no, text, "init_chi", deck.number(no, text, args[1], 0.0, 1.0))
    elif args[0] == "file" and len(args) == 3:
        deck.setting(no, text, "init_chi", None)
        deck.untranslated.append((no, text, "a start design from a DETO_2D dump is not read: "
                                  "the case starts at the volume fraction"))
    else:
        raise CaseError(deck.path, f"{no}: {text}", "init_chi uniform VALUE or init_chi file "
                        "FILE STEP", " ".join(args))


def _interaction(deck, no, text, words):
    law = words[1] if len(words) > 1 else None
    if law == "sinh":
        raise CaseError(deck.path, f"{no}: {text}", "a DETO_2D interaction this import maps "
                        "(lin, tanh, e-x, e+x): its sinh law has no counterpart here", law)
    if law not in LAWS:
        raise CaseError(deck.path, f"{no}: {text}", f"a DETO_2D interaction {sorted(LAWS)}",
                        law)
    args = deck.args(no, text, words, (2,) if law == "lin" else (3,),
                     "interaction lin K" if law == "lin" else f"interaction {law} K A")
    value = {"potential": LAWS[law], "k0": deck.number(no, text, args[1], 0.0)}
    if law != "lin":
        value["a"] = deck.number(no, text, args[2], 0.0)
    deck.setting(no, text, "interaction", value)


def _filtering(deck, no, text, words):
    args = deck.args(no, text, words, (1, 3), "filtering on RMIN BETA | filtering off")
    if args[0] == "off" and len(args) == 1:
        deck.setting(no, text, "filtering", 0.0)
    elif args[0] == "on" and len(args) == 3:
        deck.setting(no, text, "filtering", deck.number(no, text, args[1], 0.0))
        if deck.number(no, text, args[2]) != 1:
            deck.untranslated.append((no, text, f"BETA {args[2]}: DETO_2D weighs the filtered "
                                      f"sensitivities by chi^{args[2]}, the case's filter by chi "
                                      "(Eq. 3.10)"))
    else:
        raise CaseError(deck.path, f"{no}: {text}", "filtering on RMIN BETA or filtering off",
                        " ".join(args))


READERS = {"geometry": _geometry, "init_chi": _init_chi, "interaction": _interaction,
           "filtering": _filtering}
USAGE = {"fix": "fix x|y I", "setforce": "setforce x|y I F", "setdisp": "setdisp x|y I U RATE"}


def _boundary(deck, no, text, words):
    """fix x|y I, setforce x|y I F, setdisp x|y I U RATE: kept as (line, keyword, axis,
    particle, value)."""
    key = words[0]
    args = deck.args(no, text, words, (len(USAGE[key].split()) - 1,), USAGE[key])
    if args[0] not in AXES:
        raise CaseError(deck.path, f"{no}: {text}", USAGE[key], args[0])
    particle = deck.number(no, text, args[1], 0, None, True)
    value = None if key == "fix" else deck.number(no, text, args[2])
    if key == "setdisp":
        deck.number(no, text, args[3])
        deck.untranslated.append((no, text, f"RATE {args[3]}: the step DETO_2D's relaxation "
                                  "ramps the displacement by (a static solve imposes it)"))
    deck.boundary.append((no, key, args[0], particle, value))
    deck.used[no] = "supports" if key == "fix" else "simulations[0].loads"


def _check_particles(deck, n):
    """Every particle a line names is one of the geometry's n (0-based, as DETO_2D counts)."""
    for no, _, _, particle, _ in deck.boundary:
        if particle >= n:
            raise CaseError(deck.path, f"{no}: particle {particle}", "a particle of the "
                            f"geometry, 0 .. {n - 1}", particle)


def _per_particle(deck, key):
    """{particle: {axis: (value, line)}} of one boundary keyword, a later line on the same
    particle and axis replacing an earlier one (as DETO_2D's arrays do)."""
    out = {}
    for no, kind, axis, particle, value in deck.boundary:
        if kind == key:
            earlier = out.setdefault(particle, {}).get(axis)
            if earlier is not None and key != "fix":
                deck.untranslated.append((earlier[1], f"{key} {axis} {particle}",
                                          f"replaced by line {no}"))
            out[particle][axis] = (value, no)
    return out


def _design(deck):
    design = {"volume_fraction": deck.settings["target_f"][2],
              "penalty": deck.value("ppow", "design.penalty", 2.0,
                                    "DETO_2D's default penalisation power")}
    chi_min = deck.value("chi_min", "design.chi_min", 0.0, "DETO_2D's default")
    if chi_min <= 0:
        deck.defaults.append(("design.chi_min", 1e-3, f"chi_min {chi_min}: a particle needs a "
                              "stiffness above 0 here"))
        chi_min = 1e-3
    design["chi_min"] = chi_min
    start = deck.settings["init_chi"][2]
    if start is not None:
        design["initial"] = max(start, chi_min)
    return design


def _supports(deck):
    """One supports entry per set of held axes, its particles in DETO_2D's order."""
    groups = {}
    for particle, axes in sorted(_per_particle(deck, "fix").items()):
        groups.setdefault(tuple(sorted(axes)), []).append(particle + 1)
    return [{"select": {"ids": ids}, "fix": list(axes)} for axes, ids in groups.items()]


def _hold_drift(deck, supports, loads):
    """An axis no support or imposed displacement holds, with loads that sum to 0 along it
    (DETO_2D's beam on rollers), leaves the body free to drift: DETO_2D's damped dynamics
    stand still regardless, a static solve finds no unique answer. Holding that axis at one
    supported particle removes only the drift (the reactions along it are 0)."""
    for k, axis in enumerate(AXES):
        held = any(axis in s["fix"] for s in supports) or \
            any(ld.get("displacement", [None] * 2)[k] is not None for ld in loads)
        net = sum(ld.get("force", [0.0] * 2)[k] for ld in loads)
        if held or net != 0:
            continue
        particle = supports[0]["select"]["ids"][0] if supports else 1
        supports.append({"select": {"ids": [particle]}, "fix": [axis]})
        deck.defaults.append((f"supports[{len(supports) - 1}]", supports[-1],
                              f"nothing holds {axis} and the loads sum to 0 along it: particle "
                              f"{particle} holds {axis} against drift alone (reaction 0)"))


def _simulation(deck):
    """The one static simulation, a load per particle: compliance under forces, the strain
    energy maximised under imposed displacements alone."""
    held, loads = _per_particle(deck, "fix"), []
    for particle, axes in sorted(_per_particle(deck, "setforce").items()):
        for axis in [a for a in axes if a in held.get(particle, {})]:
            value, no = axes.pop(axis)
            deck.untranslated.append((no, f"setforce {axis} {particle} {value}", "a force on a "
                                      "held axis: DETO_2D's support cancels it"))
            deck.used.pop(no, None)
        if axes:
            loads.append({"select": {"ids": [particle + 1]},
                          "force": [axes[a][0] if a in axes else 0.0 for a in AXES]})
    forces = bool(loads)
    for particle, axes in sorted(_per_particle(deck, "setdisp").items()):
        loads.append({"select": {"ids": [particle + 1]},
                      "displacement": [axes[a][0] if a in axes else None for a in AXES]})
    return {"name": "load", "type": "static", "loads": loads,
            "objective": "compliance" if forces else "strain_energy"}


def _optimiser(deck):
    deck.defaults.append(("optimiser.max_iterations", MAX_ITERATIONS, "DETO_2D stops only at "
                          "its tolerance; the case also stops after this many iterations"))
    return {"method": "oc",
            "move_limit": deck.value("move", "optimiser.move_limit", 0.2,
                                     "DETO_2D's default move limit"),
            "tolerance": deck.value("tol_chi", "optimiser.tolerance", 4e-3,
                                    "no tol_chi line: the case's default"),
            "stop": ["change"], "max_iterations": MAX_ITERATIONS}
