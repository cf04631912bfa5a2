# Multi-load cantilever, thesis Fig. 5.4 in 2D: a cantilever clamped along its left edge with two
# load cases at the free end, one up and one down, each its own simulation on the same design:
# C = 0.5 C1 + 0.5 C2 (Eq. 5.1). The design comes out symmetric about the mid-height.
# Chosen here: 60 x 30 lattice, D = 1 mm, k0 = 100 kN/mm, 100 N at the right end, f = 0.4.
name: two-load-cantilever
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 60, nely: 31, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.4, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, 0.0006], [null, null]]}, fix: [x, y]}
simulations:
  - name: up
    weight: 0.5
    loads: [{select: {nearest: [0.0595, 0.01299]}, force: [0.0, 100.0]}]
  - name: down
    weight: 0.5
    loads: [{select: {nearest: [0.0595, 0.01299]}, force: [0.0, -100.0]}]
optimiser: {move_limit: 0.2, max_iterations: 100, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/two-load-cantilever, dump_every: 0}
