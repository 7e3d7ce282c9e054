# Implicit adaptive super-twisting, our own law (uam_core/control/implicit_stw.py,
# docs/implicit-stw.md): the structure of STWCA (eqs. 25-37: sigma = e_dot + lambda e, the
# model compensation) with an implicit discretisation after Brogliato, Polyakov and Efimov
# (2020), the gain adaptation of Shtessel, Taleb and Plestan (2012) and a gain floor. x and
# y stay PID (eqs. 23-24). Gains tuned on the helix only (benchmarks/controllers_table.py).
/**:
  ros__parameters:
    control:
      law: implicit_stw
      attitude_reference_filter: 0.02   # s, derivative filter giving phi_d_dot, theta_d_dot
      mass_model: uav_and_links         # mass of eqs. 22, 28: uav_and_links (2.2 kg) | uav (2 kg)
      thrust_filter: 0.0                # s, low-pass on the U1 of eq. 22; 0 = off
      # eqs. 23-24; on the linear model x_ddot = v a lightly damped loop (zeta 0.13), which
      # moves the UAV, and with it the joint torques, more on the pick-and-place; better
      # damped loops chosen on the helix alone all failed there (docs/implicit-stw.md)
      outer:
        x: {kp: 11.0, ki: 12.0, kd: 2.0}
        y: {kp: 11.0, ki: 12.0, kd: 2.0}
      implicit_stw:
        # lambda: sliding surface slope (eq. 25) [1/s]; horizon: step H [s] of the implicit
        # discretisation (the control period: Brogliato et al.'s scheme; longer: the gain
        # 1/H of its set-valued part bounded); K1 starts at k1_0, stays in [k1_min, k1_max]
        # and changes by rate per second, up while |sigma| > band, down inside it; K2 = 2
        # epsilon K1 + beta_0 + 4 epsilon^2 (Shtessel, Taleb and Plestan 2012).
        z:     {lambda: 10.0, horizon: 0.02, k1_0: 2.0, k1_min: 1.0, k1_max: 200.0, rate: 20.0, band: 0.01, epsilon: 2.0, beta_0: 1.0}
        roll:  {lambda: 5.0, horizon: 0.1, k1_0: 2.0, k1_min: 1.0, k1_max: 200.0, rate: 20.0, band: 0.01, epsilon: 2.0, beta_0: 1.0}
        pitch: {lambda: 5.0, horizon: 0.1, k1_0: 2.0, k1_min: 1.0, k1_max: 200.0, rate: 20.0, band: 0.01, epsilon: 2.0, beta_0: 1.0}
        yaw:   {lambda: 10.0, horizon: 0.2, k1_0: 2.0, k1_min: 1.0, k1_max: 5.0, rate: 2.0, band: 0.01, epsilon: 2.0, beta_0: 1.0}
        # q1, q2: chosen again on the helix alone among 18 settings (H 0.01-0.1 s, lambda
        # 7.5-30, rate/epsilon 200/5 or 20/2): only H 0.01 keeps the rotation at half
        # STWCA's under the tip mass, and none lowers the joint torques' variation on the
        # helix by much (1.74x -> 1.68x PID's at best), so these stay (docs/implicit-stw.md)
        q1:    {lambda: 30.0, horizon: 0.01, k1_0: 2.0, k1_min: 1.0, k1_max: 200.0, rate: 200.0, band: 0.01, epsilon: 5.0, beta_0: 1.0}
        q2:    {lambda: 30.0, horizon: 0.01, k1_0: 2.0, k1_min: 1.0, k1_max: 200.0, rate: 200.0, band: 0.01, epsilon: 5.0, beta_0: 1.0}
