from fish_core.planning import StepGate

S = 10**9


def test_first_step_needs_fresh_odometry_later_steps_wait_for_the_step_end():
    gate = StepGate(tolerance_s=0.005, settle_s=0.04, max_start_age_s=0.1)
    assert not gate.ready(5 * S, 5 * S + int(0.3 * S))      # a start state that arrived 300 ms late
    assert gate.ready(6 * S, 6 * S + int(0.05 * S))          # the next, 50 ms old
    end = gate.commanded(6 * S, 0.4, 0.6)
    assert end == 6 * S + S + int(0.04 * S)
    assert not gate.ready(end - int(0.006 * S), end)         # before the step end (beyond the tolerance)
    assert gate.ready(end - int(0.004 * S), end)             # within the tolerance
    assert gate.ready(end, end + 5 * S)                      # later steps: the age no longer matters


def test_no_age_bound_when_zero_and_a_clock_behind_the_stamp_is_fresh():
    assert StepGate(max_start_age_s=0.0).ready(0, 100 * S)
    assert StepGate(max_start_age_s=0.1).ready(2 * S, 1 * S)   # e.g. /clock not yet received
