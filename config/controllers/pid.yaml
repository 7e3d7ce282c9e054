# PID baseline (paper Table I). Gains act on accelerations: each loop keeps the model
# compensation of eqs. 28 and 31-34 and replaces "-lambda e_dot + u" by the PID law.
/**:
  ros__parameters:
    control:
      law: pid
      attitude_reference_filter: 0.02   # s, derivative filter giving phi_d_dot, theta_d_dot
      outer:                            # eqs. 23-24
        x: {kp: 7.5, ki: 6.42, kd: 2.19}
        y: {kp: 7.5, ki: 6.42, kd: 2.19}
      pid:
        z: {kp: 26.0, ki: 18.4, kd: 9.18}
        roll: {kp: 108.0, ki: 272.0, kd: 10.4}
        pitch: {kp: 108.0, ki: 272.0, kd: 10.4}
        yaw: {kp: 30.0, ki: 22.8, kd: 9.86}
        q1: {kp: 70.0, ki: 81.3, kd: 15.1}
        q2: {kp: 70.0, ki: 81.3, kd: 15.1}
