"""Imitation-learning controller (ILC) that learns G-MPC's actions. No nodes yet."""
