# Pinned beam, thesis Fig. 4.1d-f: 109 x 45 lattice, both bottom corners pinned, 1 kN at the
# top middle; otherwise the base case (D = 1 mm, k0 = 100 kN/mm, f = 0.6, r_min = 1.5 mm).
name: pinned-beam
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 109, nely: 45, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.6, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.5e-3}
supports:
  - {select: {nearest: [0.0, 0.0]}, fix: [x, y]}
  - {select: {nearest: [0.109, 0.0]}, fix: [x, y]}
simulations:
  - name: load
    loads: [{select: {nearest: [0.0545, 0.0381]}, force: [0.0, -1000.0]}]
optimiser: {move_limit: 0.2, max_iterations: 200, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/pinned-beam, dump_every: 10}
