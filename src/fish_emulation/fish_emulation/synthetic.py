"""Synthetic overhead camera: renders the tank and the robot for a given pose and time.

No ROS here. The model (docs/tracker.md, "The synthetic camera") in short:

- geometry: a 600 x 600 mm tank (8 mm acrylic walls, rim 150 mm above the floor, water 100 mm
  deep) on a table; the robot floats with its back 105 mm above the floor, a 20 mm ArUco marker
  (DICT_4X4_50 id 0) on a white patch on its orange body; four 30 mm corner markers on brackets at
  rim height for the calibration.
- camera: 640 x 480 pinhole, f = 560 px, principal point off centre, barrel distortion
  (k1 = -0.10, k2 = 0.02); lens about 0.9 m above the floor, optical axis 4 degrees off vertical,
  rolled 1.5 degrees against the tank's axes.
- image formation: every pixel integrates 4 x 4 sub-samples of the scene (area sampling); the
  robot is rendered at several instants over a 12 ms exposure centred on the capture time (motion
  blur); lens blur (Gaussian PSF); lighting = slow drift of the global level, a moving gradient,
  abrupt dips (a lamp switched, a cloud), vignetting and a glare spot; sensor noise = read noise
  plus shot noise, quantised to 8 bits; occlusions = a hand reaching over the robot and back
  (opaque, out of focus) or a shadow passing over it.

Every random choice comes from the seed: events (occlusions, dips) from (seed, 30 s block), the
sensor noise of a frame from the seed's bank of unit noise read at an offset drawn from (seed, its
time in microseconds), so a frame depends only on (seed, t, pose, twist) and render() can serve a
live emulation. It does so in ~4 ms on one core: the empty scene's exposure is precomputed (the
lighting is a gain times fixed images, the lens blur linear) and only the robot's neighbourhood is
exposed anew; a hand or shadow in view exposes the whole frame, the reference both paths agree with.

Not modelled: refraction of the floor seen through the water (nothing measured lies under water),
waves and caustics, rolling shutter, Bayer demosaicing, auto exposure.
"""

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache

import cv2
import numpy as np

from fish_core.limits import PAPER_ON_TIME_RANGE_S
from fish_core.schema import Param, Schema
from fish_tracker.camera_model import Camera, Intrinsics, look_at_rotation
from fish_tracker.markers import DEFAULT_CORNER_MARKERS, DEFAULT_DICTIONARY, marker_bits, robot_marker_corners_body

WATER_TINT = np.array([0.93, 0.90, 0.78])     # BGR transmission seen through ~0.1 m of water (red absorbed)


@dataclass(frozen=True)
class SceneConfig:
    """Geometry of tank, robot and camera (SI units; heights above the tank floor)."""

    tank_size_m: float = 0.6
    wall_thickness_m: float = 0.008
    wall_height_m: float = 0.15
    water_depth_m: float = 0.10
    robot_top_m: float = 0.105             # the robot's back, where its marker is
    marker_size_m: float = 0.020
    marker_id: int = 0
    dictionary: str = DEFAULT_DICTIONARY
    corner_markers: tuple = DEFAULT_CORNER_MARKERS
    width: int = 640
    height: int = 480
    focal_px: float = 560.0
    principal_point: tuple = (322.5, 236.0)
    distortion: tuple = (-0.10, 0.02, 0.0, 0.0, 0.0)
    look_at: tuple = (0.30, 0.30)          # where the optical axis meets the robot plane
    lens_distance_m: float = 0.79          # lens to look_at along the axis (lens ~0.89 m above the floor)
    tilt_deg: float = 4.0                  # optical axis from vertical
    tilt_azimuth_deg: float = 35.0         # direction of the tilt in the tank frame
    roll_deg: float = 1.5                  # image axes against the tank's

    def intrinsics(self):
        k = np.array([[self.focal_px, 0.0, self.principal_point[0]],
                      [0.0, self.focal_px, self.principal_point[1]], [0.0, 0.0, 1.0]])
        return Intrinsics(self.width, self.height, k, np.array(self.distortion, dtype=float))

    def camera(self):
        tilt, az = math.radians(self.tilt_deg), math.radians(self.tilt_azimuth_deg)
        axis = np.array([math.sin(tilt) * math.cos(az), math.sin(tilt) * math.sin(az), -math.cos(tilt)])
        target = np.array([self.look_at[0], self.look_at[1], self.robot_top_m])
        return Camera(self.intrinsics(), look_at_rotation(axis, math.radians(self.roll_deg)),
                      target - self.lens_distance_m * axis)


@dataclass(frozen=True)
class EffectsConfig:
    """Image degradations. `clean()` turns all of them off (ideal camera, for tests)."""

    exposure_s: float = 0.012
    exposure_samples: int = 5
    psf_sigma_px: float = 0.7
    white_dn: float = 225.0                # grey level of a white surface at nominal light
    read_noise_dn: float = 2.0
    shot_noise_dn: float = 0.08            # noise variance per grey level of signal
    vignetting: float = 0.25               # relative fall-off in the image corners
    light_drift: float = 0.15              # amplitude of the slow global drift
    light_drift_period_s: float = 11.0
    light_gradient: float = 0.10           # amplitude of a spatial gradient turning once per 40 s
    dip_rate_hz: float = 1.0 / 15.0        # abrupt light dips: a lamp switched, a cloud
    dip_depth: float = 0.35
    dip_duration_s: tuple = (1.5, 4.0)
    glare_dn: float = 60.0                 # reflection of a lamp on the water
    glare_px: tuple = (215.0, 300.0)
    glare_sigma_px: float = 18.0
    occlusion_rate_hz: float = 0.2         # one hand or shadow every 5 s on average
    hand_share: float = 0.6
    hand_duration_s: tuple = (0.6, 1.2)
    hand_height_m: float = 0.30
    shadow_duration_s: tuple = (0.6, 1.4)
    shadow_depth: float = 0.55
    occlusion_start_s: float = 1.0         # no event before this time

    def clean(self):
        return replace(self, exposure_samples=1, psf_sigma_px=0.0, read_noise_dn=0.0, shot_noise_dn=0.0,
                       vignetting=0.0, light_drift=0.0, light_gradient=0.0, dip_rate_hz=0.0, glare_dn=0.0,
                       occlusion_rate_hz=0.0)

    def without_occlusions(self):
        return replace(self, occlusion_rate_hz=0.0)


