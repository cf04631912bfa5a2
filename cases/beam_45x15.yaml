# The base beam (D = 1 mm, k0 = 100 kN/mm, f = 0.6) at 45 x 15, simply supported at its bottom
# corners and loaded at its top middle, r_min = 1.1 mm: a small, quick beam (the optimiser
# comparison of bench/oc_vs_mma.py). The thesis's Ch. 4.3.1 beam is cases/full_vs_partial.yaml.
name: beam-45x15
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 45, nely: 15, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.6, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.1e-3}
supports:
  - {select: {nearest: [0.0, 0.0]}, fix: [x, y]}
  - {select: {nearest: [0.045, 0.0]}, fix: [y]}
simulations:
  - name: load
    fd_step: 0.01
    loads: [{select: {nearest: [0.0225, 0.0121]}, force: [0.0, -1000.0]}]
optimiser: {move_limit: 0.2, max_iterations: 100, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/beam-45x15, dump_every: 0}
