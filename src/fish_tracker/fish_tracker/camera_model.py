"""Pinhole camera with OpenCV lens distortion: projection, back-projection onto planes, camera parameters.

No ROS here. Coordinates: the tank frame (m), z up; camera frame x right, y down, z along the
optical axis (OpenCV). Pixel (u, v) = (column, row), integer values at pixel centres.
Camera parameter files are the ROS camera_info YAML that camera_calibration writes
(camera_matrix, distortion_coefficients with rows/cols/data) or an OpenCV FileStorage file with
nodes camera_matrix and distortion_coefficients.
"""

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

# undistortPoints runs a fixed 5 iterations by default; iterate to convergence instead
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-10)


class CameraParamsError(ValueError):
    """A camera parameter file that cannot be read or has the wrong shape."""


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    camera_matrix: np.ndarray            # 3x3
    dist_coeffs: np.ndarray              # OpenCV order (k1, k2, p1, p2[, k3, ...])

    def undistort(self, pixels):
        """(N, 2) distorted pixels -> (N, 2) ideal pixels (the same camera matrix, no distortion)."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if not np.any(self.dist_coeffs):
            return pts.reshape(-1, 2).copy()
        out = cv2.undistortPoints(pts, self.camera_matrix, self.dist_coeffs, None, self.camera_matrix,
                                  criteria=UNDISTORT_CRITERIA)
        return out.reshape(-1, 2)

    def normalized(self, pixels):
        """(N, 2) distorted pixels -> (N, 2) normalised image coordinates (x/z, y/z)."""
        pts = np.asarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        out = cv2.undistortPoints(pts, self.camera_matrix, self.dist_coeffs, criteria=UNDISTORT_CRITERIA)
        return out.reshape(-1, 2)

    def to_camera_info(self, camera_name='synthetic_overhead'):
        """The ROS camera_info YAML dictionary (as camera_calibration writes it)."""
        k = self.camera_matrix
        p = np.hstack([k, np.zeros((3, 1))])
        d = [float(v) for v in self.dist_coeffs]
        return {'image_width': int(self.width), 'image_height': int(self.height), 'camera_name': camera_name,
                'camera_matrix': {'rows': 3, 'cols': 3, 'data': [float(v) for v in k.ravel()]},
                'distortion_model': 'plumb_bob',
                'distortion_coefficients': {'rows': 1, 'cols': len(d), 'data': d},
                'rectification_matrix': {'rows': 3, 'cols': 3, 'data': [float(v) for v in np.eye(3).ravel()]},
                'projection_matrix': {'rows': 3, 'cols': 4, 'data': [float(v) for v in p.ravel()]}}


def load_intrinsics(path):
    """Read a ROS camera_info YAML or an OpenCV FileStorage file; CameraParamsError when unusable."""
    if not os.path.isfile(path):
        raise CameraParamsError(f'camera parameter file {path!r}: no such file')
    with open(path, 'rb') as f:
        head = f.read(64)
    if head.lstrip().startswith(b'%YAML:1.0') or head.lstrip().startswith(b'<?xml'):
        return _load_filestorage(path)
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
        k = np.array(data['camera_matrix']['data'], dtype=float).reshape(3, 3)
        d = np.array(data['distortion_coefficients']['data'], dtype=float).ravel()
        model = data.get('distortion_model', 'plumb_bob')
        width, height = int(data['image_width']), int(data['image_height'])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as e:
        raise CameraParamsError(f'camera parameter file {path!r} is not a camera_info YAML '
                                f'(camera_matrix, distortion_coefficients, image_width/height): {e}') from e
    if model not in ('plumb_bob', 'rational_polynomial'):
        raise CameraParamsError(f'{path!r}: distortion model {model!r} is not supported (plumb_bob, '
                                'rational_polynomial)')
    return _checked(path, width, height, k, d)


def _load_filestorage(path):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    try:
        if not fs.isOpened():
            raise CameraParamsError(f'camera parameter file {path!r} cannot be read by OpenCV')
        k = fs.getNode('camera_matrix').mat()
        d = fs.getNode('distortion_coefficients').mat()
        width, height = fs.getNode('image_width').real(), fs.getNode('image_height').real()
    finally:
        fs.release()
    if k is None or d is None:
        raise CameraParamsError(f'{path!r} has no camera_matrix / distortion_coefficients nodes')
    return _checked(path, int(width), int(height), np.asarray(k, float).reshape(3, 3), np.asarray(d, float).ravel())


def _checked(path, width, height, k, d):
    if not (np.all(np.isfinite(k)) and np.all(np.isfinite(d)) and k[0, 0] > 0 and k[1, 1] > 0):
        raise CameraParamsError(f'{path!r}: camera matrix must be finite with positive focal lengths')
    if d.size not in (4, 5, 8, 12, 14):
        raise CameraParamsError(f'{path!r}: {d.size} distortion coefficients (OpenCV takes 4, 5, 8, 12 or 14)')
    return Intrinsics(width, height, k, d)


def look_at_rotation(optical_axis, roll_rad=0.0):
    """World->camera rotation for a camera looking along optical_axis (mostly down).

    Image x follows the tank's +x (then rolled by roll_rad about the optical axis), image y is
    z cross x: looking down, the image shows the tank un-mirrored with the tank's +y up.
    """
    z = np.asarray(optical_axis, dtype=float)
    z = z / np.linalg.norm(z)
    x = np.array([1.0, 0.0, 0.0]) - z * z[0]
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = math.cos(roll_rad), math.sin(roll_rad)
    x, y = c * x + s * y, -s * x + c * y
    return np.stack([x, y, z])


@dataclass(frozen=True)
class Camera:
    """Intrinsics plus pose: rotation R (world->camera) and centre C in the tank frame."""

    intrinsics: Intrinsics
    rotation: np.ndarray
    centre: np.ndarray

    @property
    def rvec_tvec(self):
        rvec, _ = cv2.Rodrigues(self.rotation)
        return rvec, -self.rotation @ self.centre

    def project(self, points):
        """(N, 3) tank points -> (N, 2) distorted pixels."""
        rvec, tvec = self.rvec_tvec
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
        out, _ = cv2.projectPoints(pts, rvec, tvec, self.intrinsics.camera_matrix, self.intrinsics.dist_coeffs)
        return out.reshape(-1, 2)

    def rays(self, normalized):
        """(..., 2) normalised image coordinates -> (..., 3) ray directions in the tank frame."""
        n = np.asarray(normalized, dtype=np.float64)
        r = self.rotation                 # R^T (x, y, 1) for each point, written out (faster than matmul here)
        x, y = n[..., 0], n[..., 1]
        return np.stack([r[0, 0] * x + r[1, 0] * y + r[2, 0], r[0, 1] * x + r[1, 1] * y + r[2, 1],
                         r[0, 2] * x + r[1, 2] * y + r[2, 2]], axis=-1)

    def on_plane(self, normalized, height):
        """Normalised image coordinates -> (..., 2) tank x, y where the rays meet the plane z = height."""
        d = self.rays(normalized)
        lam = (height - self.centre[2]) / d[..., 2]
        return self.centre[:2] + lam[..., None] * d[..., :2]

    def plane_homography(self, height):
        """3x3 map from tank (x, y, 1) on the plane z = height to ideal (undistorted) pixels."""
        k = self.intrinsics.camera_matrix
        r = self.rotation
        t = -r @ self.centre
        return k @ np.column_stack([r[:, 0], r[:, 1], r[:, 2] * height + t])
