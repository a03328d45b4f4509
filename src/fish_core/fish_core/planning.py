"""The planning rule every controller node follows (docs/interfaces.md, "The control step").

No ROS here; fish_ros.controller_node applies it to the messages. SHELL is the schema of the
controller shell's parameters (every controller node declares it).

When to plan. A controller plans from the first odometry whose stamp is at or after the end of
its previous command: send time + settle + b + d (settle: the radio and firmware delay before the
coils start). In simulation fdm_sim_node publishes exactly that message when the step ends; with
the camera tracker it is the first frame after the step. One rule, both worlds. The first step
has no previous command: any usable odometry starts it.

Which odometry is usable (StepGate.classify):
- 'ahead': stamped more than future_tolerance after the node's clock. In simulation /clock may
  reach the controller a moment after the odometry of the same instant, so such a message is
  held until the clock reaches it; one the clock does not reach within a hold time is rejected
  (a tracker on a machine with another clock, a broken stamp). It never moves the step end.
- 'stale': older than max_state_age on arrival. Dropped and counted; the next frame may be fresh.
- 'early': before the running step's end. Not planned from (the tracker keeps sending).
- 'ready': plan from it.

What state to plan from. A camera frame reaches the controller tens of ms after it was taken, and
the command takes effect settle later still; the robot keeps moving meanwhile. The controller
plans from the state predicted to the command's effect time (predict_state: the measured body
twist held constant). A robot at rest stays where the odometry says. In the lockstep simulation
the odometry is stamped at the clock's now and settle is 0: nothing is predicted.
"""

import math

from .episode import GOAL_TOLERANCE, SETTLE_TIME, STEP_END_TOLERANCE, ends_step, step_end_ns
from .schema import Param, Schema

READY, EARLY, STALE, AHEAD = 'ready', 'early', 'stale', 'ahead'


# The controller shell's own parameters (fish_ros.controller_node), declared by every controller node.
SHELL = Schema('controller_shell', [
    Param('goal_tolerance', GOAL_TOLERANCE, 'stop commanding once within this distance of the path end; 0 never stops',
          unit='m', lo=0.0, hi=1.0, read_only=True),
    Param('step_end_tolerance', STEP_END_TOLERANCE, 'odometry this much before the expected step end still counts '
          'as the step end', unit='s', lo=0.0, hi=1.0, read_only=True),
    Param('settle_time', SETTLE_TIME, 'plan from the first odometry at or after send time + b + d + this: the radio '
          'and firmware delay before the coils start (0 in simulation)', unit='s', lo=0.0, hi=1.0, read_only=True),
    Param('max_state_age', 0.5, 'odometry older than this on arrival is not planned from (dropped and counted); '
          '0: no bound', unit='s', lo=0.0, hi=60.0, read_only=True),
    Param('future_tolerance', 0.05, 'odometry stamped more than this after the clock is held until the clock '
          'reaches it', unit='s', lo=0.0, hi=10.0, read_only=True),
    Param('future_hold', 1.0, 'odometry the clock has not reached after this long is rejected', unit='wall s',
          lo=0.0, hi=60.0, read_only=True),
    Param('predict_state', True, "plan from the state predicted (constant body twist) to the command's effect "
          'time, send time + settle_time', read_only=True),
    Param('stale_timeout', 2.0, 'no usable odometry for this long (outside a running step) is reported: WARN '
          'log, ERROR diagnostics', unit='wall s', lo=0.1, hi=600.0, read_only=True),
    Param('min_command_subscribers', 1, 'hold until this many subscribers listen on fish/coil_cmd (the '
          'simulation or the bridge, plus any recorder or monitor that must not miss a step)', lo=1, hi=100,
          read_only=True),
])


class StepGate:
    """The step end of the last command and the classification of odometry against it.

    tolerance_s: odometry this much before the step end counts as the step end.
    settle_s: delay from sending a command to the coils starting (0 in simulation).
    max_state_age_s: odometry older than this on arrival is not planned from (0: no bound).
    future_tolerance_s: odometry stamped more than this after the clock is 'ahead'.
    """

    def __init__(self, tolerance_s=STEP_END_TOLERANCE, settle_s=SETTLE_TIME, max_state_age_s=0.0,
                 future_tolerance_s=0.05):
        self.tolerance_s, self.settle_s = tolerance_s, settle_s     # the step end: fish_core.episode
        self.settle_ns = _ns(settle_s)
        self.max_state_age_ns = _ns(max_state_age_s)
        self.future_tolerance_ns = _ns(future_tolerance_s)
        self.step_end_ns = None

    def classify(self, stamp_ns, now_ns):
        """READY, EARLY, STALE or AHEAD for odometry stamped stamp_ns, seen at clock time now_ns."""
        if stamp_ns > now_ns + self.future_tolerance_ns:
            return AHEAD
        if self.max_state_age_ns and now_ns - stamp_ns > self.max_state_age_ns:
            return STALE
        if self.step_end_ns is not None and not ends_step(stamp_ns, self.step_end_ns, self.tolerance_s):
            return EARLY
        return READY

    def effect_ns(self, now_ns):
        """When a command sent at now_ns takes effect: the time to predict the planning state to."""
        return int(now_ns) + self.settle_ns

    def commanded(self, send_ns, left_s, right_s):
        """Record a command sent at send_ns; the step it starts ends settle + b + d later."""
        self.step_end_ns = step_end_ns(send_ns, left_s, right_s, self.settle_s)
        return self.step_end_ns


def predict_state(state, dt_s):
    """World state (x, y, theta, v_x^W, v_y^W, omega) after dt_s with its body twist held constant.

    The body velocity turns with the heading, so the robot moves on a circular arc (a straight line
    when omega is 0). dt_s <= 0 returns the state unchanged.
    """
    x, y, theta, vx, vy, omega = (float(v) for v in state)
    if dt_s <= 0.0:
        return (x, y, theta, vx, vy, omega)
    c, s = math.cos(theta), math.sin(theta)
    u, v = c * vx + s * vy, -s * vx + c * vy            # body twist
    turn = omega * dt_s
    theta1 = theta + turn
    c1, s1 = math.cos(theta1), math.sin(theta1)
    if abs(turn) < 1e-9:
        cm, sm = math.cos(theta + turn / 2.0), math.sin(theta + turn / 2.0)
        dx, dy = (u * cm - v * sm) * dt_s, (u * sm + v * cm) * dt_s
    else:
        # integral over [0, dt] of R(theta + omega t) (u, v)
        ic, is_ = (s1 - s) / omega, (c - c1) / omega
        dx, dy = u * ic - v * is_, u * is_ + v * ic
    return (x + dx, y + dy, theta1, c1 * u - s1 * v, s1 * u + c1 * v, omega)


def _ns(seconds):
    return int(round(seconds * 1e9))
