"""uam_control_node: the quadrotor and arm controller nodes."""
