"""Closed-loop evaluation of G-MPC, BC and DAgger from sets of starts, without ROS (for make results).

The controllers are the objects the nodes run (fish_gmpc.controller.GmpcController,
fish_ilc.controller.IlcController) on the robots
fdm_sim_node runs (fish_fdm_sim.simulator); ros2_ws/results.py also runs the paper's case through
the ROS graph to show both give the same figures.
"""

import numpy as np

from fish_core import assets as core_assets
from fish_core import fdm
from fish_core.path import bezier_path
from fish_gmpc.controller import GmpcController

from . import assets, demonstrations
from .controller import IlcController
from .policy import load

OFF_GRID_SEED = 1000   # evaluation starts off the grid; DAgger trains on other seeds
OFF_GRID_COUNT = 20


def start_sets():
    return {'paper': [demonstrations.PAPER_CASE], 'grid': demonstrations.grid_starts(),
            'off_grid': demonstrations.random_starts(OFF_GRID_COUNT, OFF_GRID_SEED)}


def controllers(model):
    """name -> factory of a controller, for each expert cost c of assets.EXPERT_COSTS: its G-MPC demonstrator
    ('gmpc' + assets.tag(c)) and the BC and DAgger ILCs trained on it ('bc' + ..., 'dagger' + ...); the ILCs
    use the GetRef settings they were trained with (as ilc_node does by default). Also the look-ahead
    expert's settings."""
    out, settings = {}, None
    for cost in assets.EXPERT_COSTS:
        _, bc = load(assets.shipped(assets.for_cost(assets.ILC_BC, cost)))
        _, dagger = load(assets.shipped(assets.for_cost(assets.ILC_DAGGER, cost)))
        e = bc.meta['expert']
        expert = demonstrations.ExpertSettings(fdm_file=core_assets.shipped(core_assets.FDM), gmpc={
            'mode': e['mode'], 'cost': e.get('cost', 'lookahead'), 'lookahead': e['lookahead_m'],
            'heading_weight': e['heading_weight_m2']})
        if expert.values()['cost'] != cost:
            raise ValueError(f"{assets.for_cost(assets.ILC_BC, cost)} imitates a G-MPC with cost "
                             f"{expert.values()['cost']!r}, not {cost!r}")
        settings = settings or expert
        suffix = assets.tag(cost)
        out[f'gmpc{suffix}'] = lambda g=expert.gmpc: GmpcController(model, g)
        out[f'bc{suffix}'] = lambda p=bc: IlcController(p)
        out[f'dagger{suffix}'] = lambda p=dagger: IlcController(p)
    return out, settings


def run_all(seed=0):
    """{model: {controller: {set: [(summary, trajectory (K, 2) m incl. start)]}}} and the expert settings."""
    model = fdm.load(core_assets.shipped(core_assets.FDM))
    path_m = bezier_path()
    ctrls, settings = controllers(model)
    out = {}
    for model_name in ('fdm', 'plant'):
        out[model_name] = {}
        for name, factory in ctrls.items():
            out[model_name][name] = {}
            for set_name, starts in start_sets().items():
                runs = demonstrations.evaluate(factory, starts, model, path_m, model_name, seed=seed)
                out[model_name][name][set_name] = [(s, np.array([x[:2] for x in ep.states])) for s, ep in runs]
    return out, settings, path_m
