# Thesis Fig. 4.10: rollers vs pins on the central axis, 10 kN at the centre. A linear solver
# (engine 'linear', examples/engine-plugin) gives the same design for both; DETO's geometrically
# exact engines do not (catenary action of the pins).
name: geometric-nonlinearity
case: ../cases/geometric_nonlinearity.yaml
variants:
  - {label: rollers, set: {}}
  - {label: pins, set: {"supports[0].fix": [x, y], "supports[1].fix": [x, y]}}
  # OC ends the pinned run in a local optimum 2.9 % above the rollers' design evaluated with
  # pins; a penalty continuation (p 1 -> 1.5 -> 2, 15 iterations each) ends below it
  - {label: pins-continuation, set: {"supports[0].fix": [x, y], "supports[1].fix": [x, y],
                                     "optimiser.continuation": {penalty: [1, 1.5, 2], every: 15}}}
output: runs/studies/geometric-nonlinearity
