# RMSE against the intensity of Dryden turbulence in a 4 m/s wind (wind.params.yaml: light
# low-altitude turbulence shape, sigma_u = sigma_v = 2 sigma_w, from t = 5 s), both
# controllers, 3 seeds of the turbulence per point (the band of the figures).
# uam sweep config/sweeps/gust.yaml --out out/sweeps/gust
scenarios: [nominal]
controllers: [stwca, pid]
params_files: [wind.params.yaml]
duration: 20.0
grid:
  scenario.dryden.intensity:           # m/s: none, light (~1), moderate (~2), severe (~4)
    - [0.0, 0.0, 0.0]
    - [1.0, 1.0, 0.5]
    - [2.0, 2.0, 1.0]
    - [4.0, 4.0, 2.0]
repeats: 3                             # turbulence seeds 0, 1, 2
divergence_bound: 1.0
metric: pos_rmse