# camera_emulator's parameters: the synthetic camera looking at an emulated robot
CAMERA = Schema('emulated camera', [
    Param('seed', 0, 'seed of the sensor noise, lighting changes and random occlusions', lo=0, hi=2**31 - 1,
          read_only=True),
    Param('occlusion_rate', 0.0, 'random hand or shadow passes; 0 = only on request (~/occlude)', unit='1/s',
          lo=0.0, hi=10.0, read_only=True),
    Param('clean', False, 'an ideal camera: no blur, noise, lighting changes or occlusions', read_only=True),
    Param('occlusion_duration', 1.5, 'how long ~/occlude hides the robot', unit='s', lo=0.0, hi=60.0,
          read_only=True),
    Param('image_reliability', 'reliable', "QoS of image_raw (KEEP_LAST, depth 5): 'reliable' is what tracker_node "
          "subscribes with by default", choices=('reliable', 'best_effort'), read_only=True),
    Param('frame_id', 'camera', 'header.frame_id of the images', read_only=True),
])


def camera_effects(values):
    """The EffectsConfig of checked CAMERA values."""
    return EffectsConfig().clean() if values['clean'] else EffectsConfig(occlusion_rate_hz=values['occlusion_rate'])


@dataclass
class FrameInfo:
    """What the renderer knows about one frame (the ground truth beside the image)."""

    t_s: float
    hand_cover: float = 0.0        # share of the robot's marker hidden by a hand (area, alpha-weighted)
    hand_cover_max: float = 0.0    # the largest hand opacity on the marker (0 = fully visible)
    shadow: float = 0.0            # mean light lost to a shadow on the marker (0-1)
    light_gain: float = 1.0        # global light level
    marker_px: np.ndarray = field(default_factory=lambda: np.zeros((4, 2)))  # true marker corners (pixels)


@dataclass(frozen=True)
class Event:
    kind: str          # 'hand' or 'shadow' or 'dip'
    t0: float
    duration: float
    direction: float   # rad, direction the hand reaches in / the shadow moves
    offset: float      # m, lateral offset of the path from the robot
    depth: float = 0.0


BLOCK_S = 30.0


