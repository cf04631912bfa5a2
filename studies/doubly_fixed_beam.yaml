# Thesis Fig. 4.26-4.29: the doubly fixed beam optimised for each material of Table 4.3.
# validation/cross_material.py then evaluates each design under the other materials.
name: doubly-fixed-beam
case: ../cases/doubly_fixed_beam.yaml
parameter: interaction.potential
values: [harmonic, weak, weak-t, weak-c]
output: runs/studies/doubly-fixed-beam
