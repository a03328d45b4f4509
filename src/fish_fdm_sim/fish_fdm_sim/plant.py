"""Reference plant: a physics-inspired stand-in for the magnetically actuated fish robot.

No ROS here. Equations, parameters and their reasons are in PLANT.md beside this package.
SI units throughout: m, s, rad, kg, N. The state the plant exposes is what a tracker sees,
the pose (x, y, yaw) in the tank frame and the body twist (u, v, r); the fin angle and its
rate are hidden state carried from one step to the next.
"""

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from fish_core.assets import DEFAULT_ROBOT
from fish_core.limits import FIRMWARE_ON_TIME_MAX_S, FIRMWARE_ON_TIME_MIN_S
from fish_core.tank import TANK_SIZE_M

from .walls import BODY_RADIUS_M, keep_inside_body


@dataclass(frozen=True)
class PlantParams:
    # --- actuation: coil -> magnet -> fin -------------------------------------------------
    dead_time_s: float = 0.08          # coil current rise + magnet stiction: no torque before this
    fin_hold_angle_rad: float = 0.6    # angle the energised coil pulls the fin to (static balance)
    fin_limit_rad: float = 0.75        # mechanical stop of the fin
    fin_natural_freq: float = 9.0      # rad/s, fin + magnet torsional spring
    fin_damping_ratio: float = 1.2     # overdamped in water
    # --- hydrodynamics (body frame, Fossen-style 3 DOF with added mass) -------------------
    mass_surge_kg: float = 0.012
    mass_sway_kg: float = 0.020
    inertia_yaw: float = 4.0e-6        # kg m^2
    thrust_gain: float = 8.0e-5        # N s^2/rad^2: T = k_T * fin_rate^2 * cos(fin)
    sway_gain: float = 4.0e-5          # N s/rad:    Y = -k_Y * fin_rate (tail slap)
    recoil_gain: float = 3.0e-7        # N m s/rad:  N_recoil = -k_N * fin_rate
    rudder_gain: float = 1.5e-3        # N m s/(m rad): N_rudder = k_d * u * fin
    drag_surge_lin: float = 0.010      # N s/m
    drag_surge_quad: float = 0.30      # N s^2/m^2
    drag_sway_lin: float = 0.10
    drag_sway_quad: float = 3.0
    drag_yaw_lin: float = 1.6e-5       # N m s/rad
    drag_yaw_quad: float = 2.0e-6      # N m s^2/rad^2
    # --- timing ----------------------------------------------------------------------------
    link_delay_s: float = 0.02         # radio + firmware before the coils start (robot coasts)
    link_jitter_s: float = 0.01        # uniform extra delay in [0, jitter]
    dt_s: float = 0.001                # integration step inside a control step
    max_on_time_s: float = FIRMWARE_ON_TIME_MAX_S   # the firmware refuses longer on-times
    # --- process noise ---------------------------------------------------------------------
    thrust_noise: float = 0.10         # relative std of each stroke's thrust gain
    yaw_disturbance_std: float = 1.5e-7  # N m, Ornstein-Uhlenbeck disturbance torque (stationary std)
    disturbance_time_s: float = 1.0    # correlation time of the disturbance
    # --- measurement noise (what a tracker adds) -------------------------------------------
    position_noise_m: float = 0.0005
    yaw_noise_rad: float = math.radians(0.5)
    velocity_noise_m_s: float = 0.001
    yaw_rate_noise_rad_s: float = 0.01
    # --- disturbances (PLANT.md, "Disturbances"; all off by default, each on by its own parameter) -----------
    current_x_m_s: float = 0.0         # uniform water current in the tank frame (m/s): drag acts on the
    current_y_m_s: float = 0.0         # body's velocity through the water, not over the ground
    circulation_m_s: float = 0.0       # circulation around the tank centre, counter-clockwise: water speed at
    circulation_radius_m: float = 0.2  # this radius; a Rankine vortex (rigid inside it, falling as 1/r outside)
    battery_fade_s: float = 0.0        # thrust falls linearly with plant time to battery_floor at this time
    battery_floor: float = 0.6         # (a sagging battery), then stays there; 0: no fade
    thrust_step_at: int = 0            # from this step on (1 = the first) thrust x thrust_step_factor; 0: never
    thrust_step_factor: float = 0.6
    # --- tank --------------------------------------------------------------------------------
    tank_size_m: float = TANK_SIZE_M   # fish_core.tank
    body_radius_m: float = BODY_RADIUS_M   # the centre stays this far from the walls (fish_fdm_sim.walls)

    def noiseless(self):
        """The same plant without process or measurement noise (for tests and ground truth)."""
        return replace(self, thrust_noise=0.0, yaw_disturbance_std=0.0, link_jitter_s=0.0,
                       position_noise_m=0.0, yaw_noise_rad=0.0, velocity_noise_m_s=0.0,
                       yaw_rate_noise_rad_s=0.0)

    def as_dict(self):
        return asdict(self)

    def thrust_factor(self, time_s, step):
        """The battery's and the thrust step's factor on k_T at plant time time_s, in step `step` (1-based)."""
        factor = 1.0
        if self.battery_fade_s > 0.0:
            factor *= 1.0 - (1.0 - self.battery_floor) * min(1.0, time_s / self.battery_fade_s)
        if self.thrust_step_at > 0 and step >= self.thrust_step_at:
            factor *= self.thrust_step_factor
        return factor

    def water(self, x, y):
        """The water's velocity (m/s, tank frame) at (x, y): the uniform current plus the circulation."""
        wx, wy = self.current_x_m_s, self.current_y_m_s
        if self.circulation_m_s:
            c = 0.5 * self.tank_size_m
            dx, dy = x - c, y - c
            r = math.hypot(dx, dy)
            if r > 1e-9:
                R = self.circulation_radius_m
                speed = self.circulation_m_s * (r / R if r <= R else R / r)
                wx -= speed * dy / r
                wy += speed * dx / r
        return wx, wy

    @property
    def has_current(self):
        return bool(self.current_x_m_s or self.current_y_m_s or self.circulation_m_s)


