"""The controller shell's decisions (fish_core.planning.Planner), times passed in: no ROS, no waiting."""

import numpy as np
import pytest

from fish_core.control import Step
from fish_core.path import bezier_path
from fish_core.planning import (
    DROP,
    END,
    ERROR,
    FAULT,
    HOLD,
    IDLE,
    INFO,
    OK,
    PLAN,
    REJECT,
    REPORT,
    SHELL,
    WAIT,
    WARN,
    WARNING,
    Moment,
    Planner,
)

S = 10**9
MS = 10**6
T0 = 100.0                              # wall time the planner starts at (s)
AT_START = (0.1, 0.45, 0.0, 0.0, 0.0, 0.0)  # the probe's state, far from the path end


def planner(path=True, **values):
    p = Planner({**SHELL.defaults(), **values}, T0)
    if path:
        p.new_path(bezier_path(), T0)
    return p


def at(clock_s, wall=T0, running=False, subscribers=1):
    return Moment(int(round(clock_s * S)), wall, running, subscribers)


def step(b=0.3, d=0.4, **diagnostics):
    return Step(action=(b, d), reference_index=7, reference=(0.1, 0.2, 0.0), diagnostics=diagnostics)


def test_usable_odometry_is_planned_from_with_its_stamp_and_the_clock():
    p = planner()
    d = p.odometry(10 * S, AT_START, at(10.02))
    assert d.kind == PLAN and d.plan == (10 * S, AT_START, 10 * S + 20 * MS) and d.logs == () and d.status is None
    assert p.last_age_s == pytest.approx(0.02)


def test_odometry_ahead_of_the_clock_is_held_then_planned_from_when_the_clock_gets_there():
    p = planner()
    stamp = 10 * S + 200 * MS
    assert p.odometry(stamp, AT_START, at(10.0, wall=T0)).kind == HOLD
    assert p.held == (stamp, AT_START, T0)
    assert p.poll(at(10.1, wall=T0 + 0.5)).kind == HOLD                  # 100 ms ahead: still beyond the tolerance
    d = p.poll(at(10.16, wall=T0 + 0.9))                                 # within future_tolerance (0.05 s)
    assert d.kind == PLAN and d.plan == (stamp, AT_START, 10 * S + 160 * MS)
    assert p.held is None and p.poll(at(10.2)).kind == IDLE
    assert p.usable_at == T0                                             # usable since it was received
    assert p.counts['ahead_rejected'] == 0


def test_odometry_the_clock_does_not_reach_within_future_hold_is_rejected_and_blocks_nothing():
    p = planner(future_hold=0.5)
    assert p.odometry(3610 * S, AT_START, at(10.0, wall=T0)).kind == HOLD   # an hour ahead
    assert p.poll(at(10.0, wall=T0 + 0.5)).kind == HOLD                     # future_hold not yet passed
    d = p.poll(at(10.5, wall=T0 + 0.51))
    assert d.kind == REJECT and p.held is None
    assert d.logs == ((ERROR, 'rejected odometry: stamped 3599.500 s after the clock (future_tolerance 0.05 s) and '
                               'not reached within future_hold 0.5 s; no command from it'),)
    assert d.status == (FAULT, d.logs[0][1], {'steps': 0})
    assert p.counts['ahead_rejected'] == 1 and p.counts['rejected'] == 1
    assert p.odometry(11 * S, AT_START, at(11.0)).kind == PLAN


def test_the_newest_ahead_odometry_is_held_and_usable_odometry_at_or_after_it_supersedes_it():
    p = planner()
    p.odometry(10 * S + 300 * MS, AT_START, at(10.0))
    p.odometry(10 * S + 200 * MS, AT_START, at(10.0))                    # older: the newer stays held
    assert p.held[0] == 10 * S + 300 * MS
    p.odometry(10 * S + 400 * MS, AT_START, at(10.0))
    assert p.held[0] == 10 * S + 400 * MS
    assert p.odometry(10 * S + 400 * MS, AT_START, at(10.4)).kind == PLAN
    assert p.held is None


