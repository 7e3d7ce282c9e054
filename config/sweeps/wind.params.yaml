# Wind on the UAV (beyond the paper), a parameter file applied after a scenario's:
#   uam batch --scenario nominal --params-file config/sweeps/wind.params.yaml
#   uam run   --scenario nominal --params-file config/sweeps/wind.params.yaml
# and by config/sweeps/gust.yaml (params_files). A 4 m/s mean wind along world x with
# Dryden turbulence of light intensity at low altitude (MIL-HDBK-1797 at h = 2 m: L_w = h,
# L_u = L_v = h / (0.177 + 0.000823 h)^1.2 with h in feet = 15 m, sigma_u = sigma_v =
# 2 sigma_w), from t = 5 s, through a drag coefficient of 0.05 N s^2/m^2 (0.8 N at 4 m/s).
/**:
  ros__parameters:
    scenario:
      wind:
        speed: 4.0                      # m/s, mean wind along world x (carries the turbulence)
        drag_coefficient: 0.05          # k of F = k |w| w, N s^2/m^2
        start: 5.0                      # s
      dryden:
        intensity: [1.0, 1.0, 0.5]      # m/s, sigma_u, sigma_v, sigma_w
        scale_length: [15.0, 15.0, 2.0] # m, L_u, L_v, L_w
        seed: 1.0                       # a whole number (uam sweep sets it per run)
