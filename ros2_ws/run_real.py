#!/usr/bin/env python3
"""

The entry point only; the script is fish_bringup.real (`ros2 run fish_bringup run_real` on a ROS machine).
Options: run_real.py --help.
"""

from _entry import main

raise SystemExit(main('fish_bringup.real'))