class SyntheticCamera:
    """Render frames of the tank with the robot at a given pose and time.

        cam = SyntheticCamera(seed=0)
        image, info = cam.render(t_s, pose=(x, y, yaw), twist=(u, v, r))   # BGR uint8, FrameInfo
        image, _ = cam.render(0.0, pose=None)                              # the empty tank
    """

    SUPERSAMPLE = 4

    def __init__(self, scene=None, effects=None, seed=0, events=None):
        """events: a fixed list of Event (occlusions, light dips) instead of the seeded schedule."""
        self.scene = scene or SceneConfig()
        self.fixed_events = None if events is None else list(events)
        self.effects = effects or EffectsConfig()
        self.seed = int(seed)
        self.camera = self.scene.camera()
        self.intrinsics = self.camera.intrinsics
        self._check_view()
        static = _static_scene(self.scene)
        self.albedo = static['albedo']              # (H, W, 3) float32, distorted image
        # (H, W, 2) tank x, y where each pixel's ray meets the robot plane, float32 relative to the tank centre
        self.robot_plane_origin = (self.scene.tank_size_m / 2.0, self.scene.tank_size_m / 2.0)
        self.robot_plane = (static['robot_plane'] - self.robot_plane_origin).astype(np.float32)
        self.texture, self.tex_origin, self.tex_ppm = _robot_texture(self.scene)
        th, tw = self.texture.shape[:2]
        xa, ya = self.tex_origin
        xb, yb = xa + tw / self.tex_ppm, ya - th / self.tex_ppm
        self.tex_box = np.array([[xa, ya], [xb, ya], [xb, yb], [xa, yb]])
        h, w = self.scene.height, self.scene.width
        v, u = np.mgrid[0:h, 0:w].astype(np.float32)
        un, vn = (u - w / 2.0) / (w / 2.0), (v - h / 2.0) / (h / 2.0)
        self._un, self._vn = un, vn
        self._vignette = (1.0 - self.effects.vignetting * (un * un + vn * vn) / 2.0).astype(np.float32)
        gu, gv = self.effects.glare_px
        self._glare = np.exp(-((u - gu) ** 2 + (v - gv) ** 2) / (2.0 * self.effects.glare_sigma_px ** 2))
        self._glare = self._glare.astype(np.float32)
        self._blocks = {}
        self._skin = None                          # colour of a hand over the scene, when there is one
        self._texture_pm = np.concatenate([self.texture[..., :3] * self.texture[..., 3:4], self.texture[..., 3:]], 2)
        self._background = self._background_terms()
        e = self.effects
        self._noisy = e.read_noise_dn > 0 or e.shot_noise_dn > 0
        self._noise_bank = _noise_bank(self.seed, h, 3 * w) if self._noisy else None
        self._sigma_lut = np.sqrt(e.read_noise_dn ** 2 + e.shot_noise_dn * np.arange(256.0)).astype(np.float32)

    # --- public ------------------------------------------------------------------------------
    def render(self, t_s, pose, twist=(0.0, 0.0, 0.0), full_frame=False):
        """The frame captured at t_s (the middle of the exposure), BGR uint8, and its FrameInfo.

        Without a hand or shadow over the scene the frame is the precomputed exposure of the empty
        scene with the robot's neighbourhood exposed anew and pasted in; with one (or full_frame=True,
        the reference) the whole frame is exposed. Both give the same image up to float rounding.
        """
        info = FrameInfo(t_s=float(t_s), light_gain=self.light_gain(t_s))
        layer = None
        if pose is not None:
            pose = np.asarray(pose, dtype=float)
            layer = self._robot_layer(pose, np.asarray(twist, dtype=float))
            info.marker_px = self.marker_pixels(pose)
        events = self.events_at(t_s)
        if not events and not full_frame:
            return self._sense(self._signal_fast(t_s, layer), t_s), info
        albedo = self.albedo.copy()
        if layer is not None:
            _composite(albedo, layer)
        hand = np.zeros(albedo.shape[:2], np.float32)
        shade = np.zeros(albedo.shape[:2], np.float32)
        centre = pose[:2] if pose is not None else np.array(self.scene.look_at)
        for ev in events:
            if ev.kind == 'hand':
                hand = np.maximum(hand, self._hand_mask(ev, t_s, centre))
            elif ev.kind == 'shadow':
                shade = np.maximum(shade, self._shadow_mask(ev, t_s, centre))
        if hand.any():
            if self._skin is None:
                self._skin = np.array([0.50, 0.62, 0.82], np.float32) * (0.9 + 0.1 * self._vn[..., None])
            over = self._skin - albedo
            over *= hand[..., None]
            albedo += over
        image = self._expose(albedo, t_s, shade if shade.any() else None)
        if pose is not None:
            info.hand_cover, info.hand_cover_max = self._coverage(hand, info.marker_px)
            info.shadow = self._coverage(shade, info.marker_px)[0] * self.effects.shadow_depth
        return image, info

    def render_checkerboard(self, t_s, rotation, origin, cols=9, rows=6, square_m=0.03):
        """A frame of a flat checkerboard held in view (for an intrinsic calibration), no robot.

        The board's inner corners are cols x rows, squares square_m; board point (bx, by, 0) is at
        tank point rotation @ (bx, by, 0) + origin. Returns (image, (rows*cols, 3) true corners).
        """
        s = self.SUPERSAMPLE
        h, w = self.scene.height, self.scene.width
        albedo = self.albedo.copy()
        r, o = np.asarray(rotation, float), np.asarray(origin, float)
        n = r[:, 2]
        margin = square_m
        bx0, by0 = -square_m - margin, -square_m - margin
        bx1, by1 = cols * square_m + margin, rows * square_m + margin
        corners3 = o + np.array([[bx, by, 0.0] for bx in (bx0, bx1) for by in (by0, by1)]) @ r.T
        px = self.camera.project(corners3)
        u0, v0 = np.clip(np.floor(px.min(axis=0)).astype(int) - 1, 0, (w, h))
        u1, v1 = np.clip(np.ceil(px.max(axis=0)).astype(int) + 2, 0, (w, h))
        su = u0 - 0.5 + (np.arange((u1 - u0) * s) + 0.5) / s
        sv = v0 - 0.5 + (np.arange((v1 - v0) * s) + 0.5) / s
        uu, vv = np.meshgrid(su, sv)
        d = self.camera.rays(self.intrinsics.normalized(np.column_stack([uu.ravel(), vv.ravel()])))
        c = self.camera.centre
        lam = ((o - c) @ n) / (d @ n)
        local = (c + lam[:, None] * d - o) @ r
        bx, by = local[:, 0], local[:, 1]
        on = (lam > 0) & (bx >= bx0) & (bx <= bx1) & (by >= by0) & (by <= by1)
        ix, iy = np.floor(bx / square_m).astype(int), np.floor(by / square_m).astype(int)
        black = on & (ix >= -1) & (ix <= cols - 1) & (iy >= -1) & (iy <= rows - 1) & ((ix + iy) % 2 == 0)
        roi = cv2.resize(albedo[v0:v1, u0:u1], ((u1 - u0) * s, (v1 - v0) * s), interpolation=cv2.INTER_NEAREST)
        flat = roi.reshape(-1, 3)
        flat[on] = 0.88
        flat[black] = 0.06
        albedo[v0:v1, u0:u1] = cv2.resize(roi, (u1 - u0, v1 - v0), interpolation=cv2.INTER_AREA)
        grid = np.array([[(i + 1) * square_m, (j + 1) * square_m, 0.0] for j in range(rows) for i in range(cols)])
        grid[:, :2] -= square_m
        return self._expose(albedo, t_s, None), o + grid @ r.T

    def _expose(self, albedo, t_s, shade):
        """Light, lens blur and sensor noise: albedo (H, W, 3) -> 8-bit BGR frame."""
        return self._sense(self._signal(albedo, t_s, shade), t_s)

    def _signal(self, albedo, t_s, shade=None, window=(slice(None), slice(None))):
        """Light and lens blur: the albedo of a window of the frame -> its signal (DN, float32), before noise."""
        e = self.effects
        light = self._lighting(t_s, window)
        if shade is not None:
            light = light * (1.0 - e.shadow_depth * shade)
        img = albedo * (light * e.white_dn)[..., None]
        if e.glare_dn > 0:
            img += (e.glare_dn * self.light_gain(t_s) * self._glare[window])[..., None]
        return _blur(img, e.psf_sigma_px)

    def _background_terms(self):
        """The empty scene's signal, before noise, as three images: at light gain g and gradient (a, b)
        (_gradient) it is g * (B0 + a * Bu + b * Bv). The light is g x vignette x (1 + a un + b vn) and the
        glare g x a fixed spot; the lens blur is linear, so it commutes with that combination."""
        e = self.effects
        lit = self.albedo * (self._vignette * e.white_dn)[..., None]
        b0 = lit + (e.glare_dn * self._glare)[..., None] if e.glare_dn > 0 else lit
        return tuple(_blur(np.ascontiguousarray(x, np.float32), e.psf_sigma_px)
                     for x in (b0, lit * self._un[..., None], lit * self._vn[..., None]))

    def _signal_fast(self, t_s, layer):
        """The signal of a frame without occluders: the precomputed empty scene at this light, and the
        robot's neighbourhood exposed as _signal does for the whole frame (margins beyond the blur's reach)."""
        g = self.light_gain(t_s)
        a, b = self._gradient(t_s)
        b0, bu, bv = self._background
        img = cv2.addWeighted(b0, g, bu, g * a, 0.0)
        cv2.scaleAdd(bv, g * b, img, dst=img)
        if layer is None:
            return img
        h, w = img.shape[:2]
        r = _blur_radius(self.effects.psf_sigma_px)
        u0, v0 = layer[0], layer[1]
        u1, v1 = u0 + layer[2].shape[1], v0 + layer[2].shape[0]
        # window: the robot's ROI grown by 2 r (the pixels its blur reaches and the blur's support of those);
        # kept: the window shrunk by r where it is inside the frame (the frame's own border is the same border)
        wu0, wv0, wu1, wv1 = max(0, u0 - 2 * r), max(0, v0 - 2 * r), min(w, u1 + 2 * r), min(h, v1 + 2 * r)
        window = (slice(wv0, wv1), slice(wu0, wu1))
        albedo = self.albedo[window].copy()
        _composite(albedo, (u0 - wu0, v0 - wv0) + layer[2:])
        sig = self._signal(albedo, t_s, None, window)
        ku0, kv0 = wu0 + r if wu0 > 0 else 0, wv0 + r if wv0 > 0 else 0
        ku1, kv1 = wu1 - r if wu1 < w else w, wv1 - r if wv1 < h else h
        img[kv0:kv1, ku0:ku1] = sig[kv0 - wv0:kv1 - wv0, ku0 - wu0:ku1 - wu0]
        return img

    def _sense(self, img, t_s):
        """Sensor noise and 8-bit quantisation: signal (H, W, 3) float32 -> BGR uint8.

        Read noise and shot noise, sigma = sqrt(read^2 + shot x signal) (from the signal rounded to 1 DN,
        a lookup table), times unit noise read from the seed's noise bank at an offset (and sign) drawn
        from (seed, t): the noise of a frame depends only on (seed, t) and its signal."""
        h = img.shape[0]
        flat = np.ascontiguousarray(img, np.float32).reshape(h, -1)
        if self._noisy:
            rng = np.random.default_rng([self.seed, 7, int(round(t_s * 1e6)) & 0x7FFFFFFFFFFF])
            bank = self._noise_bank
            dv = int(rng.integers(bank.shape[0] - h + 1))
            du = int(rng.integers(bank.shape[1] - flat.shape[1] + 1))
            sign = 1.0 if rng.random() < 0.5 else -1.0
            sigma = cv2.LUT(cv2.convertScaleAbs(flat), self._sigma_lut)        # the signal is >= 0
            noise = cv2.multiply(sigma, bank[dv:dv + h, du:du + flat.shape[1]], scale=sign)
            out = cv2.add(flat, noise, dtype=cv2.CV_8U)                           # rounded, saturated
        else:
            out = cv2.addWeighted(flat, 1.0, flat, 0.0, 0.0, dtype=cv2.CV_8U)
        return out.reshape(img.shape)

    def marker_pixels(self, pose):
        """(4, 2) distorted pixel positions of the robot marker's corners at pose (OpenCV order)."""
        body = robot_marker_corners_body(self.scene.marker_size_m)
        return self.camera.project(_body_to_tank(body, pose, self.scene.robot_top_m))

    def corner_marker_pixels(self):
        """{id: (4, 2) pixels} of the calibration markers."""
        return {m.marker_id: self.camera.project(m.corners()) for m in self.scene.corner_markers}

    def events_at(self, t_s):
        """Occlusion events active at t_s."""
        block = int(math.floor(t_s / BLOCK_S))
        out = []
        for b in (block - 1, block):
            out += [ev for ev in self._events(b) if ev.kind != 'dip' and ev.t0 <= t_s <= ev.t0 + ev.duration]
        return out

    def events_between(self, t0, t1):
        """Every event (occlusions and light dips) starting in [t0, t1)."""
        out = []
        for b in range(int(math.floor(t0 / BLOCK_S)), int(math.floor(t1 / BLOCK_S)) + 1):
            out += [ev for ev in self._events(b) if t0 <= ev.t0 < t1]
        return out

    # --- schedule ------------------------------------------------------------------------------
    def _events(self, block):
        if self.fixed_events is not None:
            return [ev for ev in self.fixed_events if block * BLOCK_S <= ev.t0 < (block + 1) * BLOCK_S]
        if block < 0:
            return []
        if block not in self._blocks:
            self._blocks[block] = _block_events(self.effects, self.seed, block)
        return self._blocks[block]

    def light_gain(self, t_s):
        """Global light level at t_s (1 = nominal): slow drift times any light dip."""
        e = self.effects
        g = 1.0 + e.light_drift * math.sin(2.0 * math.pi * t_s / e.light_drift_period_s + 0.7 * self.seed)
        block = int(math.floor(t_s / BLOCK_S))
        for b in (block - 1, block):
            for ev in self._events(b):
                if ev.kind == 'dip' and ev.t0 <= t_s <= ev.t0 + ev.duration:
                    ramp = 0.2
                    s = min(1.0, (t_s - ev.t0) / ramp, (ev.t0 + ev.duration - t_s) / ramp)
                    g *= 1.0 - ev.depth * max(0.0, s)
        return g

    def _gradient(self, t_s):
        """(a, b) of the lighting gradient 1 + a un + b vn (un, vn: -1 .. 1 across the image), turning once per 40 s."""
        phi = 2.0 * math.pi * t_s / 40.0
        return self.effects.light_gradient * math.cos(phi), self.effects.light_gradient * math.sin(phi)

    def _lighting(self, t_s, window=(slice(None), slice(None))):
        a, b = self._gradient(t_s)
        grad = 1.0 + (a * self._un[window] + b * self._vn[window])
        return (self.light_gain(t_s) * self._vignette[window] * grad).astype(np.float32)

    # --- robot -------------------------------------------------------------------------------
    def _robot_layer(self, pose, twist):
        """The robot over its ROI, area-sampled and averaged over the exposure: (u0, v0, alpha (h, w),
        colour premultiplied by alpha (h, w, 3)) with (u0, v0) the ROI's top-left pixel; None outside the frame."""
        s, e = self.SUPERSAMPLE, self.effects
        n = max(1, e.exposure_samples)
        offsets = [0.0] if n == 1 else np.linspace(-e.exposure_s / 2.0, e.exposure_s / 2.0, n)
        poses = [_advance(pose, twist, dt) for dt in offsets]
        # ROI: the texture's outline at the first and last instant of the exposure, plus 2 px
        box = np.vstack([_body_to_tank(self.tex_box, p, self.scene.robot_top_m) for p in (poses[0], poses[-1])])
        px = self.camera.project(box)
        h, w = self.scene.height, self.scene.width
        u0, v0 = np.clip(np.floor(px.min(axis=0)).astype(int) - 2, 0, (w, h))
        u1, v1 = np.clip(np.ceil(px.max(axis=0)).astype(int) + 3, 0, (w, h))
        if u1 <= u0 or v1 <= v0:
            return None
        # the robot-plane point seen by each sub-sample centre u0 - 0.5 + (k + 0.5) / s of the ROI's
        # pixels: cv2.resize's bilinear sampling uses exactly these centres (float weights for float32)
        x0, y0 = self.robot_plane_origin
        plane = cv2.resize(self.robot_plane[v0:v1, u0:u1], ((u1 - u0) * s, (v1 - v0) * s),
                           interpolation=cv2.INTER_LINEAR)                  # relative to (x0, y0), float32
        acc = np.zeros(plane.shape[:2] + (4,), np.float32)
        k = self.tex_ppm
        for p in poses:
            c, sn = math.cos(p[2]), math.sin(p[2])
            # tank -> body frame -> texture pixel, as one affine map of the plane coordinates
            ox, oy = float(p[0] - x0), float(p[1] - y0)
            m = np.array([[c * k, sn * k, (-(c * ox + sn * oy) - self.tex_origin[0]) * k - 0.5],
                          [sn * k, -c * k, (self.tex_origin[1] + (-sn * ox + c * oy)) * k - 0.5]])
            acc += cv2.remap(self._texture_pm, cv2.transform(plane, m), None, cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
        layer = cv2.resize(acc, (u1 - u0, v1 - v0), interpolation=cv2.INTER_AREA) * np.float32(1.0 / n)
        return int(u0), int(v0), layer[..., 3], layer[..., :3]

    # --- occluders ---------------------------------------------------------------------------
    def _hand_mask(self, ev, t_s, robot_xy):
        """Opacity of a hand (palm, fingers, forearm) reaching over the robot and back."""
        tau = (t_s - ev.t0) / ev.duration
        reach = -0.30 + 0.34 * math.sin(math.pi * tau)            # palm centre along the reach direction
        d = np.array([math.cos(ev.direction), math.sin(ev.direction)])
        lat = np.array([-d[1], d[0]])
        palm = robot_xy + d * reach + lat * ev.offset
        z = self.effects.hand_height_m
        shapes = [_ellipse(palm, d, 0.045, 0.042)]                           # palm
        for k, (off, length) in enumerate(((-0.027, 0.040), (-0.009, 0.046), (0.009, 0.044), (0.026, 0.036))):
            base = palm + d * 0.040 + lat * off
            shapes.append(_ellipse(base + d * length / 2.0, d, length / 2.0 + 0.004, 0.0085))
        shapes.append(_ellipse(palm + lat * 0.048 + d * 0.005, _rot(d, 0.9), 0.030, 0.011))  # thumb
        arm = [palm - lat * 0.035 - d * 0.02, palm + lat * 0.035 - d * 0.02, palm + lat * 0.045 - d * 0.6,
               palm - lat * 0.045 - d * 0.6]
        shapes.append(np.array(arm))
        mask = self._fill(shapes, z)
        return cv2.GaussianBlur(mask, (0, 0), 3.0)               # out of focus: 0.6 m from the lens

    def _shadow_mask(self, ev, t_s, robot_xy):
        """Soft shadow of an arm passing over the robot (on the water surface)."""
        tau = (t_s - ev.t0) / ev.duration
        d = np.array([math.cos(ev.direction), math.sin(ev.direction)])
        lat = np.array([-d[1], d[0]])
        centre = robot_xy + d * (-0.22 + 0.44 * tau) + lat * ev.offset
        shapes = [_ellipse(centre, d, 0.06, 0.045),
                  np.array([centre - lat * 0.035, centre + lat * 0.035, centre + lat * 0.05 - d * 0.6,
                            centre - lat * 0.05 - d * 0.6])]
        mask = self._fill(shapes, self.scene.water_depth_m)
        return cv2.GaussianBlur(mask, (0, 0), 8.0)

    def _fill(self, shapes, z):
        h, w = self.scene.height, self.scene.width
        mask = np.zeros((h, w), np.uint8)
        cam_h = self.camera.centre[2]
        for pts in shapes:
            pts3 = np.column_stack([pts, np.full(len(pts), min(z, cam_h - 0.05))])
            px = self.camera.project(pts3)
            if not np.all(np.isfinite(px)):
                continue
            px = np.clip(px, -4 * w, 5 * w)
            cv2.fillPoly(mask, [np.round(px * 16).astype(np.int32)], 255, lineType=cv2.LINE_AA, shift=4)
        return mask.astype(np.float32) / 255.0

    def _coverage(self, mask, marker_px):
        """(mean, max) of a mask over the marker's quadrilateral."""
        h, w = mask.shape
        u0, v0 = np.clip(np.floor(marker_px.min(axis=0)).astype(int) - 1, 0, (w - 1, h - 1))
        u1, v1 = np.clip(np.ceil(marker_px.max(axis=0)).astype(int) + 2, 1, (w, h))
        quad = np.zeros((v1 - v0, u1 - u0), np.uint8)
        cv2.fillConvexPoly(quad, np.round((marker_px - (u0, v0)) * 16).astype(np.int32), 1, lineType=cv2.LINE_8,
                           shift=4)
        inside = mask[v0:v1, u0:u1][quad > 0]
        if inside.size == 0:
            return 0.0, 0.0
        return float(inside.mean()), float(inside.max())

    def _check_view(self):
        corners = np.array([[x, y, self.scene.wall_height_m] for x in (-0.01, self.scene.tank_size_m + 0.01)
                            for y in (-0.01, self.scene.tank_size_m + 0.01)])
        pts = np.vstack([self.camera.project(corners)] + list(self.corner_marker_pixels().values()))
        if not (np.all(pts >= 0) and np.all(pts[:, 0] < self.scene.width) and np.all(pts[:, 1] < self.scene.height)):
            raise ValueError('the tank and its corner markers do not fit in the synthetic camera view')


# --- plant trajectories ---------------------------------------------------------------------

def plant_samples(fps=30.0, seed=0, start=None, on_time_range_s=PAPER_ON_TIME_RANGE_S, wall_margin_m=0.12):
    """Endless true (t, pose, twist) of the reference plant at t = k / fps, k = 0, 1, ...

    Random on-times (seeded), turning towards the tank centre when near a wall, as a data
    collection run would. Yaw is continuous (not wrapped), the twist is in the body frame.
    """
    from fish_fdm_sim.plant import Plant  # only here: the tracker itself needs no plant

    rng = np.random.default_rng([seed, 11])
    plant = Plant(seed=int(rng.integers(2 ** 31)))
    if start is None:
        start = (rng.uniform(0.2, 0.4), rng.uniform(0.2, 0.4), rng.uniform(-math.pi, math.pi))
    plant.reset(start)
    period = 1.0 / fps
    lo, hi = on_time_range_s
    size = plant.params.tank_size_m
    yield 0.0, plant.state.pose(), plant.state.twist()
    while True:
        x, y, yaw = plant.state.pose()
        near = min(x, y, size - x, size - y) < wall_margin_m
        to_centre = math.atan2(size / 2 - y, size / 2 - x)
        err = math.atan2(math.sin(to_centre - yaw), math.cos(to_centre - yaw))
        if near and abs(err) > 0.5:
            action = (hi, lo) if err > 0 else (lo, hi)          # longer left on-time turns left
        else:
            action = tuple(rng.uniform(lo, hi, 2))
        t, pose, twist = plant.step(*action, sample_period_s=period).samples
        for k in range(len(t)):
            yield float(t[k]), pose[k], twist[k]


def plant_trajectory(seconds, fps=30.0, seed=0, start=None):
    """(t (N,), pose (N, 3), twist (N, 3)) of plant_samples for t = 0 .. seconds."""
    n = int(math.floor(seconds * fps + 1e-9)) + 1
    rows = [s for _, s in zip(range(n), plant_samples(fps, seed, start))]
    return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]))


