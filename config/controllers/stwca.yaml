# Adaptive-gain super-twisting (paper Table II; eqs. 25-33, 36-40). x and y stay PID.
/**:
  ros__parameters:
    control:
      law: stwca
      attitude_reference_filter: 0.02   # s, derivative filter giving phi_d_dot, theta_d_dot
      # Switches of issue 11's candidate causes (docs/stwca-analysis.md); the defaults keep
      # the reproduction's numbers.
      mass_model: uav_and_links         # mass of eqs. 22, 28: uav_and_links (2.2 kg) | uav (2 kg)
      thrust_filter: 0.0                # s, low-pass on the U1 of eq. 22; 0 = off
      outer:                            # eqs. 23-24
        x: {kp: 5.0, ki: 4.44, kd: 1.34}
        y: {kp: 5.0, ki: 4.44, kd: 1.34}
      stwca:
        # lambda: sliding surface slope (eq. 25); k1_0, k2_0: initial gains; alpha, epsilon:
        # adaptation (eqs. 38-39); tau: time constant of the filtered differentiator giving
        # sigma_dot (eq. 40; not in Table II, our choice).
        z: {lambda: 10.0, k1_0: 0.1, k2_0: 0.1, alpha: 110.0, epsilon: 0.1, tau: 0.01}
        roll: {lambda: 30.0, k1_0: 0.1, k2_0: 0.1, alpha: 52.0, epsilon: 0.01, tau: 0.01}
        pitch: {lambda: 30.0, k1_0: 0.1, k2_0: 0.1, alpha: 50.0, epsilon: 0.01, tau: 0.01}
        yaw: {lambda: 10.0, k1_0: 0.1, k2_0: 0.1, alpha: 148.0, epsilon: 0.1, tau: 0.01}
        q1: {lambda: 30.0, k1_0: 0.1, k2_0: 0.1, alpha: 510.0, epsilon: 0.01, tau: 0.01}
        q2: {lambda: 30.0, k1_0: 0.1, k2_0: 0.1, alpha: 1440.0, epsilon: 0.01, tau: 0.01}
        # Options, off by default (see uam_core/control/super_twisting.py):
        gain_floor: 0.0                 # 0 = off; else K1, K2 never fall below it
        gain_ceiling: 0.0               # 0 = off; else K1, K2 never exceed it
        discretisation: explicit        # explicit (Euler, as in the paper) | implicit
