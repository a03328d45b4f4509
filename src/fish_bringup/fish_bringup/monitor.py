"""Watching one path-following episode from outside the graph: an rclpy node that listens to the
topics every controller graph has (fish/path, fish/odom, fish/coil_cmd, fish/coil_sent,
fish/reference, /diagnostics), decides when the episode is over, and writes summary.json,
trajectory.csv and the Fig.-6-style plot. Used by run_sim.py and run_real.py; imports the fish_*
packages, so call fish_bringup.runner.use_env_here() first.
"""

import csv
import json
import os
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray

from fish_core.episode import GOAL_TOLERANCE, SETTLE_TIME, STEP_END_TOLERANCE, measure
from fish_core.planning import PATH_END
from fish_core.plot import plot_run
from fish_ros.diagnostics import in_namespace
from fish_ros.matching import matched
from fish_ros.msg_conv import (
    MessageError,
    coil_sent_to_commands,
    odometry_to_state,
    path_to_points,
    quaternion_to_yaw,
    stamp_to_ns,
)

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class EpisodeMonitor:
    """Records the episode and measures it with fish_core.episode.measure: the step boundaries are
    the commands as the robot ran them, on fish/coil_sent (send time `sent_ns`, on-times b, d; from
    fdm_sim_node or bridge_node), and the position after a step is the first odometry stamped at or
    after sent_ns + settle_time + b + d - step_end_tolerance: the planning rule, seen from outside.
    Never the order messages arrive in: topics are not ordered with each other. fish/coil_cmd only
    says that a command is on its way (its fish/coil_sent has not arrived yet).

    The end is the controller's: it stops commanding at the path end (its goal_tolerance, on the odometry
    it plans from) or when its max_steps are spent, and says so on /diagnostics (`stopped`, with how many
    steps it commanded). The episode ends once every one of those commands was reported on fish/coil_sent
    and its step ended, so summary.json's steps, its solve times and the bag's fish/coil_cmd agree. Never
    by this monitor's own reading of the path end: its step end (the bridge's send time) is a moment after
    the controller's (its publish time), so it may take the next camera frame, within the goal, for the end
    of a step after which the controller, one frame earlier, planned another. The step budget (max_steps)
    also ends it by itself, for a controller that was not given it."""

    def __init__(self, node, goal_tolerance, max_steps, step_end_tolerance=STEP_END_TOLERANCE,
                 settle_time=SETTLE_TIME):
        self.node = node
        self.goal_tolerance = goal_tolerance
        self.max_steps = max_steps
        self.step_end_tolerance = step_end_tolerance
        self.settle_time = settle_time
        self.path = None
        self.odom = {}             # stamp_ns -> world state (SI)
        self.requested = 0         # commands on fish/coil_cmd
        self.sent = []             # fish_core.episode.Command per command on fish/coil_sent (sent_ns None: never)
        self.references = []       # (stamp ns, x, y, yaw)
        self.solve_ms = []
        self.last_progress = time.monotonic()
        self.command_at = self.sent_at = None   # monotonic arrival of the last fish/coil_cmd and fish/coil_sent
        self.stopped = None        # (why, steps) once the controller said it stopped commanding
        self.end_reason = None
        node.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        # every topic it measures from: matched (fish_ros.matching) before the graph's first output. fish/coil_cmd
        # last: a controller that counts it among its min_command_subscribers has taken the announcements of
        # the others (/diagnostics: its solve times) before it, in order
        self.topics = [
            node.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE),
            node.create_subscription(DiagnosticArray, 'fish/coil_sent', self.on_sent, RELIABLE),
            node.create_subscription(PoseStamped, 'fish/reference', self.on_reference, RELIABLE),
            node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, RELIABLE),
            node.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE)]

    @classmethod
    def for_controller(cls, node, controller_params, max_steps):
        """A monitor that applies the controller's own planning rule: its goal_tolerance,
        step_end_tolerance and settle_time (ros__parameters, the nodes' defaults where unset)."""
        return cls(node, controller_params.get('goal_tolerance', GOAL_TOLERANCE), max_steps,
                   controller_params.get('step_end_tolerance', STEP_END_TOLERANCE),
                   controller_params.get('settle_time', SETTLE_TIME))

    def hears_controller(self):
        """The path arrived and this monitor's subscriptions are matched with their publishers: the odometry's,
        the controller's and fish/coil_sent's (the simulation or the bridge)."""
        return self.path is not None and matched(self.topics)

    def on_path(self, msg):
        try:
            self.path = path_to_points(msg)
        except MessageError:
            pass

    def on_odom(self, msg):
        try:
            stamp, state = odometry_to_state(msg)
        except MessageError:
            return
        if stamp not in self.odom:
            self.odom[stamp] = state   # (a 30 Hz tracker keeps sending; progress is a command)
        self.check_end()

    def on_command(self, msg):
        self.requested += 1            # (a malformed one is rejected by the robot's side: its coil_sent says so)
        self.last_progress = self.command_at = time.monotonic()
        self.check_end()

    def on_sent(self, msg):
        try:
            self.sent += coil_sent_to_commands(msg)
        except MessageError as e:
            self.node.get_logger().warning(str(e))
            return
        self.last_progress = self.sent_at = time.monotonic()
        self.check_end()

    def on_reference(self, msg):
        p = msg.pose
        self.references.append((stamp_to_ns(msg.header.stamp), p.position.x, p.position.y,
                                quaternion_to_yaw(p.orientation)))

    def on_diagnostics(self, msg):
        for status in msg.status:
            if not in_namespace(status.name, self.node.get_namespace()):
                continue            # /diagnostics is global: another robot's controller
            values = {kv.key: kv.value for kv in status.values}
            if 'solve_ms' in values:
                self.solve_ms.append(float(values['solve_ms']))
            elif 'stopped' in values and status.name.endswith(': controller'):
                # the latest word counts: a new path makes it command again ('' while it may)
                self.stopped = (values['stopped'], int(values['steps'])) if values['stopped'] else None
                self.check_end()

    def commands(self):
        """The commands that went out to the robot, in send order."""
        return sorted((c for c in self.sent if c.sent), key=lambda c: c.sent_ns)

    def result(self):
        """fish_core.episode.EpisodeResult of what has been seen so far (no path yet: NaN errors)."""
        stamps = sorted(self.odom)
        path = self.path if self.path is not None else np.zeros((0, 3))
        return measure(self.commands(), stamps, np.array([self.odom[s] for s in stamps]).reshape(-1, 6), path,
                       self.goal_tolerance, self.settle_time, self.step_end_tolerance)

    def handled(self):
        """Commands the graph has taken: on fish/coil_cmd, or already reported on fish/coil_sent."""
        return max(self.requested, len(self.sent))

    def in_flight(self):
        """A command is on its way: fewer fish/coil_sent than fish/coil_cmd, and the last command arrived after
        the last report. Both must say so: a report lost before this monitor's subscription matched (counts) or
        a report overtaking its command on another path (order) alone must not hold the episode open."""
        return len(self.sent) < self.requested and (self.sent_at is None or self.command_at > self.sent_at)

    def check_end(self):
        if self.end_reason or self.path is None or not self.requested or self.in_flight():
            return      # no command yet, or one whose fish/coil_sent has not arrived
        if self.stopped is not None and min(self.requested, len(self.sent)) < self.stopped[1]:
            return      # the controller commanded more than this monitor has heard of yet
        result = self.result()
        if result.steps < len(result.commands):
            return      # a step is still running
        if self.stopped is not None:
            why = self.stopped[0]
            self.end_reason = (why if why != PATH_END else 'reached_end' if result.reached_end
                               else 'path end by the controller, not reached by this measure')
        elif self.handled() >= self.max_steps:
            self.end_reason = 'step_budget'


