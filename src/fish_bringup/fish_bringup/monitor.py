"""Watching one path-following episode from outside the graph: an rclpy node that listens to the
topics every controller graph has (fish/path, fish/odom, fish/coil_cmd, fish/reference,
/diagnostics), decides when the episode is over, and writes summary.json, trajectory.csv and the
Fig.-6-style plot. Used by run_sim.py and run_real.py; imports the fish_* packages, so call
fish_launch.use_env_here() first.
"""

import csv
import json
import math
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

from fish_core.metrics import tracking_summary
from fish_core.path import reached_end
from fish_core.plot import plot_run
from fish_ros.msg_conv import (
    MessageError,
    coil_command_to_on_times,
    odometry_to_state,
    path_to_points,
    quaternion_to_yaw,
    stamp_to_ns,
)

RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class EpisodeMonitor:
    """Records the episode. The position after control step k is the first odometry stamped at or
    after (stamp of the state step k was planned from) + b_k + d_k: the planning rule, seen from outside.
    The step end is the one the controller reports on /diagnostics (`step_end_ns`: send time + b + d
    + settle_time), else the stamp of its fish/reference for the step (the planning state) + b + d;
    never the order messages arrive in: topics are not ordered with each other."""

    def __init__(self, node, goal_tolerance, max_steps, step_end_tolerance=0.005, settle_time=0.0):
        self.node = node
        self.goal_tolerance = goal_tolerance
        self.max_steps = max_steps
        self.tol_ns = int(step_end_tolerance * 1e9)
        self.settle_ns = int(settle_time * 1e9)
        self.path = None
        self.odom = {}             # stamp_ns -> world state (SI)
        self.commands = []         # (b, d) in s
        self.references = []       # (stamp ns, x, y, yaw)
        self.solve_ms = []
        self.step_ends = {}        # step number -> the step end the controller waits for (its diagnostics)
        self.last_progress = time.monotonic()
        self.end_reason = None
        node.create_subscription(Path, 'fish/path', self.on_path, LATCHED)
        node.create_subscription(Odometry, 'fish/odom', self.on_odom, RELIABLE)
        self.controller_topics = [
            node.create_subscription(Float64MultiArray, 'fish/coil_cmd', self.on_command, RELIABLE),
            node.create_subscription(PoseStamped, 'fish/reference', self.on_reference, RELIABLE),
            node.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics, RELIABLE)]

    @classmethod
    def for_controller(cls, node, controller_params, max_steps):
        """A monitor that applies the controller's own planning rule: its goal_tolerance,
        step_end_tolerance and settle_time (ros__parameters, the nodes' defaults where unset)."""
        return cls(node, controller_params.get('goal_tolerance', 0.025), max_steps,
                   controller_params.get('step_end_tolerance', 0.005), controller_params.get('settle_time', 0.0))

    def hears_controller(self):
        """The controller's publishers are matched with this monitor's subscriptions."""
        return self.path is not None and all(s.get_publisher_count() > 0 for s in self.controller_topics)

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
        try:
            b, d = coil_command_to_on_times(msg)
        except MessageError:
            return
        self.commands.append((b, d))
        self.last_progress = time.monotonic()

    def on_reference(self, msg):
        p = msg.pose
        self.references.append((stamp_to_ns(msg.header.stamp), p.position.x, p.position.y,
                                quaternion_to_yaw(p.orientation)))

    def on_diagnostics(self, msg):
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            if 'solve_ms' in values:
                self.solve_ms.append(float(values['solve_ms']))
            if 'step' in values and 'step_end_ns' in values:
                self.step_ends[int(values['step'])] = int(values['step_end_ns'])

    def step_positions(self):
        """(planning-stamp-ordered) list of (stamp, state) after each control step that has ended."""
        stamps = sorted(self.odom)
        out = []
        for k, ((b, d), (planned, *_)) in enumerate(zip(self.commands, self.references)):
            # the controller's own step end (send time + b + d + settle), else the same from the stamps
            end = self.step_ends.get(k + 1, planned + int(round((b + d) * 1e9)) + self.settle_ns) - self.tol_ns
            later = [s for s in stamps if s >= end]
            if not later:
                break
            out.append((later[0], self.odom[later[0]]))
        return out

    def check_end(self):
        if self.end_reason or self.path is None or not self.commands:
            return
        after = self.step_positions()
        if len(after) < len(self.commands):
            return  # a step is still running (or its reference has not arrived yet)
        if reached_end(self.path, after[-1][1][:2], self.goal_tolerance):
            self.end_reason = 'reached_end'
        elif len(self.commands) >= self.max_steps:
            self.end_reason = 'step_budget'

    def start_stamp(self):
        """Stamp of the state the first step was planned from (else of the first odometry seen)."""
        if self.references and self.references[0][0] in self.odom:
            return self.references[0][0]
        return min(self.odom) if self.odom else None

    def start_state(self):
        stamp = self.start_stamp()
        return None if stamp is None else self.odom[stamp]


