# Mass loading at the end effector (paper IV-B2): a 1.3 N weight at the tip.
/**:
  ros__parameters:
    scenario:
      name: tip_mass
      duration: 30.0                    # s of simulated flight
      plant: multibody                  # multibody (exact, Pinocchio) | paper (eqs. 1-18)
      uav_force: [0.0, 0.0, 0.0]        # N, external force on the UAV, world frame
      uav_force_start: 0.0              # s, applied from this time on
      tip_weight: 1.3                   # N, payload weight at the end effector (unknown to the controllers)
