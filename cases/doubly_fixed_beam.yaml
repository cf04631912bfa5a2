# Material nonlinearity, thesis Fig. 4.26-4.29: a beam partly fixed at both ends with an
# imposed settlement of its mid point, so that ties in tension work in parallel with struts in
# compression; maximise the strain energy at u = 0.6 mm, f = 0.4. This file is the linear
# material (Lin); studies/doubly_fixed_beam.yaml runs Weak, Weak-T and Weak-C.
# Chosen here (the thesis says only "similar to Fig. 4.10"): the 135 x 45 lattice of Fig. 4.10
# (D = 1 mm; H = 38 mm, which matches the thesis's 2.1 % strain estimate u / (sqrt(2) H / 2)),
# the middle third of each end column held in x and y, the settlement imposed vertically on
# the 3 particles at the centre of the middle row (solid, x free).
# Every design is solved along the loading path, 8 load steps from the undeformed state (no
# warm start): at 0.6 mm on 3 particles a single Newton step from rest lands on a spurious
# equilibrium of the geometrically exact lattice (8.56 J instead of 0.049 J for the uniform
# design, measured), and a warm start carries it from design to design.
name: doubly-fixed-beam
units: SI
engine: {name: reference, options: {warm_start: false, min_load_steps: 8}}
geometry: {lattice: hex2d, nelx: 135, nely: 45, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8, a: 4.0e5}
design:
  volume_fraction: 0.4
  penalty: 2
  chi_min: 1.0e-3
  fixed:
    - {select: {box: [[null, 0.0008], [0.0127, 0.0254]]}, chi: 1.0}
    - {select: {box: [[0.1342, null], [0.0127, 0.0254]]}, chi: 1.0}
    - {select: {box: [[0.0660, 0.0690], [0.0186, 0.0195]]}, chi: 1.0}
filter: {radius: 1.5e-3}
supports:
  - {select: {box: [[null, 0.0008], [0.0127, 0.0254]]}, fix: [x, y]}
  - {select: {box: [[0.1342, null], [0.0127, 0.0254]]}, fix: [x, y]}
simulations:
  - name: settle
    objective: strain_energy
    loads: [{select: {box: [[0.0660, 0.0690], [0.0186, 0.0195]]}, displacement: [null, -6.0e-4]}]
optimiser: {move_limit: 0.2, max_iterations: 150, tolerance: 4.0e-3,
            stop: [change, window, objective], window: 10, objective_tolerance: 1.0e-4}
output: {directory: runs/doubly-fixed-beam, dump_every: 0}