@pytest.mark.parametrize('age_s, severity, hint', [(2.0, INFO, False), (6.0, WARNING, True)])
def test_stale_odometry_is_dropped_counted_and_logged_throttled(age_s, severity, hint):
    p = planner(max_state_age=0.5)
    d = p.odometry(10 * S, AT_START, at(10 + age_s, wall=T0 + 1))
    assert d.kind == DROP and d.status is None
    (got, text), = d.logs
    assert got == severity and text.startswith(f'odometry {age_s:.3f} s old on arrival (max_state_age 0.5 s): '
                                               'not planned from')
    assert ('use_sim_time' in text) == hint
    assert p.odometry(10 * S, AT_START, at(10 + age_s, wall=T0 + 5.9)).logs == ()  # within 5 s: not logged again
    assert p.odometry(10 * S, AT_START, at(10 + age_s, wall=T0 + 6.0)).logs != ()
    assert p.counts['stale_dropped'] == 3 and p.last_age_s == pytest.approx(age_s)
    assert p.usable_at == T0                                             # stale odometry is not usable


def test_odometry_before_the_step_end_or_during_a_step_waits():
    p = planner(settle_time=0.04)
    p.commanded(step(0.3, 0.4), (10 * S, AT_START, 10 * S), 10 * S, 3.0, 0.0, T0)
    end = 10 * S + 740 * MS
    assert p.gate.step_end_ns == end
    assert p.odometry(end - 6 * MS, AT_START, at(10.74)).kind == WAIT   # before the step end (tolerance 5 ms)
    assert p.odometry(end, AT_START, at(10.74, running=True)).kind == WAIT   # the last step still computing
    d = p.odometry(end - 4 * MS, AT_START, at(10.75, wall=T0 + 0.8))
    assert d.kind == PLAN and p.usable_at == T0 + 0.8


def test_the_path_end_stops_commanding_until_a_new_path():
    p = planner(goal_tolerance=0.025)
    end = tuple(bezier_path()[-1, :2]) + (0.0, 0.0, 0.0, 0.0)
    p.commanded(step(), (1 * S, AT_START, 1 * S), 1 * S, 3.0, 0.0, T0)
    d = p.odometry(5 * S, end, at(5.0))
    assert d.kind == END and p.done
    assert d.logs == ((INFO, 'path end reached after 1 steps; no further commands'),)
    assert d.status == (OK, 'path end reached', {'steps': 1, 'stopped': 'path_end'})
    assert p.odometry(6 * S, AT_START, at(6.0)).kind == IDLE
    status = p.status(at(6.0, wall=T0 + 100)).status        # no stale watch at the end
    assert status[:2] == (OK, 'path end reached') and status[2]['stopped'] == 'path_end'
    p.new_path(bezier_path(), T0 + 100)
    assert p.odometry(7 * S, AT_START, at(7.0, wall=T0 + 100)).kind == PLAN
    assert p.status(at(7.0, wall=T0 + 100)).status[2]['stopped'] == ''


def test_the_step_budget_stops_commanding_once_its_last_step_ended():
    """max_steps: the last commanded step runs to its end; the odometry that ends it is not planned from."""
    p = planner(max_steps=2)
    for k in range(2):
        assert p.odometry((1 + k) * S, AT_START, at(1.0 + k)).kind == PLAN
        p.commanded(step(0.3, 0.4), ((1 + k) * S, AT_START, (1 + k) * S), (1 + k) * S, 3.0, 0.0, T0)
    assert p.odometry(2 * S + 500 * MS, AT_START, at(2.5)).kind == WAIT           # the second step is running
    d = p.odometry(2 * S + 700 * MS, AT_START, at(2.7))
    assert d.kind == END and p.done
    assert d.logs == ((INFO, 'step budget spent after 2 steps; no further commands'),)
    assert d.status == (OK, 'step budget spent', {'steps': 2, 'stopped': 'step_budget'})
    assert p.status(at(3.0)).status[:2] == (OK, 'step budget spent')
    p.new_path(bezier_path(), T0)                          # a new path does not refill the budget
    assert p.odometry(4 * S, AT_START, at(4.0)).kind == END
    assert planner(max_steps=0).steps == 0 and SHELL.defaults()['max_steps'] == 0     # 0: no limit


