"""Where the shipped params files and the colcon install are, from an install or from the source tree.

Installed (colcon): <install>/fish_bringup/lib/python3.X/site-packages/fish_bringup/ and the params
files in <install>/fish_bringup/share/fish_bringup/params/. From the source tree (unit tests):
src/fish_bringup/fish_bringup/ and src/fish_bringup/params/, with the workspace's install in
ros2_ws/install.
"""

import os

_PKG = os.path.dirname(os.path.abspath(__file__))
_PREFIX = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(_PKG))))
_SHARE_PARAMS = os.path.join(_PREFIX, 'share', 'fish_bringup', 'params')
INSTALLED = os.path.isdir(_SHARE_PARAMS)
PARAMS_DIR = _SHARE_PARAMS if INSTALLED else os.path.join(os.path.dirname(_PKG), 'params')
DEFAULT_INSTALL = (os.path.dirname(_PREFIX) if INSTALLED
                   else os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(_PKG))), 'ros2_ws', 'install'))
FASTDDS_LOCALHOST = os.path.join(PARAMS_DIR, 'fastdds_localhost.xml')


def params_file(name):
    """The shipped params file `name` (sim, real, bridge, tracker) as a path."""
    return os.path.join(PARAMS_DIR, f'{name}.yaml')
