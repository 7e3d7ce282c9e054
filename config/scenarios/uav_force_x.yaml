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