# run_sim.py --disturbance NAME[,NAME]: the disturbances with their documented magnitudes (PLANT.md,
# "Disturbances"), set from the default robot's motion and the session length, never from a controller's result.
# The current is ~0.3x the default robot's steady speed (17.6 mm/s at 550, 550 ms); the battery fades to 60 % over
# a 5-episode session of the default robot (SESSION_S, measured in PLANT.md).
SESSION_S = 190.0
DISTURBANCES = {
    'current': {'current_x_m_s': 0.005},
    'circulation': {'circulation_m_s': 0.005},
    'battery': {'battery_fade_s': SESSION_S, 'battery_floor': 0.6},
    'thrust_step': {'thrust_step_at': 10, 'thrust_step_factor': 0.6},
}


DISTURBANCE_FIELDS = ('current_x_m_s', 'current_y_m_s', 'circulation_m_s', 'circulation_radius_m', 'battery_fade_s',
                      'battery_floor', 'thrust_step_at', 'thrust_step_factor')


def disturbed(params):
    """Whether any disturbance of `params` is on."""
    return params.has_current or params.battery_fade_s > 0.0 or params.thrust_step_at > 0


def with_disturbances(params, names):
    """`params` with the disturbances `names` (DISTURBANCES) on; ValueError naming the known ones for another."""
    changes = {}
    for name in names:
        if name not in DISTURBANCES:
            raise ValueError(f'unknown disturbance {name!r}: one of {", ".join(DISTURBANCES)}')
        changes.update(DISTURBANCES[name])
    return replace(params, **changes)


# The robot variants (PLANT.md, "Robot variants"): the reference plant and two robots whose fin
# pushes harder or softer. One parameter differs, the thrust gain k_T, scaled so that the steady speed
# under a repeated (550, 550) ms action is about 0.5x and 2x the reference plant's (measured with
# steady_step; drag is partly quadratic, so the speed does not scale with k_T one to one).
THRUST_SCALE = {DEFAULT_ROBOT: 1.0, 'slow': 0.4, 'fast': 2.75}
ROBOTS = {name: replace(PlantParams(), thrust_gain=PlantParams.thrust_gain * scale)
          for name, scale in THRUST_SCALE.items()}


def robot_params(name):
    """The PlantParams of the robot variant `name` (ROBOTS); ValueError naming the variants for another."""
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise ValueError(f'unknown robot {name!r}: one of {", ".join(ROBOTS)}') from None


def steady_step(params, left_on_time_s, right_on_time_s, steps=30, settle=10):
    """(travel per step in m, speed in m/s, turn per step in rad) of the noise-free plant `params`
    repeating one action from rest, far from any wall, averaged over the steps after the first `settle`."""
    plant = Plant(replace(params.noiseless(), tank_size_m=100.0))
    plant.reset((50.0, 50.0, 0.0))
    poses, durations = [], []
    for _ in range(steps):
        r = plant.step(left_on_time_s, right_on_time_s)
        poses.append(r.pose.copy())
        durations.append(r.duration_s)
    poses = np.array(poses[settle:])
    travel = float(np.mean(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)))
    return travel, travel / float(np.mean(durations[settle + 1:])), float(np.mean(np.diff(poses[:, 2])))


