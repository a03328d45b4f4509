"""Constant-velocity Kalman filter on the planar pose (x, y, yaw): smoothed pose, body twist, covariance.

No ROS here. State s = (x, y, yaw, vx, vy, omega): position and heading in the tank frame (yaw kept
continuous, unwrapped), velocity in the tank frame. The motion model is a white-noise acceleration
(continuous white noise of spectral density q on the second derivative of each coordinate), so a
frame's prediction needs only the time since the last one: frames need not be evenly spaced.
Measurements are the marker's (x, y, yaw); the heading innovation is wrapped to (-pi, pi], which
unwraps the heading across +-pi. The output twist is the filter's velocity turned into the body
frame (x forward, y left), with its covariance turned the same way.
"""

import math
from dataclasses import dataclass

import numpy as np

from fish_core.frames import wrap_angle
from fish_core.schema import Param, Schema

# defaults chosen on the synthetic camera, seed 7 (the benchmark reports other seeds), for a low velocity
# error with a reported covariance that is not optimistic: the per-frame noise there is ~0.02-0.03 mm and
# ~0.1 deg; position_noise sits above it, the gate leaves room for noisier cameras
FILTER = Schema('tracker filter', [
    Param('position_noise', 5e-5, "filter: measurement noise of one frame's marker position", unit='m',
          lo=1e-6, hi=0.05, read_only=True),
    Param('heading_noise', 0.003, "filter: measurement noise of one frame's heading", unit='rad',
          lo=1e-5, hi=0.5, read_only=True),
    Param('acceleration_noise', 1e-4, 'filter process noise: white acceleration of x and y', unit='m^2/s^3',
          lo=1e-6, hi=100.0, read_only=True),
    Param('yaw_acceleration_noise', 0.2, 'filter process noise: white angular acceleration', unit='rad^2/s^3',
          lo=1e-6, hi=1000.0, read_only=True),
])


@dataclass(frozen=True)
class FilterConfig:
    position_std_m: float = FILTER['position_noise'].default        # measurement noise of one frame's position
    yaw_std_rad: float = FILTER['heading_noise'].default            # ... and heading
    accel_psd: float = FILTER['acceleration_noise'].default         # q of x and y, m^2/s^3 (white-noise acceleration)
    yaw_accel_psd: float = FILTER['yaw_acceleration_noise'].default  # q of yaw, rad^2/s^3
    initial_speed_std_m_s: float = 0.05   # velocity uncertainty when a track starts
    initial_yaw_rate_std_rad_s: float = 1.0
    gate_chi2: float = 30.0               # Mahalanobis gate on (x, y, yaw) (chi^2, 3 dof: 99.9 % is 16.3)


def filter_config(values):
    """The FilterConfig of checked FILTER values (FILTER.check)."""
    return FilterConfig(position_std_m=values['position_noise'], yaw_std_rad=values['heading_noise'],
                        accel_psd=values['acceleration_noise'], yaw_accel_psd=values['yaw_acceleration_noise'])


class PoseFilter:
    def __init__(self, config=None):
        self.config = config or FilterConfig()
        self.s = np.zeros(6)
        self.p = np.eye(6)
        self.stamp_ns = None

    @property
    def initialised(self):
        return self.stamp_ns is not None

    def reset(self):
        self.stamp_ns = None

    def start(self, stamp_ns, z):
        """Start a track at measurement z = (x, y, yaw): position known, velocity not."""
        c = self.config
        self.s = np.array([z[0], z[1], z[2], 0.0, 0.0, 0.0], dtype=float)
        self.p = np.diag([c.position_std_m ** 2, c.position_std_m ** 2, c.yaw_std_rad ** 2,
                          c.initial_speed_std_m_s ** 2, c.initial_speed_std_m_s ** 2,
                          c.initial_yaw_rate_std_rad_s ** 2])
        self.stamp_ns = int(stamp_ns)

    def predicted(self, stamp_ns):
        """(state, covariance) predicted to stamp_ns without changing the filter."""
        dt = (int(stamp_ns) - self.stamp_ns) * 1e-9
        f = np.eye(6)
        f[0, 3] = f[1, 4] = f[2, 5] = dt
        q = np.zeros((6, 6))
        for i, psd in ((0, self.config.accel_psd), (1, self.config.accel_psd), (2, self.config.yaw_accel_psd)):
            q[i, i] = psd * dt ** 3 / 3.0
            q[i, i + 3] = q[i + 3, i] = psd * dt ** 2 / 2.0
            q[i + 3, i + 3] = psd * dt
        return f @ self.s, f @ self.p @ f.T + q

    def update(self, stamp_ns, z, gate=True):
        """Predict to stamp_ns and fuse z = (x, y, yaw). Returns (accepted, mahalanobis d^2).

        Rejected measurements (outside the gate) leave the filter as it was. A stamp not after the
        previous one raises ValueError: capture times must increase.
        """
        if not self.initialised:
            raise RuntimeError('start() the filter before update()')
        if int(stamp_ns) <= self.stamp_ns:
            raise ValueError(f'stamp {stamp_ns} ns is not after the previous {self.stamp_ns} ns')
        c = self.config
        s, p = self.predicted(stamp_ns)
        nu = np.array([z[0] - s[0], z[1] - s[1], wrap_angle(float(z[2]) - s[2])])
        r = np.diag([c.position_std_m ** 2, c.position_std_m ** 2, c.yaw_std_rad ** 2])
        smat = p[:3, :3] + r
        sinv = np.linalg.inv(smat)
        d2 = float(nu @ sinv @ nu)
        if gate and d2 > c.gate_chi2:
            return False, d2
        k = p[:, :3] @ sinv
        self.s = s + k @ nu
        ikh = np.eye(6)
        ikh[:, :3] -= k
        self.p = ikh @ p @ ikh.T + k @ r @ k.T          # Joseph form: stays symmetric positive definite
        self.stamp_ns = int(stamp_ns)
        return True, d2

    # --- output -----------------------------------------------------------------------------
    def pose(self):
        """(x, y, yaw) with yaw wrapped to (-pi, pi]."""
        return np.array([self.s[0], self.s[1], wrap_angle(float(self.s[2]))])

    def twist_body(self):
        """(v_x, v_y, omega) in the body frame."""
        c, sn = math.cos(self.s[2]), math.sin(self.s[2])
        vx, vy = self.s[3], self.s[4]
        return np.array([c * vx + sn * vy, -sn * vx + c * vy, self.s[5]])

    def pose_std(self):
        return np.sqrt(np.diag(self.p)[:3])

    def twist_std(self):
        """Standard deviations of the body-frame twist (velocity covariance turned into the body frame)."""
        c, sn = math.cos(self.s[2]), math.sin(self.s[2])
        rot = np.array([[c, sn], [-sn, c]])               # world -> body
        cov = rot @ self.p[3:5, 3:5] @ rot.T
        return np.sqrt(np.array([cov[0, 0], cov[1, 1], self.p[5, 5]]))

    def position_std_at(self, stamp_ns):
        """Predicted 1-sigma position uncertainty (m) at stamp_ns (for the search window)."""
        _, p = self.predicted(stamp_ns)
        return float(math.sqrt(max(p[0, 0], p[1, 1])))