TRUTH_COLUMNS = ('frame', 't_s', 'x_m', 'y_m', 'yaw_rad', 'u_m_s', 'v_m_s', 'r_rad_s',
                 'hand_cover', 'hand_cover_max', 'shadow', 'light_gain')


def write_truth(path, rows):
    """Ground-truth CSV: one row per frame; yaw continuous (not wrapped), twist in the body frame."""
    with open(path, 'w') as f:
        f.write(','.join(TRUTH_COLUMNS) + '\n')
        for r in rows:
            f.write(f'{int(r[0])},' + ','.join(f'{float(v):.9g}' for v in r[1:]) + '\n')


def read_truth(path):
    """Ground-truth CSV -> dict of column name -> array."""
    data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    return {name: data[:, i] for i, name in enumerate(TRUTH_COLUMNS)}


def truth_row(frame, t_s, pose, twist, info):
    return (frame, t_s, *pose, *twist, info.hand_cover, info.hand_cover_max, info.shadow, info.light_gain)


# --- helpers --------------------------------------------------------------------------------

def _block_events(e, seed, block):
    rng = np.random.default_rng([seed, 5, block])
    t_lo, t_hi = block * BLOCK_S, (block + 1) * BLOCK_S
    events = []
    if e.occlusion_rate_hz > 0:
        t = t_lo + rng.exponential(1.0 / e.occlusion_rate_hz)
        while t < t_hi:
            hand = rng.random() < e.hand_share
            lo, hi = e.hand_duration_s if hand else e.shadow_duration_s
            dur = rng.uniform(lo, hi)
            ev = Event('hand' if hand else 'shadow', t, dur, rng.uniform(-math.pi, math.pi), rng.uniform(-0.01, 0.01))
            if t >= e.occlusion_start_s:
                events.append(ev)
            t += dur + 1.5 + rng.exponential(1.0 / e.occlusion_rate_hz)   # at least 1.5 s between events
    if e.dip_rate_hz > 0:
        t = t_lo + rng.exponential(1.0 / e.dip_rate_hz)
        while t < t_hi:
            dur = rng.uniform(*e.dip_duration_s)
            events.append(Event('dip', t, dur, 0.0, 0.0, e.dip_depth * rng.uniform(0.5, 1.0)))
            t += dur + rng.exponential(1.0 / e.dip_rate_hz)
    return events


