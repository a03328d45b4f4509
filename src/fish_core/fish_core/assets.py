"""Files that ship with fish_core: the transition data set and the FDM trained on it.

`make fdm` regenerates both (see README). They are package data, so they are found the same way
from a source tree, a pip install, or a colcon install.
"""

from importlib import resources

DATASET = 'transitions.npz'
FDM = 'fdm.pt'


def shipped(name):
    """Absolute path of a shipped file, e.g. shipped(FDM)."""
    return str(resources.files('fish_core').joinpath('data', name))
