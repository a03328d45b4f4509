"""run_sim.py --robot: the simulation's robot variant and the controller's matching FDM, without ROS."""

import os

import pytest

from fish_bringup import sim
from fish_bringup.graphs import sim_graph
from fish_core import assets, fdm
from fish_fdm_sim.fdm_sim_node import PARAMETERS as FDM_SIM
from fish_gmpc.gmpc_node import PARAMETERS as GMPC_NODE


def params_of(argv, controller='gmpc'):
    args = sim.build_parser().parse_args(['--controller', controller, *argv])
    merged = sim.merged_params(args, sim_graph(controller, record=False))
    return {node: body['ros__parameters'] for node, body in merged.items()}


@pytest.mark.parametrize('robot', ['slow', 'fast'])
def test_a_variant_sets_the_simulation_and_the_gmpc_fdm(robot):
    p = params_of(['--robot', robot, '--model', 'plant'])
    assert p['fdm_sim_node']['robot'] == robot and p['fdm_sim_node']['model'] == 'plant'
    fdm_file = p['gmpc_node']['fdm_file']
    assert os.path.basename(fdm_file) == f'fdm_{robot}.pt' and os.path.isfile(fdm_file)
    assert fdm.load(fdm_file).meta['datasets'][0]['file'] == assets.dataset_for(robot)


def test_the_default_robot_keeps_the_shipped_fdm():
    p = params_of(['--robot', 'default'])
    assert p['fdm_sim_node']['robot'] == 'default' and p['gmpc_node']['fdm_file'] == ''


def test_without_robot_the_params_file_decides():
    p = params_of([])           # sim.yaml sets neither: the nodes' defaults, the default robot and its shipped FDM
    assert 'robot' not in p['fdm_sim_node'] and 'fdm_file' not in p['gmpc_node']
    assert FDM_SIM['robot'].default == 'default' and GMPC_NODE['fdm_file'].default == ''


def test_a_set_fdm_file_wins_and_the_ilc_gets_none():
    p = params_of(['--robot', 'slow', '--set', 'gmpc_node.fdm_file=/x/fdm.pt'])
    assert p['gmpc_node']['fdm_file'] == '/x/fdm.pt' and p['fdm_sim_node']['robot'] == 'slow'
    ilc = params_of(['--robot', 'fast'], controller='ilc')
    assert 'gmpc_node' not in ilc and 'fdm_file' not in ilc['ilc_node'] and ilc['fdm_sim_node']['robot'] == 'fast'


def test_an_unknown_robot_is_refused(capsys):
    with pytest.raises(SystemExit):
        sim.build_parser().parse_args(['--robot', 'medium'])
    assert "invalid choice: 'medium'" in capsys.readouterr().err