def _composite(albedo, layer):
    """Lay a _robot_layer (u0, v0, alpha, premultiplied colour) over albedo, in place."""
    u0, v0, alpha, colour = layer
    roi = albedo[v0:v0 + alpha.shape[0], u0:u0 + alpha.shape[1]]
    roi *= (1.0 - alpha)[..., None]
    roi += colour


def _blur_radius(sigma):
    """Half-width (px) of the Gaussian lens blur's kernel; 0 without blur."""
    return int(math.ceil(4.0 * sigma)) if sigma > 0 else 0


def _blur(img, sigma):
    """Gaussian lens blur (OpenCV's default border, kernel 2 _blur_radius + 1)."""
    r = _blur_radius(sigma)
    return cv2.GaussianBlur(img, (2 * r + 1, 2 * r + 1), sigma) if r else img


@lru_cache(maxsize=4)
def _noise_bank(seed, rows, cols):
    """Unit noise for frames of rows x cols values, twice as large each way (read-only, float32): a
    frame reads it at an offset drawn from (seed, t), a million different offsets."""
    bank = _unit_noise(np.random.default_rng([seed, 8]), (2 * rows, 2 * cols))
    bank.flags.writeable = False
    return bank


def _unit_noise(rng, shape):
    """Zero-mean, unit-variance noise: the sum of three uniform bytes (Irwin-Hall, near Gaussian,
    bounded at 3 sigma), several times faster than normal deviates."""
    n = int(np.prod(shape))
    b = np.frombuffer(rng.bytes(3 * n), dtype=np.int8).reshape(3, n)
    total = b[0].astype(np.float32) + b[1] + b[2] + 1.5           # int8 has mean -0.5
    return (total * (1.0 / 128.0)).reshape(shape)                 # 3 * 65536 / 12 = 128^2


