# Thesis Fig. 4.19-4.21: the three-support system optimised for each material of Table 4.3.
# validation/cross_material.py then evaluates each design under the other materials.
name: material-nonlinearity
case: ../cases/three_supports.yaml
parameter: interaction.potential
values: [harmonic, weak, weak-t, weak-c]
output: runs/studies/material-nonlinearity
