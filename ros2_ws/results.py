#!/usr/bin/env python3
"""Regenerate docs/results.md through the ROS graph (make results); the script is fish_experiments.results."""

from _entry import main

if __name__ == '__main__':      # the robots section's worker processes (spawn) import this file again
    raise SystemExit(main('fish_experiments.results'))
