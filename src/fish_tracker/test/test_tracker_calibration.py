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


def good_file():
    """The fields of a calibration file with camera parameters, as calibrate_camera writes them."""
    cam = SceneConfig().camera()
    rim = CORNERS * 1.1 - 0.03
    return calib.from_points(cam.project(on_plane(rim, 0.15)), on_plane(rim, 0.15), PLANE, (640, 480),
                             cam.intrinsics).to_dict()


NAN, INF = float('nan'), float('inf')
K = [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]]
# (field, value (a function of the good value for a change inside it), fragment of the refusal or None: loads)
FIELD_CASES = [
    ('image_width', 640, None),
    ('image_width', 1, None),
    ('image_width', 640.0, None),
    ('image_width', -640, 'image_width = -640: must be a whole number of pixels above 0'),
    ('image_width', 0, 'image_width = 0'),
    ('image_width', 640.5, 'image_width = 640.5'),
    ('image_width', NAN, 'image_width = nan'),
    ('image_width', 'wide', "image_width = 'wide'"),
    ('image_width', True, 'image_width = True'),
    ('image_height', -1, 'image_height = -1'),
    ('image_height', None, 'image_height = None'),
    ('plane_height_m', 0.0, None),
    ('plane_height_m', -0.01, None),
    ('plane_height_m', NAN, 'plane_height_m = nan: must be a finite height'),
    ('plane_height_m', INF, 'plane_height_m = inf'),
    ('plane_height_m', 'low', "plane_height_m = 'low'"),
    ('homography', lambda h: [[v * 2 for v in row] for row in h], None),     # a homography's scale is free
    ('homography', [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, NAN]], 'homography has NaN or infinite values'),
    ('homography', [[0.0] * 3] * 3, 'homography is singular'),
    ('homography', [[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]], 'homography is singular'),
    ('homography', [[1.0, 0.0], [0.0, 1.0]], 'homography must be 3x3'),
    ('camera_matrix', K, None),
    ('camera_matrix', [[NAN, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]], 'camera_matrix has NaN'),
    ('camera_matrix', [[0.0] * 3] * 3, 'camera_matrix focal lengths fx = 0, fy = 0 px: both must be above 0'),
    ('camera_matrix', [[500.0, 0.0, 320.0], [0.0, -500.0, 240.0], [0.0, 0.0, 1.0]], 'fy = -500'),
    ('camera_matrix', [[1e-9, 0.0, 320.0], [0.0, 1e-9, 240.0], [0.0, 0.0, 1.0]], None),
    ('camera_matrix', [[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 0.0]], 'camera_matrix last row'),
    ('camera_matrix', [500.0, 500.0, 320.0, 240.0], 'camera_matrix must be 3x3'),
    ('distortion_coefficients', [0.0] * 4, None),
    ('distortion_coefficients', [0.1, -0.2, 0.0, 0.0, 0.01], None),
    ('distortion_coefficients', [0.0] * 14, None),
    ('distortion_coefficients', [0.0, NAN, 0.0, 0.0, 0.0], 'distortion_coefficients has NaN'),
    ('distortion_coefficients', [0.0] * 3, 'distortion_coefficients has 3 values: OpenCV takes 4, 5, 8, 12 or 14'),
    ('distortion_coefficients', [[0.0] * 5], 'distortion_coefficients must be a flat list'),
    ('reprojection_rms_px', None, None),
    ('reprojection_rms_px', 0.0, None),
    ('reprojection_rms_px', -0.1, 'reprojection_rms_px = -0.1'),
    ('reprojection_rms_px', NAN, 'reprojection_rms_px = nan'),
    ('reference', lambda r: {**r, 'pixels': [[NAN, 1.0]] + r['pixels'][1:]}, 'reference pixels has NaN'),
    ('reference', lambda r: {**r, 'tank': r['tank'][:-1]}, 'pixels and'),
    ('reference', lambda r: {**r, 'tank': [p[:2] for p in r['tank']]}, 'reference tank must be Nx3'),
]


@pytest.mark.parametrize('name, value, refused', FIELD_CASES,
                         ids=[f'{i}-{c[0]}' for i, c in enumerate(FIELD_CASES)])
def test_every_field_of_a_calibration_file_is_checked(tmp_path, name, value, refused):
    d = good_file()
    d[name] = value(d[name]) if callable(value) else value
    path = tmp_path / 'cal.yaml'
    path.write_text(yaml.safe_dump(d))
    if refused is None:
        assert calib.load(str(path)).image_width == int(d['image_width'])
        return
    with pytest.raises(calib.CalibrationError) as e:
        calib.load(str(path))
    assert str(e.value).startswith(f'calibration file {str(path)!r}: ') and refused in str(e.value), e.value


def test_a_calibration_without_camera_parameters_needs_no_distortion():
    d = {**good_file(), 'camera_matrix': None, 'distortion_coefficients': None}
    assert calib.field_problem(d) is None
    assert 'distortion_coefficients without a camera_matrix' in calib.field_problem(
        {**d, 'distortion_coefficients': [0.0] * 5})
