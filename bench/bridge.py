#!/usr/bin/env python3
"""Benchmark of the serial radio bridge: the fault matrix, the watchdog and the round-trip latency.

    .venv/bin/python bench/bridge.py --json bench/results/bridge.json
    .venv/bin/python bench/bridge.py --quick     # every phase, fewer commands and trials (QUICK)

bridge_node runs as its own process from the colcon install (make build), exactly as in the lab;
the robot emulator (fish_emulation.emulator, ROS-free) and a controller stand-in (an rclpy node
publishing fish/coil_cmd and reading fish/coil_sent) run in this process. Three phases:

1. fault matrix: --commands commands with seeded faults on the pty (10 % of frames dropped and 5 %
   corrupted, each direction; 10 % of ACKs delayed 20-100 ms) and one unplug/replug of the "dongle"
   halfway through. Each command is published, then its outcome awaited on fish/coil_sent; a
   command without an outcome within 2 s counts as lost silently. The emulator's own log is the
   ground truth for what the robot ran.
2. latency: faults off, round trips on the pty as measured by the bridge (write -> ACK decoded),
   plus controller publish -> robot receipt and publish -> outcome on fish/coil_sent.
3. watchdog: faults off, a command, then silence; the time from the controller's last publish to
   the stop arriving at the emulator (watchdog_stop_ms is the worst trial), and the same from the
   moment bridge_node received that command (its fish/coil_sent submitted_ns), against one
   watchdog period plus one frame time at 115200 bit/s. The difference is the DDS delivery.
4. idle gaps: faults off, the emulator's firmware now runs the reference plant (a PlantDriver, as
   robot_emulator does) and its clock jumps by the gap before a command, with no poll in between:
   the worst case, the command's own work coasts the whole gap. The robot ACKs on receipt, so the
   round trip (and attempts = 1) should not depend on the gap; `work_ms` is the receipt -> step
   computed time on the firmware thread (what the ACK used to wait for).

DDS discovery stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set).
"""

import os
import tempfile
import threading
import time

import _bench
import yaml

from fish_bringup import runner

ACK_TIMEOUT_S = 0.05
MAX_RETRIES = 3
WATCHDOG_S = 0.5
BAUDRATE = 115200
OUTCOME_TIMEOUT_S = 2.0
FULL = {'commands': 1000, 'latency_commands': 300, 'watchdog_trials': 20, 'idle_gap_trials': 5}
QUICK = {'commands': 300, 'latency_commands': 100, 'watchdog_trials': 8, 'idle_gap_trials': 2}


def summary(values_s):
    """n, median, p99, min, max in ms of durations in s."""
    return _bench.stats([v * 1e3 for v in values_s])