def _advance(pose, twist, dt):
    """Pose after dt with a constant body twist (the exposure is short)."""
    if dt == 0.0:
        return pose
    x, y, yaw = pose
    u, v, r = twist
    c, s = math.cos(yaw + r * dt / 2.0), math.sin(yaw + r * dt / 2.0)
    return np.array([x + (c * u - s * v) * dt, y + (s * u + c * v) * dt, yaw + r * dt])


def _body_to_tank(points_body, pose, z):
    c, s = math.cos(pose[2]), math.sin(pose[2])
    pts = np.asarray(points_body, dtype=float)
    x = pose[0] + c * pts[:, 0] - s * pts[:, 1]
    y = pose[1] + s * pts[:, 0] + c * pts[:, 1]
    return np.column_stack([x, y, np.full(len(pts), z)])


def _rot(d, a):
    c, s = math.cos(a), math.sin(a)
    return np.array([c * d[0] - s * d[1], s * d[0] + c * d[1]])


def _ellipse(centre, axis, a, b, n=40):
    t = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    lat = np.array([-axis[1], axis[0]])
    return centre + np.outer(a * np.cos(t), axis) + np.outer(b * np.sin(t), lat)


@lru_cache(maxsize=4)
def _static_scene(scene):
    """Albedo of the empty scene as the camera sees it, and the robot-plane point of every pixel."""
    cam = scene.camera()
    h, w, s = scene.height, scene.width, SyntheticCamera.SUPERSAMPLE
    albedo = np.zeros((h, w, 3), np.float32)
    tex_rng = np.random.default_rng(12345)                    # fixed texture, not part of the seed
    blotches = cv2.GaussianBlur(tex_rng.standard_normal((128, 128)).astype(np.float32), (0, 0), 6.0)
    blotches /= np.abs(blotches).max()
    bits = {m.marker_id: marker_bits(scene.dictionary, m.marker_id) for m in scene.corner_markers}
    # normalised image coordinates of every pixel centre; the sub-samples' come from this smooth map
    # (cv2.resize puts its samples exactly at the sub-sample centres)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    norm = cam.intrinsics.normalized(np.column_stack([u.ravel(), v.ravel()])).reshape(h, w, 2)
    rows = 32
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        lo, hi = max(0, r0 - 1), min(h, r1 + 1)                   # one row of context for the interpolation
        sub = cv2.resize(norm[lo:hi], (w * s, (hi - lo) * s), interpolation=cv2.INTER_LINEAR)
        sub = sub[(r0 - lo) * s:(r0 - lo) * s + (r1 - r0) * s].reshape(-1, 2)
        col = _shade_rays(scene, cam, cam.rays(sub), blotches, bits)
        col = col.reshape((r1 - r0) * s, w * s, 3).astype(np.float32)
        albedo[r0:r1] = cv2.resize(col, (w, r1 - r0), interpolation=cv2.INTER_AREA)
    plane = cam.on_plane(norm.reshape(-1, 2), scene.robot_top_m).reshape(h, w, 2)
    return {'albedo': albedo, 'robot_plane': plane}


