# Material nonlinearity, thesis Fig. 4.18-4.21, on the thesis's 30 x 15 lattice of D = 1 mm
# (its Fig. 4.20, compared there with Maute et al. 1998). The thesis gives no other dimensions;
# chosen here so that the linear optimum is a central pillar with thin diagonal branches to
# the lateral supports, as in Fig. 4.19a: lateral supports of 8 particles at the bottom
# corners (centres 0.5-7.5 mm and 22.5-29.5 mm), a mid support of 2 (14.5, 15.5 mm), a plate
# of 4 at the top middle (13.5-16.5 mm), all held in x and y, solid non-design particles;
# f = 0.3; imposed displacement 0.2 mm (the strain of the thesis's 0.4 mm on a lattice twice
# as tall). The plate is wider than the mid support, so under the saturating Weak law a pillar
# is capped by its support and branches to the lateral supports add strength.
# studies/material_nonlinearity_30x15.yaml runs Lin and Weak (a = 400 / mm, Table 4.3).
name: three-supports-30x15
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 30, nely: 15, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8, a: 4.0e5}
design:
  volume_fraction: 0.3
  penalty: 2
  chi_min: 1.0e-3
  fixed:
    - {select: {box: [[null, 0.00775], [null, 0.00025]]}, chi: 1.0}
    - {select: {box: [[0.01425, 0.01575], [null, 0.00025]]}, chi: 1.0}
    - {select: {box: [[0.02225, null], [null, 0.00025]]}, chi: 1.0}
    - {select: {box: [[0.01325, 0.01675], [0.0119, null]]}, chi: 1.0}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, 0.00775], [null, 0.00025]]}, fix: [x, y]}
  - {select: {box: [[0.01425, 0.01575], [null, 0.00025]]}, fix: [x, y]}
  - {select: {box: [[0.02225, null], [null, 0.00025]]}, fix: [x, y]}
simulations:
  - name: press
    objective: strain_energy
    loads: [{select: {box: [[0.01325, 0.01675], [0.0119, null]]}, displacement: [0.0, -2.0e-4]}]
optimiser: {move_limit: 0.2, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/three-supports-30x15, dump_every: 0}
