# Thesis Ch. 5.5 (Figs. 5.6-5.8): C = alpha U_frac + beta U* for (alpha, beta) = (0, 1),
# (0.5, 0.5), (1, 0); weights are alpha / U_frac and beta / U* of the uniform design.
# Finite differences over every design particle for the impact, direct for the static load.
name: impact-fracture
case: ../cases/impact_fracture.yaml
variants:
  - {label: "compliance-only", set: {"simulations[0].weight": 0.0, "simulations[1].weight": 5.18e6}}
  - {label: "combined", set: {}}
  # fracture only, run 60 iterations: its degeneration (a disconnected design) takes longer
  # than 20; the other two stop at the case's 20 (continuing the combined run to 60, FIRE
  # stops finding the static equilibrium on the way: its design nears a mechanism)
  - {label: "fracture-only", set: {"simulations[0].weight": 3.98e5, "simulations[1].weight": 0.0,
                                   "optimiser.max_iterations": 60}}
output: runs/studies/impact-fracture
