# RMSE against the payload at the tip (paper IV-B2 tests 1.3 N): 0 to 3 N, both controllers.
# uam sweep config/sweeps/payload.yaml --out out/sweeps/payload
scenarios: [tip_mass]
controllers: [stwca, pid]
duration: 30.0
grid:
  scenario.tip_weight: {linspace: [0.0, 3.0, 7]}    # N: 0, 0.5, ..., 3
repeats: 1
divergence_bound: 1.0                               # m of end-effector position error
metric: pos_rmse
