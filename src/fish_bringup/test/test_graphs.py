"""The graphs as data and the runner's start and stop order, without ROS: the nodes are small
Python scripts in a fake install prefix that write what happened to them into one file."""

import os
import stat
import sys
import textwrap
import time

import pytest

from fish_bringup.graphs import (
    CONTROLLERS,
    GraphSpec,
    Hold,
    NodeSpec,
    collect_graph,
    graph_params,
    lab_graph,
    sim_graph,
)
from fish_bringup.runner import Graph, LaunchError, find_executable, stop_groups


def test_sim_graph_starts_everything_at_once_and_holds_the_simulation():
    spec = sim_graph('gmpc', record=True)
    assert spec.names() == ['recorder_node', 'path_publisher', 'gmpc_node', 'fdm_sim_node']
    assert not any(n.after for n in spec.nodes)            # no start-up waits for another
    assert [n.name for n in spec.held()] == ['fdm_sim_node']
    assert spec.node('fdm_sim_node').hold == Hold('controller', 'min_subscribers', 'fish/odom')
    assert spec.stop_order == (('gmpc_node',),) and spec.stop_last == ('recorder_node',)
    assert 'recorder_node' not in sim_graph('ilc', record=False).names()
    assert sim_graph('ilc', record=False).node('ilc_node').package == 'fish_ilc'


def test_lab_graphs_stop_the_controller_then_the_bridge_and_wait_for_the_link():
    lab = lab_graph('ilc', emulate=False, record=False)
    assert lab.name == 'lab' and lab.names() == ['tracker_node', 'path_publisher', 'ilc_node', 'bridge_node']
    assert not any(n.after for n in lab.nodes)
    # the camera streams from the start: the controller's first command waits for the monitor's gate, or the
    # monitor could miss the bridge's first report (issue 22: summary.json's steps one short of its solve times)
    assert [n.name for n in lab.held()] == ['ilc_node']
    assert lab.node('ilc_node').hold == Hold('controller', 'min_command_subscribers', 'fish/coil_cmd')
    emulated = lab_graph('gmpc', emulate=True)
    assert emulated.name == 'emulated'
    assert emulated.names()[:3] == ['recorder_node', 'robot_emulator', 'camera_emulator']
    assert emulated.node('bridge_node').after == 'link' and emulated.names()[-1] == 'bridge_node'
    assert emulated.stop_order == (('gmpc_node',), ('bridge_node',))
    assert collect_graph().names() == ['recorder_node', 'excitation_node', 'fdm_sim_node']
    assert set(CONTROLLERS) == {'gmpc', 'ilc'}


def test_graph_params_keeps_the_graph_nodes_applies_sets_and_raises_the_held_count():
    spec = sim_graph('gmpc', record=False)
    base = {'fdm_sim_node': {'ros__parameters': {'min_subscribers': 2, 'seed': 1}},
            'gmpc_node': {'ros__parameters': {'lookahead': 0.05}},
            'tracker_node': {'ros__parameters': {'source': 'topic'}}}
    params = graph_params(spec, base, [('gmpc_node', 'lookahead', 0.02), ('path_publisher', 'path_file', 'a.csv')])
    assert set(params) == {'fdm_sim_node', 'gmpc_node', 'path_publisher'}      # no tracker_node, no recorder
    assert params['fdm_sim_node']['ros__parameters'] == {'min_subscribers': 3, 'seed': 1}   # + the gate
    assert params['gmpc_node']['ros__parameters']['lookahead'] == 0.02
    assert params['path_publisher']['ros__parameters']['path_file'] == 'a.csv'
    assert base['fdm_sim_node']['ros__parameters']['min_subscribers'] == 2      # the input is not changed
    with pytest.raises(ValueError, match='min_subscribers'):
        graph_params(spec, {}, [])


def test_stop_groups_named_groups_then_the_rest_then_the_last():
    names = ['recorder_node', 'robot_emulator', 'tracker_node', 'gmpc_node', 'bridge_node']
    assert stop_groups(names, [('gmpc_node', 'ilc_node'), ('bridge_node',)], ('recorder_node',)) == [
        ['gmpc_node'], ['bridge_node'], ['robot_emulator', 'tracker_node'], ['recorder_node']]
    assert stop_groups(['a', 'b'], (), ('c',)) == [['a', 'b']]
    assert stop_groups(['recorder_node'], [('recorder_node',)], ('recorder_node',)) == [['recorder_node']]


NODE = textwrap.dedent('''\
    #!{python}
    import os, signal, sys, time
    journal = os.environ['JOURNAL']
    name = os.path.basename(sys.argv[0])
    def note(what):
        with open(journal, 'a') as f:
            f.write(f'{{what}} {{name}}\\n')
    note('start')
    def on_sigint(*_):
        note('stop')
        sys.exit(0)
    signal.signal(signal.SIGINT, on_sigint)
    while True:
        time.sleep(0.01)
    ''')


@pytest.fixture
def fake_install(tmp_path):
    """A prefix with lib/<package>/<executable> scripts, and the environment that finds them."""
    prefix = tmp_path / 'prefix'
    for package, executable in (('p', 'recorder_node'), ('p', 'controller'), ('p', 'bridge_node'),
                                ('p', 'camera'), ('p', 'late')):
        exe = prefix / 'lib' / package / executable
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.write_text(NODE.format(python=sys.executable))
        exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    journal = tmp_path / 'journal.txt'
    journal.touch()
    env = dict(os.environ, AMENT_PREFIX_PATH=str(prefix), JOURNAL=str(journal))
    return env, journal


