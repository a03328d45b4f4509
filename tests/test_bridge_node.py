"""bridge_node as a process against the robot emulator on a pty (in this process, ROS-free), each
test on its own ROS domain with loopback-only discovery: normal flow, each fault kind, watchdog,
e-stop, unplug/replug, invalid commands, clamping, shutdown and dry run.

No wall-clock upper bounds: the ACK timeout is generous (0.5 s) unless a test is about retries or
failures; every wait is for an event (a message, an emulator event) with a generous time-out; speed
figures (round trip, watchdog delay) are measured in bench/bridge.py."""

import math
import signal
import time

import pytest

from fish_emulation.emulator import Faults, RobotEmulator
from ros_probe import RosProbe, level, stamp_ns

pytestmark = pytest.mark.integration

BASE = {'ack_timeout': 0.5, 'max_retries': 3, 'watchdog_period': 30.0, 'reconnect_period': 0.1,
        'diagnostics_period': 0.2}
QUICK = {'ack_timeout': 0.05}             # the bridge's shipped timeout, for the tests of retries and failures


class Probe(RosProbe):
    """An in-test node: publishes fish/coil_cmd, records fish/coil_sent and /diagnostics, calls e-stop."""

    def __init__(self, env):
        super().__init__(env)
        from diagnostic_msgs.msg import DiagnosticArray
        from std_msgs.msg import Float64MultiArray
        from std_srvs.srv import Trigger
        self.Float64MultiArray, self.Trigger = Float64MultiArray, Trigger
        reliable = self.reliable
        self.cmd_pub = self.node.create_publisher(Float64MultiArray, 'fish/coil_cmd', reliable)
        self.sent, self.diag = [], []
        self.sent_sub = self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, reliable)
        self.diag_sub = self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, reliable)
        self.estop = self.node.create_client(Trigger, 'fish/estop')
        self.release = self.node.create_client(Trigger, 'fish/estop_release')

    def on_sent(self, msg):
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            v['level'], v['stamp_ns'] = level(s), stamp_ns(msg.header)
            self.sent.append(v)

    def on_diag(self, msg):
        for s in msg.status:
            self.diag.append((level(s), s.name, s.message, {kv.key: kv.value for kv in s.values}, stamp_ns(msg.header)))

    def link_status(self):
        return [d for d in self.diag if d[1] == 'bridge_node: link']

    def wait_for_bridge(self, connected=True):
        # matched endpoints, both ways, so that no command or report is lost to discovery; and a link status
        self.wait_matched([self.cmd_pub, self.sent_sub, self.diag_sub], seconds=60, also=self.link_status,
                          why='bridge_node did not come up, or sent no link status')
        if connected:
            assert self.spin(10, lambda: any(d[2] == 'connected' for d in self.link_status())), self.link_status()

    def publish(self, data):
        msg = self.Float64MultiArray()
        msg.data = [float(v) for v in data]
        self.cmd_pub.publish(msg)

    def send(self, left_s, right_s, timeout=10.0):
        """Publish one command and wait for its outcome on fish/coil_sent."""
        n = len(self.sent)
        self.publish([left_s, right_s])
        assert self.spin(timeout, lambda: len(self.sent) > n), 'no outcome on fish/coil_sent'
        return self.sent[n]

    def call(self, client, timeout=10.0):
        assert client.wait_for_service(timeout_sec=timeout)
        future = client.call_async(self.Trigger.Request())
        assert self.spin(timeout, future.done)
        return future.result()

    def errors(self, name='bridge_node: command'):
        return [d[2] for d in self.diag if d[1] == name and d[0] == 2]


@pytest.fixture
def bridge(tmp_path, ros_env):
    """start(faults=..., **params) -> (probe, emulator, node process); everything stopped afterwards."""
    import yaml

    from fish_bringup import runner
    probe = Probe(ros_env)
    emulators, graphs = [], []

    def start(faults=None, emulator=True, **params):
        emu = None
        if emulator:
            emu = RobotEmulator(str(tmp_path / 'robot'), faults).start()
            emulators.append(emu)
        p = {**BASE, 'port': str(tmp_path / 'robot'), **params}
        path = tmp_path / 'bridge.yaml'
        path.write_text(yaml.safe_dump({'bridge_node': {'ros__parameters': p}}))
        graph = runner.Graph(ros_env, str(tmp_path / 'logs'), str(path))
        graphs.append(graph)
        node = graph.start('fish_bridge', 'bridge_node')
        probe.wait_for_bridge(connected=not p.get('dry_run', False))
        return probe, emu, node

    yield start
    for g in graphs:
        g.stop()
    for e in emulators:
        e.close()
    probe.close()


