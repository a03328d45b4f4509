"""Gradient-based MPC (G-MPC) through the learned FDM, its node, and the path publisher."""