def lines(journal, what):
    return [line.split()[1] for line in journal.read_text().splitlines() if line.startswith(what + ' ')]


def wait_for(predicate, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, 'timed out'
        time.sleep(0.01)


def test_the_runner_starts_in_order_waits_where_told_and_stops_in_the_stop_order(fake_install, tmp_path):
    env, journal = fake_install
    spec = GraphSpec('test', (NodeSpec('p', 'recorder_node'), NodeSpec('p', 'controller'), NodeSpec('p', 'camera'),
                              NodeSpec('p', 'late', after='started'), NodeSpec('p', 'bridge_node')),
                     stop_order=(('controller',), ('bridge_node',)))
    seen_at_wait = []

    def started(graph):       # 'late' starts once the three before it are running
        wait_for(lambda: len(lines(journal, 'start')) == 3)
        seen_at_wait.extend(n.name for n in graph.nodes)
        return None

    with Graph.for_spec(spec, env, str(tmp_path / 'logs')) as graph:
        assert graph.start_spec(spec, {'started': started}) is None
        wait_for(lambda: len(lines(journal, 'start')) == 5)
    assert seen_at_wait == ['recorder_node', 'controller', 'camera']
    assert [n.name for n in graph.nodes] == spec.names()      # started in the spec's order
    stops = lines(journal, 'stop')
    assert stops[:2] == ['controller', 'bridge_node'] and stops[-1] == 'recorder_node'
    assert sorted(stops[2:4]) == ['camera', 'late']
    assert all(n.proc.returncode == 0 and n.stop_seconds is not None for n in graph.nodes)


def test_a_failed_wait_starts_nothing_after_it(fake_install, tmp_path):
    env, journal = fake_install
    spec = GraphSpec('test', (NodeSpec('p', 'camera'), NodeSpec('p', 'late', after='never'),
                              NodeSpec('p', 'bridge_node')))
    with Graph.for_spec(spec, env) as graph:
        assert graph.start_spec(spec, {'never': lambda g: 'no link'}) == 'no link'
        assert [n.name for n in graph.nodes] == ['camera']


def test_an_unknown_executable_is_a_launch_error(fake_install):
    env, _ = fake_install
    with pytest.raises(LaunchError, match="'nope' of package 'p'"):
        find_executable('p', 'nope', env)


def test_params_keys_apply_under_any_namespace_and_merge_by_node_name(tmp_path):
    from fish_bringup.graphs import load_params, node_key, node_of, params_document, put_param
    assert [node_of(k) for k in ('gmpc_node', '/gmpc_node', '/**/gmpc_node', '/**')] == ['gmpc_node'] * 3 + ['/**']
    for bad in ('/fish2/gmpc_node', '/**/fish2/gmpc_node', '/*/gmpc_node', '/**/'):
        with pytest.raises(ValueError, match='--namespace'):
            node_of(bad)
    assert node_key('gmpc_node') == '/**/gmpc_node' and node_key('/**') == '/**'
    f = tmp_path / 'p.yaml'       # the key forms mix; one node's values from all of them
    f.write_text('/**/gmpc_node:\n  ros__parameters:\n    lookahead: 0.02\n'
                 'gmpc_node:\n  ros__parameters:\n    horizon: 5\n/**:\n  ros__parameters:\n    use_sim_time: true\n')
    params = load_params(str(f))
    assert params == {'gmpc_node': {'ros__parameters': {'lookahead': 0.02, 'horizon': 5}},
                      '/**': {'ros__parameters': {'use_sim_time': True}}}
    put_param(params, 'gmpc_node', 'lookahead', 0.03)
    merged = graph_params(sim_graph('gmpc', record=False), dict(params, fdm_sim_node={
        'ros__parameters': {'min_subscribers': 2}}))
    assert list(params_document(merged)) == ['/**', '/**/gmpc_node', '/**/fdm_sim_node']
    assert merged['gmpc_node']['ros__parameters'] == {'lookahead': 0.03, 'horizon': 5}


def test_namespace_option_and_every_node_started_in_it(fake_install, tmp_path):
    import argparse

    from fish_bringup import cli
    assert cli.parse_namespace('/fish2') == cli.parse_namespace('fish2/') == '/fish2'
    assert cli.parse_namespace('/lab/fish_2') == '/lab/fish_2'
    for bad in ('', '/', '/2fish', '/fish-2', '/a//b'):
        with pytest.raises(argparse.ArgumentTypeError, match='--namespace'):
            cli.parse_namespace(bad)
    env, _ = fake_install
    with Graph(env, str(tmp_path / 'logs'), namespace='/fish2') as graph, Graph(env) as plain:
        graph.start('p', 'camera', ros_args=['-p', 'x:=1'])
        plain.start('p', 'late')
    assert graph.nodes[0].cmd[1:] == ['--ros-args', '-r', '__ns:=/fish2', '-p', 'x:=1']
    assert plain.nodes[0].cmd[1:] == ['--ros-args']
