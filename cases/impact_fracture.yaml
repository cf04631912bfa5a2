# Fracture under impact with a static stiffness objective, thesis Ch. 5.5 (Figs. 5.5-5.8), on a
# 15 x 5 version of the thesis's 45 x 15 beam so that finite differences over every particle
# run here in minutes (the 45 x 15 version: cases/impact_fracture_45x15.yaml).
# C = alpha U_frac + beta U*: sim 1 a soft impact (the top-centre patch starts at 2 m/s
# downwards, bonds break at 10 % strain, Hertz contact between particles), sim 2 a static point
# load; studies/impact_fracture.yaml runs (alpha, beta) = (0, 1), (0.5, 0.5), (1, 0).
# Chosen here (the thesis's Table 4.1 stiffness, k0 = 100 kN/mm, gives a bond wave speed of
# ~9 km/s: a 2 m/s impact strains bonds by ~2e-4 and breaks none): D = 1 mm, density 2500 kg/m^3,
# k0 = 500 N/m (bond wave speed ~20 m/s, so 2 m/s strains bonds by ~10 %), Hertz modulus 5 MPa
# (contacts stiffer than bonds, ~10 k0 / D), timestep 1 us (0.07 of the fastest bond period
# / 2 pi), 2,000 steps,
# static load 1 mN (u ~ 0.02 D); the weights are alpha / U_frac and beta / U* of the uniform
# design (2.51e-6 J and 1.93e-7 J), so that both terms count.
name: impact-fracture
units: SI
# FIRE stalls near 1e-7 of the 1 mN load on some of these designs: 1e-6 is ample for U*
engine: {name: lammps, options: {force_tolerance: 1.0e-6}}
geometry: {lattice: hex2d, nelx: 15, nely: 5, diameter: 1.0e-3}
interaction:
  potential: harmonic
  k0: 500.0
  density: 2500.0
  break_strain: 0.1
  contact: {young: 5.0e6, poisson: 0.3}
design: {volume_fraction: 0.5, penalty: 2, chi_min: 1.0e-3, chi_map: {levels: 11}}
filter: {radius: 1.5e-3}
supports:
  - {select: {nearest: [0.0, 0.0]}, fix: [x, y]}
  - {select: {nearest: [0.015, 0.0]}, fix: [y]}
simulations:
  - name: impact
    type: dynamic
    objective: fracture_energy
    weight: 1.99e5          # 0.5 / 2.51e-6 J
    timestep: 1.0e-6
    steps: 2000
    record_every: 50
    loads: [{select: {box: [[0.0065, 0.0085], [0.0034, null]]}, velocity: [0.0, -2.0]}]
  - name: static
    objective: compliance
    weight: 2.59e6          # 0.5 / 1.93e-7 J
    loads: [{select: {nearest: [0.0075, 0.00346]}, force: [0.0, -1.0e-3]}]
optimiser: {move_limit: 0.2, max_iterations: 20, tolerance: 4.0e-3, stop: [change]}
output: {directory: runs/impact-fracture, dump_every: 0}
