# The thesis's 3D cantilever (Fig. 5.3, Appendix A: DETO_3D's input deck), SI units on 1 m
# spheres: `lattice hcp 1` filling 75 x 45 x 25 (83,825 particles here, close-packed layers in
# x-y stacked in z), harmonic bonds K = 100 (chi_i chi_j)^2 of its potential file, i.e.
# k0 = 2 K = 200 N/m, p = 2; the face x <= 1.1 lattice units clamped (setforce 0 0 0); 0.1 N
# along +y on each particle of the patch x >= 73, y in [17.6, 20.6], z in [8.8, 11.0] (the
# deck's force region converted from lattice units; 20 particles, 2 N in all); 20 chi levels
# 0.05 .. 1 (its chimap.dat), volume fraction 0.3, move limit 0.1; objective ebond, which under
# this dead load in the linear range is the compliance minimised here. The deck states no
# filter: 1.5 D is this project's default. Lattice positions are shifted by D/2 in x against
# LAMMPS's (hex rows start at D/2 here), so the regions are shifted alike.
# The run starts from the optimum of the same beam at half the resolution
# (cantilever_3d_coarse.yaml, 11,219 particles, a few minutes): from the uniform start this
# lattice was still reorganising its members after 150 iterations (J 0.03495 J, 71 min).
name: cantilever-3d
units: SI
# The static solver stops each solve at an estimated relative displacement error of 1e-4 (its
# default, 1e-10, is for cross-checking engines): at an
# iteration-28 design that changes J by 1e-9 and the bond-energy sensitivities by 2e-5 of their
# largest, far below what 20 chi levels 0.05 apart resolve.
engine:
  name: reference
  options: {accuracy: 1.0e-4}
geometry: {lattice: hcp3d, nelx: 75, nely: 45, nelz: 25, diameter: 1.0}
interaction: {potential: harmonic, k0: 200.0}
design:
  volume_fraction: 0.3
  initial: {file: data/cantilever_3d_coarse.lammpstrj.gz}
  penalty: 2
  chi_min: 0.05
  chi_map: {file: data/cantilever_3d_chimap.dat}
filter: {radius: 1.5}
supports:
  - {select: {box: [[null, 1.6], [null, null], [null, null]]}, fix: [x, y, z]}
simulations:
  - name: load
    loads: [{select: {box: [[73.4, null], [17.6, 20.65], [8.8, 11.0]]}, force: [0.0, 2.0, 0.0]}]
    objective: compliance
optimiser: {move_limit: 0.1, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-3}
output: {directory: runs/cantilever-3d, dump_every: 25}