def _shade_rays(scene, cam, d, blotches, bits):
    """Albedo (BGR 0-1) seen along each ray: nearest surface of table, floor, walls, rim, brackets."""
    c = cam.centre
    n = len(d)
    depth = np.full(n, np.inf)
    colour = np.zeros((n, 3))
    size, t, hw, zw = scene.tank_size_m, scene.wall_thickness_m, scene.wall_height_m, scene.water_depth_m
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]

    def hit_z(z):
        lam = (z - c[2]) / dz
        return lam, c[0] + lam * dx, c[1] + lam * dy

    def take(sel, lam, paint):
        """Where sel and nearer than what is there: the surface; paint(index) gives its colours."""
        idx = np.flatnonzero(sel & (lam > 0) & (lam < depth))
        depth[idx] = lam[idx]
        colour[idx] = paint(idx)

    def mottle(x, y, amp):
        i = np.clip(((y + 0.2) * 127).astype(int), 0, 127)
        j = np.clip(((x + 0.2) * 127).astype(int), 0, 127)
        return 1.0 + amp * blotches[i, j]

    lam, x, y = hit_z(-0.01)                                              # table (tank floor 10 mm thick)
    take(np.ones(n, bool), lam, lambda k: np.array([0.42, 0.47, 0.52]) * mottle(x[k], y[k], 0.08)[:, None])
    lam, x, y = hit_z(0.0)                                                # tank floor, under water
    inside = (x >= 0) & (x <= size) & (y >= 0) & (y <= size)
    floor = np.array([0.80, 0.80, 0.78]) * WATER_TINT
    take(inside, lam, lambda k: floor * mottle(x[k], y[k], 0.04)[:, None])
    dry, wet, line = np.array([0.70, 0.72, 0.72]), np.array([0.62, 0.64, 0.64]) * WATER_TINT, [0.35, 0.37, 0.38]
    for axis, value in ((0, 0.0), (0, size), (1, 0.0), (1, size)):       # inner wall faces
        lam = (value - c[axis]) / d[:, axis]
        other = c[1 - axis] + lam * d[:, 1 - axis]
        z = c[2] + lam * dz
        sel = (other >= 0) & (other <= size) & (z >= 0) & (z <= hw)

        def wall(k, z=z):
            out = np.where((z[k] < zw)[:, None], wet, dry)
            out[np.abs(z[k] - zw) < 0.0015] = line                        # the water line
            return out
        take(sel, lam, wall)
    lam, x, y = hit_z(hw)                                                 # rim and corner brackets
    outer = (x >= -t) & (x <= size + t) & (y >= -t) & (y <= size + t)
    take(outer & ~((x > 0) & (x < size) & (y > 0) & (y < size)), lam, lambda k: np.array([0.86, 0.88, 0.88]))
    for m in scene.corner_markers:
        plate = 0.75 * m.size_m
        sel = (np.abs(x - m.x_m) <= plate) & (np.abs(y - m.y_m) <= plate)
        cells = bits[m.marker_id].shape[0]
        cell = m.size_m / cells

        def marker(k, m=m, cells=cells, cell=cell):
            j = np.floor((x[k] - (m.x_m - m.size_m / 2)) / cell).astype(int)
            i = np.floor(((m.y_m + m.size_m / 2) - y[k]) / cell).astype(int)
            inm = (i >= 0) & (i < cells) & (j >= 0) & (j < cells)
            white = np.ones(len(k), bool)
            white[inm] = bits[m.marker_id][i[inm], j[inm]] > 0
            return np.where(white[:, None], [0.90, 0.90, 0.90], [0.05, 0.05, 0.05])
        take(sel, lam, marker)
    return colour


