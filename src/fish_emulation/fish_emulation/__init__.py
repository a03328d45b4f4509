"""Stand-ins for the lab hardware, so every real code path runs here: the robot's firmware on a pty
swimming the reference plant, and the synthetic overhead camera."""
