"""What the ros2_ws/*.py entry points share: run a fish_bringup (or fish_experiments) module from the built workspace.

`make build` puts the install's packages on the venv's import path; without it, say what to do.
"""

import importlib
import sys


def main(module):
    try:
        mod = importlib.import_module(module)
    except ImportError as e:
        print(f'{sys.argv[0]}: cannot import {module} ({e}): run `make build` first, then use .venv/bin/python '
              '(or source ros2_ws/install/setup.bash)', file=sys.stderr)
        return 2
    return mod.main()
