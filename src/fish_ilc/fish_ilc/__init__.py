"""Imitation-learning controller (ILC): G-MPC demonstrations, BC and DAgger training, ilc_node."""
