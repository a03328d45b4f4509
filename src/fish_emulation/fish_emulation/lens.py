"""The lens calibration a lab does with ROS camera_calibration, done on the synthetic camera.

calibrate_lens renders checkerboard views held under the emulated camera and calibrates its
intrinsics with OpenCV (cv2.findChessboardCornersSB, cv2.calibrateCamera with k3 fixed), so the
emulated lab graph and the tracker bench work with estimated, not true, camera parameters.
emulated_calibration then does the rest of a lab's set-up: the empty tank seen by the camera and
calibrate_camera's corner-marker calibration onto the robot's marker plane.
"""

import math
import os

import cv2
import numpy as np
import yaml

from fish_tracker import calibration as calib
from fish_tracker.camera_model import Intrinsics
from fish_tracker.markers import DEFAULT_CORNER_MARKERS, DEFAULT_DICTIONARY

from .synthetic import EffectsConfig, SceneConfig, SyntheticCamera

PLANE_HEIGHT_M = 0.106   # the marker plane as measured with a ruler: 1 mm off the true 0.105 m


def calibrate_lens(seed, views=15, cols=9, rows=6, square=0.03):
    """Intrinsics from rendered checkerboard views, as a lab would get them."""
    cam = SyntheticCamera(SceneConfig(), EffectsConfig().without_occlusions(), seed=seed)
    rng = np.random.default_rng([seed, 21])
    objp = np.array([[i * square, j * square, 0.0] for j in range(rows) for i in range(cols)], np.float32)
    obj, img = [], []
    w, h = cam.scene.width, cam.scene.height
    for v in range(views):
        for _ in range(50):
            dist = rng.uniform(0.40, 0.65)
            target = cam.camera.centre + np.array([rng.uniform(-0.35, 0.35) * dist, rng.uniform(-0.25, 0.25) * dist,
                                                   -dist])
            axis, tilt, spin = rng.uniform(-math.pi, math.pi), rng.uniform(0, math.radians(35)), rng.uniform(-3.2, 3.2)
            rot = cv2.Rodrigues(tilt * np.array([math.cos(axis), math.sin(axis), 0.0]))[0] @ \
                cv2.Rodrigues(np.array([0.0, 0.0, spin]))[0]
            origin = target - rot @ np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
            outline = origin + np.array([[x, y, 0.0] for x in (-2 * square, (cols + 1) * square)
                                         for y in (-2 * square, (rows + 1) * square)]) @ rot.T
            px = cam.camera.project(outline)
            if np.all(px > 5) and np.all(px[:, 0] < w - 5) and np.all(px[:, 1] < h - 5):
                break
        frame, _ = cam.render_checkerboard(100.0 + v, rot, origin, cols, rows, square)
        ok, corners = cv2.findChessboardCornersSB(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), (cols, rows),
                                                  flags=cv2.CALIB_CB_ACCURACY)
        if ok:
            obj.append(objp)
            img.append(corners.astype(np.float32))
    rms, k, d, _, _ = cv2.calibrateCamera(obj, img, (w, h), None, None, flags=cv2.CALIB_FIX_K3)
    truth = cam.intrinsics
    info = {'views_used': len(obj), 'views_rendered': views, 'rms_px': float(rms),
            'focal_px': [float(k[0, 0]), float(k[1, 1])], 'principal_point_px': [float(k[0, 2]), float(k[1, 2])],
            'distortion': [float(v) for v in d.ravel()[:5]],
            'true_focal_px': float(truth.camera_matrix[0, 0]),
            'true_principal_point_px': [float(truth.camera_matrix[0, 2]), float(truth.camera_matrix[1, 2])],
            'true_distortion': [float(v) for v in truth.dist_coeffs]}
    return Intrinsics(w, h, k, d.ravel()), info


def emulated_calibration(out_dir, seed=0, plane_height_m=PLANE_HEIGHT_M):
    """Write camera_info.yaml (estimated lens), calibration_frame.png and calibration.yaml for the
    emulated camera of `seed` into out_dir; returns (calibration.yaml path, lens report)."""
    os.makedirs(out_dir, exist_ok=True)
    lens, info = calibrate_lens(seed)
    with open(os.path.join(out_dir, 'camera_info.yaml'), 'w') as f:
        yaml.safe_dump(lens.to_camera_info(), f, sort_keys=False, default_flow_style=None)
    cam = SyntheticCamera(SceneConfig(), EffectsConfig().without_occlusions(), seed=seed)
    frame, _ = cam.render(0.0, None)
    cv2.imwrite(os.path.join(out_dir, 'calibration_frame.png'), frame)
    cal = calib.from_aruco(frame, plane_height_m, lens, DEFAULT_CORNER_MARKERS, DEFAULT_DICTIONARY,
                           cam.scene.tank_size_m)
    path = os.path.join(out_dir, 'calibration.yaml')
    cal.save(path)
    return path, info
