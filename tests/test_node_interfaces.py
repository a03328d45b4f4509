"""Every node, started alone on a ROS domain of its own, publishes its /diagnostics status about once a
second while idle (stable name and hardware_id, the documented level and keys), and its publishers,
subscriptions (type, reliability, durability) and services are those of fish_bringup.interfaces, from
which docs/interfaces.md's per-node tables are written (tests/test_interfaces_doc.py)."""

import pytest
import yaml
from graph_probe import GraphProbe, start_command, stop

from fish_bringup.interfaces import NODES, periodic, resolve
from fish_bringup.runner import find_executable

pytestmark = pytest.mark.integration

PACKAGES = {'fdm_sim_node': 'fish_fdm_sim', 'path_publisher': 'fish_gmpc', 'gmpc_node': 'fish_gmpc',
            'ilc_node': 'fish_ilc', 'excitation_node': 'fish_record', 'bridge_node': 'fish_bridge',
            'robot_emulator': 'fish_emulation', 'camera_emulator': 'fish_emulation', 'render_camera': 'fish_emulation',
            'tracker_node': 'fish_tracker', 'recorder_node': 'fish_record', 'player_node': 'fish_record',
            'live_view': 'fish_viz', 'foxglove_relay': 'fish_viz'}
# what the nodes' dynamic topics are in this test: the player publishes the bag's topic as it was recorded
DYNAMIC = {'player_node': {('/fish/odom', 'nav_msgs/msg/Odometry', 'pub'): [('reliable', 'volatile')]}}
STATUSES, TIMEOUT_S = 2, 180         # generous: the machine may be loaded (gmpc_node's first start compiles)


@pytest.fixture(scope='module')
def inputs(tmp_path_factory):
    """What the nodes that cannot start without one need: a calibration file, a bag."""
    from fish_emulation.lens import emulated_calibration
    from fish_record.bag import BagWriter
    from synthetic_bags import RELIABLE, odom_cdr
    base = tmp_path_factory.mktemp('inputs')
    calibration, _ = emulated_calibration(str(base / 'calibration'))
    w = BagWriter(str(base / 'bag'))
    w.add_topic('/fish/odom', 'nav_msgs/msg/Odometry', [RELIABLE])
    w.write('/fish/odom', 10**9, odom_cdr(10**9, (0.1, 0.3, 0.0, 0.0, 0.0, 0.0)))
    w.close()
    return {'calibration': calibration, 'bag': str(base / 'bag')}


def parameters(node, inputs, tmp_path):
    """The parameters a node needs to start alone and stay idle (None: a command without parameters)."""
    return {'bridge_node': {'dry_run': True},
            'robot_emulator': {'link_path': str(tmp_path / 'robot')},
            'tracker_node': {'calibration_file': inputs['calibration']},
            'recorder_node': {'output': str(tmp_path / 'bag'), 'topics': ['fish/odom']},      # nothing publishes it
            'player_node': {'bag': inputs['bag'], 'loop': True, 'min_subscribers': 1},      # waits for a subscriber
            'foxglove_relay': {'port': 0, 'topics': ['fish/odom']},
            'render_camera': None}.get(node, {})


def command(node, params, env, tmp_path):
    exe = find_executable(PACKAGES[node], node, env)
    if params is None:
        return [exe, '--topic', '--seconds', '0']
    path = tmp_path / 'params.yaml'
    path.write_text(yaml.safe_dump({node: {'ros__parameters': params}}))
    return [exe, '--ros-args', '--params-file', str(path)]


@pytest.fixture
def lone_node(request, inputs, ros_env, tmp_path):
    node = request.param
    probe = GraphProbe(ros_env)
    proc = start_command(command(node, parameters(node, inputs, tmp_path), ros_env, tmp_path), ros_env,
                         str(tmp_path / f'{node}.log'))
    try:
        yield node, probe, proc, tmp_path / f'{node}.log'
    finally:
        stop(proc)
        probe.close()


def test_every_node_has_a_start_recipe():
    assert sorted(PACKAGES) == sorted(NODES)


@pytest.mark.parametrize('lone_node', sorted(NODES), indirect=True)
def test_a_lone_node_reports_once_a_second_and_has_the_documented_interface(lone_node):
    node, probe, proc, log = lone_node
    status = periodic(node)
    mine = lambda: [s for s in probe.statuses if s[0] == status.name]     # noqa: E731
    assert probe.spin(TIMEOUT_S, lambda: len(mine()) >= STATUSES or proc.poll() is not None), \
        f'{node}: fewer than {STATUSES} statuses named {status.name!r}:\n{open(log).read()[-3000:]}'
    assert proc.poll() is None, open(log).read()[-3000:]
    got = mine()
    assert len({s[1] for s in got}) == 1 and got[0][1], f'hardware_id not stable: {[s[1] for s in got]}'
    assert {s[2] for s in got} <= set(NODES[node].levels), [s[2:4] for s in got]
    undocumented = set().union(*(s[4] for s in got)) - set(status.keys)
    assert not undocumented, f'{node}: keys not in fish_bringup.interfaces (and the docs): {sorted(undocumented)}'
    assert {s[0] for s in probe.statuses if s[0].startswith(f'{node}:')} <= {s.name for s in NODES[node].statuses}

    seen = probe.settled_interface(node)
    want = NODES[node]
    topics = {(resolve(t.name, node), t.type, t.direction): [t.qos[:2]] for t in want.topics}
    topics.update(DYNAMIC.get(node, {}))
    assert seen['topics'] == topics
    assert seen['services'] == {(resolve(name, node), type_) for name, type_ in want.services}
