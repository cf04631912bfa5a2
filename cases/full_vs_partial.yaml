# Full vs partial sensitivities, thesis Ch. 4.3.1 (Eq. 4.2, Figs. 4.12-4.16): a 45 x 15 beam
# pinned at both ends of its central axis, loaded at its centre (Fig. 4.10a's layout; the text
# says "double-pinned"), r_min = 1.1 mm; otherwise the base case (D = 1 mm, k0 = 100 kN/mm,
# f = 0.6). The central axis is row 8 of 15, which has no particle at mid-span: the load is
# shared by its two middle particles. validation/full_vs_partial.py scales the 1 kN to 0.2, 2
# and 20 kN.
name: full-vs-partial
units: SI
engine: reference
geometry: {lattice: hex2d, nelx: 45, nely: 15, diameter: 1.0e-3}
interaction: {potential: harmonic, k0: 1.0e8}
design: {volume_fraction: 0.6, penalty: 2, chi_min: 1.0e-3}
filter: {radius: 1.1e-3}
supports:
  - {select: {nearest: [0.001, 0.0060622]}, fix: [x, y]}
  - {select: {nearest: [0.044, 0.0060622]}, fix: [x, y]}
simulations:
  - name: load
    loads: [{select: {box: [[0.0215, 0.0235], [0.006, 0.0062]]}, force: [0.0, -1000.0]}]
optimiser: {move_limit: 0.2, max_iterations: 30, tolerance: 4.0e-3}
output: {directory: runs/full-vs-partial, dump_every: 0}
