"""The tracker core on a rendered run: accurate while seen, silent while hidden, back by itself."""

import math

import numpy as np
import pytest

from fish_emulation.synthetic import EffectsConfig, Event, SyntheticCamera, plant_trajectory
from fish_tracker import calibration
from fish_tracker.tracking import LOST, TRACKING, Tracker, TrackerConfig, angle_error

FPS = 30.0


@pytest.fixture(scope='module')
def run():
    """2.7 s of the plant, every effect, and a hand over the robot from 0.8 s for 1 s."""
    cam = SyntheticCamera(effects=EffectsConfig(), seed=21, events=[Event('hand', 0.8, 1.0, 2.0, 0.0)])
    empty, _ = cam.render(0.0, None)
    cal = calibration.from_aruco(empty, cam.scene.robot_top_m, cam.intrinsics)
    t, pose, twist = plant_trajectory(2.7, FPS, seed=21)
    tracker = Tracker(cal, TrackerConfig())
    rows = []
    for k in range(len(t)):
        image, info = cam.render(t[k], pose[k], twist[k])
        rows.append((tracker.process(image, int(round(t[k] * 1e9))), info, pose[k], twist[k]))
    return tracker, rows


def test_accurate_while_the_marker_is_seen(run):
    _, rows = run
    seen = [(r, p, v) for r, info, p, v in rows if info.hand_cover_max < 0.02]
    assert all(r.publish for r, _, _ in seen)
    pos = [math.hypot(*(r.pose[:2] - p[:2])) for r, p, _ in seen]
    yaw = [angle_error(r.pose[2], p[2]) for r, p, _ in seen]
    assert max(pos) < 0.5e-3 and math.degrees(max(map(abs, yaw))) < 1.0
    first = seen[0][0]
    assert first.event == 'acquired' and np.all(first.pose_std > 0) and np.all(first.twist_std > 0)
    settled = [(r, v) for r, v in ((r, v) for r, _, v in seen) if 10 <= r.stamp_ns * FPS * 1e-9 < 23]
    assert max(math.hypot(*(r.twist[:2] - v[:2])) for r, v in settled) < 0.005   # body velocity, m/s


def test_nothing_published_while_hidden_then_lost_and_reacquired(run):
    _, rows = run
    hidden = [k for k, (_, info, _, _) in enumerate(rows) if info.hand_cover > 0.98]
    assert len(hidden) >= 10
    assert not any(rows[k][0].publish for k in hidden)
    events = [(k, r.event) for k, (r, _, _, _) in enumerate(rows) if r.event]
    assert [e for _, e in events] == ['acquired', 'lost', 'reacquired']
    lost_at = events[1][0]
    assert rows[lost_at][0].status == LOST and lost_at - hidden[0] <= 0.3 * FPS + 3   # lost_after_s = 0.3
    back = next(k for k in range(hidden[-1], len(rows)) if rows[k][1].hand_cover_max < 0.02)
    first = next(k for k in range(hidden[0], len(rows)) if rows[k][0].publish)
    assert first - back <= 3 and rows[first][0].event == 'reacquired'
    assert rows[-1][0].status == TRACKING


def test_frames_must_come_in_capture_order(run):
    tracker, rows = run
    last = rows[-1][0].stamp_ns
    with pytest.raises(ValueError, match='not after'):
        tracker.process(np.zeros((480, 640, 3), np.uint8), last)