def test_goal_tolerance_zero_or_absent_never_stops():
    end = tuple(bezier_path()[-1, :2]) + (0.0, 0.0, 0.0, 0.0)
    assert planner(goal_tolerance=0.0).odometry(5 * S, end, at(5.0)).kind == PLAN
    values = {k: v for k, v in SHELL.defaults().items() if k != 'goal_tolerance'}   # excitation_node's shell
    p = Planner(values, T0, follows_path=False)
    assert p.active() and p.odometry(5 * S, end, at(5.0)).kind == PLAN


def test_without_a_path_nothing_is_planned():
    p = planner(path=False)
    assert not p.active() and p.odometry(5 * S, AT_START, at(5.0)).kind == IDLE
    assert p.status(at(5.0, wall=T0 + 100)).status == (OK, 'waiting for a path', {
        'steps': 0, 'stopped': '', 'odometry': 0, 'stale_dropped': 0, 'ahead_rejected': 0, 'rejected': 0,
        'last_state_age_ms': ''})


def test_a_step_waits_for_the_command_subscribers_with_a_throttled_warning():
    p = planner(min_command_subscribers=2)
    d = p.odometry(5 * S, AT_START, at(5.0, subscribers=1))
    assert d.kind == WAIT and d.logs == ((WARNING, 'waiting for 2 subscriber(s) on fish/coil_cmd; holding'),)
    assert p.odometry(6 * S, AT_START, at(6.0, wall=T0 + 4.0, subscribers=1)).logs == ()
    assert p.odometry(7 * S, AT_START, at(7.0, wall=T0 + 4.5, subscribers=2)).kind == PLAN


def test_the_stale_watch_reports_no_usable_odometry_and_recovers():
    p = planner(stale_timeout=2.0)
    assert p.status(at(1.0, wall=T0 + 2.0)).status[:2] == (OK, 'running')
    d = p.status(at(1.0, wall=T0 + 2.5))
    text = 'no usable odometry for 2.5 s (none yet): not planning'
    assert d.logs == ((WARNING, text),) and d.status[:2] == (FAULT, text) and p.stale
    assert p.status(at(1.0, wall=T0 + 3.5)).logs == ()                  # the WARN throttled, the status not
    assert p.status(at(1.0, wall=T0 + 3.5)).status[0] == FAULT
    assert p.odometry(1 * S, AT_START, at(1.6, wall=T0 + 4.0)).kind == DROP   # stale: not usable
    d = p.status(at(1.6, wall=T0 + 4.0))
    assert d.status[1] == 'no usable odometry for 4.0 s (the last was 0.600 s old on arrival): not planning'
    d = p.odometry(2 * S, AT_START, at(2.0, wall=T0 + 4.1))
    assert d.kind == PLAN and d.logs == ((INFO, 'usable odometry again: planning resumes'),)
    assert not p.stale and p.status(at(2.0, wall=T0 + 4.2)).status[:2] == (OK, 'running')


def test_a_running_step_does_not_count_as_no_usable_odometry():
    p = planner(stale_timeout=2.0)
    assert p.status(at(1.0, wall=T0 + 10.0, running=True)).status[0] == OK       # a long solve
    p.commanded(step(0.9, 0.9), (1 * S, AT_START, 1 * S), 1 * S, 3.0, 0.0, T0 + 10.0)
    assert p.status(at(2.7, wall=T0 + 20.0)).status[0] == OK                      # the clock before the step end
    assert p.status(at(2.8, wall=T0 + 22.1)).status[0] == FAULT                   # 2.1 s after it


def test_the_status_values_count_what_came_in():
    p = planner(max_state_age=0.5, future_hold=0.1)
    for _ in range(3):
        p.received()
    p.odometry(1 * S, AT_START, at(2.0))                                 # stale
    p.odometry(9 * S, AT_START, at(2.0))                                 # ahead, then rejected
    p.poll(at(2.0, wall=T0 + 0.2))
    p.error('rejected path: empty', T0)
    p.odometry(2 * S, AT_START, at(2.0123))
    p.commanded(step(), (2 * S, AT_START, 2 * S), 2 * S, 3.0, 0.0, T0)
    assert p.status(at(2.1, wall=T0 + 0.3)).status == (OK, 'running', {
        'steps': 1, 'stopped': '', 'odometry': 3, 'stale_dropped': 1, 'ahead_rejected': 1, 'rejected': 2,
        'last_state_age_ms': '12.3'})


