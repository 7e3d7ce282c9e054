# Disturbance on the UAV (paper IV-B1): 1.5 N along world x.
/**:
  ros__parameters:
    scenario:
      name: uav_force_x
      duration: 30.0                    # s of simulated flight
      plant: multibody                  # multibody (exact, Pinocchio) | paper (eqs. 1-18)
      uav_force: [1.5, 0.0, 0.0]        # N, external force on the UAV, world frame
      uav_force_start: 5.0              # s, applied from this time on (while tracking, as in IV-B1)
      tip_weight: 0.0                   # N, payload weight at the end effector (unknown to the controllers)
      tip_weight_start: 0.0             # s, picked up (at rest) at this time; 0: carried from the start
      # further disturbances (uam_core/disturbance.py, docs/sweeps.md); zeros = off
      sine_force:
        amplitude: [0.0, 0.0, 0.0]      # N, world frame: amplitude sin(2 pi frequency (t - start))
        frequency: 0.0                  # Hz
        start: 0.0                      # s
      wind:                             # force k |w| w of the wind velocity w on the UAV
        speed: 0.0                      # m/s, mean wind along world x (carries the turbulence)
        drag_coefficient: 0.0           # k, N s^2/m^2 (0: no wind force)
        start: 0.0                      # s, mean wind, turbulence and gust from this time on
      dryden:                           # Dryden turbulence (MIL-F-8785C), u along x, v along y, w vertical
        intensity: [0.0, 0.0, 0.0]      # m/s, sigma_u, sigma_v, sigma_w (0: none)
        scale_length: [15.0, 15.0, 2.0] # m, L_u, L_v, L_w
        seed: 0.0                       # a whole number (uam sweep sets it per run)
      gust:                             # 1-cosine discrete gust of the wind
        amplitude: [0.0, 0.0, 0.0]      # m/s, peak wind, world frame
        start: 0.0                      # s
        length: 1.0                     # s, duration of the whole 1 - cos
