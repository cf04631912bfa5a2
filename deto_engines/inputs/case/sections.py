"""The sections of a case file read into the frozen types of types.py, each key by its
declaration in schema.py; what ties keys within one section together (a dynamic simulation's
timestep, a lattice's sizes) is here, what ties sections together is in rules.py."""
from pathlib import Path

from ...common.trust import engine_text, folder_name, max_workers, output_folder
from ...physics.potentials import POTENTIALS
from .schema import (BED, CONSTRAINT, CONTACT, CONTINUATION, DESIGN, FILTER, FIXED, GEOMETRY,
                     GRANULAR, INTERACTION, LOAD, LOAD_KINDS, LOCAL, MATERIAL, MAX_PARTICLES,
                     OPTIMISER, OUTPUT, OUTPUT_PORT, PROJECTION, QUANTITY, QUANTITY_DIMENSIONS,
                     SIMULATION, START_FILE, STOP_RULES, SUPPORT)
from .types import (AXES, LINEAR_BELOW, LINEAR_OBJECTIVES, ChiMapSpec, Constraint, Design,
                    Geometry, Granular, Interaction, Load, Material, Optimiser, Output, Schedule,
                    Simulation)


def _given(value, empty):
    """An optional section's value: null (or absent) stands for `empty`."""
    return empty if value is None else value


def _list(r, value, key, what):
    """A list section's entries (absent or null: none)."""
    value = _given(value, [])
    if not isinstance(value, list):
        r.fail(key, what, value)
    return value


def engine_section(r, data):
    """engine: a name, or {name, options}."""
    engine = data.get("engine", "reference")
    engine_options = {}
    if isinstance(engine, dict):
        r.mapping(engine, "engine", ("name", "options"), required=("name",))
        engine_options = _given(engine.get("options"), {})
        if not isinstance(engine_options, dict):
            r.fail("engine.options", "a mapping", engine_options)
        engine = engine["name"]
    if not isinstance(engine, str):
        r.fail("engine", "an engine name or {name: ..., options: {...}}", engine)
    return engine, engine_options


def geometry_section(r, data, base):
    """geometry: a lattice or a particle file, cut-outs; (geometry, dim or None)."""
    g = r.section(data["geometry"], "geometry", GEOMETRY)
    lattice, diameter = (r.read(g, GEOMETRY, k, "geometry") for k in ("lattice", "diameter"))
    dim = {"hex2d": 2, "hcp3d": 3}.get(lattice)
    values = {}
    if dim is not None:
        sizes = ("nelx", "nely", "nelz")[:dim]
        values = {k: r.read(g, GEOMETRY, k, "geometry", required=True) for k in sizes}
        r.unused(g, GEOMETRY, ("nelz",)[: 3 - dim], "geometry", "a hex2d lattice is 2D")
        r.unused(g, GEOMETRY, ("file",), "geometry", f"lattice {lattice} is generated, not read")
        size = values["nelx"] * values["nely"] * values.get("nelz", 1)
        if size > MAX_PARTICLES:
            r.fail("geometry", f"a lattice of at most {MAX_PARTICLES:,} particles (nelx x nely"
                   f"{' x nelz' if lattice == 'hcp3d' else ''})", f"{size:,}")
    else:
        r.unused(g, GEOMETRY, ("nelx", "nely", "nelz"), "geometry", "the particles come from geometry.file")
        values["file"] = r.file(g.get("file"), "geometry.file", base,
                                "an existing particle file (CSV x,y[,z][,diameter])")
    remove = _list(r, g.get("remove"), "geometry.remove", "a list of selections")
    values["remove"] = tuple(r.selection(s, f"geometry.remove[{i}]", dim)
                             for i, s in enumerate(remove))
    return Geometry(lattice, diameter, **values), dim


