"""The synthetic overhead camera: geometry true to its camera model, seeded, occlusions reported."""

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from fish_emulation.synthetic import (
    EffectsConfig,
    Event,
    SceneConfig,
    SyntheticCamera,
    plant_trajectory,
    read_truth,
    truth_row,
    write_truth,
)


@pytest.fixture(scope='module')
def camera():
    return SyntheticCamera(seed=4)


def test_camera_model_round_trip(camera):
    """Pixels back-projected onto a plane land where the tank points were projected from."""
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0.0, 0.6, (50, 2)), np.full(50, 0.105)])
    px = camera.camera.project(pts)
    back = camera.camera.on_plane(camera.intrinsics.normalized(px), 0.105)
    np.testing.assert_allclose(back, pts[:, :2], atol=1e-9)
    assert camera.scene.tilt_deg > 1.0 and np.any(camera.intrinsics.dist_coeffs)  # not an ideal camera


def test_rendered_checkerboard_corners_sit_on_their_projections(camera):
    """An independent detector (OpenCV's checkerboard) finds the rendered corners where the model
    projects them: area sampling, distortion and blur do not shift the geometry."""
    rot = cv2.Rodrigues(np.array([0.25, -0.15, 0.4]))[0]
    origin = camera.camera.centre + np.array([-0.12, -0.08, -0.5])
    image, corners = camera.render_checkerboard(1.0, rot, origin)
    ok, found = cv2.findChessboardCornersSB(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), (9, 6),
                                            flags=cv2.CALIB_CB_ACCURACY)
    assert ok
    truth = camera.camera.project(corners)
    found = found.reshape(-1, 2)
    nearest = np.min(np.linalg.norm(found[:, None, :] - truth[None, :, :], axis=2), axis=1)
    assert np.sqrt(np.mean(nearest ** 2)) < 0.1 and nearest.max() < 0.3


def test_frames_are_seeded_and_depend_on_time_pose_and_seed(camera):
    pose, twist = (0.3, 0.3, 0.4), (0.02, 0.0, 0.3)
    a, _ = camera.render(2.0, pose, twist)
    b, _ = camera.render(2.0, pose, twist)
    np.testing.assert_array_equal(a, b)
    c, _ = SyntheticCamera(seed=5).render(2.0, pose, twist)
    assert np.abs(a.astype(int) - c).mean() > 1.0                     # other noise (and lighting)
    d, _ = camera.render(2.0, (0.32, 0.3, 0.4), twist)
    assert np.abs(a.astype(int) - d)[150:350, 200:450].max() > 100    # the robot moved


def test_the_robot_is_drawn_where_its_marker_projects():
    clean = SyntheticCamera(effects=EffectsConfig().clean())
    empty, _ = clean.render(0.0, None)
    image, info = clean.render(0.0, (0.2, 0.4, 1.0))
    changed = np.abs(image.astype(int) - empty).max(axis=2) > 30
    v, u = np.nonzero(changed)
    centre = info.marker_px.mean(axis=0)
    assert abs(np.median(u) - centre[0]) < 6 and abs(np.median(v) - centre[1]) < 6
    side = np.mean(np.linalg.norm(info.marker_px - np.roll(info.marker_px, 1, axis=0), axis=1))
    assert 12.0 < side < 16.0             # a 20 mm marker is about 14 px at 640 x 480 over the tank


@pytest.mark.parametrize('effects', [EffectsConfig().without_occlusions(), EffectsConfig().clean()],
                         ids=['noisy', 'clean'])
def test_the_fast_frame_is_the_full_frame_exposure(effects):
    """Without a hand or shadow only the robot's neighbourhood is exposed anew over the precomputed
    empty scene; the frame is the one the whole-frame exposure gives, noise included, up to rounding
    (a few values off by 1 DN). Poses in the middle, at the frame's left and top border, none."""
    cam = SyntheticCamera(effects=effects, seed=3)
    twist = (0.03, 0.01, 0.5)
    for t, pose in ((0.4, (0.3, 0.3, 0.4)), (7.3, (0.05, 0.55, 2.0)), (23.1, (-0.16, 0.3, 1.0)),
                    (11.0, (0.76, 0.61, -1.0)), (2.0, None)):
        fast, info = cam.render(t, pose, twist)
        full, full_info = cam.render(t, pose, twist, full_frame=True)
        diff = np.abs(fast.astype(int) - full)
        assert diff.max() <= 1 and np.count_nonzero(diff) < 50, (t, pose)
        np.testing.assert_array_equal(info.marker_px, full_info.marker_px)
        if pose is not None:
            u0, v0 = np.floor(info.marker_px.min(axis=0)).astype(int) - 8
            u1, v1 = np.ceil(info.marker_px.max(axis=0)).astype(int) + 8
            roi = (slice(max(v0, 0), v1), slice(max(u0, 0), u1))
            assert np.count_nonzero(diff[roi]) <= 2, (t, pose)


