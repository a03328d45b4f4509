"""The graphs as data and the runner that starts and stops them; the start scripts; the shipped params."""
