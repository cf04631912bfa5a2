# Thesis Fig. 4.4 / Table 4.2: penalty p = 1, 2, 3 on the 75 x 25 beam, with the fit
# c(n) = k1 + k2 exp(-n / k3) of each objective history.
name: penalty
case: ../cases/penalty_75x25.yaml
parameter: design.penalty
values: [1, 2, 3]
fit: exponential
output: runs/studies/penalty
