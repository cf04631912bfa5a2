# The thesis's 3D cantilever (Fig. 5.3, Appendix A): DETO_3D's input deck as `deto import-deto`
# reads it. The particles are the deck's own (`lattice hcp 1` filling the region 0..74 x 0..22
# x 0..12 lattice units: 82,925 unit spheres, close-packed layers in x-y stacked in z), written
# by the importer and gzipped (data/cantilever_3d_particles.csv.gz). Harmonic bonds
# K = 100 (chi_i chi_j)^2 of its potential file, i.e. k0 = 2 K = 200 N/m, p = 2; the region
# x <= 1.1 clamped (setforce 0 0 0); 0.1 N along +y on each particle of the deck's force region
# x >= 73, y in [17.625, 20.625], z in [8.839, 10.960] (its lattice-unit expressions evaluated:
# 16 particles, 1.6 N in all); 20 chi levels 0.05 .. 1 (its chimap), volume fraction 0.3, move
# limit 0.1; objective ebond, which under this dead load in the linear range is the compliance
# minimised here. The deck states no filter: 1.5 D is this project's default.
# The run starts from the optimum of the same beam at half the resolution
# (cantilever_3d_coarse.yaml, a few minutes): from the uniform start the full lattice is still
# reorganising its members after 150 iterations.
name: cantilever-3d
units: SI
# The static solver stops each solve at an estimated relative displacement error of 1e-4 (its
# default, 1e-10, is for cross-checking engines): at an
# iteration-28 design that changes J by 1e-9 and the bond-energy sensitivities by 2e-5 of their
# largest, far below what 20 chi levels 0.05 apart resolve.
engine:
  name: reference
  options: {accuracy: 1.0e-4}
geometry: {lattice: file, file: data/cantilever_3d_particles.csv.gz, diameter: 1.0}
interaction: {potential: harmonic, k0: 200.0}
design:
  volume_fraction: 0.3
  initial: {file: data/cantilever_3d_coarse.lammpstrj.gz}
  penalty: 2
  chi_min: 0.05
  chi_map: {file: data/cantilever_3d_chimap.dat}
filter: {radius: 1.5}
supports:
  - {select: {box: [[null, 1.1], [null, null], [null, null]]}, fix: [x, y, z]}
simulations:
  - name: load
    loads: [{select: {box: [[73.0, null], [17.625, 20.625], [8.839, 10.960]]},
             force: [0.0, 1.6, 0.0]}]
    objective: compliance
optimiser: {move_limit: 0.1, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-3}
output: {directory: runs/cantilever-3d, dump_every: 25}
