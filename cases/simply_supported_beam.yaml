# Simply supported beam, thesis Fig. 4.1a-c, Table 4.1 in SI units:
# 135 x 45 hexagonal lattice, D = 1 mm, k0 = 100 kN/mm, F = 1 kN at the top middle,
# pin at the bottom-left corner, roller at the bottom-right corner.
name: simply-supported-beam
units: SI
engine: reference
geometry:
  lattice: hex2d
  nelx: 135
  nely: 45
  diameter: 1.0e-3
interaction:
  potential: harmonic
  k0: 1.0e8
  bond_cutoff: 1.01
design:
  volume_fraction: 0.6
  penalty: 2
  chi_min: 1.0e-3
  chi_map: continuous
filter: {radius: 1.5e-3}
supports:
  - {select: {nearest: [0.0, 0.0]}, fix: [x, y]}
  - {select: {nearest: [0.135, 0.0]}, fix: [y]}
simulations:
  - name: load
    type: static
    loads: [{select: {nearest: [0.0675, 0.0381]}, force: [0.0, -1000.0]}]
    objective: compliance
# Not stated in the thesis: the objective-change rule is added because plain OC keeps a few
# boundary particles oscillating on this case, so the strict change rule may never trigger.
optimiser: {method: oc, move_limit: 0.2, max_iterations: 200, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/simply-supported-beam, dump_every: 10}
