# Thesis Fig. 4.6: volume fraction f = 0.5 .. 0.7 on the simply supported beam.
name: volume-fraction
case: ../cases/simply_supported_beam.yaml
parameter: design.volume_fraction
values: [0.5, 0.55, 0.6, 0.65, 0.7]
output: runs/studies/volume-fraction