def executed(emu):
    return [(b, d) for _, _, b, d in emu.executed()]


def test_commands_are_forwarded_acked_and_reported(bridge):
    probe, emu, node = bridge()
    commands = [(0.2, 0.9), (0.55, 0.55), (0.9, 0.2), (0.3004, 0.4996), (1.5, 0.0)]
    t0 = time.time_ns()
    outs = [probe.send(b, d) for b, d in commands]
    assert executed(emu) == [(200, 900), (550, 550), (900, 200), (300, 500), (1500, 0)]   # ms, rounded
    assert [o['result'] for o in outs] == ['acked'] * 5 and all(o['attempts'] == '1' for o in outs)
    assert [float(o['left_on_time_s']) for o in outs] == [0.2, 0.55, 0.9, 0.3, 1.5]
    seqs = [int(o['seq']) for o in outs]
    assert seqs == list(range(seqs[0], seqs[0] + 5)) and seqs == [s for _, s, _, _ in emu.executed()]
    stamps = [o['stamp_ns'] for o in outs]
    assert stamps == sorted(stamps) and t0 <= stamps[0] and stamps[-1] <= time.time_ns()
    # the times of one report are on one clock: received, written, acknowledged, in that order
    assert all(int(o['submitted_ns']) <= int(o['first_sent_ns']) <= int(o['sent_ns']) <= int(o['acked_ns'])
               and float(o['rtt_ms']) > 0 for o in outs)
    assert probe.spin(10, lambda: probe.link_status() and probe.link_status()[-1][3]['acked'] == '5')
    assert probe.link_status()[-1][0] == 0 and emu.stops() == []


FAULTS = {     # the faults, and the bridge's ACK timeout and retries against them
    'drop': (Faults(drop=0.3, seed=1), 3),
    'corrupt': (Faults(corrupt=0.3, seed=2), 3),
    # every ACK after the 50 ms timeout; 9 retries, so that the first attempt's ACK is in time however slow
    # the machine is
    'delay': (Faults(delay=1.0, delay_min_s=0.06, delay_max_s=0.08, seed=3), 9),
}


@pytest.mark.parametrize('kind', sorted(FAULTS))
def test_each_fault_kind_ends_in_acked_or_reported_failed(bridge, kind):
    faults, retries = FAULTS[kind]
    probe, emu, node = bridge(faults, **QUICK, max_retries=retries)
    n = 12
    outs = [probe.send(0.2 + 0.01 * i, 0.3) for i in range(n)]
    # the bridge counted n outcomes, and reported each exactly once
    assert probe.spin(10, lambda: sum(int(probe.link_status()[-1][3][k]) for k in ('acked', 'failed')) == n)
    assert len(probe.sent) == n and sorted(int(o['seq']) for o in probe.sent) == sorted(int(o['seq']) for o in outs)
    ran = emu.executed()
    ran_seqs = [s for _, s, _, _ in ran]
    assert len(ran_seqs) == len(set(ran_seqs))                # retries never run a command twice
    sent_ms = {int(o['seq']): (round(float(o['left_on_time_s']) * 1000), 300) for o in outs}
    assert all(sent_ms[s] == (b, d) for _, s, b, d in ran)    # nothing runs that was not sent
    acked = [int(o['seq']) for o in outs if o['result'] == 'acked']
    assert set(acked) <= set(ran_seqs)
    for o in outs:
        assert o['result'] in ('acked', 'failed')
        if o['result'] == 'failed':
            assert o['level'] == 2 and f'no ack after {1 + retries} attempts' in o['detail']
    assert any(int(o['attempts']) > 1 for o in outs)          # the fault did bite, and retries answered it
    if kind == 'drop':
        assert emu.count('dropped') > 0 and emu.count('ack_dropped') > 0
    if kind == 'corrupt':
        assert emu.count('corrupted') > 0 and emu.count('ack_corrupted') > 0
        assert probe.spin(10, lambda: int(probe.link_status()[-1][3]['rx_errors']) > 0)
    if kind == 'delay':
        assert len(acked) == n and emu.count('duplicate') > 0  # the late ACK of attempt 1 is taken
        assert probe.spin(10, lambda: int(probe.link_status()[-1][3]['stale_acks']) > 0)
    failed = len(outs) - len(acked)
    assert probe.spin(10, lambda: len(probe.errors()) >= failed)


