# The 3D cantilever of cantilever_3d.yaml at half its resolution, the first stage of its
# optimisation: 38 x 23 x 13 HCP spheres of the same diameter (11,219 particles, a geometrically
# similar beam), the same clamp, a load patch at the same place of the free end (1.6 N along +y),
# the same chi levels, volume fraction, move limit and filter (1.5 D). Its optimum, in
# data/cantilever_3d_coarse.lammpstrj.gz (this run's final.lammpstrj, gzipped), is where
# cantilever_3d.yaml starts: the full lattice then refines the layout of members found here
# instead of finding it in 150 iterations of its own. Regenerate with
#   deto run cases/cantilever_3d_coarse.yaml
#   gzip -c runs/cantilever-3d-coarse/final.lammpstrj > cases/data/cantilever_3d_coarse.lammpstrj.gz
name: cantilever-3d-coarse
units: SI
engine:
  name: reference
  options: {accuracy: 1.0e-4}
geometry: {lattice: hcp3d, nelx: 38, nely: 23, nelz: 13, diameter: 1.0}
interaction: {potential: harmonic, k0: 200.0}
design:
  volume_fraction: 0.3
  penalty: 2
  chi_min: 0.05
  chi_map: {file: data/cantilever_3d_chimap.dat}
filter: {radius: 1.5}
supports:
  - {select: {box: [[null, 1.6], [null, null], [null, null]]}, fix: [x, y, z]}
simulations:
  - name: load
    loads: [{select: {box: [[36.4, null], [8.6, 11.0], [4.3, 6.0]]}, force: [0.0, 1.6, 0.0]}]
    objective: compliance
optimiser: {move_limit: 0.1, max_iterations: 300, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-3}
output: {directory: runs/cantilever-3d-coarse}
