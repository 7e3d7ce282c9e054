"""uam_clik_node: the CLIK reference node (desired trajectory and eq. 21)."""
