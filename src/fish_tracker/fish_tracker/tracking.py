"""The tracker's core: one camera frame and its capture time in, a filtered pose (or nothing) out.

No ROS here; tracker_node is the shell around it. Per frame:

1. search for the marker in a window around the filter's prediction (its size follows the
   prediction's uncertainty), and in the whole frame when that fails or no track is running;
2. map the refined corners onto the marker plane (calibration) -> marker position and heading;
   a quadrilateral whose size on the plane is not the marker's is refused;
3. fuse into the Kalman filter, gated by the Mahalanobis distance (a track that keeps refusing
   measurements restarts at the new one: the robot was moved by hand).

A pose is published only for frames with an accepted measurement. Without one the track
"coasts" (nothing published); after lost_after_s without one it is "lost": the filter is dropped
and the next detection starts a new track (re-acquisition needs nothing from outside).
"""

import math
from dataclasses import dataclass, field

import numpy as np

from fish_core.schema import Param, Schema

from . import calibration as calib
from .detector import DETECTOR, DetectorConfig, MarkerDetector, detector_config, marker_pose_in_tank
from .pose_filter import FILTER, FilterConfig, PoseFilter, filter_config

TRACKING, COASTING, LOST = 'tracking', 'coasting', 'lost'


class FrameSizeError(ValueError):
    """A frame whose size is not the calibration's."""


TRACK = Schema('tracker', [
    Param('calibration_file', '', 'calibration YAML written by calibrate_camera (required)', unit='path',
          read_only=True),
    Param('marker_size', 0.020, "side of the robot marker's black square", unit='m', lo=0.002, hi=0.2,
          read_only=True),
    Param('lost_timeout', 0.3, 'without a detection for this long the track is lost (WARN on /diagnostics) and '
          'restarts at the next detection', unit='s', lo=0.05, hi=10.0, read_only=True),
])
TRACKER = TRACK + DETECTOR + FILTER       # everything Tracker is configured with


@dataclass(frozen=True)
class TrackerConfig:
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)
    marker_size_m: float = TRACK['marker_size'].default
    size_tolerance: float = 0.15          # a marker whose side on the plane is off by more is refused
    lost_after_s: float = TRACK['lost_timeout'].default   # without a measurement for this long the track is lost
    search_sigmas: float = 4.0            # search window: prediction +- this many sigmas ...
    search_margin_px: float = 8.0         # ... plus the marker's half diagonal and this margin
    restart_after_rejections: int = 3     # gate refusals in a row that restart the track


def tracker_config(values):
    """The TrackerConfig of checked TRACKER values (TRACKER.check)."""
    return TrackerConfig(detector=detector_config(values), filter=filter_config(values),
                         marker_size_m=values['marker_size'], lost_after_s=values['lost_timeout'])


def tracker_from(values):
    """The Tracker of checked TRACKER values, on the calibration of their calibration_file; ValueError (a
    calib.CalibrationError for the file) says what is wrong."""
    if not values['calibration_file']:
        raise ValueError('calibration_file is required: write one with calibrate_camera (docs/tracker.md)')
    return Tracker(calib.load(values['calibration_file']), tracker_config(values))


@dataclass
class TrackResult:
    stamp_ns: int
    status: str                           # tracking | coasting | lost
    publish: bool = False
    pose: np.ndarray = None               # (x, y, yaw) tank frame, m and rad
    twist: np.ndarray = None              # (v_x, v_y, omega) body frame
    pose_std: np.ndarray = None
    twist_std: np.ndarray = None
    measurement: np.ndarray = None        # the marker's (x, y, yaw) in this frame, before filtering
    correlation: float = float('nan')
    search: str = ''                      # where the marker was found: window | frame
    rejected: str = ''                    # why a detection was not used
    event: str = ''                       # acquired | reacquired | restarted | lost


