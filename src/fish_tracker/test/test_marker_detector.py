"""The marker detector on rendered frames: found, sub-pixel accurate, and refusing what is not the marker."""

import math

import numpy as np
import pytest

from fish_emulation.synthetic import EffectsConfig, Event, SyntheticCamera
from fish_tracker import calibration
from fish_tracker.detector import DetectorConfig, MarkerDetector, marker_pose_in_tank
from fish_tracker.tracking import angle_error


@pytest.fixture(scope='module')
def scene():
    """Frames with every effect but occlusions, at 12 seeded poses over the tank, moving."""
    cam = SyntheticCamera(effects=EffectsConfig().without_occlusions(), seed=11)
    rng = np.random.default_rng(3)
    frames = []
    for k in range(12):
        pose = np.array([rng.uniform(0.04, 0.56), rng.uniform(0.04, 0.56), rng.uniform(-math.pi, math.pi)])
        twist = np.array([rng.uniform(0.0, 0.05), rng.uniform(-0.005, 0.005), rng.uniform(-1.0, 1.0)])
        image, info = cam.render(0.1 + k / 30.0, pose, twist)
        frames.append((image, info, pose))
    empty, _ = cam.render(0.0, None)
    cal = calibration.from_aruco(empty, cam.scene.robot_top_m, cam.intrinsics)
    return cam, frames, cal


def test_whole_frame_detection_is_sub_pixel_accurate(scene):
    cam, frames, cal = scene
    det = MarkerDetector()
    errors, pos, yaw = [], [], []
    for image, info, pose in frames:
        d = det.detect(image, expected_side_px=14.0)
        assert d is not None
        errors.append(np.linalg.norm(d.corners - info.marker_px, axis=1))
        (x, y), heading, side = marker_pose_in_tank(cal.pixels_to_tank(d.corners))
        pos.append(math.hypot(x - pose[0], y - pose[1]))
        yaw.append(angle_error(heading, pose[2]))
        assert abs(side - cam.scene.marker_size_m) < 0.001
        assert d.correlation > 0.9
    errors = np.array(errors)
    # the four corners agree with the true projection to a fraction of a pixel (a 14 px marker)
    assert np.sqrt(np.mean(errors ** 2)) < 0.5 and errors.max() < 1.0
    assert max(pos) < 0.5e-3 and math.degrees(max(np.abs(yaw))) < 1.0


def test_pattern_alignment_beats_the_decoder_corners(scene):
    _, frames, _ = scene
    refined, raw = MarkerDetector(), MarkerDetector(DetectorConfig(refine=False))
    e_ref, e_raw = [], []
    for image, info, _ in frames:
        a, b = refined.detect(image, expected_side_px=14.0), raw.detect(image, expected_side_px=14.0)
        if a is None or b is None:
            continue
        true_c = info.marker_px.mean(axis=0)
        e_ref.append(np.linalg.norm(a.corners.mean(axis=0) - true_c))
        e_raw.append(np.linalg.norm(b.corners.mean(axis=0) - true_c))
    assert len(e_ref) >= 6
    assert np.sqrt(np.mean(np.square(e_ref))) < 0.5 * np.sqrt(np.mean(np.square(e_raw)))


def test_window_search_finds_the_marker_and_a_window_elsewhere_does_not(scene):
    _, frames, _ = scene
    det = MarkerDetector()
    image, info, _ = frames[0]
    u, v = info.marker_px.mean(axis=0)
    found = det.detect(image, (u - 30, v - 30, u + 31, v + 31))
    assert found is not None and np.linalg.norm(found.corners - info.marker_px, axis=1).max() < 1.0
    far_u = 60.0 if u > 320 else 560.0
    assert det.detect(image, (far_u - 30, v - 30, far_u + 31, v + 31)) is None


def test_nothing_is_found_without_the_marker(scene):
    cam, frames, _ = scene
    empty, _ = cam.render(0.0, None)
    assert MarkerDetector().detect(empty) is None                          # corner markers have other ids
    image, _, _ = frames[1]
    assert MarkerDetector(DetectorConfig(marker_id=7)).detect(image) is None   # another robot's id


def test_a_hidden_marker_is_not_detected():
    cam = SyntheticCamera(effects=EffectsConfig().without_occlusions(), seed=2,
                          events=[Event('hand', 0.0, 1.0, direction=1.0, offset=0.0)])
    image, info = cam.render(0.5, (0.3, 0.25, 0.0))
    assert info.hand_cover > 0.98
    assert MarkerDetector().detect(image) is None


def test_marker_pose_convention():
    """Heading is the marker's top edge direction; corners in OpenCV order (top-left first)."""
    h = 0.01
    for yaw in (0.0, 1.0, -2.5, math.pi):
        c, s = math.cos(yaw), math.sin(yaw)
        body = np.array([[h, h], [h, -h], [-h, -h], [-h, h]])   # nose = +x: top-left is front-left
        tank = body @ np.array([[c, s], [-s, c]]) + (0.2, 0.3)
        (x, y), heading, side = marker_pose_in_tank(tank)
        assert math.isclose(x, 0.2, abs_tol=1e-12) and math.isclose(y, 0.3, abs_tol=1e-12)
        assert abs(angle_error(heading, yaw)) < 1e-12 and math.isclose(side, 2 * h)
