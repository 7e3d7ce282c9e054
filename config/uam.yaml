# Physical model of the aerial manipulator (paper section IV; docs/design.md section 5).
# Read by every node (the "/**" wildcard) and by batch mode. Doubles are written with a
# decimal point: ROS 2 refuses an integer for a double parameter.
/**:
  ros__parameters:
    gravity: 9.81                       # m/s^2, world -z (eq. 3)
    uav:
      mass: 2.0                         # kg
      inertia: [1.24, 1.24, 2.48]       # kg m^2, diag(Ixx, Iyy, Izz)
      rotor_arm_length: 0.25            # m, rotor distance from the centre of mass
      thrust_coefficient: 3.0e-5        # N s^2, thrust = b Omega^2
      drag_coefficient: 7.5e-7          # N m s^2, rotor drag torque = d Omega^2
      rotor_speed_min: 0.0              # rad/s
      rotor_speed_max: 1000.0           # rad/s (hover with the arm needs about 424 rad/s)
      motor_time_constant: 0.0          # s; 0 = no motor lag (as in the paper)
    arm:
      # Geometry of docs/design.md section 5: joint 1 pitches about y_B at the UAV centre of
      # mass, joint 2 rolls about x of link 1, links hang along -z at q = 0.
      base_offset: [0.0, 0.0, 0.0]      # m, joint 1 in the UAV body frame
      joint1_axis: [0.0, 1.0, 0.0]
      joint2_axis: [1.0, 0.0, 0.0]
      link_direction: [0.0, 0.0, -1.0]  # each link extends along this axis of its frame
      link_mass: 0.1                    # kg
      link_length: 0.25                 # m
      link_inertia_joint: 0.0021        # kg m^2 about the joint (a uniform rod: 5.4e-4 at the CoM)
      link_inertia_axial: 1.0e-6        # kg m^2 about the rod's own axis (thin rod)
