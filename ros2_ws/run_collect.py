#!/usr/bin/env python3
"""

The entry point only; the script is fish_bringup.collect (`ros2 run fish_bringup run_collect` on a ROS machine).
Options: run_collect.py --help.
"""

from _entry import main

raise SystemExit(main('fish_bringup.collect'))
