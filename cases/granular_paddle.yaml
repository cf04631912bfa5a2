# Granular design: a paddle pushed sideways through a bed of grains, designed for the largest
# flow energy (the work the drive does, as a powder rheometer measures it) at half its volume.
# Plane run: spheres at z = 0. The paddle is a 4 x 14 hex lattice of 2 mm particles; its top five
# rows (y > 15 mm, just above the bed) are solid and driven at 0.25 m/s; the 32 particles below,
# in the bed, are the design, bonded (k0) and in Hertz-Mindlin contact with the grains with
# their modulus penalised, E = young chi^p per level.
# The bed: 522 grains of 1.6-2.0 mm in a 65 mm wide container, settled once under gravity
# (`deto settle cases/granular_paddle_loose.yaml --steps 60000 -o cases/data/paddle_bed.csv`,
# LIGGGHTS), so that every design starts from the same packing. Finite differences over the
# design particles, one chi level per step.
name: granular-paddle
units: SI
engine: liggghts
geometry: {lattice: hex2d, nelx: 4, nely: 14, diameter: 2.0e-3}
interaction: {potential: harmonic, k0: 2000.0, density: 2500.0}
design:
  volume_fraction: 0.5
  penalty: 2
  chi_min: 1.0e-3
  chi_map: {levels: 11}
  fixed: [{select: {box: [[null, null], [0.015, null]]}, chi: 1.0}]
filter: {radius: 5.0e-3}        # 2.5 D: finite-difference noise averaged (docs/validation.md)
granular:
  bed: {file: data/paddle_bed.csv}
  container: [[-0.02, 0.045], [-0.012, 0.03]]
  young: 5.0e6
  poisson: 0.3
  restitution: 0.5
  friction: 0.5
  gravity: [0.0, -9.81]
simulations:
  - name: stir
    type: dynamic
    objective: flow_energy
    maximise: true
    timestep: 5.0e-6
    steps: 6000
    record_every: 200
    loads: [{select: {box: [[null, null], [0.015, null]]}, motion: [0.25, 0.0]}]
optimiser: {move_limit: 0.1, max_iterations: 30, tolerance: 0.01, workers: 2}
output: {directory: runs/granular-paddle, dump_every: 2}
