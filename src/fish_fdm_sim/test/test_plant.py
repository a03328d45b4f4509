import math
from dataclasses import replace

import numpy as np
import pytest

from fish_fdm_sim.plant import Plant, PlantParams

QUIET = replace(PlantParams().noiseless(), tank_size_m=100.0)  # noiseless, no walls in reach


def fresh(params=QUIET, seed=0):
    p = Plant(params, seed=seed)
    p.reset((50.0, 50.0, 0.0))
    return p


def test_seeded_noise_is_reproducible():
    a, b, c = Plant(seed=7), Plant(seed=7), Plant(seed=8)
    for p in (a, b, c):
        p.reset((0.3, 0.3, 0.0))
    ra, rb, rc = (p.step(0.5, 0.4) for p in (a, b, c))
    np.testing.assert_array_equal(ra.measured_pose, rb.measured_pose)
    assert not np.allclose(ra.measured_pose, rc.measured_pose)


def test_minimum_on_time_gives_no_stroke():
    p = fresh()
    r = p.step(0.9 * QUIET.dead_time_s, 0.9 * QUIET.dead_time_s)
    assert r.stroke_rad == (0.0, 0.0)
    assert np.allclose(r.pose, (50.0, 50.0, 0.0))


def test_stroke_saturates_with_on_time():
    strokes = {}
    for t in (0.2, 0.5, 0.9, 1.1):
        p = fresh()
        p.step(1.0, 1.0)  # fin ends on the right
        strokes[t] = p.step(t, 1.0).stroke_rad[0]
    assert strokes[0.2] < 0.5 * strokes[0.9]
    assert strokes[0.5] < strokes[0.9]
    assert abs(strokes[1.1] - strokes[0.9]) < 0.05 * strokes[0.9]
    assert strokes[1.1] <= 2 * QUIET.fin_limit_rad


def test_hidden_fin_state_makes_the_same_step_differ():
    """Hysteresis: the same state-visible start and action, different fin histories."""
    results = []
    for previous_right in (0.2, 0.9):
        p = fresh()
        p.step(0.6, previous_right)
        p.reset(p.state.pose(), p.state.twist(), fin=p.state.fin)  # same pose/twist, keep the fin
        p.state.u, p.state.v, p.state.r = 0.01, 0.0, 0.0            # identical visible state
        results.append(p.step(0.5, 0.5))
    assert abs(results[0].stroke_rad[0] - results[1].stroke_rad[0]) > 0.1
    assert not np.allclose(results[0].twist, results[1].twist, atol=1e-4)


def test_drag_is_anisotropic():
    still = replace(QUIET, fin_hold_angle_rad=0.0)  # coils do nothing: pure coasting
    p = Plant(still)
    p.reset((50.0, 50.0, 0.0), twist=(0.02, 0.02, 0.5))
    r = p.step(0.3, 0.3)
    u, v, w = r.twist
    assert 0 < v / 0.02 < 0.5 * (u / 0.02)   # sway decays much faster than surge
    assert abs(w) < 0.5 * 0.5                 # yaw is damped


def test_magnitudes_fit_a_small_robot():
    rng = np.random.default_rng(0)
    p = fresh()
    travel, turn = [], []
    for _ in range(200):
        p0 = p.state.pose()
        r = p.step(*rng.uniform(0.2, 0.9, 2))
        travel.append(1000 * np.hypot(*(r.pose[:2] - p0[:2])))
        turn.append(math.degrees(abs(r.pose[2] - p0[2])))
    assert 1.0 < min(travel) and np.median(travel) < 25.0 and max(travel) < 35.0
    assert 8.0 < max(turn) < 28.0


def test_turn_direction_follows_on_time_asymmetry():
    left, right = fresh(), fresh()
    for _ in range(3):
        rl = left.step(0.9, 0.3)
        rr = right.step(0.3, 0.9)
    assert rl.pose[2] > 0.1 and rr.pose[2] < -0.1  # longer left on-time: counter-clockwise


def test_invalid_on_times_are_refused():
    p = fresh()
    for bad in (-0.1, float('nan'), 2.0):
        with pytest.raises(ValueError, match='on-time'):
            p.step(bad, 0.5)


def test_walls_stop_the_body():
    p = Plant(PlantParams().noiseless())
    p.reset((0.56, 0.3, 0.0))
    touched = False
    for _ in range(10):
        touched |= p.step(0.6, 0.6).wall_contact
    assert touched
    assert p.state.x <= 0.6 - p.params.body_radius_m + 1e-12


def test_sampling_inside_a_step_observes_without_changing_the_step():
    """sample_period_s gives the state at k*T inside each step; the outcome and noise stay identical."""
    plain, sampled = Plant(seed=3), Plant(seed=3)
    for p in (plain, sampled):
        p.reset((0.3, 0.3, 0.5))
    period = 1.0 / 30.0
    times, poses = [], []
    for action in ((0.5, 0.4), (0.9, 0.2), (0.3, 0.8)):
        a = plain.step(*action)
        b = sampled.step(*action, sample_period_s=period)
        for field_name in ('pose', 'twist', 'measured_pose', 'measured_twist'):
            np.testing.assert_array_equal(getattr(a, field_name), getattr(b, field_name))
        assert a.samples is None
        t, pose, twist = b.samples
        assert pose.shape == twist.shape == (len(t), 3)
        times += list(t)
        poses += list(pose)
        # the last sample lies within one period of the step end and moves towards its end pose
        assert sampled.time_s - period < t[-1] <= sampled.time_s
        assert np.hypot(*(pose[-1, :2] - b.pose[:2])) < 0.1 * period + 1e-9  # < 0.1 m/s * T
    k = np.array(times) / period
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)          # on the camera clock
    np.testing.assert_allclose(np.diff(np.round(k)), 1.0)           # no frame lost or doubled at step edges
    assert np.round(k[0]) == 1 and times[-1] <= sampled.time_s
    assert np.ptp(np.array(poses)[:, 0]) > 0.005                    # the robot moved between samples
    with pytest.raises(ValueError, match='sample_period_s'):
        sampled.step(0.5, 0.5, sample_period_s=0.0)