def test_total_loss_reports_every_command_failed(bridge):
    probe, emu, node = bridge(Faults(drop=1.0), **QUICK)
    outs = [probe.send(0.5, 0.5) for _ in range(3)]
    assert [o['result'] for o in outs] == ['failed'] * 3 and all(o['attempts'] == '4' for o in outs)
    assert probe.spin(10, lambda: len(probe.errors()) >= 3)
    assert all('failed: no ack after 4 attempts' in e for e in probe.errors())
    assert emu.wait_for(lambda: emu.count('dropped') == 12, 10), emu.count('dropped')   # every attempt got there
    assert emu.executed() == []


def test_watchdog_stops_the_robot_when_the_controller_goes_silent(bridge):
    period, lead = 1.0, 0.025
    probe, emu, node = bridge(watchdog_period=period, watchdog_lead=lead)
    outs = [probe.send(0.2, 0.2) for _ in range(5)]           # a live controller, a command after each outcome
    assert probe.spin(10, lambda: any(s['kind'] == 'stop' for s in probe.sent))   # then silence
    (stop,) = [s for s in probe.sent if s['kind'] == 'stop']
    (_, seq), = emu.stops()                                   # none while the controller was live
    assert [o['result'] for o in outs] == ['acked'] * 5
    assert stop['stop_reason'] == 'watchdog' and stop['result'] == 'acked' and int(stop['seq']) == seq
    # never early: submitted one period (less the lead) after the end of the last command's step (0.4 s after it
    # was written), on the bridge's clock (each report maps it to ROS time on its own: 20 ms allowed for that)
    assert int(stop['submitted_ns']) - int(outs[-1]['sent_ns']) >= (0.4 + period - lead - 0.02) * 1e9
    # acknowledged, so sent once: still so in a link status stamped two periods later
    def later():
        return [d for d in probe.link_status() if d[4] >= int(stop['acked_ns']) + 2 * period * 1e9]
    assert probe.spin(10, later)
    assert later()[0][3]['watchdog_stops'] == '1' and len(emu.stops()) == 1


def test_the_longest_legal_step_is_never_cut_short_by_the_watchdog(bridge):
    # 1.5 + 1.5 s, the firmware's maximum each, against a watchdog of 1 s: the stop comes one period after the
    # step's end (it came 2 s into a 3 s step with watchdog_period 2 s)
    period, lead = 1.0, 0.025
    probe, emu, node = bridge(watchdog_period=period, watchdog_lead=lead)
    out = probe.send(1.5, 1.5)
    assert out['result'] == 'acked'
    assert probe.spin(20, lambda: any(s['kind'] == 'stop' for s in probe.sent)), probe.sent
    (stop,) = [s for s in probe.sent if s['kind'] == 'stop']
    assert stop['stop_reason'] == 'watchdog'
    assert int(stop['submitted_ns']) - int(out['sent_ns']) >= (3.0 + period - lead - 0.02) * 1e9
    (t_run, *_), = emu.executed()
    (t_stop, _), = emu.stops()
    assert t_stop - t_run >= 3.0                               # on the emulator's clock: the whole step ran
    assert 'cut it short' not in node.log_tail(100)


def test_estop_service_stops_and_latches_until_released(bridge):
    probe, emu, node = bridge()
    assert probe.send(0.4, 0.4)['result'] == 'acked'
    res = probe.call(probe.estop)
    assert res.success and 'acked' in res.message
    assert len(emu.stops()) == 1
    probe.publish([0.4, 0.4])
    assert probe.spin(10, lambda: any('e-stop is latched' in e for e in probe.errors()))
    assert len(executed(emu)) == 1
    assert probe.call(probe.release).success
    assert probe.send(0.3, 0.3)['result'] == 'acked'
    assert executed(emu) == [(400, 400), (300, 300)]


