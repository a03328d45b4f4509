"""The episode measure on hand-built commands and odometry with known answers."""

import math

import numpy as np
import pytest

from fish_core.closed_loop import Episode
from fish_core.episode import Command, bracket, ends_step, measure, score, step_end_ns

S = 10**9
MS = 10**6
PATH = np.array([[0.1, 0.3, 0.0], [0.3, 0.3, 0.0], [0.5, 0.3, 0.0]])   # straight along +x at y = 0.3 m


def state(x, y):
    return np.array([x, y, 0.0, 0.0, 0.0, 0.0])


def odometry(samples):
    """[(t in s, x, y)] -> (stamps ns, states)."""
    return (np.array([int(round(t * S)) for t, *_ in samples], dtype=np.int64),
            np.array([state(x, y) for _, x, y in samples]).reshape(-1, 6))


def test_the_step_end_is_send_time_plus_settle_plus_the_on_times():
    assert step_end_ns(2 * S, 0.2, 0.3) == 2 * S + 500 * MS
    assert step_end_ns(2 * S, 0.2, 0.3, settle_time=0.04) == 2 * S + 540 * MS
    end = 3 * S
    assert ends_step(end - 5 * MS, end, tolerance=0.005) and not ends_step(end - 5 * MS - 1, end, tolerance=0.005)


def test_each_step_ends_at_the_first_odometry_at_or_after_its_end():
    # commands at 0 and 1 s, each 0.5 s long; odometry every 0.25 s
    ns, states = odometry([(0.25 * k, 0.1 + 0.01 * k, 0.3) for k in range(9)])
    r = measure([Command(0, 0.2, 0.3), Command(1 * S, 0.25, 0.25)], ns, states, PATH)
    assert r.steps == 2
    assert list(r.end_stamps_ns) == [500 * MS, 1500 * MS]
    np.testing.assert_allclose(r.positions[:, 0], [0.12, 0.16])
    assert r.start_ns == 0 and r.start_state[0] == pytest.approx(0.1)
    assert r.duration_s == pytest.approx(1.5)


def test_a_late_end_odometry_is_the_step_end():
    # the tracker lost the robot around the step end (0.5 s): the next frame, at 0.8 s, ends the step
    ns, states = odometry([(0.0, 0.1, 0.3), (0.2, 0.11, 0.3), (0.8, 0.15, 0.3), (0.9, 0.16, 0.3)])
    r = measure([Command(0, 0.2, 0.3)], ns, states, PATH)
    assert r.steps == 1 and r.end_stamps_ns[0] == 800 * MS and r.positions[0, 0] == pytest.approx(0.15)


def test_odometry_within_the_tolerance_before_the_end_counts_and_settle_time_moves_the_end():
    ns, states = odometry([(0.0, 0.1, 0.3), (0.496, 0.12, 0.3), (0.536, 0.13, 0.3), (0.6, 0.14, 0.3)])
    c = [Command(0, 0.2, 0.3)]
    assert measure(c, ns, states, PATH, tolerance=0.005).end_stamps_ns[0] == 496 * MS      # 4 ms early: counts
    assert measure(c, ns, states, PATH, tolerance=0.003).end_stamps_ns[0] == 536 * MS      # beyond: the next
    assert measure(c, ns, states, PATH, settle_time=0.04).end_stamps_ns[0] == 536 * MS


def test_a_step_without_end_odometry_is_not_counted_nor_any_after_it():
    ns, states = odometry([(0.25 * k, 0.1 + 0.01 * k, 0.3) for k in range(6)])          # up to 1.25 s
    commands = [Command(0, 0.2, 0.3), Command(600 * MS, 0.4, 0.4), Command(2 * S, 0.2, 0.2)]
    r = measure(commands, ns, states, PATH)
    assert r.steps == 1 and len(r.commands) == 3
    assert r.summary()['steps'] == 1


def test_no_step_ended_gives_nan_and_not_reached():
    ns, states = odometry([(0.0, 0.5, 0.3)])
    r = measure([Command(0, 0.2, 0.3)], ns, states, PATH)
    assert r.steps == 0 and math.isnan(r.rmse_mm) and math.isnan(r.max_error_mm) and not r.reached_end
    assert r.start_ns == 0 and r.duration_s == 0.0
    r = measure([Command(-S, 0.2, 0.3)], ns, states, PATH)                                 # before any odometry
    assert r.start_state is None


