"""Pixel <-> tank calibration: a homography onto the plane of the robot's marker, saved as YAML.

No ROS here. The tracker maps image points onto one horizontal plane, z = plane_height_m above
the tank floor, where the robot's marker is (its back, at the water line). A homography is exact
for one plane; a marker at another height would be displaced by parallax (at 0.8 m from the lens,
1 mm of height error moves a point 0.3 m off the optical axis by ~0.4 mm).

Two ways in:

- four (or more) reference points with known tank coordinates, e.g. the tank's inner corners
  where the water line meets the walls (so they lie on the marker plane), clicked in an image;
- the four corner ArUco markers (markers.DEFAULT_CORNER_MARKERS or a layout file), detected
  and refined like the robot's marker: 16 points.

When the reference points are not on the marker plane (the corner markers lie on the rim), the
camera's intrinsics are needed: the camera pose is solved from the points (cv2.solvePnP, IPPE)
and the homography of the marker plane is derived from it. With intrinsics, image points are
undistorted first; the homography then maps ideal (undistorted) pixels.

The YAML file (format fish_tracker.calibration.v1) is documented in docs/tracker.md.
"""

import datetime
import os
from dataclasses import dataclass, field

import cv2
import numpy as np
import yaml

from .camera_model import Intrinsics
from .detector import DetectorConfig, MarkerDetector
from .markers import DEFAULT_CORNER_MARKERS, DEFAULT_DICTIONARY, CornerMarker

FORMAT = 'fish_tracker.calibration.v1'


class CalibrationError(ValueError):
    """Reference points or a calibration file that cannot give a usable calibration."""


@dataclass
class Calibration:
    image_width: int
    image_height: int
    homography: np.ndarray                  # 3x3: ideal pixel (u, v, 1) -> tank (x, y, 1) on the plane
    plane_height_m: float
    intrinsics: Intrinsics = None            # None: pixels are used as captured (no distortion model)
    method: str = 'points'
    reference_pixels: np.ndarray = None      # (N, 2) as measured in the image
    reference_tank: np.ndarray = None        # (N, 3) tank coordinates
    reprojection_rms_px: float = float('nan')
    created: str = ''
    notes: dict = field(default_factory=dict)

    def __post_init__(self):
        self.homography = np.asarray(self.homography, dtype=float)
        self._inverse = np.linalg.inv(self.homography)

    # --- mapping --------------------------------------------------------------------------
    def ideal(self, pixels):
        px = np.asarray(pixels, dtype=float).reshape(-1, 2)
        return self.intrinsics.undistort(px) if self.intrinsics is not None else px

    def pixels_to_tank(self, pixels):
        """(N, 2) image pixels as captured -> (N, 2) tank x, y (m) on the marker plane."""
        return _apply(self.homography, self.ideal(pixels))

    def tank_to_pixels(self, xy):
        """(N, 2) tank x, y on the marker plane -> (N, 2) image pixels as captured."""
        ideal = _apply(self._inverse, np.asarray(xy, dtype=float).reshape(-1, 2))
        if self.intrinsics is None or not np.any(self.intrinsics.dist_coeffs):
            return ideal
        k = self.intrinsics.camera_matrix
        norm = np.column_stack([(ideal[:, 0] - k[0, 2]) / k[0, 0], (ideal[:, 1] - k[1, 2]) / k[1, 1],
                                np.ones(len(ideal))])
        out, _ = cv2.projectPoints(norm.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, self.intrinsics.dist_coeffs)
        return out.reshape(-1, 2)

    def metres_per_pixel(self, xy):
        """Approximate size of one pixel (m) on the marker plane near tank point xy."""
        px = self.tank_to_pixels(np.array([xy]))[0]
        a = self.pixels_to_tank(np.array([px, px + (1.0, 0.0), px + (0.0, 1.0)]))
        return float(np.mean([np.linalg.norm(a[1] - a[0]), np.linalg.norm(a[2] - a[0])]))

    # --- file -----------------------------------------------------------------------------
    def to_dict(self):
        d = {'format': FORMAT, 'image_width': int(self.image_width), 'image_height': int(self.image_height),
             'plane_height_m': float(self.plane_height_m),
             'homography': [[float(v) for v in row] for row in self.homography],
             'camera_matrix': None, 'distortion_coefficients': None,
             'method': self.method, 'reprojection_rms_px': _num(self.reprojection_rms_px),
             'created': self.created}
        if self.intrinsics is not None:
            d['camera_matrix'] = [[float(v) for v in row] for row in self.intrinsics.camera_matrix]
            d['distortion_coefficients'] = [float(v) for v in self.intrinsics.dist_coeffs]
        if self.reference_pixels is not None:
            d['reference'] = {'pixels': [[float(v) for v in p] for p in self.reference_pixels],
                              'tank': [[float(v) for v in p] for p in self.reference_tank]}
        if self.notes:
            d['notes'] = self.notes
        return d

    def save(self, path):
        header = ('# fish_tracker camera calibration (calibrate_camera). homography: ideal pixel (u, v, 1) ->\n'
                  '# tank (x, y, 1) in metres on the plane z = plane_height_m above the tank floor.\n')
        with open(path, 'w') as f:
            f.write(header)
            yaml.safe_dump(self.to_dict(), f, sort_keys=False, default_flow_style=None)


