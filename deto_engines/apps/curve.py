"""Load-path curves: one design's response as its loads grow from zero, step by step, each
step a static equilibrium warm-started from the one before (so the path, not a jump from rest,
decides which equilibrium is reached).

Under imposed displacements the curve is the actuator's force against the imposed
displacement (displacement control: softening and the maximum force are followed); under
forces it is the displacement work-conjugate to the load (F.u / |F|) against the load.
Figures: the initial stiffness (first step's secant), the maximum of the response, the work
done (the area under the curve) and the strain energy at the end. The thesis compares designs
by these (Fig. 4.21, 4.25, 4.29: slope, maximum force, U at the final displacement).
"""
import dataclasses

import numpy as np

from ..physics.mechanics import internal_force


def _drive_and_response(model, sim, chi, result):
    """(drive, response) of one solve: (imposed displacement, actuator force) or (load,
    conjugate displacement)."""
    u = result.displacement
    imposed = sim.imposed & (sim.displacement != 0)
    if imposed.any():
        sign = np.sign(sim.displacement[imposed])
        f_int, _ = internal_force(model, model.bond_stiffness(chi), u)
        return float(np.abs(sim.displacement[imposed]).max()), float(np.sum(f_int[imposed] * sign))
    total = float(np.linalg.norm(sim.force.sum(0)))
    return total, float(np.sum(sim.force * u)) / total


def load_path(engine, model, sim_name, chi, steps=20, final=1.0, progress=None):
    """The curve of simulation `sim_name` on design chi: `steps` equal load increments up to
    `final` times the case's loads. Returns {'rows': [...], 'kind', 'stiffness' (force over
    displacement at the first step), 'max_force', 'work' (the integral of force over
    displacement), 'strain_energy' (at the end)}; rows hold factor, drive, response,
    strain_energy and the solver's figures."""
    sim = next(s for s in model.simulations if s.name == sim_name)
    chi = model.chi_map.quantise(np.asarray(chi, dtype=float))
    rows = [{"factor": 0.0, "drive": 0.0, "response": 0.0, "strain_energy": 0.0}]
    for k in range(1, steps + 1):
        f = final * k / steps
        scaled = dataclasses.replace(sim, force=f * sim.force, displacement=f * sim.displacement)
        res = engine.solve_static(scaled, chi)
        drive, response = _drive_and_response(model, scaled, chi, res)
        rows.append({"factor": f, "drive": drive, "response": response,
                     "strain_energy": res.strain_energy,
                     **{key: res.info[key] for key in ("iterations", "residual") if key in res.info}})
        if progress:
            progress(k, steps, rows[-1])
    d = np.array([r["drive"] for r in rows])
    y = np.array([r["response"] for r in rows])
    kind = "displacement" if (sim.imposed & (sim.displacement != 0)).any() else "force"
    force, disp = (y, d) if kind == "displacement" else (d, y)
    return {"kind": kind, "rows": rows, "stiffness": float(force[1] / disp[1]),
            "max_force": float(force.max()), "work": float(np.trapezoid(force, disp)),
            "strain_energy": float(rows[-1]["strain_energy"])}
