# Granular design in 3D, sized for a cluster: a blade pushed through a bed of grains, designed
# for the largest flow energy at half its volume (cases/granular_paddle.yaml in 3D). The blade
# is a 2 x 10 x 14 HCP lattice of 2 mm particles (4 x 16 x 21 mm, 210 particles), upright in
# the y-z plane and pushed along x; its top four layers (z > 16 mm, above the bed) are solid
# and driven at 0.25 m/s, the 150 particles below, in the bed, are the design. The bed: 1.6-2.0
# mm grains, 20 mm deep in an 80 x 30 mm container (floor across z, walls at both ends of x
# and y), settled once under gravity (`deto settle cases/granular_blade_3d_loose.yaml
# --steps 60000 -o cases/data/blade_3d_bed.csv`, LIGGGHTS). Finite differences over the design
# particles, one chi level per step: 151 runs per iteration, each a 6,000-step run of the whole
# bed (docs/validation.md gives the measured cost here), so run it on many cores:
# mpirun -n 152 deto run cases/granular_blade_3d.yaml (one engine instance per rank).
name: granular-blade-3d
units: SI
engine: liggghts
geometry: {lattice: hcp3d, nelx: 2, nely: 10, nelz: 14, diameter: 2.0e-3}
interaction: {potential: harmonic, k0: 2000.0, density: 2500.0}
design:
  volume_fraction: 0.5
  penalty: 2
  chi_min: 1.0e-3
  chi_map: {levels: 11}
  fixed: [{select: {box: [[null, null], [null, null], [0.016, null]]}, chi: 1.0}]
filter: {radius: 5.0e-3}
granular:
  bed: {file: data/blade_3d_bed.csv}
  container: [[-0.03, 0.05], [-0.006, 0.024], [-0.006, 0.036]]
  young: 5.0e6
  poisson: 0.3
  restitution: 0.5
  friction: 0.5
  gravity: [0.0, 0.0, -9.81]
simulations:
  - name: stir
    type: dynamic
    objective: flow_energy
    maximise: true
    timestep: 5.0e-6
    steps: 6000
    record_every: 200
    loads: [{select: {box: [[null, null], [null, null], [0.016, null]]}, motion: [0.25, 0.0, 0.0]}]
optimiser: {move_limit: 0.1, max_iterations: 30, tolerance: 0.01}
output: {directory: runs/granular-blade-3d, dump_every: 2}
