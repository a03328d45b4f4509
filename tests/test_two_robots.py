"""Two robots side by side in one ROS domain: two bridge loops (gmpc_node -> fish/coil_cmd -> bridge_node
-> pty -> robot_emulator (reference plant) -> fish/odom, with path_publisher), one under /fish1 and one
under /fish2, each started as the start scripts start a graph (fish_bringup.runner.Graph with a namespace,
one params file merged from the shipped ones with /**/NODE keys). Wall clock, so there is no /clock to share.

Checked: every node, topic and service of each robot is under its namespace (only /diagnostics, /rosout and
/parameter_events are global); the params applied in both (read back through the nodes' parameter services;
and every shipped params file, loaded by rcl under /fish2, gives each node every value it sets); each robot's
commands have one publisher, its own controller, and its bridge sent exactly its controller's commands;
both robots reach the end of their own path (the start scripts' episode monitor, one per namespace)."""

import math

import pytest

from fish_bringup.graphs import CONTROLLERS, load_params, params_document, put_param
from fish_bringup.paths import params_file
from ros_probe import RosProbe

pytestmark = pytest.mark.integration

ROBOTS = {'/fish1': ((0.10, 0.45, 0.0), [(0.10, 0.45), (0.20, 0.45)]),     # start pose, path waypoints (m)
          '/fish2': ((0.10, 0.30, 0.0), [(0.10, 0.30), (0.20, 0.28)])}
NODES = ('robot_emulator', 'bridge_node', 'path_publisher', 'gmpc_node')
GLOBAL_TOPICS = {'/diagnostics', '/rosout', '/parameter_events'}
MAX_STEPS = 40


def robot_params(tmp_path, ns):
    """The params file of one robot: the shipped values (bridge.yaml for the bridge and the emulator,
    real.yaml's wall-clock lab values for path_publisher and gmpc_node) plus what this robot's own."""
    start, waypoints = ROBOTS[ns]
    folder = tmp_path / ns.strip('/')
    folder.mkdir()
    path_csv = folder / 'path.csv'
    path_csv.write_text('x,y\n' + ''.join(f'{x},{y}\n' for x, y in waypoints))
    bridge, real = load_params(params_file('bridge')), load_params(params_file('real'))
    params = {n: (bridge if n in bridge else real)[n] for n in NODES}
    link = str(folder / 'robot_link')
    for node, name, value in (
            ('robot_emulator', 'link_path', link), ('robot_emulator', 'initial_pose', list(start)),
            ('robot_emulator', 'min_subscribers', 2),            # the controller and this test's monitor
            ('bridge_node', 'port', link), ('bridge_node', 'reconnect_period', 0.1),
            ('path_publisher', 'path_file', str(path_csv)),
            # the plant publishes its state at each step's end itself (no camera, no radio delay to wait for)
            ('gmpc_node', 'settle_time', 0.0), ('gmpc_node', 'lookahead', 0.02),
            # the bridge, this test's monitor and its gate (TwoRobotProbe.open_gates)
            ('gmpc_node', 'min_command_subscribers', 3)):
        put_param(params, node, name, value)
    import yaml
    file = folder / 'params.yaml'
    file.write_text(yaml.safe_dump(params_document(params), sort_keys=False))
    return str(file), params, folder


