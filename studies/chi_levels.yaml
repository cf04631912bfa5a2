# Thesis Fig. 5.1: the simply supported beam (135 x 45, Table 4.1) with continuous chi, as the
# 2D code ran it, against a chi map of 20 levels, as DETO_3D runs it on LAMMPS (one particle type
# per level). The third variant separates the levels' effect from the engine's.
name: chi-levels
case: ../cases/simply_supported_beam.yaml
variants:
  - {label: continuous, set: {}}
  - {label: levels-20, set: {design.chi_map: {levels: 20}}}
  - {label: levels-20-lammps, set: {design.chi_map: {levels: 20}, engine: lammps}}
output: runs/studies/chi-levels
