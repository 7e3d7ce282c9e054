# PID baseline (paper Table I). Gains act on accelerations (times mass or inertia). The
# quadrotor loops are plain feedback, with gravity and tilt compensation on z only; the arm
# keeps the computed-torque structure of eq. 34 with q_ddot_r feed-forward.
/**:
  ros__parameters:
    control:
      law: pid
      attitude_reference_filter: 0.02   # s, derivative filter giving phi_d_dot, theta_d_dot
      # Switches of issue 11's candidate causes (docs/stwca-analysis.md); the defaults keep
      # the reproduction's numbers.
      mass_model: uav_and_links         # mass of eqs. 22, 28: uav_and_links (2.2 kg) | uav (2 kg)
      thrust_filter: 0.0                # s, low-pass on the U1 of eq. 22; 0 = off
      outer:                            # eqs. 23-24
        x: {kp: 7.5, ki: 6.42, kd: 2.19}
        y: {kp: 7.5, ki: 6.42, kd: 2.19}
      pid:
        feedforward: none               # none (plain feedback) | full (a_ref, eqs. 31-33)
        z: {kp: 26.0, ki: 18.4, kd: 9.18}
        roll: {kp: 108.0, ki: 272.0, kd: 10.4}
        pitch: {kp: 108.0, ki: 272.0, kd: 10.4}
        yaw: {kp: 30.0, ki: 22.8, kd: 9.86}
        q1: {kp: 70.0, ki: 81.3, kd: 15.1}
        q2: {kp: 70.0, ki: 81.3, kd: 15.1}
