# A small, quick simply supported beam (60 x 20 lattice), same physics as the thesis's base case.
name: beam-60x20
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 60, nely: 20, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.5, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.5e-3}
supports:
  - {select: {nearest: [0.0, 0.0]}, fix: [x, y]}
  - {select: {nearest: [0.060, 0.0]}, fix: [y]}
simulations:
  - name: load
    loads: [{select: {nearest: [0.030, 0.0165]}, force: [0.0, -1000.0]}]
optimiser: {move_limit: 0.2, max_iterations: 120, tolerance: 4.0e-3,
            stop: [change, window, objective]}
output: {directory: runs/beam-60x20, dump_every: 20}
