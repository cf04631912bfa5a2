# Material nonlinearity, thesis Fig. 4.22-4.25: the three-support beam of three_supports.yaml
# with the displacement imposed as a settlement of the mid support instead of a plate on top,
# and lateral supports half as wide; maximise the strain energy at that settlement, f = 0.25.
# This file is the linear material (Lin); studies/settlement.yaml runs Weak, Weak-T and Weak-C.
# Chosen here (the thesis gives no dimensions): the 60 x 30 lattice of three_supports.yaml
# (D = 1 mm), lateral supports the outer 2 particles of the bottom row (4 in three_supports),
# mid support the central 8, all solid non-design particles held in x (the lateral ones in y
# too); settlement 0.1 mm (at 0.2 mm the Newton solver cannot follow saturated Weak designs).
name: settlement
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 60, nely: 30, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8, a: 4.0e5}
design:
  volume_fraction: 0.25
  penalty: 2
  chi_min: 1.0e-3
  fixed:
    - {select: {box: [[null, 0.0015], [null, 0.0005]]}, chi: 1.0}
    - {select: {box: [[0.0265, 0.0335], [null, 0.0005]]}, chi: 1.0}
    - {select: {box: [[0.0585, null], [null, 0.0005]]}, chi: 1.0}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, 0.0015], [null, 0.0005]]}, fix: [x, y]}
  - {select: {box: [[0.0265, 0.0335], [null, 0.0005]]}, fix: [x]}
  - {select: {box: [[0.0585, null], [null, 0.0005]]}, fix: [x, y]}
simulations:
  - name: settle
    objective: strain_energy
    loads: [{select: {box: [[0.0265, 0.0335], [null, 0.0005]]}, displacement: [null, -1.0e-4]}]
optimiser: {move_limit: 0.2, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/settlement, dump_every: 0}