def exited(monitor, graph):
    """True (and the monitor's end_reason says which) when a node of the graph has exited."""
    dead = graph.dead()
    if dead:
        monitor.end_reason = 'node exited: ' + ', '.join(f'{n.name} (exit {n.proc.returncode})' for n in dead)
    return bool(dead)


def show_exited_logs(graph, reason):
    """After an episode that ended because a node exited: the log tails of the failed ones
    (or of every exited one, when none failed) on stderr, indented (a node's `[fatal]` line is its own;
    the script's start-up error is the one line that starts with it)."""
    if not reason.startswith('node exited'):
        return
    dead = graph.dead()
    for n in [n for n in dead if n.proc.returncode] or dead:
        tail = ''.join('  ' + line for line in n.log_tail().splitlines(True))
        sys.stderr.write(f'--- {n.name} log ({n.log_path}) ---\n{tail}\n')


def other_graph(node):
    """Why this episode cannot be measured, when a second graph shares the ROS domain (two path
    publishers or two controllers: their paths, odometry and commands would mix), else None."""
    counts = {t: node.count_publishers(t) for t in ('fish/path', 'fish/coil_cmd')}
    if max(counts.values()) <= 1:
        return None
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    return (f'another graph runs on ROS domain {domain} ({counts["fish/path"]} publishers on fish/path, '
            f'{counts["fish/coil_cmd"]} on fish/coil_cmd): stop it or give this run --domain-id')


