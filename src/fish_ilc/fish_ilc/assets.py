"""Files that ship with fish_ilc: the G-MPC demonstrations and the ILCs trained on them.

`make ilc` regenerates them (fish_ilc.train). Package data, found from a source tree or an install.
"""

from importlib import resources

from fish_core.assets import variant

DEMONSTRATIONS = 'demonstrations.npz'
DAGGER_DEMONSTRATIONS = 'dagger_demonstrations.npz'
ILC_BC = 'ilc_bc.pt'
ILC_DAGGER = 'ilc_dagger.pt'


EXPERT_COSTS = ('lookahead', 'contouring')   # the G-MPC objectives whose demonstrations trained a shipped ILC


def tag(cost):
    """The suffix of an expert cost's names: '' for Algorithm 1's look-ahead, '_contouring'."""
    return '' if cost == 'lookahead' else f'_{cost}'


def for_cost(name, cost):
    """The name of file `name` for the ILC that imitates G-MPC with objective `cost` (fish_gmpc.gmpc.COSTS):
    `name` itself for Algorithm 1's look-ahead, else with _<cost> before the extension (ilc_dagger_contouring.pt)."""
    return variant(name, tag(cost)[1:])


def shipped(name):
    return str(resources.files('fish_ilc').joinpath('data', name))
