# Thesis Fig. 4.22-4.25: the three-support beam with a settling mid support optimised for each material of Table 4.3.
# validation/cross_material.py then evaluates each design under the other materials.
name: settlement
case: ../cases/settlement.yaml
parameter: interaction.potential
values: [harmonic, weak, weak-t, weak-c]
output: runs/studies/settlement