def test_unplugged_port_is_reported_and_reconnected(bridge):
    probe, emu, node = bridge()
    assert probe.send(0.3, 0.3)['result'] == 'acked'
    emu.unplug()
    assert probe.spin(10, lambda: probe.link_status()[-1][0] == 2)
    assert 'disconnected' in probe.link_status()[-1][2]
    out = probe.send(0.4, 0.4)
    assert out['result'] == 'failed' and 'port down' in out['detail']
    emu.replug()
    assert probe.spin(10, lambda: probe.link_status()[-1][2] == 'connected')
    assert probe.send(0.5, 0.5)['result'] == 'acked'
    assert node.alive() and executed(emu) == [(300, 300), (500, 500)]
    assert probe.link_status()[-1][3]['disconnects'] == '1'


def test_a_failure_after_a_stop_is_reported_like_any_other(bridge):
    # a stop's outcome is logged at info, a failure at error: rclpy refuses a second level at one call site, so
    # sharing one lost every report (fish/coil_sent, the ERROR) of the first failure after a stop
    probe, emu, node = bridge()
    assert probe.send(0.3, 0.3)['result'] == 'acked'
    assert probe.call(probe.estop).success and probe.call(probe.release).success
    assert probe.spin(10, lambda: any(s['kind'] == 'stop' and s['result'] == 'acked' for s in probe.sent))
    emu.unplug()
    assert probe.spin(10, lambda: probe.link_status()[-1][0] == 2)
    out = probe.send(0.4, 0.4)
    assert out['result'] == 'failed' and 'port down' in out['detail'] and out['level'] == 2
    assert probe.spin(10, lambda: any('command seq' in e and 'port down' in e for e in probe.errors()))
    assert node.alive() and 'callback' not in node.log_tail(200)


def test_invalid_commands_are_rejected_and_never_forwarded(bridge):
    probe, emu, node = bridge()
    bad = [[math.nan, 0.5], [0.5, math.inf], [0.5, 0.5, 0.5], [0.5], [], [2.0, 0.5], [0.5, -0.1]]
    for data in bad:
        probe.publish(data)
    assert probe.spin(10, lambda: len(probe.errors()) >= len(bad)), probe.errors()
    errors = probe.errors()
    assert all('rejected command' in e and 'not forwarded' in e for e in errors)
    assert sum('NaN or infinite' in e for e in errors) == 2
    assert sum('needs 2 values' in e for e in errors) == 3
    assert sum('outside [0.0, 1.5] s' in e for e in errors) == 2
    # a valid command after them (the bridge takes fish/coil_cmd in order) is the only one forwarded
    assert probe.send(0.5, 0.5)['result'] == 'acked'
    assert len(probe.sent) == 1 and executed(emu) == [(500, 500)]


def test_clamping_only_where_the_parameter_says_so(bridge):
    probe, emu, node = bridge(clamp_to_range=True, on_time_min=0.2, on_time_max=0.9)
    out = probe.send(1.2, 0.1)
    assert out['result'] == 'acked' and out['left_on_time_s'] == '0.900' and out['right_on_time_s'] == '0.200'
    assert executed(emu) == [(900, 200)]
    assert probe.spin(10, lambda: any(d[0] == 1 and 'clamped' in d[2] for d in probe.diag))   # another topic
    probe.publish([math.nan, 0.5])                            # never clamped
    assert probe.spin(10, lambda: any('rejected command' in e for e in probe.errors()))
    assert len(executed(emu)) == 1


def test_shutdown_sends_stop(bridge):
    probe, emu, node = bridge()
    probe.send(0.5, 0.5)
    node.signal(signal.SIGINT)
    node.proc.wait(timeout=10)
    assert node.proc.returncode == 0
    assert len(emu.stops()) == 1
    assert 'shutdown stop seq' in node.log_tail(5) and 'acked' in node.log_tail(5)


def test_dry_run_needs_no_port(bridge):
    probe, _, node = bridge(emulator=False, dry_run=True, port='')
    out = probe.send(0.5, 0.25)
    assert out['result'] == 'dry_run' and out['left_on_time_s'] == '0.500' and out['right_on_time_s'] == '0.250'
    probe.publish([math.nan, 0.5])
    assert probe.spin(10, lambda: probe.errors())
    assert probe.spin(10, lambda: probe.link_status() and probe.link_status()[-1][2] == 'dry run: no port')
    assert node.alive()
