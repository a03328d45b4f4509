import math

import numpy as np
import pytest

from fish_core.planning import AHEAD, EARLY, READY, STALE, StepGate, predict_state

S = 10**9
MS = 10**6


def test_the_first_step_takes_any_usable_odometry_later_steps_wait_for_the_step_end():
    gate = StepGate(tolerance_s=0.005, settle_s=0.04, max_state_age_s=0.5)
    assert gate.classify(5 * S, 5 * S + 300 * MS) == READY        # 300 ms late: still a start (predicted)
    end = gate.commanded(6 * S, 0.4, 0.6)
    assert end == 6 * S + S + 40 * MS
    assert gate.classify(end - 6 * MS, end) == EARLY               # before the step end (beyond the tolerance)
    assert gate.classify(end - 4 * MS, end) == READY               # within the tolerance
    assert gate.classify(end + 10 * MS, end + 400 * MS) == READY
    assert gate.effect_ns(end) == end + 40 * MS


@pytest.mark.parametrize('age_ms, kind', [(499, READY), (501, STALE), (5000, STALE)])
def test_odometry_older_than_max_state_age_is_stale(age_ms, kind):
    gate = StepGate(max_state_age_s=0.5)
    assert gate.classify(10 * S, 10 * S + age_ms * MS) == kind
    gate.commanded(9 * S, 0.2, 0.2)                                  # and during a run the same
    assert gate.classify(10 * S, 10 * S + age_ms * MS) == kind


def test_no_age_bound_when_zero():
    assert StepGate(max_state_age_s=0.0).classify(0, 100 * S) == READY


@pytest.mark.parametrize('ahead_ms, kind', [(49, READY), (51, AHEAD), (3600 * 1000, AHEAD)])
def test_odometry_stamped_after_the_clock_beyond_the_tolerance_is_ahead(ahead_ms, kind):
    gate = StepGate(future_tolerance_s=0.05)
    assert gate.classify(10 * S + ahead_ms * MS, 10 * S) == kind


def test_odometry_ahead_of_the_clock_never_moves_the_step_end():
    """Only a command moves the step end, and it is computed from the send time, not the stamp."""
    gate = StepGate(max_state_age_s=0.5, future_tolerance_s=0.05)
    assert gate.classify(10**6 * S, 10 * S) == AHEAD
    assert gate.step_end_ns is None
    assert gate.classify(10 * S, 10 * S) == READY


def test_a_state_at_rest_is_not_moved_by_the_prediction():
    state = (0.1, 0.45, 0.3, 0.0, 0.0, 0.0)
    assert predict_state(state, 0.2) == pytest.approx(state)
    assert predict_state((0.1, 0.45, 0.3, 0.02, 0.0, 0.5), 0.0) == pytest.approx((0.1, 0.45, 0.3, 0.02, 0.0, 0.5))
    assert predict_state((0.1, 0.45, 0.3, 0.02, 0.0, 0.5), -1.0) == pytest.approx((0.1, 0.45, 0.3, 0.02, 0.0, 0.5))


def test_a_straight_constant_velocity_prediction():
    # heading 90 deg, world velocity along +y of 0.02 m/s: 0.1 s later 2 mm further in y
    out = predict_state((0.1, 0.4, math.pi / 2, 0.0, 0.02, 0.0), 0.1)
    assert out == pytest.approx((0.1, 0.402, math.pi / 2, 0.0, 0.02, 0.0), abs=1e-12)


@pytest.mark.parametrize('omega', [0.8, -1.3, 1e-12])
def test_the_prediction_equals_fine_integration_of_the_constant_body_twist(omega):
    u, v, theta, dt = 0.03, -0.004, 0.7, 0.3
    c, s = math.cos(theta), math.sin(theta)
    state = (0.2, 0.3, theta, c * u - s * v, s * u + c * v, omega)
    out = predict_state(state, dt)
    # reference: many small steps of the body twist turned with the heading
    n = 20000
    x, y, th = 0.2, 0.3, theta
    h = dt / n
    for _ in range(n):
        mid = th + omega * h / 2
        x += (math.cos(mid) * u - math.sin(mid) * v) * h
        y += (math.sin(mid) * u + math.cos(mid) * v) * h
        th += omega * h
    assert out[:3] == pytest.approx((x, y, th), abs=1e-9)
    # the body twist is unchanged: the world velocity turned with the heading
    c1, s1 = math.cos(th), math.sin(th)
    assert np.allclose(out[3:], (c1 * u - s1 * v, s1 * u + c1 * v, omega))
