"""A YADE session: builds a bonded sphere packing once, then answers design requests.

Runs under the interpreter YADE was built for (Debian's python3), not the project's, so it
imports nothing from deto-engines: the protocol carries everything. One JSON object per line:

  request  {"op": "build" | "static" | "dynamic" | "quit", "args": {...}}
  reply    {"ok": true, ...}  or  {"ok": false, "error": "...", "traceback": "..."}

All quantities are in the adapter's internal units (force F0, length F0/k0). Bonds are explicit
interactions over the adapter's neighbour list (no collider); each bond's normal stiffness is
overwritten with the exact k0 chi_i^p chi_j^p, shear and rolling stiffness are zero and the rest
length is the initial distance, so a bond is the axial spring of the model, following rotations.
"""
import ctypes
import json
import os
import signal
import sys
import time
import traceback

O = utils = yw = Vector3 = None     # bound in main() once YADE is importable


class Session:
    def build(self, dim, positions, radii, bonds):
        O.reset()
        mat = O.materials.append(yw.CohFrictMat(
            young=1.0, poisson=1.0, density=1.0, frictionAngle=0.0, isCohesive=True,
            fragile=False, normalCohesion=1e100, shearCohesion=1e100, momentRotationLaw=False))
        for x, r in zip(positions, radii):
            O.bodies.append(utils.sphere(center=Vector3(*(list(x) + [0.0] * (3 - dim))),
                                         radius=r, material=mat))
        self.dim = dim
        self.base_blocked = "zXYZ" if dim == 2 else "XYZ"   # no rotations: bonds are axial
        self.newton = yw.NewtonIntegrator(damping=0.5, gravity=Vector3(0, 0, 0))
        self.loop = yw.InteractionLoop(
            [yw.Ig2_Sphere_Sphere_ScGeom6D(updateRotations=False)],
            [yw.Ip2_CohFrictMat_CohFrictMat_CohFrictPhys(setCohesionNow=True,
                                                         setCohesionOnNewContacts=True)],
            [yw.Law2_ScGeom6D_CohFrictPhys_CohesionMoment()])
        O.engines = [yw.ForceResetter(), self.loop, self.newton]
        self.bonds = []
        for a, b in bonds:
            i = utils.createInteraction(int(a), int(b))
            i.phys.unp = i.geom.penetrationDepth        # rest length = initial distance
            i.phys.ks, i.phys.kr, i.phys.ktw = 0.0, 0.0, 0.0
            self.bonds.append(i)
        O.dt = 1.0
        return {"bodies": len(O.bodies), "interactions": len(O.interactions)}

    # --- one design and one simulation ----------------------------------------------------
    def _prepare(self, stiffness, mass, start, held, forces, damping, dt, velocity=None):
        for i, k in zip(self.bonds, stiffness):
            i.phys.kn = k
        held = {int(j): axes for j, axes in held}
        for j, b in enumerate(O.bodies):
            s = b.state
            s.mass = mass[j]
            s.inertia = Vector3(mass[j], mass[j], mass[j])
            s.pos = Vector3(*(list(start[j]) + [0.0] * (3 - self.dim)))
            s.vel = Vector3(*(list(velocity[j]) + [0.0] * (3 - self.dim))) if velocity \
                else Vector3(0, 0, 0)
            s.angVel = Vector3(0, 0, 0)
            s.blockedDOFs = self.base_blocked + held.get(j, "")
        loads = [yw.ForceEngine(ids=[int(j) for j in ids],
                                force=Vector3(*(list(vec) + [0.0] * (3 - self.dim))))
                 for vec, ids in forces]
        self.newton.damping = damping
        O.engines = [O.engines[0], self.loop] + loads + [self.newton]
        O.dt = dt
        self.free = [(j, [a for a in range(self.dim) if "xyz"[a] not in held.get(j, "")])
                     for j in range(len(O.bodies))]
        self.free = [(j, axes) for j, axes in self.free if axes]

    def _residual(self):
        total = 0.0
        for j, axes in self.free:
            f = O.forces.f(j, sync=True)
            total += sum(f[a] ** 2 for a in axes)
        return total ** 0.5

    def _state(self):
        pos = [list(b.state.pos)[: self.dim] for b in O.bodies]
        energy = []
        for i in self.bonds:
            fn = i.phys.normalForce
            energy.append(0.5 * fn.dot(fn) / i.phys.kn)
        return pos, energy

    def design(self, stiffness, held, forces):
        """Set a design's bond stiffnesses and one simulation's supports and loads, for
        `forces` requests."""
        self._prepare(stiffness, [1.0] * len(O.bodies),
                      [list(b.state.pos)[: self.dim] for b in O.bodies],
                      held, forces, 0.0, 1.0)
        return {}

    def forces(self, positions):
        """The net force YADE computes on every body at these positions: one step with every
        DOF blocked, so nothing moves and the bonds, ForceEngines and reactions are evaluated."""
        for b, x in zip(O.bodies, positions):
            b.state.pos = Vector3(*(list(x) + [0.0] * (3 - self.dim)))
            b.state.vel = Vector3(0, 0, 0)
            b.state.blockedDOFs = "xyzXYZ"
        O.step()
        return {"forces": [list(O.forces.f(b.id, sync=True))[: self.dim] for b in O.bodies]}

    def static(self, stiffness, mass, start, held, forces, tolerance, check_every, max_steps,
               stall_steps, wall_seconds, damping, dt):
        """Damped dynamic relaxation until |residual on free DOFs| <= tolerance."""
        self._prepare(stiffness, mass, start, held, forces, damping, dt)
        t0, steps, best, best_step, residual = time.time(), 0, float("inf"), 0, float("inf")
        status = "converged"
        while True:
            for _ in range(check_every):
                O.step()
            steps += check_every
            residual = self._residual()
            if residual != residual or residual > 1e100:
                status = "diverged"
                break
            if residual <= tolerance:
                break
            if residual < 0.99 * best:
                best, best_step = residual, steps
            if steps - best_step >= stall_steps:
                status = "stalled"
                break
            if steps >= max_steps:
                status = "max_steps"
                break
            if time.time() - t0 > wall_seconds:
                status = "wall_clock"
                break
        pos, energy = self._state()
        return {"status": status, "steps": steps, "residual": residual, "positions": pos,
                "bond_energy": energy, "seconds": time.time() - t0}


    def dynamic(self, stiffness, mass, start, velocity, held, forces, steps, record_every):
        """Undamped leapfrog (NewtonIntegrator, damping 0), dt = 1; positions and velocities
        recorded every record_every steps."""
        self._prepare(stiffness, mass, start, held, forces, 0.0, 1.0, velocity)
        t0, done, records = time.time(), 0, []
        while True:
            records.append([done, [list(b.state.pos)[: self.dim] for b in O.bodies],
                            [list(b.state.vel)[: self.dim] for b in O.bodies]])
            if done >= steps:
                break
            for _ in range(min(record_every, steps - done)):
                O.step()
            done = min(done + record_every, steps)
        return {"records": records, "seconds": time.time() - t0}


def main():
    global O, utils, yw, Vector3
    libc = ctypes.CDLL(None)
    libc.prctl(1, signal.SIGTERM)               # PR_SET_PDEATHSIG: never outlive the adapter
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.path.insert(0, sys.argv[1])
    reply = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)                               # whatever YADE prints goes to stderr
    try:
        import yade.config
        from yade import O, utils               # noqa: F811
        from yade.minieigenHP import Vector3    # noqa: F811
        import yade.wrapper as yw               # noqa: F811
    except Exception as e:
        reply.write(json.dumps({"ok": False, "error": f"cannot import YADE: {e}",
                                "traceback": traceback.format_exc()}) + "\n")
        return
    reply.write(json.dumps({"ok": True, "version": yade.config.version}) + "\n")
    session = Session()
    for line in sys.stdin:
        request = json.loads(line)
        if request["op"] == "quit":
            break
        try:
            out = getattr(session, request["op"])(**request["args"])
            reply.write(json.dumps({"ok": True, **out}) + "\n")
        except Exception as e:
            reply.write(json.dumps({"ok": False, "error": f"{type(e).__name__}: {e}",
                                    "traceback": traceback.format_exc()}) + "\n")


if __name__ == "__main__":
    main()