def interaction_section(r, data, base):
    """interaction: the bond law, k0, cutoff, density, breakage, contacts, a potential table."""
    it = r.section(data["interaction"], "interaction", INTERACTION)
    values = r.read_all(it, INTERACTION, "interaction", ("potential", "k0", "bond_cutoff",
                                                          "max_strain", "density",
                                                          "break_strain"))
    pot = values["potential"]
    if POTENTIALS[pot].needs_a:
        values["a"] = r.read(it, INTERACTION, "a", "interaction", required=True)
        values["linear_below"] = r.read(it, INTERACTION, "linear_below", "interaction",
                                        default=LINEAR_BELOW)
    else:
        r.unused(it, INTERACTION, ("a",), "interaction", f"the {pot} potential has no parameter a")
        r.unused(it, INTERACTION, ("linear_below",), "interaction", f"the {pot} potential is linear")
    if it.get("table") is not None:
        values["table"] = r.file(it["table"], "interaction.table", base,
                                 "an existing DETO potential file")
        if pot != "harmonic":
            r.fail("interaction.potential", "harmonic: a potential table lists harmonic bond "
                   "coefficients", pot)
    if it.get("contact") is not None:
        ct = r.section(it["contact"], "interaction.contact", CONTACT)
        values["contact"] = tuple(r.read(ct, CONTACT, k, "interaction.contact")
                                  for k in ("young", "poisson"))
    return Interaction(**values)


def _start(r, d, base, values):
    """design.initial: a uniform chi, or {file, fit}: a run's dump to start from."""
    start = d.get("initial")
    if isinstance(start, dict):
        r.section(start, "design.initial", START_FILE)
        values["initial_file"] = r.file(start["file"], "design.initial.file", base,
                                        "an existing LAMMPS-style dump with x, y[, z] and chi "
                                        "columns (a run's final.lammpstrj)")
        if start.get("fit", "box") not in ("box", "none"):
            r.fail("design.initial.fit", "box (the dump's particles span this case's) or none "
                   "(the same coordinates)", start["fit"])
        values["initial_fit"] = start.get("fit", "box")
        values["initial"] = values["volume_fraction"]
    else:
        values["initial"] = r.number(d, "initial", "design", values["volume_fraction"],
                                     lo=values["chi_min"], hi=1.0)


def _chi_map(r, d, base):
    """design.chi_map: continuous, {levels: N} or {file: chimap.dat}."""
    cm = d.get("chi_map", "continuous")
    if cm == "continuous":
        return ChiMapSpec("continuous")
    if isinstance(cm, dict) and set(cm) == {"levels"}:
        return ChiMapSpec("levels", levels=r.number(cm, "levels", "design.chi_map",
                                                    integer=True, lo=2, hi=1000))
    if isinstance(cm, dict) and set(cm) == {"file"} and isinstance(cm["file"], str):
        return ChiMapSpec("file", file=r.file(cm["file"], "design.chi_map.file", base,
                                              "an existing chimap file"))
    r.fail("design.chi_map", "continuous, {levels: N} or {file: chimap.dat}", cm)


def design_section(r, data, base, dim, k0):
    """design: volume fraction, penalty, chi_min, chi map, fixed particles, materials."""
    d = r.section(data["design"], "design", DESIGN)
    values = r.read_all(d, DESIGN, "design", ("volume_fraction", "penalty", "chi_min"))
    chi_min = values["chi_min"]
    if not chi_min < values["volume_fraction"]:
        r.fail("design.volume_fraction", f"a value above design.chi_min ({chi_min})",
               values["volume_fraction"])
    _start(r, d, base, values)
    values["chi_map"] = _chi_map(r, d, base)
    fixed = []
    for i, f in enumerate(_list(r, d.get("fixed"), "design.fixed",
                                "a list of {select: ..., chi: ...}")):
        key = f"design.fixed[{i}]"
        r.section(f, key, FIXED)
        fixed.append((r.selection(f["select"], key + ".select", dim),
                      r.read(f, FIXED, "chi", key, lo=chi_min), r.read(f, FIXED, "type", key)))
    values["fixed"] = tuple(fixed)
    values["materials"] = _materials(r, d, dim, values, k0)
    if values["materials"]:
        r.unused(d, DESIGN, ("initial",), "design", "with design.materials each material starts at its "
                 "volume fraction")
    return Design(**values)


