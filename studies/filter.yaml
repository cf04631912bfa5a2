# Thesis Fig. 4.7: filter radius r_min = off (0), 1.1 D .. 3 D on the
# simply supported beam (D = 1 mm).
name: filter
case: ../cases/simply_supported_beam.yaml
parameter: filter.radius
values: [0.0, 1.1e-3, 1.5e-3, 2.0e-3, 2.5e-3, 3.0e-3]
output: runs/studies/filter
