# The material-nonlinearity pair (Lin, Weak) of studies/material_nonlinearity.yaml on LAMMPS:
# FIRE damped dynamics instead of Newton-Raphson. LAMMPS tabulates the Weak law per pair of
# chi levels, so both runs use a 20-level chi map; the relative force tolerance 1e-5 is what
# FIRE reaches on these imposed-displacement designs within its iteration budget (measured).
name: material-nonlinearity-lammps
case: ../cases/three_supports.yaml
engine: lammps
variants:
  - label: Lin
    set: {interaction.potential: harmonic, design.chi_map: {levels: 20},
          engine: {name: lammps, options: {force_tolerance: 1.0e-5}}}
  - label: Weak
    set: {interaction.potential: weak, design.chi_map: {levels: 20},
          engine: {name: lammps, options: {force_tolerance: 1.0e-5}}}
output: runs/studies/material-nonlinearity-lammps