def test_a_command_moves_the_step_end_and_reports_the_step():
    p = planner(settle_time=0.04)
    plan = (10 * S, AT_START, 10 * S + 30 * MS)
    d = p.commanded(step(0.3, 0.4, mode='fast', cost=1.23456789, iterations=5), plan, 10 * S - 2 * MS, 12.5, 0.07,
                    T0)
    assert d.kind == REPORT and d.logs == ()
    assert d.status == (OK, 'solved', {
        'step': 1, 'solve_ms': '12.500', 'mode': 'fast', 'cost': '1.23457', 'iterations': 5,
        'on_time_s': '0.3000,0.4000', 'reference_index': 7, 'state_stamp_ns': 10 * S,
        'state_received_ns': 10 * S + 30 * MS, 'predicted_s': '0.0700',
        'send_ns': 10 * S,                                               # not before the odometry's stamp
        'step_end_ns': 10 * S + 740 * MS})
    assert p.steps == 1 and p.gate.step_end_ns == 10 * S + 740 * MS and not p.done
    p.commanded(Step(action=(0.2, 0.2)), plan, 11 * S, 1.0, -0.01, T0, controller_done=True)
    assert p.done and p.steps == 2


def test_a_solve_longer_than_its_step_is_a_throttled_warning():
    p = planner()
    plan = (10 * S, AT_START, 10 * S)
    d = p.commanded(step(0.2, 0.25), plan, 10 * S, 460.0, 0.0, T0)
    assert d.kind == REPORT and d.plan is None          # a report, not a new step to submit
    assert d.status[:2] == (WARN, 'solve overran the step')
    assert d.logs == ((WARNING, 'solve took 460 ms, longer than the 450 ms step it plans: too slow for the real '
                                'robot'),)
    assert p.commanded(step(0.2, 0.25), plan, 11 * S, 460.0, 0.0, T0 + 9.9).logs == ()
    assert p.commanded(step(0.2, 0.25), plan, 12 * S, 460.0, 0.0, T0 + 10.0).logs != ()
    assert p.commanded(step(0.2, 0.25), plan, 13 * S, 440.0, 0.0, T0 + 30).status[:2] == (OK, 'solved')


def test_a_step_the_controller_warns_about_is_a_throttled_warning_with_its_values():
    p = planner()
    plan = (10 * S, AT_START, 10 * S)
    warned = Step(action=(0.3, 0.4), diagnostics={'model_error_ratio': 4.5}, warning='model no longer fits')
    d = p.commanded(warned, plan, 10 * S, 3.0, 0.0, T0)
    assert d.status[0] == WARN and d.status[1] == 'model no longer fits'
    assert d.status[2]['model_error_ratio'] == '4.5' and d.logs == ((WARNING, 'model no longer fits'),)
    assert p.commanded(warned, plan, 11 * S, 3.0, 0.0, T0 + 1.0).logs == ()         # throttled, status still WARN
    assert p.commanded(step(), plan, 12 * S, 3.0, 0.0, T0 + 2.0).status[:2] == (OK, 'solved')


def test_the_planning_state_is_predicted_to_the_effect_time_unless_switched_off():
    moving = (0.1, 0.4, 0.0, 0.02, 0.0, 0.0)
    state, ahead_s = planner(settle_time=0.04).planning_state(10 * S, moving, 10 * S + 60 * MS)
    assert ahead_s == pytest.approx(0.1) and np.allclose(state, (0.102, 0.4, 0.0, 0.02, 0.0, 0.0))
    state, ahead_s = planner(settle_time=0.04, predict_state=False).planning_state(10 * S, moving, 10 * S + 60 * MS)
    assert ahead_s == 0.0 and state == moving


def test_errors_are_counted_and_reported_each_time_but_logged_once_a_second():
    p = planner()
    d = p.error('rejected path: empty', T0)
    assert d.kind == REJECT and d.logs == ((ERROR, 'rejected path: empty'),)
    assert d.status == (FAULT, 'rejected path: empty', {'steps': 0})
    d = p.error('rejected odometry: NaN', T0 + 0.5)
    assert d.logs == () and d.status[1] == 'rejected odometry: NaN'
    assert p.error('rejected odometry: NaN', T0 + 1.0).logs != ()
    assert p.counts['rejected'] == 3
