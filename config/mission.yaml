# The task: rates, initial hover, the helical end-effector trajectory and the CLIK.
/**:
  ros__parameters:
    rates:
      physics: 1000.0                   # Hz, RK4 step h = 1/physics
      control: 1000.0                   # Hz, must divide physics (Tc = n h)
    initial:
      position: [0.0, 0.0, 1.0]         # m, UAV hover position
      yaw: 0.0                          # rad
    # The desired end-effector trajectory: helix (below), or lemniscate or pick_and_place
    # (config/trajectories/<name>.yaml, read after this file: uam batch|run --trajectory NAME).
    trajectory: helix
    helix:
      # kappa_d: the end effector circles about a vertical axis while climbing, and all
      # three of its Euler angles oscillate at the same time. Starts from the hover pose
      # with a quintic ramp of the angular speed (zero velocity and acceleration at t=0).
      radius: 0.5                       # m
      period: 10.0                      # s per turn once ramped up
      climb_rate: 0.02                  # m/s once ramped up
      ramp_time: 3.0                    # s
      roll_amplitude: 0.2               # rad, phi_T = a sin(s)      (s: helix phase angle)
      pitch_amplitude: 0.2              # rad, theta_T = a (1 - cos s)
      yaw_amplitude: 0.25               # rad, psi_T = psi_0 + a sin(s)
    clik:
      gain: [20.0, 20.0, 20.0, 20.0, 20.0, 20.0]   # K of eq. 21 (diagonal), 1/s
      damping: 0.01                     # damped-least-squares factor of J_zeta^dagger
      acceleration_filter: 0.005        # s, time constant of the filter on d(zeta_r_dot)/dt
      rate_filter: 0.0                  # s, low-pass on theta_dot, phi_dot of the J_beta term; 0 = off
