# Material nonlinearity, thesis Fig. 4.18-4.21: a beam on three supports with an imposed
# displacement at a plate at the top middle; maximise the strain energy at that
# displacement, f = 0.3. This file is the linear material (Lin); studies/material_nonlinearity.yaml
# runs Weak, Weak-T and Weak-C (a = 400 / mm, Table 4.3) as well.
# Chosen here (the thesis gives no dimensions): a 60 x 30 lattice of D = 1 mm, supports and plate
# 6 mm wide, all held in x and y; supports and plate are solid non-design particles; u = 0.2 mm
# (the thesis: 0.4 mm on its own lattice; at 0.4 mm here the saturated Weak bonds turn designs
# into near-mechanisms that the Newton solver cannot follow).
name: three-supports
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 60, nely: 30, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8, a: 4.0e5}
design:
  volume_fraction: 0.3
  penalty: 2
  chi_min: 1.0e-3
  fixed:
    - {select: {box: [[null, 0.0035], [null, 0.0005]]}, chi: 1.0}
    - {select: {box: [[0.0265, 0.0335], [null, 0.0005]]}, chi: 1.0}
    - {select: {box: [[0.0565, null], [null, 0.0005]]}, chi: 1.0}
    - {select: {box: [[0.0265, 0.0335], [0.0247, null]]}, chi: 1.0}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, 0.0035], [null, 0.0005]]}, fix: [x, y]}
  - {select: {box: [[0.0265, 0.0335], [null, 0.0005]]}, fix: [x, y]}
  - {select: {box: [[0.0565, null], [null, 0.0005]]}, fix: [x, y]}
simulations:
  - name: press
    objective: strain_energy
    loads: [{select: {box: [[0.0265, 0.0335], [0.0247, null]]}, displacement: [0.0, -2.0e-4]}]
optimiser: {move_limit: 0.2, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/three-supports, dump_every: 0}
