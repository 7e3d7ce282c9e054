"""uam_core: physics and control of the quadrotor with a 2-DOF arm, no ROS."""