def test_rmse_and_max_of_known_offsets():
    # 3 mm and 4 mm off the path: RMSE sqrt((9 + 16) / 2), max 4
    ns, states = odometry([(0.0, 0.2, 0.3), (0.5, 0.25, 0.303), (1.0, 0.3, 0.296)])
    r = measure([Command(0, 0.2, 0.3), Command(500 * MS, 0.2, 0.3)], ns, states, PATH)
    np.testing.assert_allclose(r.errors_mm, [3.0, 4.0], atol=1e-9)
    assert r.rmse_mm == pytest.approx(math.sqrt(12.5)) and r.max_error_mm == pytest.approx(4.0)
    # a constant offset: the RMSE is the offset
    ns, states = odometry([(0.5 * k, 0.15 + 0.05 * k, 0.31) for k in range(5)])
    r = measure([Command(500 * MS * k, 0.25, 0.25) for k in range(4)], ns, states, PATH)
    assert r.steps == 4 and r.rmse_mm == pytest.approx(10.0) and r.max_error_mm == pytest.approx(10.0)


@pytest.mark.parametrize('y_end, reached', [(0.425, True), (0.4250001, False)])
def test_reached_end_is_within_the_goal_tolerance_inclusive(y_end, reached):
    path = np.array([[0.5, 0.0, 0.0], [0.5, 0.25, 0.0], [0.5, 0.3, 0.0]])
    ns, states = odometry([(0.0, 0.5, 0.2), (0.5, 0.5, y_end)])
    # 0.425 - 0.3 = 0.125 exactly in binary
    r = measure([Command(0, 0.2, 0.3)], ns, states, path, goal_tolerance=0.125)
    assert r.reached_end is reached


def test_unsorted_odometry_is_refused():
    with pytest.raises(ValueError, match='sorted'):
        measure([Command(0, 0.2, 0.3)], [0, 2 * S, 1 * S], np.zeros((3, 6)), PATH)


def test_bracket_takes_the_last_of_equal_start_stamps_and_the_first_of_equal_end_stamps():
    ns = np.array([0, 0, 500 * MS, 500 * MS], dtype=np.int64)
    assert bracket(Command(0, 0.2, 0.3), ns) == (1, 2, 500 * MS)


def test_closed_loop_summary_is_the_measure_of_the_same_steps():
    """closed_loop has no clock: each state after a step is its step end. Timed, the measure agrees."""
    rng = np.random.default_rng(3)
    states = [state(0.1 + 0.02 * k, 0.3 + rng.normal(0, 0.004)) for k in range(12)]
    actions = [tuple(rng.uniform(0.2, 0.9, 2)) for _ in range(11)]
    ep = Episode(states=states, actions=actions, reached_end=False)
    sent = np.concatenate([[0], np.cumsum([step_end_ns(0, b, d) for b, d in actions])])
    commands = [Command(int(t), b, d) for t, (b, d) in zip(sent, actions)]
    r = measure(commands, sent, np.array(states), PATH)
    assert r.steps == 11
    assert ep.summary(PATH) == pytest.approx({'rmse_mm': r.rmse_mm, 'max_error_mm': r.max_error_mm, 'steps': 11,
                                              'reached_end': False})
    assert score(PATH, np.array(states[1:]))[1] == r.rmse_mm


def test_closed_loop_sim_time_is_the_sum_of_the_robots_step_durations():
    """run_episode keeps each step's duration as the robot ran it (link delay included), not b + d."""
    from types import SimpleNamespace

    from fish_core.closed_loop import run_episode
    from fish_core.control import Step

    class Robot:
        def reset(self, pose, twist):
            self.x = pose[0]
            return np.array(pose), np.zeros(3)

        def step(self, b, d):
            self.x += 0.05
            return SimpleNamespace(pose=np.array([self.x, 0.3, 0.0]), twist=np.zeros(3), duration_s=b + d + 0.02)

    class Controller:
        def reset(self):
            pass

        def step(self, state, path):
            return Step(action=(0.3, 0.4))

    ep = run_episode(Controller(), Robot(), PATH, (0.1, 0.3, 0.0), max_steps=10)
    assert ep.reached_end and len(ep.actions) == len(ep.durations) == 8      # 0.1 m + 8 x 0.05 m = 0.5 m
    assert ep.durations == pytest.approx([0.72] * 8) and ep.sim_s == pytest.approx(8 * 0.72)
    assert Episode().sim_s == 0.0
