"""Bridge from coil on-time commands to the robot's serial radio. No nodes yet."""