def _material(r, m, key, dim, design, k0):
    """design.materials[i]."""
    r.section(m, key, MATERIAL)
    if not isinstance(m["name"], str) or not m["name"] or " " in m["name"]:
        r.fail(key + ".name", "a name without spaces", m["name"])
    chi_min = design["chi_min"]
    local = {}
    if m.get("local") is not None:
        loc = r.section(m["local"], key + ".local", LOCAL)
        local = {"local_radius": r.read(loc, LOCAL, "radius", key + ".local"),
                 "local_max": r.read(loc, LOCAL, "max", key + ".local", lo=chi_min)}
    return Material(m["name"], None if m.get("select") is None else
                    r.selection(m["select"], key + ".select", dim),
                    r.read(m, MATERIAL, "volume_fraction", key, lo=chi_min,
                           default=design["volume_fraction"]),
                    r.read(m, MATERIAL, "k0", key, default=k0), **local)


def _materials(r, d, dim, design, k0):
    """design.materials: [{name, select, volume_fraction, k0, local: {radius, max}}]; at most
    one entry without select (it takes the design particles the others leave)."""
    items = _list(r, d.get("materials"), "design.materials",
                  "a list of {name, select, volume_fraction, k0}")
    out = tuple(_material(r, m, f"design.materials[{i}]", dim, design, k0)
                for i, m in enumerate(items))
    names = [m.name for m in out]
    if len(set(names)) != len(names):
        r.fail("design.materials", "distinct names", names)
    if sum(m.select is None for m in out) > 1:
        r.fail("design.materials", "a select for every material but at most one",
               [m.name for m in out if m.select is None])
    if len(out) == 1:
        r.fail("design.materials", "two or more materials (one material is the plain design "
               "with interaction.k0)", names)
    return out


def filter_section(r, data):
    """filter: (radius, type)."""
    flt = r.section(_given(data.get("filter"), {}), "filter", FILTER)
    return r.read(flt, FILTER, "radius", "filter"), r.read(flt, FILTER, "type", "filter")


def supports_section(r, data, dim):
    """supports: selections and the axes they hold."""
    supports = []
    for i, s in enumerate(_list(r, data.get("supports"), "supports",
                                "a list of {select: ..., fix: [x, y, ...]}")):
        key = f"supports[{i}]"
        r.section(s, key, SUPPORT)
        fix = s["fix"]
        axes = AXES[: dim or 3]
        if not isinstance(fix, list) or not fix or not all(a in axes for a in fix):
            r.fail(key + ".fix", f"a non-empty list of axes from {list(axes)}", fix)
        supports.append((r.selection(s["select"], key + ".select", dim), tuple(fix)))
    return tuple(supports)


def _quantities(r, s, key, kind, builtin):
    """simulations[i].quantities: name -> (engine expression, dimension)."""
    quantities = _given(s.get("quantities"), {})
    if not isinstance(quantities, dict):
        r.fail(key + ".quantities", "a mapping name -> {expression: ..., dimension: ...}",
               quantities)
    out = {}
    for name, q in quantities.items():
        qkey = f"{key}.quantities.{name}"
        if not str(name).isidentifier() or name in builtin:
            r.fail(qkey, f"a Python identifier other than the built-in names {list(builtin)}",
                   name)
        r.section(q, qkey, QUANTITY)
        expression = engine_text(r.text(q, QUANTITY, "expression", qkey), r.path,
                                 qkey + ".expression", formula=True)
        out[name] = (expression, r.read(q, QUANTITY, "dimension", qkey,
                                        choices=QUANTITY_DIMENSIONS[kind]))
    return out