@dataclass
class PlantState:
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    u: float = 0.0          # surge velocity, body frame
    v: float = 0.0          # sway velocity, body frame
    r: float = 0.0          # yaw rate
    fin: float = 0.0        # hidden: fin angle (positive = to the robot's left)
    fin_rate: float = 0.0   # hidden
    disturbance: float = 0.0  # hidden: current yaw disturbance torque
    wall_contact: bool = False

    def pose(self):
        return np.array([self.x, self.y, self.yaw])

    def twist(self):
        return np.array([self.u, self.v, self.r])


@dataclass
class StepResult:
    duration_s: float            # link delay + left on-time + right on-time
    pose: np.ndarray             # true pose (x, y, yaw) at the end of the step
    twist: np.ndarray            # true body twist (u, v, r) at the end of the step
    measured_pose: np.ndarray    # with measurement noise
    measured_twist: np.ndarray
    wall_contact: bool           # the body touched a wall during the step
    stroke_rad: tuple = field(default=(0.0, 0.0))  # fin travel of the left and right phases
    # only with step(..., sample_period_s=T): true state at the plant times k*T inside the step,
    # (t_s (n,), pose (n, 3), twist (n, 3)), e.g. the capture times of a 30 Hz camera
    samples: tuple = None


class Plant:
    """Seeded reference plant. `step(b, d)` runs the left coil for b seconds, then the right for d."""

    def __init__(self, params=None, seed=0):
        self.params = params or PlantParams()
        self.rng = np.random.default_rng(seed)
        self.state = PlantState()
        self.time_s = 0.0
        self.steps = 0          # control steps run (the thrust step counts them); a reset keeps it, as it keeps time

    def reset(self, pose, twist=(0.0, 0.0, 0.0), fin=0.0):
        x, y, yaw = (float(p) for p in pose)
        u, v, r = (float(t) for t in twist)
        self.state = PlantState(x=x, y=y, yaw=yaw, u=u, v=v, r=r, fin=float(fin))
        self._keep_inside()
        return self.measure()

    def measure(self):
        """Noisy (pose, twist) as a tracker would report them."""
        p, s = self.params, self.state
        n = self.rng.standard_normal(6)
        pose = s.pose() + n[:3] * (p.position_noise_m, p.position_noise_m, p.yaw_noise_rad)
        twist = s.twist() + n[3:] * (p.velocity_noise_m_s, p.velocity_noise_m_s, p.yaw_rate_noise_rad_s)
        return pose, twist

    def step(self, left_on_time_s, right_on_time_s, sample_period_s=None):
        """Run one control step; return the StepResult at its end.

        With sample_period_s (s), the result also carries the true state at every plant time
        k * sample_period_s (k integer) with t_start < t <= t_end, linearly interpolated between the
        1 ms integration substeps. Sampling only observes: the step's outcome and the random
        stream are the same with and without it.
        """
        p = self.params
        if sample_period_s is not None and not (math.isfinite(sample_period_s) and sample_period_s > 0.0):
            raise ValueError(f'sample_period_s must be a positive number of seconds, got {sample_period_s!r}')
        trace = None if sample_period_s is None else [(0.0, *self.state.pose(), *self.state.twist())]
        for name, t in (('left', left_on_time_s), ('right', right_on_time_s)):
            if not (math.isfinite(t) and FIRMWARE_ON_TIME_MIN_S <= t <= p.max_on_time_s):
                raise ValueError(f'{name} on-time {t!r} s is outside [{FIRMWARE_ON_TIME_MIN_S}, {p.max_on_time_s}] s')
        delay = p.link_delay_s + p.link_jitter_s * self.rng.random()
        self.steps += 1
        self.state.wall_contact = False
        self._phase(delay, coil=0.0, trace=trace)
        f0 = self.state.fin
        self._phase(left_on_time_s, coil=+1.0, trace=trace)
        f1 = self.state.fin
        self._phase(right_on_time_s, coil=-1.0, trace=trace)
        f2 = self.state.fin
        duration = delay + left_on_time_s + right_on_time_s
        t_start = self.time_s
        self.time_s += duration
        pose, twist = self.measure()
        samples = None if trace is None else _resample(trace, t_start, self.time_s, sample_period_s)
        return StepResult(duration, self.state.pose(), self.state.twist(), pose, twist,
                          self.state.wall_contact, (f1 - f0, f2 - f1), samples)

    def coast(self, duration_s, sample_period_s=None):
        """Let the robot drift for duration_s with both coils off (between commands, in real time).

        Returns the true (t_s, pose, twist) samples at the plant times k * sample_period_s inside
        the interval (None without sample_period_s), like step()."""
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f'coast duration must be a non-negative number of seconds, got {duration_s!r}')
        trace = None if sample_period_s is None else [(0.0, *self.state.pose(), *self.state.twist())]
        self._phase(duration_s, coil=0.0, trace=trace)
        t_start = self.time_s
        self.time_s += duration_s
        return None if trace is None else _resample(trace, t_start, self.time_s, sample_period_s)

    # --- integration -----------------------------------------------------------------------
    def _phase(self, duration_s, coil, trace=None):
        """Integrate one coil phase (coil = +1 left, -1 right, 0 off) with semi-implicit Euler.

        trace, when given, gets (time since the step start, x, y, yaw, u, v, r) after each substep.
        """
        p, s = self.params, self.state
        n = int(round(duration_s / p.dt_s))
        if n == 0:
            return
        dt = duration_s / n
        gain = p.thrust_gain * max(0.0, 1.0 + p.thrust_noise * self.rng.standard_normal()) \
            * p.thrust_factor(self.time_s, self.steps)
        wn2 = p.fin_natural_freq ** 2
        c_fin = 2.0 * p.fin_damping_ratio * p.fin_natural_freq
        dead_steps = int(round(p.dead_time_s / dt))
        # exact discretisation of the OU disturbance over dt
        a_ou = math.exp(-dt / p.disturbance_time_s)
        b_ou = p.yaw_disturbance_std * math.sqrt(1.0 - a_ou * a_ou)
        noise = self.rng.standard_normal(n) * b_ou if b_ou > 0 else np.zeros(n)
        t0 = trace[-1][0] if trace is not None else 0.0
        current = p.has_current
        for i in range(n):
            target = coil * p.fin_hold_angle_rad if i >= dead_steps else 0.0
            # fin: damped torsional spring pulled towards the coil's hold angle (0 when off)
            fin_acc = wn2 * (target - s.fin) - c_fin * s.fin_rate
            s.fin_rate += fin_acc * dt
            s.fin += s.fin_rate * dt
            if abs(s.fin) > p.fin_limit_rad:
                s.fin = math.copysign(p.fin_limit_rad, s.fin)
                s.fin_rate = 0.0
            s.disturbance = a_ou * s.disturbance + noise[i]
            c, sn = math.cos(s.yaw), math.sin(s.yaw)
            ur, vr = s.u, s.v                 # the velocity through the water (relative to a current)
            if current:
                wx, wy = p.water(s.x, s.y)
                ur, vr = s.u - (c * wx + sn * wy), s.v - (-sn * wx + c * wy)
            thrust = gain * s.fin_rate * s.fin_rate * math.cos(s.fin)
            sway = -p.sway_gain * s.fin_rate
            moment = -p.recoil_gain * s.fin_rate + p.rudder_gain * ur * s.fin + s.disturbance
            du = (thrust + p.mass_sway_kg * s.v * s.r
                  - p.drag_surge_lin * ur - p.drag_surge_quad * ur * abs(ur)) / p.mass_surge_kg
            dv = (sway - p.mass_surge_kg * s.u * s.r
                  - p.drag_sway_lin * vr - p.drag_sway_quad * vr * abs(vr)) / p.mass_sway_kg
            dr = (moment - p.drag_yaw_lin * s.r - p.drag_yaw_quad * s.r * abs(s.r)) / p.inertia_yaw
            s.u += du * dt
            s.v += dv * dt
            s.r += dr * dt
            s.x += (c * s.u - sn * s.v) * dt
            s.y += (sn * s.u + c * s.v) * dt
            s.yaw += s.r * dt
            self._keep_inside()
            if trace is not None:
                trace.append((t0 + (i + 1) * dt, s.x, s.y, s.yaw, s.u, s.v, s.r))

    def _keep_inside(self):
        """Walls (fish_fdm_sim.walls, shared with the FDM robot): the body centre stays body_radius from each
        wall; the velocity component into a wall is lost."""
        p, s = self.params, self.state
        s.x, s.y, s.u, s.v, contact = keep_inside_body(s.x, s.y, s.yaw, s.u, s.v, p.tank_size_m, p.body_radius_m)
        s.wall_contact = s.wall_contact or contact


def _resample(trace, t_start, t_end, period):
    """Substep trace -> (t, pose, twist) at the plant times k * period in (t_start, t_end]."""
    k0 = math.floor(t_start / period) + 1
    k1 = math.floor(t_end / period)
    times = np.arange(k0, k1 + 1, dtype=float) * period
    times = times[(times > t_start) & (times <= t_end)]
    arr = np.asarray(trace, dtype=float)
    local = arr[:, 0] * ((t_end - t_start) / arr[-1, 0]) if arr[-1, 0] > 0 else arr[:, 0]
    values = np.stack([np.interp(times - t_start, local, arr[:, j]) for j in range(1, 7)], axis=-1)
    return times, values[:, :3].reshape(-1, 3), values[:, 3:].reshape(-1, 3)
