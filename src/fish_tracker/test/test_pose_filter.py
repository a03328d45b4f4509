"""The constant-velocity Kalman filter: body-frame twist, yaw across +-pi, covariance, gating."""

import math

import numpy as np
import pytest

from fish_tracker.pose_filter import FilterConfig, PoseFilter

NS = 1_000_000_000


def circle(t, speed=0.03, omega=0.6, yaw0=math.pi - 1.8):
    """A robot swimming forward on a circle: yaw = yaw0 + omega t (crosses +pi at t = 3 s)."""
    radius = speed / omega
    yaw = yaw0 + omega * t
    x = 0.3 + radius * np.sin(yaw)
    y = 0.3 - radius * np.cos(yaw)
    return np.array([x, y, yaw])


def run(times, pos_noise=1e-4, yaw_noise=0.002, seed=0):
    rng = np.random.default_rng(seed)
    f = PoseFilter(FilterConfig(position_std_m=pos_noise, yaw_std_rad=yaw_noise))
    out = []
    for i, t in enumerate(times):
        truth = circle(t)
        z = truth + rng.normal(0.0, [pos_noise, pos_noise, yaw_noise])
        z[2] = math.atan2(math.sin(z[2]), math.cos(z[2]))          # measurements come wrapped
        stamp = int(round(t * NS))
        if i == 0:
            f.start(stamp, z)
        else:
            assert f.update(stamp, z)[0]
        out.append((t, truth, f.pose(), f.twist_body(), f.pose_std(), f.twist_std()))
    return f, out


def test_body_twist_of_a_turning_robot_and_yaw_through_pi():
    f, out = run(np.arange(0.0, 6.0, 1 / 30))
    late = [o for o in out if o[0] > 1.5]
    rate_err = []
    for t, truth, pose, twist, _, twist_std in late:
        assert math.hypot(*(pose[:2] - truth[:2])) < 5e-4
        assert abs(math.remainder(pose[2] - truth[2], 2 * math.pi)) < 0.02
        assert -math.pi < pose[2] <= math.pi
        # forward in the body frame; a constant-velocity model trails a steady 0.6 rad/s turn a little,
        # which shows as sway of a few mm/s at 30 mm/s (the benchmark measures the real error)
        assert abs(twist[0] - 0.03) < 0.006 and abs(twist[1]) < 0.006
        assert abs(twist[2] - 0.6) < 3 * twist_std[2]                     # no jump where yaw wraps at 3 s
        rate_err.append(twist[2] - 0.6)
    assert math.sqrt(np.mean(np.square(rate_err))) < late[-1][5][2]       # not worse than it reports
    assert min(o[1][2] for o in late) < math.pi < max(o[1][2] for o in late)


def test_irregular_frame_times_are_fine():
    rng = np.random.default_rng(1)
    times = np.cumsum(rng.uniform(0.01, 0.08, 120))
    _, out = run(times)
    t, truth, pose, twist, _, _ = out[-1]
    assert math.hypot(*(pose[:2] - truth[:2])) < 5e-4 and abs(twist[0] - 0.03) < 0.005


def test_covariance_shrinks_with_measurements_and_grows_without():
    f, out = run(np.arange(0.0, 1.0, 1 / 30))
    first, last = out[0], out[-1]
    assert np.all(last[5][:2] < 0.2 * first[5][:2])                        # velocity learnt
    assert np.all(last[4] <= first[4] * 1.01) and np.all(np.isfinite(last[5]))
    stamp = f.stamp_ns
    assert f.position_std_at(stamp + NS // 2) > 3 * f.position_std_at(stamp + NS // 30)
    np.testing.assert_allclose(f.p, f.p.T, atol=1e-18)


def test_an_outlier_is_gated_and_changes_nothing():
    f, _ = run(np.arange(0.0, 1.0, 1 / 30))
    s, p, stamp = f.s.copy(), f.p.copy(), f.stamp_ns
    accepted, d2 = f.update(stamp + NS // 30, f.pose() + (0.05, 0.0, 0.0))
    assert not accepted and d2 > FilterConfig().gate_chi2
    np.testing.assert_array_equal(f.s, s)
    np.testing.assert_array_equal(f.p, p)
    assert f.stamp_ns == stamp


def test_stamps_must_increase():
    f = PoseFilter()
    f.start(10 * NS, (0.1, 0.1, 0.0))
    with pytest.raises(ValueError, match='not after'):
        f.update(10 * NS, (0.1, 0.1, 0.0))
    with pytest.raises(RuntimeError):
        PoseFilter().update(NS, (0.0, 0.0, 0.0))
