# Fracture under impact with a static stiffness objective, thesis Ch. 5.5 (Figs. 5.5-5.8), at
# the thesis's scale: 45 x 15 beam, 6 x 2 mm patch at the top centre starting at 2 m/s, bonds
# breaking at 10 % strain, Hertz contact, static point load; the material and units of
# cases/impact_fracture.yaml (its 15 x 5 version, which runs here in minutes). 6,000 steps of
# 1 us let the impact wave cross the three-times-longer beam about as often as 2,000 do on the
# 15 x 5 beam. Weights: 0.5 / U_frac and 0.5 / U* of the uniform design (1.013e-5 J, 2.294e-7 J;
# studies/impact_fracture.yaml shows how to sweep alpha, beta). Cost: one impact run takes
# ~1.7 s here, finite differences need ~670 of them per iteration: run it on many cores, e.g.
# mpirun -n 32 deto run cases/impact_fracture_45x15.yaml (one LAMMPS instance per rank).
name: impact-fracture-45x15
units: SI
engine: {name: lammps, options: {force_tolerance: 1.0e-6}}
geometry: {lattice: hex2d, nelx: 45, nely: 15, diameter: 1.0e-3}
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
  - {select: {nearest: [0.045, 0.0]}, fix: [y]}
simulations:
  - name: impact
    type: dynamic
    objective: fracture_energy
    weight: 4.93e4          # 0.5 / 1.013e-5 J
    timestep: 1.0e-6
    steps: 6000
    record_every: 100
    loads: [{select: {box: [[0.0195, 0.0255], [0.0104, null]]}, velocity: [0.0, -2.0]}]
  - name: static
    objective: compliance
    weight: 2.18e6          # 0.5 / 2.294e-7 J
    loads: [{select: {nearest: [0.0225, 0.01212]}, force: [0.0, -1.0e-3]}]
# Move limit 0.1, one chi level per iteration: with 0.2 the combined run swung with period two
# (U* between 1.9e-7 and 9.0e-7 J over 7 iterations) as the fracture term took the particle
# under the static load down two levels and the compliance term put it back.
optimiser: {move_limit: 0.1, max_iterations: 20, tolerance: 4.0e-3, stop: [change]}
output: {directory: runs/impact-fracture-45x15, dump_every: 0}
