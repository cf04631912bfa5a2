# L-shape, thesis Fig. 3.8-3.10 (Valdez et al. 2017, problem 4.5): a 50 x 50 mm square minus its
# 30 x 30 mm top-right corner, clamped along the top edge, a downward load at the right tip;
# f = 0.5, move limit 0.1, an 11-level chi map (DETO_3D's Table 3.1).
# Chosen here: D = 1 mm, k0 = 100 kN/mm, load 100 N at the top corner of the right tip.
name: l-shape
units: SI
engine: reference
geometry:
  lattice: hex2d
  nelx: 50
  nely: 58
  diameter: 1.0e-3
  remove: [{box: [[0.0205, null], [0.0205, null]]}]
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.5, penalty: 2, chi_min: 1.0e-3, chi_map: {levels: 11}}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, null], [0.049, null]]}, fix: [x, y]}
simulations:
  - name: load
    loads: [{select: {nearest: [0.05, 0.0199]}, force: [0.0, -100.0]}]
optimiser: {move_limit: 0.1, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/l-shape, dump_every: 0}
