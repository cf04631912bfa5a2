# Thesis Ch. 5.5 (Figs. 5.6-5.8) at the thesis's scale: the 45 x 15 impact beam optimised for
# C = alpha U_frac + beta U* with (alpha, beta) = (0, 1), (0.5, 0.5), (1, 0); weights are
# alpha / U_frac and beta / U* of the uniform design (cases/impact_fracture_45x15.yaml).
# Finite differences over every design particle for the impact (~670 runs per iteration,
# ~20 min on one core), direct for the static load; each variant checkpoints every iteration
# under validation/impact-45x15/, so `deto study studies/impact_fracture_45x15.yaml --resume`
# continues where an interrupted run stopped.
name: impact-fracture-45x15
case: ../cases/impact_fracture_45x15.yaml
variants:
  - {label: "compliance-only", set: {"simulations[0].weight": 0.0,
                                     "simulations[1].weight": 4.36e6}}
  - {label: "combined", set: {"optimiser.workers": 2}}
  - {label: "fracture-only", set: {"simulations[0].weight": 9.87e4,
                                   "simulations[1].weight": 0.0, "optimiser.workers": 2}}
output: validation/impact-45x15
