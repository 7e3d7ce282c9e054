# RMSE against a step force on the UAV along world x (paper IV-B1 tests 1.5 N from t = 5 s):
# 0 to 5 N, both controllers.
# uam sweep config/sweeps/force.yaml --out out/sweeps/force
scenarios: [uav_force_x]
controllers: [stwca, pid]
duration: 30.0
grid:
  scenario.uav_force[0]: {linspace: [0.0, 5.0, 11]}  # N: 0, 0.5, ..., 5
repeats: 1
divergence_bound: 1.0                                # m of end-effector position error
metric: pos_rmse
