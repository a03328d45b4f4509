"""Overhead-camera tracker publishing the robot's Odometry. No nodes yet."""