class TwoRobotProbe(RosProbe):
    """The episode monitor of the start scripts, one per namespace, on the probe's context."""

    def __init__(self, env, params):
        super().__init__(env, 'two_robot_probe')
        from fish_bringup.monitor import EpisodeMonitor
        self.monitors, self.nodes, self.commands = {}, {}, {ns: [] for ns in ROBOTS}
        for ns in ROBOTS:
            node = self.nodes[ns] = self.rclpy.create_node('monitor', namespace=ns, context=self.context)
            self.executor.add_node(node)
            self.monitors[ns] = EpisodeMonitor.for_controller(node, params[ns]['gmpc_node']['ros__parameters'],
                                                              MAX_STEPS)

    def open_gates(self):
        """The gate each controller holds for, once its monitor's subscriptions are matched; it records what the
        controller asked for (the monitor only counts it)."""
        from std_msgs.msg import Float64MultiArray
        for ns, node in self.nodes.items():
            self.open_gate(Float64MultiArray, 'fish/coil_cmd', node=node,
                           callback=lambda m, ns=ns: self.commands[ns].append(tuple(m.data)))

    def parameters(self, fqn, names):
        from rcl_interfaces.msg import Parameter as Parameter_msg
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import Parameter
        client = self.node.create_client(GetParameters, f'{fqn}/get_parameters')
        assert self.spin(60, client.service_is_ready), f'{fqn}/get_parameters'
        future = client.call_async(GetParameters.Request(names=names))
        assert self.spin(60, future.done), f'{fqn}: no answer'
        return [Parameter.from_parameter_msg(Parameter_msg(name=n, value=v)).value
                for n, v in zip(names, future.result().values)]