class Tracker:
    def __init__(self, calibration, config=None):
        self.calibration = calibration
        self.config = config or TrackerConfig()
        self.detector = MarkerDetector(self.config.detector)
        self.filter = PoseFilter(self.config.filter)
        self.status = LOST
        self.last_stamp_ns = None
        self.last_seen_ns = None
        self.side_px = None
        self.rejections = 0
        self.ever_tracked = False

    def process(self, image, stamp_ns):
        """Track one frame captured at stamp_ns (int ns). Raises FrameSizeError for a frame not of the
        calibration's size, ValueError for a stamp not after the last."""
        cal = self.calibration
        if image.shape[1] != cal.image_width or image.shape[0] != cal.image_height:
            raise FrameSizeError(f'frame is {image.shape[1]}x{image.shape[0]}, the calibration is for '
                                 f'{cal.image_width}x{cal.image_height}: frame dropped')
        stamp_ns = int(stamp_ns)
        if self.last_stamp_ns is not None and stamp_ns <= self.last_stamp_ns:
            raise ValueError(f'frame stamp {stamp_ns} ns is not after the previous frame ({self.last_stamp_ns} ns)')
        self.last_stamp_ns = stamp_ns
        result = TrackResult(stamp_ns, self.status)
        det = None
        if self.filter.initialised:
            roi = self._window(stamp_ns, image.shape)
            if roi is not None:
                det = self.detector.detect(image, roi)
                result.search = 'window'
        if det is None:
            det = self.detector.detect(image, expected_side_px=self._expected_side_px())
            result.search = 'frame'
        if det is not None:
            self._measure(result, det, stamp_ns)
        if not result.publish:
            result.search = result.search if det is not None else ''
            if self.status != LOST and (self.last_seen_ns is None
                                        or stamp_ns - self.last_seen_ns > self.config.lost_after_s * 1e9):
                self.status = LOST
                self.filter.reset()
                result.event = 'lost'
            elif self.status == TRACKING:
                self.status = COASTING
        result.status = self.status
        return result

    # --- steps ------------------------------------------------------------------------------
    def _window(self, stamp_ns, shape):
        h, w = shape[:2]
        s, _ = self.filter.predicted(stamp_ns)
        centre = self.calibration.tank_to_pixels(np.array([s[:2]]))[0]
        if not np.all(np.isfinite(centre)):
            return None
        m_per_px = self.calibration.metres_per_pixel(s[:2])
        sigma_px = self.filter.position_std_at(stamp_ns) / max(m_per_px, 1e-9)
        half = (self.side_px or 20.0) * 0.75 + self.config.search_sigmas * sigma_px + self.config.search_margin_px
        if half > 0.3 * max(w, h):
            return None                                       # as good as the whole frame
        u, v = centre
        return (u - half, v - half, u + half + 1, v + half + 1)

    def _expected_side_px(self):
        if self.side_px is not None:
            return self.side_px
        centre = (self.calibration.image_width / 2.0, self.calibration.image_height / 2.0)
        xy = self.calibration.pixels_to_tank(np.array([centre]))[0]
        return self.config.marker_size_m / self.calibration.metres_per_pixel(xy)

    def _measure(self, result, det, stamp_ns):
        c = self.config
        corners = self.calibration.pixels_to_tank(det.corners)
        (x, y), yaw, side = marker_pose_in_tank(corners)
        result.correlation = det.correlation
        if not (abs(side - c.marker_size_m) <= c.size_tolerance * c.marker_size_m):
            result.rejected = f'marker side {side * 1000:.1f} mm on the plane, expected {c.marker_size_m * 1000:.1f} mm'
            return
        z = np.array([x, y, yaw])
        result.measurement = z
        if not self.filter.initialised:
            self.filter.start(stamp_ns, z)
            result.event = 'reacquired' if self.ever_tracked else 'acquired'
        else:
            accepted, d2 = self.filter.update(stamp_ns, z)
            if not accepted:
                self.rejections += 1
                if self.rejections < c.restart_after_rejections:
                    result.rejected = f'outside the gate (d^2 = {d2:.1f})'
                    return
                self.filter.start(stamp_ns, z)
                result.event = 'restarted'
        self.rejections = 0
        self.ever_tracked = True
        self.status = TRACKING
        self.last_seen_ns = stamp_ns
        self.side_px = det.side_px
        f = self.filter
        result.publish = True
        result.pose, result.twist = f.pose(), f.twist_body()
        result.pose_std, result.twist_std = f.pose_std(), f.twist_std()


def angle_error(a, b):
    """a - b wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a - b), math.cos(a - b))