class Controller:
    """Controller stand-in: publishes fish/coil_cmd, collects fish/coil_sent and /diagnostics."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import Float64MultiArray
        self.rclpy, self.Float64MultiArray = rclpy, Float64MultiArray
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bench_controller', context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(Float64MultiArray, 'fish/coil_cmd', qos)
        self.outcomes = {}            # (left_ms, right_ms) -> (values, received monotonic)
        self.stops = []
        self.late_acks = 0
        self.link = None
        self.sent_sub = self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diag, qos)

    def on_sent(self, msg):
        now = time.monotonic()
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            if v['kind'] == 'command':
                key = (round(float(v['left_on_time_s']) * 1000), round(float(v['right_on_time_s']) * 1000))
                self.outcomes[key] = (v, now)
            else:
                self.stops.append((v, now))

    def on_diag(self, msg):
        for s in msg.status:
            if s.name == 'bridge_node: link':
                self.link = {kv.key: kv.value for kv in s.values}
            elif 'acknowledged it late' in s.message:
                self.late_acks += 1

    def spin(self, seconds, until=None):
        """Serve callbacks until until() holds (checked after each one) or seconds pass."""
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                return False
            self.executor.spin_once(timeout_sec=min(left, 0.05))   # blocks (no CPU) until a message
            if until is not None and until():
                return True

    def publish(self, left_ms, right_ms):
        msg = self.Float64MultiArray()
        msg.data = [left_ms / 1000.0, right_ms / 1000.0]
        t = time.monotonic()
        self.pub.publish(msg)
        return t

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def fault_matrix(ctl, emu, n, unplug_at, unplug_s, Faults, seed):
    emu.faults = Faults(drop=0.10, corrupt=0.05, delay=0.10, delay_min_s=0.02, delay_max_s=0.10, seed=seed)
    sent = {}
    unplugged_at = replugged_at = None
    t0 = time.monotonic()
    for i in range(n):
        if i == unplug_at:
            emu.unplug()
            unplugged_at = time.monotonic()
        if unplugged_at is not None and replugged_at is None and time.monotonic() - unplugged_at >= unplug_s:
            emu.replug()
            replugged_at = time.monotonic()
        key = (200 + i % 700, 200 + i // 700)          # unique on-times identify each command
        sent[key] = ctl.publish(*key)
        ctl.spin(OUTCOME_TIMEOUT_S, lambda: key in ctl.outcomes)
    if replugged_at is None:
        emu.replug()
        replugged_at = time.monotonic()
    wall = time.monotonic() - t0
    ctl.spin(0.5)                                        # late outcomes and ACKs
    outs = {k: ctl.outcomes[k][0] for k in sent if k in ctl.outcomes}
    acked = {k for k, v in outs.items() if v['result'] == 'acked'}
    failed = {k for k, v in outs.items() if v['result'] == 'failed'}
    ran = [(b, d) for _, _, b, d in emu.executed()]
    ran_set = set(ran)
    attempts = {}
    for v in outs.values():
        attempts[v['attempts']] = attempts.get(v['attempts'], 0) + 1
    reasons = {}
    for k in failed:
        d = outs[k]['detail']
        reasons[d] = reasons.get(d, 0) + 1
    return {
        'commands': n, 'acked': len(acked), 'failed_reported': len(failed),
        'lost_silently': n - len(acked) - len(failed),
        'acked_but_not_run': len(acked - ran_set),                 # must be 0: an ACK means it ran
        'run_twice': len(ran) - len(ran_set),                      # must be 0: retries are deduplicated
        'run_but_never_sent': len(ran_set - set(sent)),            # must be 0: corruption never runs
        'failed_but_run': len(failed & ran_set),                   # the ACK was lost each time; reported failed
        'late_acks_reported': ctl.late_acks,
        'attempts': dict(sorted(attempts.items())), 'failure_details': reasons,
        'emulator': {k: emu.count(k) for k in ('dropped', 'corrupted', 'duplicate', 'ack_dropped', 'ack_corrupted')},
        'emulator_acks_delayed': sum(1 for e in emu.snapshot() if e.delay_s > 0),
        'unplug': {'at_command': unplug_at, 'duration_s': round(replugged_at - unplugged_at, 3)},
        'wall_s': round(wall, 2),
    }


def latency(ctl, emu, n, Faults, clock_offset_ns):
    emu.faults = Faults()
    rtt, to_robot, end_to_end, to_bridge = [], [], [], []
    for i in range(n):
        key = (300 + i % 600, 1000 + i // 600)
        t_pub = ctl.publish(*key)
        if not ctl.spin(OUTCOME_TIMEOUT_S, lambda: key in ctl.outcomes):
            continue
        v, t_out = ctl.outcomes[key]
        if v['result'] != 'acked' or v['attempts'] != '1':
            continue
        rtt.append(float(v['rtt_ms']) / 1e3)
        end_to_end.append(t_out - t_pub)
        to_bridge.append((int(v['submitted_ns']) - clock_offset_ns) / 1e9 - t_pub)
        seq = int(v['seq'])
        got = [e.at for e in emu.snapshot() if e.what == 'executed' and e.seq == seq and e.kind == 'command']
        if got:
            to_robot.append(got[-1] - t_pub)
    return rtt, to_robot, end_to_end, to_bridge


def watchdog(ctl, emu, trials, Faults, clock_offset_ns):
    emu.faults = Faults()
    stopped = threading.Event()
    emu.firmware.on_stop = lambda now: stopped.set()
    from_publish, from_receipt = [], []
    for i in range(trials):
        key = (250 + i, 1400)
        before = len(emu.stops())
        stopped.clear()
        t_pub = ctl.publish(*key)
        ok = ctl.spin(OUTCOME_TIMEOUT_S, lambda: key in ctl.outcomes)
        stopped.wait(WATCHDOG_S + 1.0)                 # silence: nothing runs here but the wait
        stops = emu.stops()[before:]
        if not ok or not stops:
            continue
        t_stop = stops[0][0]
        from_publish.append(t_stop - t_pub)
        # when bridge_node received the command, from its fish/coil_sent report (ROS time = system time)
        received_mono = (int(ctl.outcomes[key][0]['submitted_ns']) - clock_offset_ns) / 1e9
        from_receipt.append(t_stop - received_mono)
        ctl.spin(0.05)
    return from_publish, from_receipt


def idle_gaps(ctl, emu, gaps_s, trials, Faults):
    from fish_emulation.emulator import PlantDriver
    from fish_fdm_sim.plant import Plant, PlantParams
    emu.faults = Faults()
    driver = PlantDriver(Plant(PlantParams(), seed=0), (0.30, 0.30, 0.0))
    jump = [0.0]
    emu.clock = lambda: time.monotonic() + jump[0]
    work = {}

    def on_command(left_ms, right_ms, now):
        driver.command(left_ms / 1000.0, right_ms / 1000.0, now)
        work[(left_ms, right_ms)] = emu.clock() - now

    emu.firmware.on_command, emu.firmware.on_stop = on_command, driver.stop
    driver.poll(emu.clock())
    out = {}
    for g, gap in enumerate(gaps_s):
        rtt, attempts, results, work_s = [], {}, {}, []
        for i in range(trials):
            ctl.spin(WATCHDOG_S + 0.3)                      # the bridge's watchdog stop of the trial before
            emu.wait_for(lambda: emu.work_pending() == 0, 30)
            key = (300 + 10 * g, 300 + i)
            jump[0] += gap
            ctl.publish(*key)
            if not ctl.spin(OUTCOME_TIMEOUT_S, lambda: key in ctl.outcomes):
                results['lost'] = results.get('lost', 0) + 1
                continue
            v = ctl.outcomes[key][0]
            results[v['result']] = results.get(v['result'], 0) + 1
            attempts[v['attempts']] = attempts.get(v['attempts'], 0) + 1
            if v['result'] == 'acked' and v['attempts'] == '1':
                rtt.append(float(v['rtt_ms']) / 1e3)
            emu.wait_for(lambda: emu.work_pending() == 0, 30)
            if key in work:
                work_s.append(work[key])
        out[f'{gap:g}s'] = {'results': results, 'attempts': dict(sorted(attempts.items())),
                            'round_trip_ms': summary(rtt), 'work_ms': summary(work_s)}
    emu.clock = time.monotonic
    return out


def report(r):
    """The figures bench/README.md tabulates, one line each."""
    m, w = r['fault_matrix'], r['watchdog']
    print(f"fault matrix: {m['commands']} commands, {m['acked']} acked, {m['failed_reported']} reported failed, "
          f"{m['lost_silently']} lost silently; acked but not run {m['acked_but_not_run']}, run twice "
          f"{m['run_twice']}, run but never sent {m['run_but_never_sent']}, failed but run {m['failed_but_run']}; "
          f"attempts {m['attempts']}")
    for name, st in r['latency'].items():
        print(f"latency {name}: median {st['median']}, p99 {st['p99']}, max {st['max']} (n={st['n']})")
    for name in ('from_last_publish_ms', 'from_bridge_receipt_ms'):
        print(f"watchdog stop {name}: median {w[name]['median']}, max {w[name]['max']}; within {w['bound_ms']} ms: "
              f"{w['within_bound_' + name.removesuffix('_ms')]}/{w['trials']}")
    for gap, g in r['idle_gap'].items():
        print(f"idle gap {gap}: {g['results']}, attempts {g['attempts']}, round trip median "
              f"{g['round_trip_ms']['median']} ms, work median {g['work_ms']['median']} ms")
    print(f"bridge_node alive throughout: {r['bridge_alive_throughout']}, exit code {r['bridge_exit_code']}")


def parser():
    ap = _bench.parser(__doc__, 'every phase with fewer commands and trials: ' +
                       ', '.join(f'{k} {v}' for k, v in QUICK.items()))
    ap.add_argument('--commands', type=int, default=None, help=f'commands in the fault matrix ({FULL["commands"]})')
    ap.add_argument('--latency-commands', type=int, default=None, help=f'({FULL["latency_commands"]})')
    ap.add_argument('--watchdog-trials', type=int, default=None, help=f'({FULL["watchdog_trials"]})')
    ap.add_argument('--idle-gaps', default='0,6,60', help='idle gaps before a command, s, comma-separated')
    ap.add_argument('--idle-gap-trials', type=int, default=None, help=f'({FULL["idle_gap_trials"]})')
    ap.add_argument('--seed', type=int, default=0, help='fault injection seed')
    ap.add_argument('--install', default=None, help='colcon install (default: sourced or ros2_ws/install)')
    ap.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID (default: 150 + pid %% 80)')
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('bridge', args, argv)
    for name, value in (QUICK if args.quick else FULL).items():
        if getattr(args, name) is None:
            setattr(args, name, value)

    domain = args.domain_id if args.domain_id is not None else 150 + os.getpid() % 80
    env = runner.ros_env(args.install, domain)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    runner.use_env_here(env)
    from fish_bridge import protocol
    from fish_emulation.emulator import Faults, RobotEmulator

    tmp = tempfile.mkdtemp(prefix='bench_bridge_')
    link = os.path.join(tmp, 'robot')
    params = {'port': link, 'baudrate': BAUDRATE, 'ack_timeout': ACK_TIMEOUT_S, 'max_retries': MAX_RETRIES,
              'watchdog_period': WATCHDOG_S, 'reconnect_period': 0.1, 'diagnostics_period': 0.5}
    params_file = os.path.join(tmp, 'bridge.yaml')
    with open(params_file, 'w') as f:
        yaml.safe_dump({'bridge_node': {'ros__parameters': params}}, f)
    frame_time_s = protocol.frame_time_s(protocol.Stop(0), BAUDRATE)
    emu = RobotEmulator(link).start()
    ctl = Controller()
    graph = runner.Graph(env, os.path.join(tmp, 'logs'), params_file)
    try:
        bridge = graph.start('fish_bridge', 'bridge_node')
        from fish_ros.matching import matched
        # this bench's command publisher and its reader of the outcomes matched with the bridge (not merely seen)
        if not ctl.spin(30, lambda: matched([ctl.pub, ctl.sent_sub]) and ctl.link is not None
                        and ctl.link.get('connected') == 'True'):
            raise SystemExit(f'bridge_node did not come up:\n{bridge.log_tail()}')
        clock_offset_ns = time.time_ns() - time.monotonic_ns()
        print(f'fault matrix: {args.commands} commands ...', flush=True)
        matrix = fault_matrix(ctl, emu, args.commands, args.commands // 2, 1.0, Faults, args.seed)
        print(f'latency: {args.latency_commands} commands ...', flush=True)
        rtt, to_robot, e2e, to_bridge = latency(ctl, emu, args.latency_commands, Faults, clock_offset_ns)
        print(f'watchdog: {args.watchdog_trials} trials ...', flush=True)
        wd_pub, wd_rx = watchdog(ctl, emu, args.watchdog_trials, Faults, clock_offset_ns)
        gaps = [float(g) for g in args.idle_gaps.split(',') if g.strip()]
        print(f'idle gaps {gaps} s: {args.idle_gap_trials} trials each ...', flush=True)
        gap_results = idle_gaps(ctl, emu, gaps, args.idle_gap_trials, Faults)
        alive = bridge.alive()
        codes = graph.stop()
    finally:
        graph.stop()
        ctl.close()
        emu.close()
    bound_ms = (WATCHDOG_S + frame_time_s) * 1e3
    wd = summary(wd_pub)
    result = {
        'commands': matrix['commands'], 'acked': matrix['acked'], 'failed_reported': matrix['failed_reported'],
        'lost_silently': matrix['lost_silently'],
        'watchdog_stop_ms': wd.get('max'),
        'latency_ms': summary(rtt),
        'fault_matrix': matrix,
        'idle_gap': gap_results,
        'watchdog': {'period_ms': WATCHDOG_S * 1e3, 'frame_time_ms': round(frame_time_s * 1e3, 3),
                     'bound_ms': round(bound_ms, 3), 'trials': len(wd_pub),
                     'from_last_publish_ms': wd, 'from_bridge_receipt_ms': summary(wd_rx),
                     'trials_from_last_publish_ms': [round(v * 1e3, 3) for v in wd_pub],
                     'trials_from_bridge_receipt_ms': [round(v * 1e3, 3) for v in wd_rx],
                     'within_bound_from_last_publish': sum(1 for v in wd_pub if v * 1e3 <= bound_ms),
                     'within_bound_from_bridge_receipt': sum(1 for v in wd_rx if v * 1e3 <= bound_ms)},
        'latency': {'pty_round_trip_ms': summary(rtt), 'publish_to_bridge_ms': summary(to_bridge),
                    'publish_to_robot_ms': summary(to_robot),
                    'publish_to_outcome_ms': summary(e2e)},
        'bridge_alive_throughout': alive, 'bridge_exit_code': codes.get('bridge_node'),
        'parameters': {**{k: v for k, v in params.items() if k != 'port'}, 'port': 'pty (emulator)'},
        'faults': {'drop': 0.10, 'corrupt': 0.05, 'ack_delay': 0.10, 'ack_delay_s': [0.02, 0.10],
                   'seed': args.seed, 'applied': 'each frame, each direction (delay: ACKs only)'},
    }
    report(result)
    session.write(args.json, result)
    return 0 if result['lost_silently'] == 0 and alive else 1


if __name__ == '__main__':
    raise SystemExit(main())
