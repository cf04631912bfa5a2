# Full vs partial sensitivities, thesis Ch. 4.3.1 (Figs. 4.12-4.16): a 45 x 15 simply supported
# beam, r_min = 1.1 mm, delta = 0.01; `deto sensitivity-check` scales the 1 kN load to 0.2, 2
# and 20 kN. Otherwise the base case (D = 1 mm, k0 = 100 kN/mm, f = 0.6).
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