def load(path):
    """Read a calibration YAML; CalibrationError with the reason when it is unusable."""
    if not os.path.isfile(path):
        raise CalibrationError(f'calibration file {path!r}: no such file (run calibrate_camera to write one)')
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as e:     # UnicodeDecodeError: a binary file
        reason = ' '.join(str(e).split())
        raise CalibrationError(f'calibration file {path!r} is not valid YAML: {reason}') from e
    if not isinstance(d, dict) or d.get('format') != FORMAT:
        raise CalibrationError(f'calibration file {path!r} is not a {FORMAT} file')
    problem = field_problem(d)
    if problem:
        raise CalibrationError(f'calibration file {path!r}: {problem}')
    try:
        h = np.array(d['homography'], dtype=float).reshape(3, 3)
        intr = None
        if d.get('camera_matrix') is not None:
            intr = Intrinsics(int(d['image_width']), int(d['image_height']),
                              np.array(d['camera_matrix'], dtype=float).reshape(3, 3),
                              np.array(d.get('distortion_coefficients') or [0.0] * 5, dtype=float))
        ref = d.get('reference') or {}
        cal = Calibration(int(d['image_width']), int(d['image_height']), h, float(d['plane_height_m']), intr,
                          d.get('method', 'points'),
                          np.array(ref['pixels'], dtype=float) if 'pixels' in ref else None,
                          np.array(ref['tank'], dtype=float) if 'tank' in ref else None,
                          float(d['reprojection_rms_px']) if d.get('reprojection_rms_px') is not None else float('nan'),
                          str(d.get('created', '')), d.get('notes') or {})
    except (KeyError, TypeError, ValueError, np.linalg.LinAlgError) as e:
        raise CalibrationError(f'calibration file {path!r} is incomplete or malformed: {e}') from e
    return cal


DISTORTION_SIZES = (4, 5, 8, 12, 14)      # the distortion models OpenCV takes


def field_problem(d):
    """What is wrong with the fields of a calibration file's mapping `d` (None if nothing): each one that is
    used must be there and usable. image_width/height: whole numbers of pixels above 0; plane_height_m finite;
    homography 3x3, finite and invertible; camera_matrix (optional) 3x3, finite, positive focal lengths, last
    row (0, 0, 1), so invertible; distortion_coefficients finite, 4, 5, 8, 12 or 14 of them;
    reprojection_rms_px (optional) finite and not negative; reference pixels (N, 2) and tank (N, 3), finite."""
    for name in ('image_width', 'image_height'):
        if name not in d:
            return f'incomplete or malformed: {name} is missing'
        v = d[name]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v != int(v) or v < 1:
            return f'{name} = {v!r}: must be a whole number of pixels above 0'
    for name in ('plane_height_m', 'homography'):
        if name not in d:
            return f'incomplete or malformed: {name} is missing'
    v = d['plane_height_m']
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        return f'plane_height_m = {v!r}: must be a finite height in metres'
    h = _matrix(d['homography'], (3, 3))
    if isinstance(h, str):
        return f'homography {h}'
    if abs(np.linalg.det(h)) <= 1e-12 * float(np.max(np.abs(h))) ** 3:
        return 'homography is singular: it maps the image onto a line or a point'
    if d.get('camera_matrix') is not None:
        k = _matrix(d['camera_matrix'], (3, 3))
        if isinstance(k, str):
            return f'camera_matrix {k}'
        if not (k[0, 0] > 0 and k[1, 1] > 0):
            return f'camera_matrix focal lengths fx = {k[0, 0]:g}, fy = {k[1, 1]:g} px: both must be above 0'
        if not np.allclose(k[2], (0.0, 0.0, 1.0), rtol=0, atol=1e-9):
            return f'camera_matrix last row {[float(v) for v in k[2]]}: must be [0, 0, 1]'
        dist = d.get('distortion_coefficients')
        if dist is not None:
            dist = _matrix(dist, None)
            if isinstance(dist, str):
                return f'distortion_coefficients {dist}'
            if dist.size not in DISTORTION_SIZES:
                return (f'distortion_coefficients has {dist.size} values: OpenCV takes '
                        f'{", ".join(map(str, DISTORTION_SIZES[:-1]))} or {DISTORTION_SIZES[-1]}')
    elif d.get('distortion_coefficients') is not None:
        return 'distortion_coefficients without a camera_matrix'
    rms = d.get('reprojection_rms_px')
    if rms is not None and (isinstance(rms, bool) or not isinstance(rms, (int, float)) or not np.isfinite(rms)
                            or rms < 0):
        return f'reprojection_rms_px = {rms!r}: must be a finite number of pixels, at least 0 (or null)'
    ref = d.get('reference')
    if ref is not None:
        if not isinstance(ref, dict):
            return 'reference must be a mapping of pixels and tank points'
        for name, cols in (('pixels', 2), ('tank', 3)):
            if name in ref:
                m = _matrix(ref[name], (-1, cols))
                if isinstance(m, str):
                    return f'reference {name} {m}'
        if 'pixels' in ref and 'tank' in ref and len(ref['pixels']) != len(ref['tank']):
            return f'reference has {len(ref["pixels"])} pixels and {len(ref["tank"])} tank points'
    return None