def test_sensor_noise_has_the_modelled_spread_and_is_new_in_every_frame():
    """Read noise 2 DN and shot noise 0.08 DN per DN around the noise-free frame, independent from
    pixel to pixel and from one frame to the next."""
    effects = EffectsConfig().without_occlusions()
    noisy = SyntheticCamera(effects=effects, seed=9)
    ideal = SyntheticCamera(effects=replace(effects, read_noise_dn=0.0, shot_noise_dn=0.0), seed=9)
    region = (slice(200, 300), slice(250, 400))          # the tank floor, about 130 DN
    res, level = [], []
    for k in range(12):
        image, _ = noisy.render(k / 30.0, None)
        clean, _ = ideal.render(k / 30.0, None)
        res.append(image[region].astype(float) - clean[region])
        level.append(clean[region].astype(float))
    res, level = np.array(res), np.array(level)
    expected = math.sqrt(2.0 ** 2 + 0.08 * level.mean() + 2 / 12.0)     # + both frames' rounding
    assert abs(res.mean()) < 0.05 and abs(res.std() / expected - 1.0) < 0.05
    assert abs(np.corrcoef(res[:, :, :-1].ravel(), res[:, :, 1:].ravel())[0, 1]) < 0.02        # neighbours
    assert max(abs(np.corrcoef(res[k].ravel(), res[k + 1].ravel())[0, 1]) for k in range(11)) < 0.03  # frames


def test_a_hand_hides_the_marker_and_is_reported():
    ev = Event('hand', 1.0, 1.0, direction=0.3, offset=0.0)
    cam = SyntheticCamera(effects=EffectsConfig().without_occlusions(), seed=1, events=[ev])
    pose = (0.3, 0.3, 0.0)
    _, before = cam.render(0.9, pose)
    _, middle = cam.render(1.5, pose)
    _, after = cam.render(2.1, pose)
    assert before.hand_cover_max == 0.0 and after.hand_cover_max == 0.0
    assert middle.hand_cover > 0.98
    assert cam.events_at(1.5) == [ev] and cam.events_at(2.1) == []


def test_lighting_changes_over_time(camera):
    gains = [camera.light_gain(t) for t in np.arange(0.0, 30.0, 0.05)]
    assert camera.render(3.0, None)[1].light_gain == camera.light_gain(3.0)
    assert max(gains) - min(gains) > 0.15 and min(gains) > 0.3


def test_plant_trajectory_on_the_camera_clock():
    t, pose, twist = plant_trajectory(3.0, 30.0, seed=2)
    assert len(t) == 91 and t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), 1.0 / 30.0, atol=1e-9)
    step = np.hypot(*np.diff(pose[:, :2], axis=0).T)
    assert step.max() < 0.005 and np.ptp(pose[:, 0]) + np.ptp(pose[:, 1]) > 0.01   # moves, smoothly
    assert np.all(np.isfinite(twist))
    same = plant_trajectory(3.0, 30.0, seed=2)
    np.testing.assert_array_equal(pose, same[1])


def test_ground_truth_csv_round_trip(tmp_path, camera):
    _, info = camera.render(0.5, (0.2, 0.3, 4.0))
    rows = [truth_row(0, 0.0, (0.1, 0.2, 0.3), (0.01, 0.0, 0.2), info),
            truth_row(1, 1 / 30, (0.1, 0.2, 4.0), (0.0, 0.001, -0.1), info)]
    write_truth(tmp_path / 'gt.csv', rows)
    back = read_truth(tmp_path / 'gt.csv')
    np.testing.assert_allclose(back['yaw_rad'], [0.3, 4.0])            # yaw continuous, not wrapped
    np.testing.assert_allclose(back['t_s'], [0.0, 1 / 30], rtol=1e-8)
    assert back['frame'].tolist() == [0, 1]


def test_scene_must_fit_the_view():
    with pytest.raises(ValueError, match='do not fit'):
        SyntheticCamera(SceneConfig(focal_px=900.0))
    assert math.isclose(SceneConfig().marker_size_m, 0.020)