def _objective(r, s, key, values, dim):
    """The objective's own keys: expression, maximise, output, quantities."""
    from ..expression import DYNAMIC_NAMES, STATIC_NAMES, check
    objective, kind = values["objective"], values["type"]
    builtin = DYNAMIC_NAMES if kind == "dynamic" else STATIC_NAMES
    values["quantities"] = _quantities(r, s, key, kind, builtin)
    if objective in LINEAR_OBJECTIVES:
        return _linear_objective(r, s, key, values, dim)
    goes_with = {"expression": "expression", "output": "displacement",
                 "maximise": "expression, work, displacement or flow_energy"}
    if objective == "flow_energy":
        values["maximise"] = r.read(s, SIMULATION, "maximise", key)
        goes_with.pop("maximise")
    if objective != "expression":
        for k, objectives in goes_with.items():
            if k in s:
                r.fail(f"{key}.{k}", f"objective: {objectives} to go with it", objective)
        return
    if "expression" not in s:
        r.fail(key + ".expression", "the objective's formula, e.g. 'max(kinetic)'")
    values["expression"] = r.text(s, SIMULATION, "expression", key)
    why = check(values["expression"], set(builtin) | set(values["quantities"]))
    if why:
        r.fail(key + ".expression", why, values["expression"])
    values["maximise"] = r.read(s, SIMULATION, "maximise", key)
    if values["sensitivity"] == "direct":
        r.fail(key + ".sensitivity", "finite_difference: an expression has no direct "
               "sensitivity", "direct")


def _linear_objective(r, s, key, values, dim):
    """objective: work (F.u, the end compliance) or displacement (the mean of u.direction over
    an output selection, e.g. a compliant mechanism's output port): minimised, or maximised."""
    objective = values["objective"]
    if "expression" in s:
        r.fail(key + ".expression", "objective: expression to go with it", objective)
    values["maximise"] = r.read(s, SIMULATION, "maximise", key)
    if values["type"] == "dynamic" and values["statistic"] != "final":
        r.fail(key + ".statistic", f"final: objective {objective} is of the final state",
               values["statistic"])
    if objective == "work":
        if "output" in s:
            r.fail(key + ".output", "objective: displacement to go with it", "work")
        return
    out = s.get("output")
    if out is None:
        r.fail(key + ".output", "{select: ..., direction: [...]}: where and along what the "
               "displacement is measured")
    r.section(out, key + ".output", OUTPUT_PORT)
    direction = r.vector(out["direction"], key + ".output.direction", dim)
    if not any(direction):
        r.fail(key + ".output.direction", "a non-zero direction", direction)
    values["output"] = (r.selection(out["select"], key + ".output.select", dim), direction)


def _loads(r, s, key, dim):
    """simulations[i].loads: each one selection and one of force / displacement / velocity."""
    out = []
    for j, ld in enumerate(_list(r, s.get("loads"), key + ".loads", "a list of loads")):
        lkey = f"{key}.loads[{j}]"
        r.section(ld, lkey, LOAD)
        kinds = [k for k in LOAD_KINDS if k in ld]
        if len(kinds) != 1:
            r.fail(lkey, "exactly one of force / displacement / velocity / motion", sorted(ld))
        kind = kinds[0]
        vec = r.vector(ld[kind], f"{lkey}.{kind}", dim, allow_none=LOAD[kind].free_items)
        out.append(Load(r.selection(ld["select"], lkey + ".select", dim), kind, vec))
    if not out:
        r.fail(key + ".loads", "at least one load (force, displacement or velocity)",
               s.get("loads"))
    return tuple(out)


