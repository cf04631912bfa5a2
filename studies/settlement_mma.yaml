# Thesis Fig. 4.23-4.25, the settlement case (cases/settlement.yaml), each saturating law's
# design optimised with MMA from the uniform start (studies/settlement.yaml: OC). On the
# three-support plate OC ends below the Lin design under Weak (0.2305 against 0.2466 J) and MMA
# above it (0.2917 J), both from the uniform start: OC's multiplicative steps cross the jumps
# between equilibrium branches of grey designs downwards, MMA's conservative ones climb.
# With MMA's stop at a change of 4e-3 the Weak run ends after 74 iterations 0.13 % below the Lin
# design under Weak (0.032304 against 0.032346 J): at 0.1 mm the designs differ by little, so
# the saturating laws' runs stop at a change of 1e-3 (or 300 iterations).
# Then: python validation/cross_material.py studies/settlement_mma.yaml --curve-to 5
name: settlement-mma
case: ../cases/settlement.yaml
variants:
  - {label: "Lin", set: {}}
  - {label: "Weak", set: {"interaction.potential": weak, "optimiser.method": mma,
                          "optimiser.tolerance": 1.0e-3, "optimiser.max_iterations": 300}}
  - {label: "Weak-T", set: {"interaction.potential": weak-t, "optimiser.method": mma,
                            "optimiser.tolerance": 1.0e-3, "optimiser.max_iterations": 300}}
  - {label: "Weak-C", set: {"interaction.potential": weak-c, "optimiser.method": mma,
                            "optimiser.tolerance": 1.0e-3, "optimiser.max_iterations": 300}}
output: validation/settlement-mma
