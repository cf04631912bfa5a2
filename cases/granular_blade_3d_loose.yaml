# cases/granular_blade_3d.yaml with the loose bed its settled bed file was made from:
# deto settle cases/granular_blade_3d_loose.yaml --steps 60000 -o cases/data/blade_3d_bed.csv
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
  bed: {box: [[-0.03, 0.05], [-0.006, 0.024], [-0.006, 0.029]], diameter: [1.6e-3, 2.0e-3],
        seed: 1}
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