def _time(r, s, key, values):
    """A dynamic simulation's timestep, steps, recording, statistic and damping; a static one
    has none of them."""
    if values["type"] == "dynamic":
        values.update(r.read_all(s, SIMULATION, key, ("statistic", "damping")))
        values["timestep"] = r.read(s, SIMULATION, "timestep", key, required=True)
        values["steps"] = r.read(s, SIMULATION, "steps", key, required=True)
        values["record_every"] = r.read(s, SIMULATION, "record_every", key,
                                        default=max(1, values["steps"] // 200))
        if values["sensitivity"] == "direct":
            r.fail(key + ".sensitivity", "finite_difference: a dynamic simulation has no "
                   "direct sensitivity", "direct")
        return
    for k in ("statistic", "record_every", "damping", "timestep", "steps"):
        if k in s:
            r.fail(f"{key}.{k}", "type: dynamic to go with it (a static simulation has no "
                   "time)", s[k])
    if values["objective"] in ("kinetic_energy", "fracture_energy", "flow_energy"):
        r.fail(key + ".objective", "compliance or strain_energy for a static simulation",
               values["objective"])


def simulation(r, s, i, dim):
    """One entry of `simulations`, key simulations[i]."""
    key = f"simulations[{i}]"
    r.section(s, key, SIMULATION)
    values = r.read_all(s, SIMULATION, key, ("name", "type", "objective", "weight", "fd_step"))
    dynamic = values["type"] == "dynamic"
    values["sensitivity"] = r.read(s, SIMULATION, "sensitivity", key, default=(
        "finite_difference" if dynamic or values["objective"] == "expression" else "direct"))
    values["fd_scheme"] = r.read(s, SIMULATION, "fd_scheme", key,
                                 default="forward" if dynamic else "central")
    _time(r, s, key, values)
    _objective(r, s, key, values, dim)
    values["loads"] = loads = _loads(r, s, key, dim)
    for kind in ("velocity", "motion"):
        if not dynamic and any(ld.kind == kind for ld in loads):
            r.fail(key + ".loads", "force or displacement loads in a static simulation", kind)
    if not dynamic and values["objective"] == "strain_energy" and \
            values["sensitivity"] == "direct" and any(ld.kind == "force" for ld in loads):
        # J = -U would rise while OC lowers U: its direct sensitivity holds for imposed
        # displacements only
        r.fail(key + ".objective", "compliance for a simulation loaded by forces "
               "(strain_energy is maximised and meant for imposed displacements; under dead "
               "loads in the linear range the complementary energy U* equals the bond "
               "energy U that DETO_3D's ebond minimises)", "strain_energy")
    return Simulation(**values)


def simulations_section(r, data, dim):
    """simulations: one or more, unique names, one with weight > 0."""
    sims = data["simulations"]
    if not isinstance(sims, list) or not sims:
        r.fail("simulations", "a non-empty list of simulations", sims)
    simulations = tuple(simulation(r, s, i, dim) for i, s in enumerate(sims))
    if not any(s.weight > 0 for s in simulations):
        r.fail("simulations", "at least one simulation with weight > 0 (the objective is their "
               "weighted sum)", [s.weight for s in simulations])
    names = [s.name for s in simulations]
    if len(set(names)) != len(names):
        r.fail("simulations", "unique simulation names", names)
    return simulations


def optimiser_section(r, data, penalty):
    """optimiser: method, move limit, stop rules, constraints, projection, continuation."""
    o = r.section(_given(data.get("optimiser"), {}), "optimiser", OPTIMISER)
    values = r.read_all(o, OPTIMISER, "optimiser", (
        "method", "move_limit", "max_iterations", "tolerance", "window", "objective_tolerance",
        "threshold"))
    values["workers"] = r.read(o, OPTIMISER, "workers", "optimiser", hi=max_workers())
    stop = o.get("stop", ["change"])
    stop = [stop] if isinstance(stop, str) else stop
    if not isinstance(stop, list) or not stop or not all(x in STOP_RULES for x in stop):
        r.fail("optimiser.stop", f"a rule or list of rules from {list(STOP_RULES)}", stop)
    values["stop"] = tuple(stop)
    values["constraints"] = _constraints(r, o)
    values["projection"] = _schedule(r, o, PROJECTION, "beta", lo=1e-6)
    if values["projection"] is not None:
        values["eta"] = r.read(o["projection"], PROJECTION, "eta", "optimiser.projection")
    values["continuation"] = _schedule(r, o, CONTINUATION, "penalty", lo=0.1, hi=penalty)
    return Optimiser(**values)


def _schedule(r, o, section, values_key, lo=None, hi=None):
    """optimiser.<section>: {<values_key>: [v1, v2, ...], every: N}: a value stepped every N
    iterations (continuation), or None."""
    name = section.name.split(".")[-1]
    if o.get(name) is None:
        return None
    sec = r.section(o[name], section.name, section)
    values = sec[values_key]
    values = values if isinstance(values, list) else [values]
    if not values:
        r.fail(f"{section.name}.{values_key}", "a non-empty list of numbers", values)
    values = tuple(r.number({values_key: v}, values_key, section.name, lo=lo, hi=hi)
                   for v in values)
    if list(values) != sorted(values):
        r.fail(f"{section.name}.{values_key}", "values in increasing order (a continuation)",
               list(values))
    return Schedule(values, r.read(sec, section, "every", section.name))


def _constraints(r, o):
    """optimiser.constraints: [{simulation: name, max: value}], each a simulation's objective
    value bounded from above besides the volume (the names are checked in rules.py)."""
    out = []
    for i, c in enumerate(_list(r, o.get("constraints"), "optimiser.constraints",
                                "a list of {simulation: name, max: value}")):
        key = f"optimiser.constraints[{i}]"
        r.section(c, key, CONSTRAINT)
        out.append(Constraint(c["simulation"], r.read(c, CONSTRAINT, "max", key)))
    return tuple(out)


def output_section(r, data, name, chosen):
    """output: directory and dump interval. A case file's folder stays inside the working
    directory (trust.output_folder) unless `chosen`: given by the user (--out, a study, a
    script); the default is runs/ and the case's name made a folder name."""
    out = r.section(_given(data.get("output"), {}), "output", OUTPUT)
    directory = out.get("directory", f"runs/{folder_name(name)}")
    if not isinstance(directory, (str, Path)) or "\x00" in str(directory):
        r.fail("output.directory", "a path", directory)
    if r.path is not None and not chosen:
        output_folder(directory, r.path, "output.directory")
    return Output(Path(directory), r.read(out, OUTPUT, "dump_every", "output"))


def _granular_box(r, value, key, dim, axes):
    """[[lo, hi], ...] of a granular box (container or bed), one pair per axis, lo < hi."""
    if not isinstance(value, list) or len(value) != dim:
        r.fail(key, axes, value)
    box = [r.vector(b, f"{key}[{d}]", 2) for d, b in enumerate(value)]
    if not all(lo < hi for lo, hi in box):
        r.fail(key, "lo < hi on every axis", box)
    return box


def _granular_bed(r, bed, key, base, dim, axes):
    """granular.bed: a CSV of grains, or a box filled with grains of diameters in a range."""
    bed = r.section(bed, key, BED)
    columns = "x, y, diameter" if dim == 2 else "x, y, z, diameter"
    if "file" in bed:
        return {"file": r.file(bed["file"], f"{key}.file", base,
                               f"an existing CSV of the grains ({columns})")}
    if "box" not in bed:
        r.fail(key, f"file: grains.csv, or box: {axes} with diameter: [d_min, d_max]",
               sorted(bed))
    d = r.vector(bed.get("diameter"), f"{key}.diameter", 2)
    if not 0 < d[0] <= d[1]:
        r.fail(f"{key}.diameter", "[d_min, d_max] with 0 < d_min <= d_max", d)
    return {"box": _granular_box(r, bed["box"], f"{key}.box", dim, axes), "diameter": tuple(d),
            "seed": r.read(bed, BED, "seed", key)}


def granular_section(r, data, base, dim):
    """granular: the bed, its container, contact law and gravity (what it asks of the rest of
    the case is in rules.py), or None."""
    if data.get("granular") is None:
        return None
    key = "granular"
    g = r.section(data["granular"], key, GRANULAR)
    if dim is None:          # a particle file, read with the model: the container says which
        given = g["container"]
        dim = len(given) if isinstance(given, list) and len(given) in (2, 3) else 2
    axes = "[[x0, x1], [y0, y1]]" if dim == 2 else "[[x0, x1], [y0, y1], [z0, z1]]"
    container = _granular_box(r, g["container"], f"{key}.container", dim, axes)
    values = r.read_all(g, GRANULAR, key, ("young", "poisson", "restitution", "friction"))
    return Granular(**values, gravity=r.vector(g["gravity"], f"{key}.gravity", dim),
                    container=container, **_granular_bed(r, g["bed"], f"{key}.bed", base, dim,
                                                         axes))