def _matrix(value, shape):
    """`value` as a float array of `shape` (-1: any count; None: a flat list), or why not (a str)."""
    try:
        m = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return f'is not a list of numbers: {value!r}'
    if shape is None:
        if m.ndim != 1:
            return f'must be a flat list of numbers, got shape {m.shape}'
    elif m.ndim != 2 or m.shape[1] != shape[1] or (shape[0] != -1 and m.shape[0] != shape[0]):
        want = 'x'.join('N' if n == -1 else str(n) for n in shape)
        return f'must be {want}, got shape {m.shape}'
    if not np.all(np.isfinite(m)):
        return 'has NaN or infinite values'
    return m


def from_points(pixels, tank_points, plane_height_m, image_size, intrinsics=None, method='points', tank_size_m=0.6):
    """Calibration from N >= 4 reference points: pixels (N, 2) as captured, tank_points (N, 3) or (N, 2).

    (N, 2) tank points lie on the marker plane. Points at other heights need intrinsics.
    """
    px = np.asarray(pixels, dtype=float).reshape(-1, 2)
    tank = np.asarray(tank_points, dtype=float)
    if tank.ndim != 2 or tank.shape[1] not in (2, 3) or len(tank) != len(px):
        raise CalibrationError(f'need as many tank points (x, y[, z]) as pixels, got {tank.shape} and {px.shape}')
    if tank.shape[1] == 2:
        tank = np.column_stack([tank, np.full(len(tank), plane_height_m)])
    if len(px) < 4:
        raise CalibrationError(f'need at least 4 reference points, got {len(px)}')
    if not (np.all(np.isfinite(px)) and np.all(np.isfinite(tank))):
        raise CalibrationError('reference points have NaN or infinite values')
    _check_spread(tank[:, :2], 'tank points')
    _check_spread(px, 'image points')
    width, height = image_size
    on_plane = np.allclose(tank[:, 2], plane_height_m, atol=1e-6)
    if intrinsics is not None:
        ideal = intrinsics.undistort(px)
    else:
        ideal = px
    if on_plane:
        h, _ = cv2.findHomography(ideal, tank[:, :2], 0)
        if h is None:
            raise CalibrationError('no homography fits these points (degenerate layout?)')
        predicted = _apply(np.linalg.inv(h), tank[:, :2])
        notes = {}
    else:
        if intrinsics is None:
            heights = sorted({round(float(z), 4) for z in tank[:, 2]})
            raise CalibrationError(f'reference points at z = {heights} m are not on the marker plane z = '
                                   f'{plane_height_m} m: give the camera parameters (camera_info YAML) so that the '
                                   'plane can be moved, or use points on the marker plane')
        h, predicted, notes = _plane_from_pnp(ideal, tank, plane_height_m, intrinsics)
    rms = float(np.sqrt(np.mean(np.sum((predicted - ideal) ** 2, axis=1))))
    cal = Calibration(width, height, h / h[2, 2], float(plane_height_m), intrinsics, method, px, tank, rms,
                      datetime.datetime.now().isoformat(timespec='seconds'), notes)
    _check_tank_view(cal, tank_size_m)
    return cal