def _robot_texture(scene, ppm=4000.0, oversample=4):
    """RGBA float32 texture of the robot seen from above, in the body frame (x forward, y left).

    Orange body (a super-ellipse 46 x 24 mm), a forked fin behind it (under water: tinted, partly
    transparent), a white patch with the ArUco marker centred on the body centre, top edge forward.
    Returns (texture, (x_min, y_max) of its top-left corner in m, pixels per metre).
    """
    x_min, x_max, y_max = -0.045, 0.030, 0.016
    hi = ppm * oversample
    w, h = int(round((x_max - x_min) * hi)), int(round(2 * y_max * hi))
    xs = x_min + (np.arange(w) + 0.5) / hi
    ys = y_max - (np.arange(h) + 0.5) / hi
    bx, by = np.meshgrid(xs, ys)
    tex = np.zeros((h, w, 4), np.float32)
    body = np.abs((bx - 0.001) / 0.023) ** 3 + np.abs(by / 0.012) ** 3 <= 1.0
    shade = 1.0 - 0.15 * (by / 0.012) ** 2
    orange = np.array([0.12, 0.42, 0.92])
    tex[body, :3] = orange * shade[body, None]
    tex[body, 3] = 1.0
    # fin: from the body's rear (x = -0.02) to x = -0.042, forked
    f = (-0.042 <= bx) & (bx <= -0.018)
    span = 0.004 + 0.010 * (-0.018 - bx) / 0.024
    notch = (bx < -0.034) & (np.abs(by) < 0.006 * (-0.034 - bx) / 0.008)
    fin = f & (np.abs(by) <= span) & ~notch & ~body
    tex[fin, :3] = orange * 0.8 * WATER_TINT
    tex[fin, 3] = 0.85
    # marker on a white patch (1 mm quiet zone)
    m = scene.marker_size_m
    patch = (np.abs(bx) <= m / 2 + 0.001) & (np.abs(by) <= m / 2 + 0.001)
    tex[patch] = (0.90, 0.90, 0.90, 1.0)
    bits = marker_bits(scene.dictionary, scene.marker_id)
    cells = bits.shape[0]
    # marker row index runs from its top edge (body +x) to its bottom edge; column from its left (body +y)
    i = np.floor((m / 2 - bx) / (m / cells)).astype(int)
    j = np.floor((m / 2 - by) / (m / cells)).astype(int)
    inm = (i >= 0) & (i < cells) & (j >= 0) & (j < cells)
    black = np.zeros(bx.shape, bool)
    black[inm] = bits[i[inm], j[inm]] == 0
    tex[black, :3] = 0.05
    small = cv2.resize(tex, (w // oversample, h // oversample), interpolation=cv2.INTER_AREA)
    # premultiplied colours were not used: re-normalise colour where alpha is fractional
    alpha = small[..., 3:4]
    colour = cv2.resize(tex[..., :3] * tex[..., 3:4], (w // oversample, h // oversample),
                        interpolation=cv2.INTER_AREA)
    small[..., :3] = np.where(alpha > 1e-6, colour / np.maximum(alpha, 1e-6), 0.0)
    return np.ascontiguousarray(small), (x_min, y_max), ppm
