"""A short closed loop through the bridge: gmpc_node -> fish/coil_cmd -> bridge_node -> pty ->
robot_emulator (reference plant) -> fish/odom -> gmpc_node, every node its own process, in wall-clock
time, bounded. Own ROS domain, discovery on loopback only."""

import signal

import pytest
import yaml

from fish_bringup.graphs import load_params
from fish_bringup.paths import params_file
from ros_probe import RosProbe, stamp_ns

pytestmark = pytest.mark.integration

STEPS = 3
BRIDGE_YAML = params_file('bridge')


class LoopProbe(RosProbe):
    def __init__(self, env):
        super().__init__(env, 'loop_probe')
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        qos = self.reliable
        self.commands, self.sent, self.odom = [], [], []
        self.node.create_subscription(Float64MultiArray, 'fish/coil_cmd', lambda m: self.commands.append(
            list(m.data)), qos)
        self.sent_sub = self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, qos)
        self.odom_sub = self.node.create_subscription(Odometry, 'fish/odom', self.on_odom, qos)

    def on_sent(self, msg):
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            v['stamp_ns'] = stamp_ns(msg.header)
            self.sent.append(v)

    def on_odom(self, msg):
        self.odom.append((stamp_ns(msg.header), msg.pose.pose.position.x, msg.pose.pose.position.y))

    def acked(self):
        return [s for s in self.sent if s['kind'] == 'command' and s['result'] == 'acked']



def test_gmpc_closes_the_loop_through_the_bridge_and_the_emulated_robot(tmp_path, ros_env):
    from fish_bringup import runner
    link = str(tmp_path / 'robot')
    params = load_params(BRIDGE_YAML)       # the shipped defaults, so the test also loads that file
    params['robot_emulator']['ros__parameters'].update(link_path=link, initial_pose=[0.10, 0.40, 0.0],
                                                       idle_publish_period=0.5)
    params['bridge_node']['ros__parameters'].update(port=link, reconnect_period=0.1)
    params['path_publisher'] = {'ros__parameters': {'use_sim_time': False}}
    # the controller holds until the bridge and this probe listen: the probe sees every command
    params['gmpc_node'] = {'ros__parameters': {'use_sim_time': False, 'mode': 'fast', 'lookahead': 0.02,
                                               'min_command_subscribers': 2}}
    params_file = tmp_path / 'loop.yaml'
    params_file.write_text(yaml.safe_dump(params))
    probe = LoopProbe(ros_env)
    try:
        with runner.Graph(ros_env, str(tmp_path / 'logs'), str(params_file)) as graph:
            graph.start('fish_emulation', 'robot_emulator')
            bridge = graph.start('fish_bridge', 'bridge_node')
            graph.start('fish_gmpc', 'path_publisher')
            # every outcome the bridge reports, and the odometry from the start state on, reach the probe: its
            # subscriptions matched before the controller can command (its fish/coil_cmd one the controller counts)
            probe.wait_matched([probe.sent_sub, probe.odom_sub], seconds=60,
                               why=f'bridge_node or robot_emulator did not come up (logs in {graph.log_dir})')
            graph.start('fish_gmpc', 'gmpc_node')
            # STEPS acked commands and the odometry at the end of the last of them
            def done():
                acked = probe.acked()
                if len(acked) < STEPS:
                    return False
                last = acked[STEPS - 1]
                end = last['stamp_ns'] + round((float(last['left_on_time_s']) + float(last['right_on_time_s'])) * 1e9)
                return any(t >= end for t, _, _ in probe.odom)
            assert probe.spin(90, done), (probe.sent, probe.odom[-3:], [n.log_tail() for n in graph.nodes])
            assert not graph.dead(), [n.log_tail() for n in graph.dead()]
            bridge.signal(signal.SIGINT)              # the bridge first, so its shutdown stop meets the robot
            bridge.proc.wait(timeout=10)
            codes = graph.stop()
        logs = {n.name: open(n.log_path).read() for n in graph.nodes}
    finally:
        probe.close()
    acked = probe.acked()[:STEPS]
    # what the controller asked for is what the bridge sent, in order, rounded to the wire's ms: one report
    # per command (acked, or failed if its ACKs were lost), paired in order
    reports = [s for s in probe.sent if s['kind'] == 'command']
    assert [[round(v, 3) for v in c] for c in probe.commands[:len(reports)]] == \
        [[float(r['left_on_time_s']), float(r['right_on_time_s'])] for r in reports]
    assert all(0.2 <= float(a['left_on_time_s']) <= 0.9 and 0.2 <= float(a['right_on_time_s']) <= 0.9 for a in acked)
    # the robot swam: the plant moved forward from x = 0.10 m along the path's direction
    start = probe.odom[0]
    assert probe.odom[-1][1] - start[1] > 0.005, probe.odom
    # a step's odometry comes after the step: stamped at least b + d after the command left the bridge
    for a in acked:
        end = a['stamp_ns'] + round((float(a['left_on_time_s']) + float(a['right_on_time_s'])) * 1e9)
        assert any(t >= end for t, _, _ in probe.odom)
    assert all(code == 0 for code in codes.values()), codes
    assert all('Traceback' not in text for text in logs.values())
    assert 'shutdown stop seq' in logs['bridge_node'] and 'acked' in logs['bridge_node'].splitlines()[-1]