def exited(monitor, graph):
    """True (and the monitor's end_reason says which) when a node of the graph has exited."""
    dead = graph.dead()
    if dead:
        monitor.end_reason = 'node exited: ' + ', '.join(f'{n.name} (exit {n.proc.returncode})' for n in dead)
    return bool(dead)


def show_exited_logs(graph, reason):
    """After an episode that ended because a node exited: the log tails of the failed ones
    (or of every exited one, when none failed) on stderr."""
    if not reason.startswith('node exited'):
        return
    dead = graph.dead()
    for n in [n for n in dead if n.proc.returncode] or dead:
        sys.stderr.write(f'--- {n.name} log ({n.log_path}) ---\n{n.log_tail()}\n')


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
    while len(monitor.solve_ms) < len(monitor.commands) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.02)


def write_outputs(out_dir, monitor, info, wall_s, title):
    """summary.json, trajectory.csv and trajectory.png; returns the summary dict."""
    os.makedirs(out_dir, exist_ok=True)
    start = monitor.start_state()
    after = monitor.step_positions()
    positions = np.array([s for _, s in after]) if after else np.zeros((0, 6))
    path = monitor.path if monitor.path is not None else np.zeros((0, 3))
    metrics = tracking_summary(path, positions) if len(path) else {'rmse_mm': math.nan, 'max_error_mm': math.nan}
    start_stamp = monitor.start_stamp() or 0
    sim_s = (after[-1][0] - start_stamp) * 1e-9 if after else 0.0
    reached = bool(after) and len(path) > 0 and reached_end(path, positions[-1, :2], monitor.goal_tolerance)
    summary = dict(info)
    summary.update({'steps': len(after), 'reached_end': reached, 'end_reason': monitor.end_reason,
                    'rmse_mm': metrics['rmse_mm'], 'max_error_mm': metrics['max_error_mm'],
                    'wall_s': round(wall_s, 3), 'sim_s': round(sim_s, 3),
                    'solve_ms': [round(v, 2) for v in monitor.solve_ms],
                    'goal_tolerance_m': monitor.goal_tolerance})
    with open(os.path.join(out_dir, 'summary.json'), 'w') as f:
        json.dump(summary, f, indent=2, allow_nan=True)
    with open(os.path.join(out_dir, 'trajectory.csv'), 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(['step', 'stamp_s', 'x_m', 'y_m', 'yaw_rad', 'left_on_time_s', 'right_on_time_s',
                    'ref_x_m', 'ref_y_m'])
        if start is not None:
            w.writerow([0, start_stamp * 1e-9, *start[:3], '', '', '', ''])
        for k, (stamp, s) in enumerate(after):
            b, d = monitor.commands[k]
            ref = monitor.references[k][1:3] if k < len(monitor.references) else ('', '')
            w.writerow([k + 1, stamp * 1e-9, *s[:3], b, d, *ref])
    if start is not None and len(path):
        traj = np.vstack([start[None, :2], positions[:, :2]]) if len(positions) else start[None, :2]
        refs = np.array([r[1:3] for r in monitor.references]) if monitor.references else np.zeros((0, 2))
        plot_run(os.path.join(out_dir, 'trajectory.png'), path, traj, refs, title)
    return summary
