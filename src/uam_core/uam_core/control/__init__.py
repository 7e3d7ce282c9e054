"""Control laws: PID, adaptive super-twisting, the quadrotor cascade and computed torque."""
