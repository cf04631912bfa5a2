# A two-material cantilever (DETO_3D's num_mat 2 designs): a 60 x 20 hex plate clamped on its
# left edge and loaded at the middle of its right edge. Material "stiff" (k0 1e8 N/m) fills the
# half next to the wall and may use 50 % of it; "soft" (k0 2.5e7 N/m) fills the outer half and
# may use 40 % of it, with an infill limit: the mean chi within 4 D of any soft particle at most
# 0.55 (DETO_3D's local_avgchi), so the soft half spreads as a lattice instead of solid members.
# A bond across the two halves has k0 = 2 k_a k_b / (k_a + k_b) = 4e7 N/m (half-bonds in series).
name: two-materials
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 60, nely: 20, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design:
  volume_fraction: 0.5
  penalty: 2
  chi_min: 1.0e-3
  materials:
    - {name: stiff, select: {box: [[null, 0.0295], [null, null]]}, volume_fraction: 0.5}
    - {name: soft, k0: 2.5e7, volume_fraction: 0.4, local: {radius: 4.0e-3, max: 0.55}}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, 0.0011], [null, null]]}, fix: [x, y]}
simulations:
  - name: load
    loads: [{select: {nearest: [0.060, 0.0082]}, force: [0.0, -100.0]}]
optimiser: {method: mma, move_limit: 0.2, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], objective_tolerance: 1.0e-3}
output: {directory: runs/two-materials, dump_every: 25}
