#!/usr/bin/env python3
"""

The entry point only; the script is fish_bringup.sim (`ros2 run fish_bringup run_sim` on a ROS machine).
Options: run_sim.py --help.
"""

from _entry import main

raise SystemExit(main('fish_bringup.sim'))
