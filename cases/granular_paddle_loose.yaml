# cases/granular_paddle.yaml with the loose bed its settled bed file was made from:
# deto settle cases/granular_paddle_loose.yaml --steps 60000 -o cases/data/paddle_bed.csv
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
filter: {radius: 3.0e-3}
granular:
  bed: {box: [[-0.02, 0.045], [-0.012, 0.02]], diameter: [1.6e-3, 2.0e-3], seed: 1}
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
optimiser: {move_limit: 0.2, max_iterations: 20, tolerance: 0.01, workers: 2}
output: {directory: runs/granular-paddle, dump_every: 0}
