"""Files that ship with fish_core: the transition data set and the FDM trained on it.

`make fdm` regenerates both (see README); `make fdm ROBOT=slow` those of a robot variant
(fish_fdm_sim.plant.ROBOTS: transitions_slow.npz, fdm_slow.pt). They are package data, so they are found the same way
from a source tree, a pip install, or a colcon install.
"""

from importlib import resources

DATASET = 'transitions.npz'
FDM = 'fdm.pt'
DEFAULT_ROBOT = 'default'    # the reference plant's files keep the plain names


def variant(name, tag):
    """`name` with _<tag> before its extension (fdm.pt, 'slow' -> fdm_slow.pt); `name` itself for no tag."""
    if not tag:
        return name
    stem, dot, ext = name.partition('.')
    return f'{stem}_{tag}{dot}{ext}'


def for_robot(name, robot=DEFAULT_ROBOT):
    """The shipped file `name` (DATASET, FDM) of a robot variant (fish_fdm_sim.plant.ROBOTS):
    the name itself for the default robot, else with _<robot> before the extension (fdm_slow.pt)."""
    return variant(name, '' if robot == DEFAULT_ROBOT else robot)


def fdm_for(robot=DEFAULT_ROBOT):
    return for_robot(FDM, robot)


def dataset_for(robot=DEFAULT_ROBOT):
    return for_robot(DATASET, robot)


def shipped(name):
    """Absolute path of a shipped file, e.g. shipped(FDM)."""
    return str(resources.files('fish_core').joinpath('data', name))
