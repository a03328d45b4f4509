#!/usr/bin/env python3
"""Latency of the emulated lab graph, per stage and end to end, quiet and with one busy loop per core.

    python bench/latency.py [--json FILE] [--quick] [--episodes 3] [--no-load] [--controllers gmpc,ilc]

Runs the README's lab command (run_real.py --emulate; G-MPC with L = 20 mm, and the ILC) from the paper's starts
while a probe node on the same ROS domain records when each message arrives (wall clock, the
clock the stamps are in; image_raw is taken raw, only its stamp is read, so the probe adds no
image copy). Per camera frame (stamp S = capture time) and per control step:

    stamp_to_truth     S -> robot_emulator's true state of S (fish/ground_truth) at a subscriber
    truth_to_image     that -> the frame of S at a subscriber (camera_emulator: render, publish, transport)
    stamp_to_image     S -> the frame at a subscriber (the two above)
    image_to_odom      that -> tracker_node's odometry of S at a subscriber (image transport, detection, filter)
    stamp_to_odom      S -> odometry at a subscriber (the two above)
    stamp_to_controller  the planning state's capture time -> the controller took it (its state_received_ns)
    controller         that -> the controller published the command (prediction, solve, publish: send_ns)
    command_to_wire    command published -> bridge_node wrote its frame to the serial port (first_sent_ns)
    wire_to_ack        frame written -> ACK received (acked_ns)
    stamp_to_wire      end to end: the planning state's capture time -> the command on the wire
    solve              the controller's own solve time (solve_ms)

The frame stages are timed at this probe (a subscriber like the others; under load it may read
late), the step stages with the nodes' own stamps. Reports median and p99 of each, in ms.
Targets (issue 12), quiet: stamp_to_wire median <= 20 ms, p99 <= 50 ms. Nothing here is a test:
the figures depend on the machine and its load. --quick: one episode per controller and condition,
cut at QUICK_STEPS control steps (--max-steps), both controllers, quiet and loaded, side by side, with
one camera calibration for all (_bench.lab_calibration) instead of each run's own.
"""

import os
import tempfile
import threading
import time

import _bench

STARTS = ('above', 'on', 'below')
QUICK_STEPS = 12


class Probe:
    """Arrival times (time.time_ns) of image_raw stamps, fish/odom stamps, controller steps, bridge outcomes."""

    def __init__(self, domain_id):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import Image
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('latency_probe', context=self.context)
        reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        self.images, self.odom, self.truth, self.steps, self.sent = {}, {}, {}, [], []
        self.node.create_subscription(Image, 'image_raw', self.on_image, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        self.node.create_subscription(Odometry, 'fish/odom', self.on_odom, reliable)
        self.node.create_subscription(Odometry, 'fish/ground_truth', self.on_truth, reliable)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, reliable)
        self.node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, reliable)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self.spin, daemon=True)
        self.thread.start()

    def spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def on_image(self, raw):
        now = time.time_ns()
        # CDR: 4 bytes encapsulation, then header.stamp: int32 sec, uint32 nanosec (little endian here)
        sec = int.from_bytes(raw[4:8], 'little', signed=True)
        nsec = int.from_bytes(raw[8:12], 'little')
        self.images.setdefault(sec * 10**9 + nsec, now)

    def on_odom(self, msg):
        now = time.time_ns()
        self.odom.setdefault(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, now)

    def on_truth(self, msg):
        now = time.time_ns()
        self.truth.setdefault(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec, now)

    def on_diagnostics(self, msg):
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            if 'state_stamp_ns' in v and 'send_ns' in v:
                self.steps.append({k: (float(v[k]) if k == 'solve_ms' else int(v[k]))
                                   for k in ('state_stamp_ns', 'state_received_ns', 'send_ns', 'solve_ms') if k in v})

    def on_sent(self, msg):
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            if v.get('kind') == 'command' and v.get('result') == 'acked':
                self.sent.append({k: int(v[k]) for k in ('submitted_ns', 'first_sent_ns', 'sent_ns', 'acked_ns')})

    def close(self):
        self.running = False
        self.thread.join(timeout=5)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def stages(probe):
    """The per-stage delays (ms) from one probe's records."""
    ms = 1e-6
    frames = sorted(set(probe.images) & set(probe.odom))
    rendered = sorted(set(probe.images) & set(probe.truth))
    out = {'stamp_to_truth': [(probe.truth[s] - s) * ms for s in probe.truth],
           'truth_to_image': [(probe.images[s] - probe.truth[s]) * ms for s in rendered],
           'stamp_to_image': [(probe.images[s] - s) * ms for s in probe.images],
           'image_to_odom': [(probe.odom[s] - probe.images[s]) * ms for s in frames],
           'stamp_to_odom': [(probe.odom[s] - s) * ms for s in probe.odom],
           'stamp_to_controller': [], 'controller': [], 'command_to_wire': [], 'wire_to_ack': [], 'stamp_to_wire': [],
           'solve': []}
    sent = sorted(probe.sent, key=lambda o: o['submitted_ns'])
    for step in sorted(probe.steps, key=lambda s: s['send_ns']):
        out['solve'].append(step.get('solve_ms'))
        if 'state_received_ns' in step:
            out['stamp_to_controller'].append((step['state_received_ns'] - step['state_stamp_ns']) * ms)
            out['controller'].append((step['send_ns'] - step['state_received_ns']) * ms)
        match = next((o for o in sent if o['submitted_ns'] >= step['send_ns']), None)
        if match is None:
            continue
        sent.remove(match)
        out['command_to_wire'].append((match['first_sent_ns'] - step['send_ns']) * ms)
        out['wire_to_ack'].append((match['acked_ns'] - match['sent_ns']) * ms)
        out['stamp_to_wire'].append((match['first_sent_ns'] - step['state_stamp_ns']) * ms)
    return out


