# Penalty study base case, thesis Fig. 4.4 / Table 4.2: the simply supported beam on a 75 x 25
# lattice, r_min = 1.1 D (the thesis's value for this study). Not stated there and chosen here:
# D = 1 mm, k0 = 100 kN/mm, F = 100 N (c scales with F^2; this puts c in the thesis's range),
# f = 0.6, and the stop rules of the base case.
name: penalty-75x25
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 75, nely: 25, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.6, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.1e-3}
supports:
  - {select: {nearest: [0.0, 0.0]}, fix: [x, y]}
  - {select: {nearest: [0.075, 0.0]}, fix: [y]}
simulations:
  - name: load
    loads: [{select: {nearest: [0.0375, 0.0208]}, force: [0.0, -100.0]}]
optimiser: {move_limit: 0.2, max_iterations: 300, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/penalty-75x25, dump_every: 0}
