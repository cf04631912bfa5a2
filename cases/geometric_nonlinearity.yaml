# Geometric nonlinearity, thesis Fig. 4.10: the base beam (135 x 45, f = 0.6) with the supports on
# the central axis and 10 kN at the centre. This file is the roller system (both ends roll
# along x); studies/geometric_nonlinearity.yaml pins both ends instead.
# Chosen here (not in the thesis): the horizontal rigid-body motion of the roller system is held
# at the loaded centre particle, which by symmetry does not move along x.
name: geometric-nonlinearity
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 135, nely: 45, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.6, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.5e-3}
supports:
  - {select: {nearest: [0.0, 0.01905]}, fix: [y]}
  - {select: {nearest: [0.135, 0.01905]}, fix: [y]}
  - {select: {nearest: [0.0675, 0.01905]}, fix: [x]}
simulations:
  - name: load
    loads: [{select: {nearest: [0.0675, 0.01905]}, force: [0.0, -10000.0]}]
optimiser: {move_limit: 0.2, max_iterations: 200, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/geometric-nonlinearity, dump_every: 10}
