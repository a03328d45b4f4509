"""The planning rule every controller node follows (docs/interfaces.md, "The control step").

No ROS here; fish_ros.controller_node applies it to the messages. SHELL is the schema of the
controller shell's parameters (every controller node declares it). StepGate classifies odometry
against the step end; Planner makes every decision of the shell from plain numbers (stamps, the
clock, wall time): plan, hold, drop, wait or end, what to log at which severity, and the status
on /diagnostics.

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
from dataclasses import dataclass
from typing import NamedTuple

from .episode import GOAL_TOLERANCE, SETTLE_TIME, STEP_END_TOLERANCE, ends_step, step_end_ns
from .path import reached_end
from .schema import Param, Schema
from .validation import INPUT_RULES

READY, EARLY, STALE, AHEAD = 'ready', 'early', 'stale', 'ahead'         # StepGate.classify
PLAN, HOLD, DROP, WAIT, END = 'plan', 'hold', 'drop', 'wait', 'end'      # Decision.kind for odometry
REJECT, REPORT, IDLE = 'reject', 'report', 'idle'                        # and otherwise
INFO, WARNING, ERROR = 'info', 'warning', 'error'                         # log severities
OK, WARN, FAULT = 0, 1, 2           # /diagnostics levels (diagnostic_msgs/DiagnosticStatus OK, WARN, ERROR)
STALE_HINT_S = 5.0                  # odometry older than this on arrival: ask about use_sim_time (WARN)
# Why a controller stopped commanding (its status value `stopped`; '' while it may command): the path end
# within goal_tolerance, max_steps spent, or the controller's own end (excitation_node's step count).
PATH_END, STEP_BUDGET, CONTROLLER_DONE = 'path_end', 'step_budget', 'controller_done'
STOPPED_TEXT = {PATH_END: 'path end reached', STEP_BUDGET: 'step budget spent', CONTROLLER_DONE: 'done'}


# The controller shell's own parameters (fish_ros.controller_node), declared by every controller node,
# with the rules it checks odometry and paths by (fish_core.validation).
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
    Param('max_steps', 0, 'stop commanding after this many steps (the step budget; the start scripts set their '
          '--max-steps); 0: no limit', lo=0, hi=1_000_000, read_only=True),
    Param('min_command_subscribers', 1, 'hold until this many subscribers listen on fish/coil_cmd (the '
          'simulation or the bridge, plus any recorder or monitor that must not miss a step)', lo=1, hi=100,
          read_only=True),
    *INPUT_RULES,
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


class Moment(NamedTuple):
    """When the shell asks the Planner: the node's clock (ns), wall time (monotonic s), whether a step
    is being computed, and how many subscribers listen on fish/coil_cmd."""
    clock_ns: int
    wall: float
    running: bool = False
    subscribers: int = 1


@dataclass(frozen=True)
class Decision:
    """What the Planner decided: kind (for odometry PLAN: submit a step, HOLD: ahead of the clock,
    DROP: stale, WAIT: early, a step running or too few subscribers, END: the path end; REJECT: a bad
    input, REPORT: only log and publish, IDLE: nothing), the lines to log now ((severity, text),
    throttled already), the status to publish now ((level, message, values) or None), and for PLAN
    the odometry to plan from: (stamp ns, state, clock ns when it was taken)."""
    kind: str
    logs: tuple = ()
    status: tuple | None = None
    plan: tuple | None = None


class Planner:
    """The controller shell's decisions, from plain numbers; no ROS, no clock of its own.

    values: the shell's parameters (SHELL; goal_tolerance missing: the path end never stops it).
    wall: the wall time it starts at (the stale watch counts from it). follows_path False: a
    controller without a path (excitation_node), active from the start, never at a path end.
    Its state (the path, steps, counts, the held odometry) is read by the shell, written only here.
    """

    def __init__(self, values, wall, follows_path=True):
        self.gate = StepGate(values['step_end_tolerance'], values['settle_time'], values['max_state_age'],
                             values['future_tolerance'])
        self.goal_tolerance = values.get('goal_tolerance', 0.0)
        self.future_hold, self.predict = values['future_hold'], values['predict_state']
        self.stale_timeout, self.min_subscribers = values['stale_timeout'], values['min_command_subscribers']
        self.max_steps = values['max_steps']
        self.follows_path = follows_path
        self.path = None
        self.steps = 0
        self.stopped = ''                       # why it stopped commanding (STOPPED_TEXT), '' while active
        self.counts = {'odometry': 0, 'stale_dropped': 0, 'ahead_rejected': 0, 'rejected': 0}
        self.held = None                        # (stamp ns, state, wall time received): odometry ahead of the clock
        self.last_age_s = None                  # age on arrival of the last valid odometry
        self.usable_at = wall                   # wall time of the last usable odometry (or of the start)
        self.stale = False                      # reported as having no usable odometry
        self._logged = {}                       # throttle key -> wall time last logged

    @property
    def done(self):
        return bool(self.stopped)

    def active(self):
        return not self.done and (self.path is not None or not self.follows_path)

    def new_path(self, points, wall):
        """A valid path: the next step follows it; a path end reached before no longer counts (a spent step
        budget still does, at the next odometry)."""
        self.path, self.stopped = points, ''
        self.usable_at = wall

    def received(self):
        """Count an odometry message, valid or not."""
        self.counts['odometry'] += 1

    def odometry(self, stamp_ns, state, at):
        """The decision for valid odometry stamped stamp_ns, received at `at` (a Moment)."""
        if not self.active():
            return Decision(IDLE)
        kind = self.gate.classify(stamp_ns, at.clock_ns)
        if kind == AHEAD:
            if self.held is None or stamp_ns >= self.held[0]:
                self.held = (stamp_ns, state, at.wall)
            return Decision(HOLD)
        return self._consider(kind, stamp_ns, state, at.wall, at)

    def poll(self, at):
        """Look at the held odometry again: released once the clock reaches it (the decision for it),
        rejected once future_hold has passed without that; HOLD while it may still get there."""
        if self.held is None:
            return Decision(IDLE)
        stamp_ns, state, received = self.held
        kind = self.gate.classify(stamp_ns, at.clock_ns)
        if kind == AHEAD and at.wall - received <= self.future_hold:
            return Decision(HOLD)
        self.held = None
        if kind != AHEAD:
            return self._consider(kind, stamp_ns, state, received, at) if self.active() else Decision(IDLE)
        self.counts['ahead_rejected'] += 1
        return self.error(f'rejected odometry: stamped {(stamp_ns - at.clock_ns) * 1e-9:.3f} s after the clock '
                          f'(future_tolerance {self.gate.future_tolerance_ns * 1e-9:g} s) and not reached within '
                          f'future_hold {self.future_hold:g} s; no command from it', at.wall, REJECT)

    def _consider(self, kind, stamp_ns, state, received, at):
        if self.held is not None and self.held[0] <= stamp_ns:
            self.held = None        # superseded
        self.last_age_s = (at.clock_ns - stamp_ns) * 1e-9
        if kind == STALE:
            self.counts['stale_dropped'] += 1
            text = (f'odometry {self.last_age_s:.3f} s old on arrival (max_state_age '
                    f'{self.gate.max_state_age_ns * 1e-9:g} s): not planned from')
            if self.last_age_s > STALE_HINT_S:
                return Decision(DROP, self._throttled('stale hint', 5.0, at.wall, WARNING,
                                                      f'{text}; is use_sim_time as in the rest of the graph?'))
            return Decision(DROP, self._throttled('stale', 5.0, at.wall, INFO, text))
        self.usable_at = received
        logs = ()
        if self.stale:
            self.stale = False
            logs = ((INFO, 'usable odometry again: planning resumes'),)
        if at.running or kind == EARLY:
            return Decision(WAIT, logs)
        if self.goal_tolerance > 0 and reached_end(self.path, state[:2], self.goal_tolerance):
            return self._stop(PATH_END, logs)
        if self.max_steps and self.steps >= self.max_steps:
            return self._stop(STEP_BUDGET, logs)
        if at.subscribers < self.min_subscribers:
            return Decision(WAIT, logs + self._throttled(
                'subscribers', 5.0, at.wall, WARNING,
                f'waiting for {self.min_subscribers} subscriber(s) on fish/coil_cmd; holding'))
        return Decision(PLAN, logs, plan=(stamp_ns, state, at.clock_ns))

    def _stop(self, why, logs):
        """No further commands: the END decision, its log line and its status (`stopped` names why, `steps`
        how many commands went out: the episode monitor waits for every one of them)."""
        self.stopped = why
        return Decision(END, logs + ((INFO, f'{STOPPED_TEXT[why]} after {self.steps} steps; no further commands'),),
                        (OK, STOPPED_TEXT[why], {'steps': self.steps, 'stopped': why}))

    def planning_state(self, stamp_ns, state, clock_ns):
        """The state to plan from (predicted to the command's effect time) and how far it was predicted (s)."""
        ahead_s = (self.gate.effect_ns(clock_ns) - stamp_ns) * 1e-9 if self.predict else 0.0
        return predict_state(state, ahead_s), ahead_s

    def commanded(self, step, plan, send_ns, solve_ms, ahead_s, wall, controller_done=False):
        """Record the Step planned from `plan` (a PLAN decision's) and sent at clock send_ns, clamped to
        its odometry's stamp (the simulation's /clock may trail it a little). Returns its status
        (OK solved, WARN when the solve took longer than the step it plans, with a throttled WARN log)."""
        stamp_ns, _, clock_ns = plan
        send_ns = max(send_ns, stamp_ns)
        left, right = step.action
        step_end = self.gate.commanded(send_ns, left, right)
        self.steps += 1
        if controller_done and not self.stopped:
            self.stopped = CONTROLLER_DONE
        ref = step.reference_index
        values = {'step': self.steps, 'solve_ms': f'{solve_ms:.3f}',
                  **{k: render(v) for k, v in step.diagnostics.items()},
                  'on_time_s': f'{left:.4f},{right:.4f}', 'reference_index': '' if ref is None else ref,
                  'state_stamp_ns': stamp_ns, 'state_received_ns': clock_ns,
                  'predicted_s': f'{max(ahead_s, 0.0):.4f}', 'send_ns': send_ns, 'step_end_ns': step_end}
        if step.warning:
            return Decision(REPORT, self._throttled('step_warning', 10.0, wall, WARNING, step.warning),
                            (WARN, step.warning, values))
        if solve_ms * 1e-3 <= left + right:
            return Decision(REPORT, (), (OK, 'solved', values))
        return Decision(REPORT, self._throttled('overrun', 10.0, wall, WARNING, f'solve took {solve_ms:.0f} ms, longer '
                                              f'than the {(left + right) * 1e3:.0f} ms step it plans: too slow for '
                                              'the real robot'), (WARN, 'solve overran the step', values))

    def status(self, at):
        """Once a second: the stale watch (no usable odometry for stale_timeout, a running step not
        counted: WARN log, ERROR status) and the status with the counts."""
        step_end = self.gate.step_end_ns
        if at.running or (step_end is not None and at.clock_ns < step_end):
            self.usable_at = max(self.usable_at, at.wall)     # a step is running: no new state is due
        quiet_s = at.wall - self.usable_at
        logs = ()
        if self.active() and quiet_s > self.stale_timeout:
            last = 'none yet' if self.last_age_s is None else f'the last was {self.last_age_s:.3f} s old on arrival'
            text = f'no usable odometry for {quiet_s:.1f} s ({last}): not planning'
            self.stale = True
            level, logs = FAULT, self._throttled('quiet', 5.0, at.wall, WARNING, text)
        else:
            level = OK
            text = STOPPED_TEXT.get(self.stopped) or ('running' if self.active() else 'waiting for a path')
        values = {'steps': self.steps, 'stopped': self.stopped, **self.counts,
                  'last_state_age_ms': '' if self.last_age_s is None else f'{self.last_age_s * 1e3:.1f}'}
        return Decision(REPORT, logs, (level, text, values))

    def error(self, text, wall, kind=REJECT):
        """A rejected input or a failed step: counted, an ERROR log (throttled to one a second) and status."""
        self.counts['rejected'] += 1
        return Decision(kind, self._throttled('error', 1.0, wall, ERROR, text), (FAULT, text, {'steps': self.steps}))

    def _throttled(self, key, period_s, wall, severity, text):
        """((severity, text),) unless a line of this key was logged less than period_s ago."""
        last = self._logged.get(key)
        if last is not None and wall < last + period_s:
            return ()
        self._logged[key] = wall
        return ((severity, text),)


def render(value):
    """A controller's diagnostic value as /diagnostics shows it (floats to 6 significant digits)."""
    return f'{value:.6g}' if isinstance(value, float) else value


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
