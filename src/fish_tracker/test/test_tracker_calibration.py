"""Pixel <-> tank calibration: exact round trips, the plane move via camera parameters, files, refusals."""

import math
from dataclasses import replace

import numpy as np
import pytest
import yaml

from fish_emulation.synthetic import EffectsConfig, SceneConfig, SyntheticCamera
from fish_tracker import calibration as calib
from fish_tracker.camera_model import CameraParamsError, load_intrinsics

PLANE = 0.105
GRID = np.stack(np.meshgrid(np.linspace(0.02, 0.58, 9), np.linspace(0.02, 0.58, 9)), -1).reshape(-1, 2)
CORNERS = np.array([[0.0, 0.0], [0.6, 0.0], [0.6, 0.6], [0.0, 0.6]])


def on_plane(xy, z):
    return np.column_stack([xy, np.full(len(xy), z)])


def test_four_corners_round_trip_without_distortion():
    cam = replace(SceneConfig(), distortion=(0.0, 0.0, 0.0, 0.0, 0.0)).camera()
    cal = calib.from_points(cam.project(on_plane(CORNERS, PLANE)), CORNERS, PLANE, (640, 480))
    px = cam.project(on_plane(GRID, PLANE))
    np.testing.assert_allclose(cal.pixels_to_tank(px), GRID, atol=1e-7)      # 0.1 um
    np.testing.assert_allclose(cal.tank_to_pixels(GRID), px, atol=1e-4)
    assert cal.reprojection_rms_px < 1e-4


def test_points_on_the_rim_moved_to_the_marker_plane_with_camera_parameters():
    """Reference points 45 mm above the marker plane: with intrinsics the plane is moved exactly;
    the plain homography of the rim would be millimetres off on the marker plane."""
    cam = SceneConfig().camera()
    rim = CORNERS * 1.1 - 0.03
    px = cam.project(on_plane(rim, 0.15))
    cal = calib.from_points(px, on_plane(rim, 0.15), PLANE, (640, 480), cam.intrinsics)
    err = np.linalg.norm(cal.pixels_to_tank(cam.project(on_plane(GRID, PLANE))) - GRID, axis=1)
    assert err.max() < 1e-5
    np.testing.assert_allclose(cal.tank_to_pixels(GRID), cam.project(on_plane(GRID, PLANE)), atol=1e-3)
    rim_only = calib.from_points(px, on_plane(rim, 0.15), 0.15, (640, 480), cam.intrinsics)
    wrong = np.linalg.norm(rim_only.pixels_to_tank(cam.project(on_plane(GRID, PLANE))) - GRID, axis=1)
    assert wrong.max() > 0.005                                # parallax: why the plane height matters
    assert math.isclose(cal.notes['camera_tilt_deg'], SceneConfig().tilt_deg, abs_tol=0.01)


def test_corner_markers_in_a_rendered_frame():
    cam = SyntheticCamera(effects=EffectsConfig().without_occlusions(), seed=6)
    empty, _ = cam.render(0.0, None)
    cal = calib.from_aruco(empty, PLANE, cam.intrinsics)
    assert cal.notes['markers_found'] == [1, 2, 3, 4] and len(cal.reference_pixels) == 16
    err = np.linalg.norm(cal.pixels_to_tank(cam.camera.project(on_plane(GRID, PLANE))) - GRID, axis=1)
    assert np.sqrt(np.mean(err ** 2)) < 1e-4 and cal.reprojection_rms_px < 0.5
    with pytest.raises(calib.CalibrationError, match='camera parameters'):
        calib.from_aruco(empty, PLANE, None)                     # markers on the rim, no intrinsics
    with pytest.raises(calib.CalibrationError, match=r'found corner markers \[\]'):
        calib.from_aruco(np.full_like(empty, 128), PLANE, cam.intrinsics)


def test_yaml_round_trip(tmp_path):
    cam = SceneConfig().camera()
    rim = CORNERS * 1.1 - 0.03
    cal = calib.from_points(cam.project(on_plane(rim, 0.15)), on_plane(rim, 0.15), PLANE, (640, 480),
                            cam.intrinsics)
    path = tmp_path / 'calibration.yaml'
    cal.save(path)
    back = calib.load(path)
    np.testing.assert_array_equal(back.homography, cal.homography)
    np.testing.assert_array_equal(back.intrinsics.camera_matrix, cal.intrinsics.camera_matrix)
    np.testing.assert_array_equal(back.intrinsics.dist_coeffs, cal.intrinsics.dist_coeffs)
    assert (back.plane_height_m, back.image_width, back.image_height) == (PLANE, 640, 480)
    px = cam.project(on_plane(GRID, PLANE))
    np.testing.assert_array_equal(back.pixels_to_tank(px), cal.pixels_to_tank(px))
    assert yaml.safe_load(path.read_text())['format'] == calib.FORMAT


def test_camera_info_yaml_round_trip(tmp_path):
    intr = SceneConfig().intrinsics()
    path = tmp_path / 'camera_info.yaml'
    path.write_text(yaml.safe_dump(intr.to_camera_info()))
    back = load_intrinsics(str(path))
    np.testing.assert_array_equal(back.camera_matrix, intr.camera_matrix)
    np.testing.assert_array_equal(back.dist_coeffs, intr.dist_coeffs)
    (tmp_path / 'bad.yaml').write_text('camera_matrix: {data: [1, 2]}\n')
    with pytest.raises(CameraParamsError, match='not a camera_info'):
        load_intrinsics(str(tmp_path / 'bad.yaml'))
    with pytest.raises(CameraParamsError, match='no such file'):
        load_intrinsics(str(tmp_path / 'missing.yaml'))


def test_unusable_reference_points_are_refused():
    cam = replace(SceneConfig(), distortion=(0.0, 0.0, 0.0, 0.0, 0.0)).camera()
    px = cam.project(on_plane(CORNERS, PLANE))
    with pytest.raises(calib.CalibrationError, match='at least 4'):
        calib.from_points(px[:3], CORNERS[:3], PLANE, (640, 480))
    line = np.array([[0.0, 0.0], [0.2, 0.2], [0.4, 0.4], [0.6, 0.6]])
    with pytest.raises(calib.CalibrationError, match='collinear'):
        calib.from_points(cam.project(on_plane(line, PLANE)), line, PLANE, (640, 480))
    with pytest.raises(calib.CalibrationError, match='mirrored'):
        calib.from_points(px[[1, 0, 3, 2]], CORNERS, PLANE, (640, 480))       # clicked in the wrong order
    with pytest.raises(calib.CalibrationError, match='not on the marker plane'):
        calib.from_points(px, on_plane(CORNERS, 0.0), PLANE, (640, 480))     # floor corners, no intrinsics


def test_bad_calibration_files_are_refused(tmp_path):
    with pytest.raises(calib.CalibrationError, match='no such file'):
        calib.load(str(tmp_path / 'missing.yaml'))
    (tmp_path / 'other.yaml').write_text('format: something_else\n')
    with pytest.raises(calib.CalibrationError, match='is not a fish_tracker'):
        calib.load(str(tmp_path / 'other.yaml'))
    (tmp_path / 'broken.yaml').write_text(f'format: {calib.FORMAT}\nhomography: [1, 2, 3]\n')
    with pytest.raises(calib.CalibrationError, match='incomplete or malformed'):
        calib.load(str(tmp_path / 'broken.yaml'))
