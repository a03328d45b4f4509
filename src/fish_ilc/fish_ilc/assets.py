"""Files that ship with fish_ilc: the G-MPC demonstrations and the ILCs trained on them.

`make ilc` regenerates them (fish_ilc.train). Package data, found from a source tree or an install.
"""

from importlib import resources

DEMONSTRATIONS = 'demonstrations.npz'
DAGGER_DEMONSTRATIONS = 'dagger_demonstrations.npz'
ILC_BC = 'ilc_bc.pt'
ILC_DAGGER = 'ilc_dagger.pt'


def shipped(name):
    return str(resources.files('fish_ilc').joinpath('data', name))