def measure(controller, episodes, tmp, domain_id, label, extra=()):
    merged = {}
    runs = []
    for k in range(episodes):
        start = STARTS[k % len(STARTS)]
        probe = Probe(domain_id)
        try:
            out = os.path.join(tmp, f'{label}_{controller}{k}')
            code, summary, err = _bench.run(_bench.lab_command(controller, start, out, domain_id, extra),
                                             timeout=900)
        finally:
            probe.close()
        reached = bool(summary and summary.get('reached_end'))
        runs.append({'start': start, 'exit': code, 'reached_end': reached,
                     'steps': summary.get('steps') if summary else None})
        print(f'  {label} {start}: exit {code}, reached_end {reached}, {len(probe.steps)} steps, '
              f'{len(probe.images)} frames seen' + ('' if code == 0 else f'\n{err}'))
        for name, values in stages(probe).items():
            merged.setdefault(name, []).extend(values)
    result = {'stamp_to_wire_ms': _bench.stats(merged['stamp_to_wire']),
              'stages': {f'{name}_ms': _bench.stats(v) for name, v in merged.items() if name != 'stamp_to_wire'},
              'runs': runs}
    return result


def parser():
    ap = _bench.parser(__doc__, f'one episode of {QUICK_STEPS} steps per controller and condition instead of 3 whole '
                                'episodes (the same four columns)')
    ap.add_argument('--episodes', type=int, default=None,
                    help='lab episodes per condition (the paper\'s starts in turn; default 3, --quick 1)')
    ap.add_argument('--no-load', dest='load', action='store_false', help='skip the loaded condition')
    ap.add_argument('--controllers', default='gmpc,ilc', help='comma-separated: gmpc (the README command), ilc')
    ap.add_argument('--domain-id', type=int, default=87)
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('latency', args, argv)
    controllers = [c for c in args.controllers.split(',') if c]
    episodes = args.episodes or (1 if args.quick else 3)
    result = {}
    with tempfile.TemporaryDirectory() as tmp:
        extra = ('--max-steps', str(QUICK_STEPS), '--calibration', _bench.lab_calibration(tmp)) if args.quick else ()
        for controller in controllers:
            print(f'{controller}, quiet:')
            result.setdefault('quiet', {})[controller] = measure(controller, episodes, tmp, args.domain_id, 'q', extra)
        if args.load:
            with _bench.busy_load() as n:
                for controller in controllers:
                    print(f'{controller}, loaded ({n} busy loops):')
                    r = measure(controller, episodes, tmp, args.domain_id, 'l', extra)
                    result.setdefault('loaded', {})[controller] = dict(r, busy_loops=n)
    # the README command's figures at the top level, as {"quiet": {"stamp_to_wire_ms": ..., "stages": ...}}
    for cond in list(result):
        by_controller = result[cond]
        result[cond] = dict(by_controller.get('gmpc') or by_controller[controllers[0]], controllers=by_controller)
    for cond, r in result.items():
        for controller, c in r['controllers'].items():
            w = c['stamp_to_wire_ms']
            print(f'{cond}, {controller}: stamp -> wire median {w["median"]} ms, p99 {w["p99"]} ms (n={w["n"]})')
            for name, st in c['stages'].items():
                print(f'    {name:22s} median {st["median"]:8.2f}  p99 {st["p99"]:8.2f}  (n={st["n"]})')
    session.write(args.json, result)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