def from_aruco(image, plane_height_m, intrinsics=None, layout=DEFAULT_CORNER_MARKERS, dictionary=DEFAULT_DICTIONARY,
               tank_size_m=0.6):
    """Calibration from the corner markers found in image; CalibrationError names the missing ones."""
    pixels, tank, found = [], [], []
    for m in layout:
        det = MarkerDetector(DetectorConfig(dictionary=dictionary, marker_id=m.marker_id)).detect(image)
        if det is None:
            continue
        pixels.append(det.corners)
        tank.append(m.corners())
        found.append(m.marker_id)
    missing = [m.marker_id for m in layout if m.marker_id not in found]
    if len(found) < 2:
        raise CalibrationError(f'found corner markers {found} of {[m.marker_id for m in layout]} ({dictionary}); '
                               'need at least 2 (8 points), better all 4')
    cal = from_points(np.vstack(pixels), np.vstack(tank), plane_height_m, (image.shape[1], image.shape[0]),
                      intrinsics, 'aruco', tank_size_m)
    cal.notes.update({'markers_found': found, 'markers_missing': missing, 'dictionary': dictionary})
    return cal


def load_layout(path):
    """Corner-marker layout YAML: {dictionary: DICT_.., markers: [{id, x, y, z, size}, ...]} (metres)."""
    try:
        with open(path) as f:
            d = yaml.safe_load(f)
        markers = tuple(CornerMarker(int(m['id']), float(m['x']), float(m['y']), float(m['z']), float(m['size']))
                        for m in d['markers'])
        return markers, str(d.get('dictionary', DEFAULT_DICTIONARY))
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as e:
        raise CalibrationError(f'marker layout {path!r}: {e}') from e


def _plane_from_pnp(ideal, tank, plane_height_m, intrinsics):
    k = intrinsics.camera_matrix
    planar = np.allclose(tank[:, 2], tank[0, 2], atol=1e-6)
    flag = cv2.SOLVEPNP_IPPE if planar else cv2.SOLVEPNP_ITERATIVE
    ok, rvec, tvec = cv2.solvePnP(tank.reshape(-1, 1, 3), ideal.reshape(-1, 1, 2), k, None, flags=flag)
    if not ok:
        raise CalibrationError('solvePnP found no camera pose for these points')
    rvec, tvec = cv2.solvePnPRefineLM(tank.reshape(-1, 1, 3), ideal.reshape(-1, 1, 2), k, None, rvec, tvec)
    r, _ = cv2.Rodrigues(rvec)
    t = tvec.ravel()
    to_pixels = k @ np.column_stack([r[:, 0], r[:, 1], r[:, 2] * plane_height_m + t])
    proj, _ = cv2.projectPoints(tank.reshape(-1, 1, 3), rvec, tvec, k, None)
    centre = -r.T @ t
    notes = {'camera_centre_m': [float(v) for v in centre],
             'camera_tilt_deg': float(np.degrees(np.arccos(min(1.0, abs(r[2, 2])))))}
    return np.linalg.inv(to_pixels), proj.reshape(-1, 2), notes


def _check_spread(points, what):
    centred = points - points.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[-1] < 1e-6 * max(s[0], 1e-12) or s[0] == 0:
        raise CalibrationError(f'{what} are collinear or coincide: they must span an area')


def _check_tank_view(cal, size):
    """The tank seen through the calibration must be a convex, un-mirrored quadrilateral."""
    corners = np.array([[0.0, 0.0], [size, 0.0], [size, size], [0.0, size]])
    ideal = _apply(cal._inverse, corners)
    if not np.all(np.isfinite(ideal)):
        raise CalibrationError('the tank maps to infinity: the reference points are inconsistent')
    e = np.roll(ideal, -1, axis=0) - ideal
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    # tank corners counter-clockwise seen from above appear clockwise in the image (v points down)
    if not np.all(cross < 0):
        raise CalibrationError('the tank appears mirrored or folded in this calibration: check the order of the '
                               'reference points ((0,0), (L,0), (L,L), (0,L): counter-clockwise seen from above)')


def _apply(h, pts):
    p = np.column_stack([pts, np.ones(len(pts))]) @ h.T
    return p[:, :2] / p[:, 2:3]


def _num(v):
    return None if v is None or not np.isfinite(v) else float(v)