def test_two_robots_in_one_domain_keep_to_their_namespaces_and_both_reach_the_path_end(tmp_path, ros_env):
    from fish_bringup.real import wait_for_file
    from fish_bringup.runner import Graph
    files = {ns: robot_params(tmp_path, ns) for ns in ROBOTS}
    probe = TwoRobotProbe(ros_env, {ns: f[1] for ns, f in files.items()})
    graphs = {}
    try:
        for ns, (file, _, folder) in files.items():
            graph = graphs[ns] = Graph(ros_env, str(folder / 'logs'), file, order=(('gmpc_node',), ('bridge_node',)),
                                       namespace=ns)
            graph.start('fish_emulation', 'robot_emulator')
            graph.start('fish_gmpc', 'path_publisher')
            graph.start(*CONTROLLERS['gmpc'])
        for ns, (_, _, folder) in files.items():    # the bridge opens the pty once it exists, as a dongle
            assert wait_for_file(str(folder / 'robot_link'))(graphs[ns]) is None
            graphs[ns].start('fish_bridge', 'bridge_node')

        def logs():
            return {f'{ns} {n.name}': n.log_tail() for ns, g in graphs.items() for n in g.nodes}

        monitors = probe.monitors
        assert probe.spin(300, lambda: all(m.hears_controller() for m in monitors.values())), logs()
        probe.open_gates()

        # names: every node, topic and service of each robot in its namespace (discovery is eventual: wait
        # until all are seen), none of them in the root
        expect_nodes = {(n, ns) for n in NODES for ns in ROBOTS}
        expect_topics = {f'{ns}/{t}' for ns in ROBOTS for t in (
            'fish/odom', 'fish/coil_cmd', 'fish/coil_sent', 'fish/path', 'fish/reference', 'fish/plan',
            'fish/ground_truth')}
        expect_services = {f'{ns}/{s}' for ns in ROBOTS for s in (
            'fish/estop', 'fish/estop_release', 'robot_emulator/unplug', 'gmpc_node/get_parameters',
            'bridge_node/set_parameters', 'path_publisher/list_parameters')}
        seen = {}

        def all_seen():
            seen['nodes'] = set(probe.node.get_node_names_and_namespaces())
            seen['topics'] = dict(probe.node.get_topic_names_and_types())
            seen['services'] = dict(probe.node.get_service_names_and_types())
            return (expect_nodes <= seen['nodes'] and expect_topics <= set(seen['topics'])
                    and expect_services <= set(seen['services']))
        assert probe.spin(120, all_seen), (expect_nodes - seen['nodes'], expect_topics - set(seen['topics']),
                                           expect_services - set(seen['services']))
        assert not {(n, '/') for n in NODES} & seen['nodes']
        mine = {f'/{ns.strip("/")}/' for ns in ROBOTS}
        assert '/clock' not in seen['topics']
        assert all(t in GLOBAL_TOPICS or t[:7] in mine for t in seen['topics']), sorted(seen['topics'])
        assert all(s.startswith('/two_robot_probe/') or s[:7] in mine for s in seen['services']), \
            sorted(seen['services'])
        for ns in ROBOTS:
            # the params file (/**/NODE keys, as the start scripts write it) applied under both namespaces:
            # lookahead 0.02 (default 0.05), each robot's own start pose and path file
            assert probe.parameters(f'{ns}/gmpc_node', ['lookahead', 'mode']) == [0.02, 'fast']
            assert probe.parameters(f'{ns}/robot_emulator', ['initial_pose'])[0] == pytest.approx(ROBOTS[ns][0])
            assert probe.parameters(f'{ns}/path_publisher', ['path_file']) == [files[ns][1]['path_publisher'][
                'ros__parameters']['path_file']]
            # each robot's commands: one publisher, its own controller; its bridge and the monitor listen
            pubs = probe.node.get_publishers_info_by_topic(f'{ns}/fish/coil_cmd')
            subs = probe.node.get_subscriptions_info_by_topic(f'{ns}/fish/coil_cmd')
            assert [(p.node_name, p.node_namespace) for p in pubs] == [('gmpc_node', ns)]
            assert {(s.node_name, s.node_namespace) for s in subs} == {('bridge_node', ns), ('monitor', ns)}

        assert probe.spin(600, lambda: all(m.end_reason for m in monitors.values())
                          or any(g.dead() for g in graphs.values())), logs()
        assert not any(g.dead() for g in graphs.values()), logs()
        assert {ns: m.end_reason for ns, m in monitors.items()} == {ns: 'reached_end' for ns in ROBOTS}, logs()
        codes = {ns: g.stop() for ns, g in graphs.items()}
    finally:
        for g in graphs.values():
            g.stop()
        probe.close()
    ends = {ns: ROBOTS[ns][1][-1] for ns in ROBOTS}
    for ns, m in monitors.items():
        # neither sees the other's commands: the bridge of each robot reported exactly the commands its
        # controller published (as many, the same on-times in order, to the wire's ms), all acked
        asked = [(round(b, 3), round(d, 3)) for b, d in probe.commands[ns]]
        assert len(asked) == m.requested >= 2, (ns, len(asked), m.requested)
        assert [(round(c.left_s, 3), round(c.right_s, 3)) for c in m.sent] == asked
        assert all(c.acked for c in m.sent), m.sent
        # and each plant swam its own robot's commands: it ended at its own path's end, far from the other's
        last = m.result().positions[-1][:2]
        other = next(e for n, e in ends.items() if n != ns)
        assert math.dist(last, ends[ns]) <= 0.025 < 0.1 < math.dist(last, other), (ns, last)
        assert all(code == 0 for code in codes[ns].values()), codes
        for n in graphs[ns].nodes:
            assert 'Traceback' not in open(n.log_path).read(), n.log_path


@pytest.mark.parametrize('name', ['sim', 'real', 'bridge', 'tracker'])
def test_every_shipped_params_file_applies_under_a_namespace(name, domain_id, monkeypatch):
    """rcl's own reading of the file: a node of each name in /fish2 (and in the root) gets every value."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy
    shipped = params_file(name)
    context = rclpy.Context()
    rclpy.init(args=['--ros-args', '--params-file', shipped], context=context)
    try:
        for node_name, body in load_params(shipped).items():
            values = body['ros__parameters']
            for ns in ('/fish2', '/lab/fish_3', ''):
                node = rclpy.create_node(node_name, namespace=ns, context=context, start_parameter_services=False,
                                         automatically_declare_parameters_from_overrides=True)
                got = {k: node.get_parameter(k).value for k in values if node.has_parameter(k)}
                node.destroy_node()
                got = {k: v if isinstance(v, (str, bool, int, float)) else list(v) for k, v in got.items()}
                assert got == values, (name, ns, node_name)
    finally:
        rclpy.shutdown(context=context)
