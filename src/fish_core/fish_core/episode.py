"""The episode measure: from the commands sent, the odometry and the target path to the robot's
position after each step, the RMSE, the max error and whether the path end was reached.

No ROS here. One measure for every place that scores a run: the start scripts' monitor
(fish_bringup.monitor, live), report_run (a recorded bag), bag_to_dataset (its cut uses the same
step boundaries) and closed_loop (no clock: the state after each step is the step end).

The step boundaries. A command sent at t (the robot's clock: fish/coil_sent `sent_ns`) with
on-times b, d starts a step that ends at t + settle_time + b + d (settle_time: the radio and
firmware delay before the coils start; 0 in simulation). The position after the step is the first
odometry stamped at or after that end minus tolerance, which is the planning rule
(fish_core.planning.StepGate) seen from outside: the odometry a controller plans its next step from.
The state the step starts from is the last odometry stamped at or before the send time (+ tolerance).
"""

from dataclasses import dataclass

import numpy as np

from .metrics import error_summary, tracking_errors_mm
from .path import reached_end

GOAL_TOLERANCE = 0.025          # m: the path end is reached within this
STEP_END_TOLERANCE = 0.005      # s: odometry this much before the step end counts as the step end
SETTLE_TIME = 0.0               # s: delay from sending a command to the coils starting (simulation)


ACKED = 'acked'


@dataclass(frozen=True)
class Command:
    """One command as the robot got it (fish/coil_sent): send time (ns, the clock of the odometry; None
    for one that never went out), on-times b, d (s) and the result (acked; failed or dry_run: the robot
    may not have run it)."""
    sent_ns: int
    left_s: float
    right_s: float
    result: str = ACKED

    @property
    def acked(self):
        return self.result == ACKED

    @property
    def sent(self):
        return self.sent_ns is not None


def seconds_to_ns(seconds):
    return int(round(seconds * 1e9))


def step_end_ns(sent_ns, left_s, right_s, settle_time=SETTLE_TIME):
    """When the step of a command sent at sent_ns with on-times left_s, right_s ends."""
    return int(sent_ns) + seconds_to_ns(settle_time) + seconds_to_ns(left_s + right_s)


def ends_step(stamp_ns, end_ns, tolerance=STEP_END_TOLERANCE):
    """True when odometry stamped stamp_ns is at or after the step end end_ns (within tolerance)."""
    return int(stamp_ns) >= int(end_ns) - seconds_to_ns(tolerance)


def bracket(command, odom_ns, settle_time=SETTLE_TIME, tolerance=STEP_END_TOLERANCE):
    """(i, j, end_ns): index into the sorted stamps odom_ns of the last odometry at or before the send
    time (-1: none), of the first one that ends the step (len(odom_ns): none yet), and the step end.
    Equal stamps: the last one at the start (a placement re-publishes at the same time), the first
    one at the end."""
    tol = seconds_to_ns(tolerance)
    end_ns = step_end_ns(command.sent_ns, command.left_s, command.right_s, settle_time)
    i = int(np.searchsorted(odom_ns, int(command.sent_ns) + tol, side='right')) - 1
    j = int(np.searchsorted(odom_ns, end_ns - tol, side='left'))
    return i, j, end_ns


@dataclass
class EpisodeResult:
    """What an episode measured. positions[k] is the odometry (world state, SI) at the end of step k+1,
    stamped end_stamps_ns[k]; errors_mm[k] its cross-track distance to the path."""
    commands: list
    positions: np.ndarray
    end_stamps_ns: np.ndarray
    errors_mm: np.ndarray
    rmse_mm: float
    max_error_mm: float
    reached_end: bool
    goal_tolerance: float
    start_ns: int = None           # the odometry the first step started from (None: none before it)
    start_state: np.ndarray = None

    @property
    def steps(self):
        """Steps that ended (a command whose step had not ended when the odometry stops is not one)."""
        return len(self.positions)

    @property
    def duration_s(self):
        """From the first command's send time to the last step end's odometry (0 without steps)."""
        return (int(self.end_stamps_ns[-1]) - int(self.commands[0].sent_ns)) * 1e-9 if self.steps else 0.0

    def summary(self):
        """{'steps', 'reached_end', 'rmse_mm', 'max_error_mm'}: what every episode summary reports."""
        return {'steps': self.steps, 'reached_end': self.reached_end, 'rmse_mm': self.rmse_mm,
                'max_error_mm': self.max_error_mm}


def score(path_m, positions_m, goal_tolerance=GOAL_TOLERANCE):
    """(errors_mm, rmse_mm, max_error_mm, reached_end) of the positions after each step (K, >= 2) in m
    against the path (M, >= 2) in m. No positions: NaN errors and not reached. Reached: the last
    position within goal_tolerance of the path's last point."""
    positions_m, path_m = np.asarray(positions_m, dtype=float), np.asarray(path_m, dtype=float)
    if positions_m.size == 0 or path_m.size == 0:
        return np.zeros(0), float('nan'), float('nan'), False
    e = tracking_errors_mm(path_m, positions_m)
    m = error_summary(e)
    return e, m['rmse_mm'], m['max_error_mm'], reached_end(path_m, positions_m[-1, :2], goal_tolerance)


def measure(commands, odom_ns, odom_states, path_m, goal_tolerance=GOAL_TOLERANCE, settle_time=SETTLE_TIME,
            tolerance=STEP_END_TOLERANCE):
    """The episode of the sent `commands` (Command with a send time, in send order) against odometry:
    odom_ns (M,) stamps (sorted; ties in arrival order) and odom_states (M, 6) world states in SI, on the
    path (M', >= 2) in m.

    Steps are counted in command order up to the first one whose step end no odometry reaches yet
    (the run stopped, or it is still running)."""
    odom_ns = np.asarray(odom_ns, dtype=np.int64).reshape(-1)
    odom_states = np.asarray(odom_states, dtype=float).reshape(-1, 6)
    if np.any(np.diff(odom_ns) < 0):
        raise ValueError('odometry stamps must be sorted')
    commands = list(commands)
    start, ends = None, []
    for c in commands:
        i, j, _ = bracket(c, odom_ns, settle_time, tolerance)
        if start is None and i >= 0:
            start = i
        if j >= len(odom_ns):
            break
        ends.append(j)
    positions = odom_states[ends].reshape(-1, 6)
    errors, rmse, max_error, reached = score(path_m, positions, goal_tolerance)
    return EpisodeResult(commands=commands, positions=positions, end_stamps_ns=odom_ns[ends], errors_mm=errors,
                         rmse_mm=rmse, max_error_mm=max_error, reached_end=reached, goal_tolerance=goal_tolerance,
                         start_ns=None if start is None else int(odom_ns[start]),
                         start_state=None if start is None else odom_states[start])
