# A compliant force inverter (Sigmund 1997), whole domain, mm / N: a 40 x 31 design domain
# pushed in +x at the middle of its left side through an input spring; the middle of its right
# side must move in -x against an output spring (the work piece). The springs are strips of
# non-design particles, grounded at their outer ends (a DEM model needs no spring elements).
# Objective: the output displacement along -x, maximised, by MMA with its adjoint sensitivity.
# The design domain's left corners are held. Pair penalty p = 2 (k ~ chi^2p: p = 3 per pair
# would leave the uniform start far softer than the input spring).
name: force-inverter
units: mm-N-s
engine: reference
geometry:
  lattice: hex2d
  nelx: 60
  nely: 31
  diameter: 1.0
  remove:                                        # leave 3-row strips either side: the springs
    - {box: [[null, 9.9], [null, 11.2]]}
    - {box: [[null, 9.9], [14.8, null]]}
    - {box: [[50.1, null], [null, 11.2]]}
    - {box: [[50.1, null], [14.8, null]]}
interaction: {potential: harmonic, k0: 1.0e3}
design:
  volume_fraction: 0.3
  penalty: 2
  chi_min: 1.0e-3
  fixed:
    - {select: {box: [[null, 9.9], [null, null]]}, chi: 0.5}     # input spring
    - {select: {box: [[50.1, null], [null, null]]}, chi: 0.25}   # output spring (softer)
    - {select: {box: [[9.9, 11.2], [11.2, 14.8]]}, chi: 1.0}     # solid input port
    - {select: {box: [[48.8, 50.1], [11.2, 14.8]]}, chi: 1.0}    # solid output port
filter: {radius: 1.5}
supports:
  - {select: {box: [[null, 1.2], [null, null]]}, fix: [x, y]}    # input spring's ground
  - {select: {box: [[58.8, null], [null, null]]}, fix: [x, y]}   # output spring's ground
  - {select: {box: [[9.9, 12.2], [null, 1.0]]}, fix: [x, y]}     # design domain's corners
  - {select: {box: [[9.9, 12.2], [24.9, null]]}, fix: [x, y]}
simulations:
  - name: push
    loads: [{select: {nearest: [10.0, 12.99]}, force: [1.0e-3, 0.0]}]
    objective: displacement
    output: {select: {nearest: [50.0, 12.99]}, direction: [-1.0, 0.0]}
    maximise: true
optimiser: {method: mma, move_limit: 0.1, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change]}
output: {directory: runs/force-inverter, dump_every: 0}
