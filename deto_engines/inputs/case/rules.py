"""The rules that tie one section of a case to another, in one place: each is a function of the
validated case that fails with the key to change. (What a key asks of its own section is
checked where the section is read, sections.py; what the case asks of its particles and files,
e.g. a selection that picks nothing, when the Model is built, model.py.)"""


def dynamic_runs_have_a_density(r, case):
    for s in case.simulations:
        if s.type == "dynamic" and case.interaction.density is None:
            r.fail("interaction.density", "a particle density (mass per volume) for the "
                   f"dynamic simulation '{s.name}'")


def a_potential_table_goes_with_a_chi_map_file(r, case):
    """interaction.table: DETO's per-type bond coefficients, as given: no chi law to
    differentiate or to give contacts, and indexed by the map's particle types."""
    if case.interaction.table is None:
        return
    for i, s in enumerate(case.simulations):
        if s.sensitivity == "direct":
            r.fail(f"simulations[{i}].sensitivity", "finite_difference: a potential table "
                   "is no law chi^p the direct sensitivity can differentiate", "direct")
    if case.design.chi_map.kind != "file":
        r.fail("design.chi_map", "{file: chimap.dat}: a potential table is indexed by the "
               "map's particle types", case.design.chi_map.kind)
    if case.interaction.contact is not None:
        r.fail("interaction.contact", "no contacts with a potential table (contacts follow "
               "the chi law)", "contact")


def contacts_have_one_material(r, case):
    if case.interaction.contact is not None and case.design.materials:
        r.fail("interaction.contact", "no contacts with design.materials (the Hertz modulus is "
               "one for all particles)", "contact")


def granular_runs_have_a_bed(r, case):
    """Motion loads and the flow_energy objective drive a body through a granular bed."""
    uses = [i for i, s in enumerate(case.simulations)
            if s.objective == "flow_energy" or any(ld.kind == "motion" for ld in s.loads)]
    if uses and case.granular is None:
        r.fail(f"simulations[{uses[0]}]", "a granular section (motion loads and the "
               "flow_energy objective drive a body through a granular bed)", "none")


def a_bed_has_levels_a_density_and_dynamic_runs(r, case):
    """granular: one particle type per chi level carries the penalised contact modulus; the
    grains have mass; granular.young is the only contact law; every run is dynamic, its
    motion's work summed over whole recording windows."""
    if case.granular is None:
        return
    design, interaction = case.design, case.interaction
    if design.chi_map.kind != "levels" or design.materials:
        r.fail("design.chi_map", "{levels: N} with one material: each level is a particle "
               "type with its own contact modulus", design.chi_map.kind)
    if interaction.density is None:
        r.fail("interaction.density", "a particle density for the granular bed")
    for k in ("contact", "table", "break_strain"):
        if getattr(interaction, k) is not None:
            r.fail(f"interaction.{k}", "none with a granular section (granular.young is the "
                   "contact law)", k)
    for i, s in enumerate(case.simulations):
        key = f"simulations[{i}]"
        motion = any(ld.kind == "motion" for ld in s.loads)
        if s.type != "dynamic":
            r.fail(f"{key}.type", "dynamic: a granular bed is a dynamic run", s.type)
        if s.objective == "flow_energy" and not motion:
            r.fail(f"{key}.loads", "a motion load (flow_energy is the work the motion does)",
                   [ld.kind for ld in s.loads])
        if s.steps % s.record_every:
            r.fail(f"{key}.record_every", f"a divisor of steps ({s.steps}): the motion's work "
                   "is summed over whole recording windows", s.record_every)


def constraints_name_simulations_for_mma(r, case):
    """optimiser.constraints bound simulations' objectives: MMA holds them, OC cannot."""
    constraints, method = case.optimiser.constraints, case.optimiser.method
    if constraints and method != "mma":
        r.fail("optimiser.method", "mma: OC handles the volume constraint only, not "
               "optimiser.constraints", method)
    names = sorted(s.name for s in case.simulations)
    for i, c in enumerate(constraints):
        if c.simulation not in names:
            r.fail(f"optimiser.constraints[{i}].simulation", f"the name of a simulation "
                   f"({names})", c.simulation)
    local = [m.name for m in case.design.materials if m.local_radius is not None]
    if local and method != "mma":
        r.fail("optimiser.method", f"mma: the local volume limits of materials {local} are "
               "constraints OC cannot hold", method)


def continuation_ends_at_the_penalty(r, case):
    """optimiser.continuation steps the penalty up to design.penalty on a continuous map."""
    steps, design = case.optimiser.continuation, case.design
    if steps is None:
        return
    if steps.values[-1] != design.penalty:
        r.fail("optimiser.continuation.penalty", f"values ending at design.penalty "
               f"({design.penalty:g})", list(steps.values))
    if design.chi_map.kind != "continuous":
        r.fail("optimiser.continuation", "a continuous chi map (continuation runs the engine "
               "at chi^(p_k / p), which levels would round)", design.chi_map.kind)


RULES = (dynamic_runs_have_a_density, a_potential_table_goes_with_a_chi_map_file,
         contacts_have_one_material, granular_runs_have_a_bed,
         a_bed_has_levels_a_density_and_dynamic_runs, constraints_name_simulations_for_mma,
         continuation_ends_at_the_penalty)


def check(r, case):
    """Every rule, in order; the first broken one fails."""
    for rule in RULES:
        rule(r, case)
