"""uam_sim_node: the plant node and clock master."""