def wait_for_controller(node, monitor, graph, timeout_s):
    """Spin until the path arrived and the controller's topics are matched; None, or why it failed.

    Matched, not merely discovered: a controller as fast as the ILC commands within a millisecond
    of the first odometry, and a command sent before the match would be missed here."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        if exited(monitor, graph):
            return monitor.end_reason
        if monitor.hears_controller():
            foreign = other_graph(node)
            if foreign:
                monitor.end_reason = foreign
                return foreign
            monitor.last_progress = time.monotonic()
            return None
    monitor.end_reason = 'timeout waiting for the path and the controller'
    return monitor.end_reason


def wait_for_episode(node, monitor, graph, timeout_s, stall_s):
    """Spin until the monitor sees the end, a node dies, nothing moves for stall_s, or timeout_s."""
    t0 = time.monotonic()
    while rclpy.ok():
        rclpy.spin_once(node, timeout_sec=0.05)
        if monitor.end_reason:
            drain_diagnostics(node, monitor)
            return monitor.end_reason
        if exited(monitor, graph):
            return monitor.end_reason
        now = time.monotonic()
        if now - t0 > timeout_s:
            monitor.end_reason = 'timeout'
            return monitor.end_reason
        if now - monitor.last_progress > stall_s:
            monitor.end_reason = 'stalled'
            return monitor.end_reason
    monitor.end_reason = 'interrupted'
    return monitor.end_reason


def drain_diagnostics(node, monitor, timeout_s=2.0):
    """Topics are not ordered with each other: the last step's diagnostics may come after the
    odometry that ended the episode. Wait (briefly) until every command has its solve time."""
    deadline = time.monotonic() + timeout_s
    while len(monitor.solve_ms) < monitor.handled() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)


def write_outputs(out_dir, monitor, info, wall_s, title):
    """summary.json, trajectory.csv and trajectory.png; returns the summary dict."""
    os.makedirs(out_dir, exist_ok=True)
    path = monitor.path if monitor.path is not None else np.zeros((0, 3))
    result = monitor.result()
    # the state the first step started from (no command: the first odometry seen)
    start_stamp = result.start_ns if result.start_ns is not None else min(monitor.odom, default=None)
    start = None if start_stamp is None else monitor.odom[start_stamp]
    sim_s = (int(result.end_stamps_ns[-1]) - start_stamp) * 1e-9 if result.steps else 0.0
    summary = dict(info)
    summary.update({'steps': result.steps, 'reached_end': result.reached_end, 'end_reason': monitor.end_reason,
                    'rmse_mm': result.rmse_mm, 'max_error_mm': result.max_error_mm,
                    'wall_s': round(wall_s, 3), 'sim_s': round(sim_s, 3),
                    'solve_ms': [round(v, 2) for v in monitor.solve_ms], 'goal_tolerance_m': monitor.goal_tolerance})
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2, allow_nan=True)
    with open(os.path.join(out_dir, 'trajectory.csv'), 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['step', 'stamp_s', 'x_m', 'y_m', 'yaw_rad', 'left_on_time_s', 'right_on_time_s',
                    'ref_x_m', 'ref_y_m'])
        if start is not None:
            w.writerow([0, start_stamp * 1e-9, *start[:3], '', '', '', ''])
        for k, (stamp, s, c) in enumerate(zip(result.end_stamps_ns, result.positions, result.commands)):
            ref = monitor.references[k][1:3] if k < len(monitor.references) else ('', '')
            w.writerow([k + 1, int(stamp) * 1e-9, *s[:3], c.left_s, c.right_s, *ref])
    if start is not None and len(path):
        traj = np.vstack([start[None, :2], result.positions[:, :2]])
        refs = np.array([r[1:3] for r in monitor.references]) if monitor.references else np.zeros((0, 2))
        plot_run(os.path.join(out_dir, 'trajectory.png'), path, traj, refs, title)
    return summary
