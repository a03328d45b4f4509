"""Detect the robot's ArUco marker in a camera image and refine it to a small fraction of a pixel.

No ROS here. Two stages:

1. cv2.aruco finds candidate markers and decodes them. A 20 mm marker is only ~14 px (2-3 px
   per cell) at 640 x 480 over the tank, so the decoder samples only the centre of each cell
   (perspectiveRemoveIgnoredMarginPerCell) and is allowed its dictionary's full error correction.
2. The known pattern of the marker (its cells, border and a thin white margin) is aligned to the
   image by ECC (cv2.findTransformECC, affine), starting from the decoded corners. The alignment
   uses every edge of the pattern, not only the four outer corners, and its correlation
   coefficient verifies the detection: a candidate that does not look like the marker, in the
   orientation the decoder gave, is refused.

Corners are returned in image pixels (as captured, i.e. distorted) in OpenCV order: top-left,
top-right, bottom-right, bottom-left of the printed marker.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from fish_core.schema import Param, Schema

from .markers import dictionary, marker_bits

DETECTOR = Schema('tracker detector', [
    Param('marker_id', 0, 'ArUco id of the marker on the robot', lo=0, hi=999, read_only=True),
    Param('dictionary', 'DICT_4X4_50', 'ArUco dictionary of the robot marker', read_only=True),
    Param('min_correlation', 0.8, 'ECC correlation a detection needs with the marker pattern', lo=0.0, hi=1.0,
          read_only=True),
    Param('template_blur', 0.7, 'blur of the marker template (lens + pixel)', unit='px', lo=0.0, hi=5.0,
          read_only=True),
])


@dataclass(frozen=True)
class DetectorConfig:
    dictionary: str = DETECTOR['dictionary'].default
    marker_id: int = DETECTOR['marker_id'].default
    refine: bool = True                 # ECC refinement (False: the decoder's corners)
    min_correlation: float = DETECTOR['min_correlation'].default    # ECC correlation needed to accept a detection
    blur_px: float = DETECTOR['template_blur'].default              # blur of the template (lens + pixel), pixels
    template_cells_px: int = 8          # template resolution, pixels per cell
    template_margin_cells: float = 0.25  # white margin of the template around the black border
    ecc_iterations: int = 40


def detector_config(values):
    """The DetectorConfig of checked DETECTOR values."""
    return DetectorConfig(dictionary=values['dictionary'], marker_id=values['marker_id'],
                          min_correlation=values['min_correlation'], blur_px=values['template_blur'])


@dataclass
class Detection:
    corners: np.ndarray         # (4, 2) image pixels
    correlation: float          # ECC correlation coefficient (1 = identical to the template), nan unrefined
    side_px: float              # mean side length in pixels


class MarkerDetector:
    def __init__(self, config=None):
        self.config = c = config or DetectorConfig()
        params = cv2.aruco.DetectorParameters()
        params.perspectiveRemoveIgnoredMarginPerCell = 0.3
        params.maxErroneousBitsInBorderRate = 0.5
        params.errorCorrectionRate = 1.0
        params.minMarkerPerimeterRate = 0.01
        self.aruco = cv2.aruco.ArucoDetector(dictionary(c.dictionary), params)
        bits = marker_bits(c.dictionary, c.marker_id).astype(np.float32)
        cells = bits.shape[0]
        t = c.template_cells_px
        m = int(round(c.template_margin_cells * t))
        n = cells * t + 2 * m
        tmpl = np.full((n, n), 0.9, np.float32)
        tmpl[m:m + cells * t, m:m + cells * t] = cv2.resize(bits, (cells * t, cells * t),
                                                           interpolation=cv2.INTER_NEAREST) * 0.85 + 0.05
        self.template = tmpl
        self.template_side = cells * t
        # template pixel centres are integers: the marker's outer corners lie half a pixel outside them
        self.template_corners = np.array([[m, m], [m + cells * t, m], [m + cells * t, m + cells * t],
                                          [m, m + cells * t]], np.float32) - 0.5
        self._blurred = {}
        self._rejected = []

    def detect(self, image, roi=None, expected_side_px=None):
        """The marker in image (BGR or grey), searching roi = (u0, v0, u1, v1) or the whole frame.

        A window (roi) is decoded at twice its resolution. The whole frame is decoded as it is;
        if that finds no marker, windows around the candidate squares the decoder could not read
        (those of about expected_side_px, when given) are decoded at twice the resolution.
        Returns the Detection that verifies best, or None.
        """
        h, w = image.shape[:2]
        u0, v0, u1, v1 = (0, 0, w, h) if roi is None else _clip_roi(roi, w, h)
        if u1 - u0 < 8 or v1 - v0 < 8:
            return None
        sub = image[v0:v1, u0:u1]
        grey = cv2.cvtColor(sub, cv2.COLOR_BGR2GRAY) if sub.ndim == 3 else sub
        if roi is not None:
            best = self._decode(grey, 2)
        else:
            best = self._decode(grey, 1, keep_rejected=True)
            if best is None:
                for cand in self._plausible(self._rejected, expected_side_px):
                    pad = int(np.ceil(np.linalg.norm(cand[0] - cand[2])))
                    (a0, b0) = np.maximum(np.floor(cand.min(axis=0)).astype(int) - pad, 0)
                    (a1, b1) = np.minimum(np.ceil(cand.max(axis=0)).astype(int) + pad, (u1 - u0, v1 - v0))
                    best = self._decode(grey[b0:b1, a0:a1], 2)
                    if best is not None:
                        best.corners = best.corners + (a0, b0)
                        break
        if best is not None:
            best.corners = best.corners + (u0, v0)
        return best

    def _decode(self, grey, scale, keep_rejected=False):
        big = grey if scale == 1 else cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        corners, ids, rejected = self.aruco.detectMarkers(big)
        if keep_rejected:
            self._rejected = [r.reshape(4, 2).astype(np.float64) for r in rejected]
        if ids is None:
            return None
        best = None
        for c, i in zip(corners, ids.ravel()):
            if int(i) != self.config.marker_id:
                continue
            c = (c.reshape(4, 2).astype(np.float64) + 0.5) / scale - 0.5      # back to grey's pixels
            det = self._verify(grey, c)
            if det is not None and (best is None or det.correlation > best.correlation):
                best = det
        return best

    @staticmethod
    def _plausible(candidates, expected_side_px, limit=8):
        """Unreadable candidate squares of about the expected size (all, smallest first, without one)."""
        out = []
        for c in candidates:
            side = float(np.mean(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)))
            if expected_side_px is None or 0.6 * expected_side_px <= side <= 1.6 * expected_side_px:
                out.append((side, c))
        out.sort(key=lambda sc: sc[0])
        return [c for _, c in out[:limit]]

    def _verify(self, grey, corners):
        side = float(np.mean(np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)))
        if not self.config.refine:
            return Detection(corners, float('nan'), side)
        warp = _affine(self.template_corners, corners)
        key = int(round(side * 4))                     # template blur in template pixels, by quarter pixel of size
        tmpl = self._blurred.get(key)
        if tmpl is None:
            sigma = self.config.blur_px * self.template_side / max(side, 1.0)
            tmpl = cv2.GaussianBlur(self.template, (0, 0), sigma) if sigma > 0.05 else self.template
            self._blurred[key] = tmpl
        # align on a patch around the candidate (the template maps inside it)
        h, w = grey.shape[:2]
        pad = int(np.ceil(side)) + 2
        a0, b0 = np.maximum(np.floor(corners.min(axis=0)).astype(int) - pad, 0)
        a1, b1 = np.minimum(np.ceil(corners.max(axis=0)).astype(int) + pad, (w, h))
        patch = grey[b0:b1, a0:a1].astype(np.float32)
        warp[:, 2] -= (a0, b0)
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, self.config.ecc_iterations, 1e-6)
        try:
            corr, warp = cv2.findTransformECC(tmpl, patch, warp.astype(np.float32), cv2.MOTION_AFFINE, criteria,
                                              None, 1)
        except cv2.error:
            return None                                  # did not converge: not the marker (or occluded)
        if not np.isfinite(corr) or corr < self.config.min_correlation:
            return None
        refined = cv2.transform(self.template_corners.reshape(-1, 1, 2), warp).reshape(4, 2).astype(np.float64)
        refined += (a0, b0)
        if np.max(np.linalg.norm(refined - corners, axis=1)) > 0.5 * side:
            return None                                  # ran away from the decoded marker
        side = float(np.mean(np.linalg.norm(refined - np.roll(refined, 1, axis=0), axis=1)))
        return Detection(refined, float(corr), side)


def _affine(src, dst):
    """Least-squares 2x3 affine map src -> dst of four points."""
    a = np.hstack([src.astype(np.float64), np.ones((len(src), 1))])
    sol, *_ = np.linalg.lstsq(a, dst, rcond=None)
    return np.ascontiguousarray(sol.T)


def _clip_roi(roi, w, h):
    u0, v0, u1, v1 = (int(round(v)) for v in roi)
    return max(0, u0), max(0, v0), min(w, u1), min(h, v1)


def marker_pose_in_tank(tank_corners):
    """(4, 2) tank-plane corners (OpenCV order) -> centre (x, y), heading (rad) and mean side (m).

    The marker's top edge faces the robot's nose: forward is the direction from its bottom edge to
    its top edge, averaged with its left-to-right direction turned 90 degrees counter-clockwise.
    """
    c = np.asarray(tank_corners, dtype=float)
    up = (c[0] + c[1] - c[2] - c[3]) / 2.0
    right = (c[1] + c[2] - c[0] - c[3]) / 2.0
    fwd = up + np.array([-right[1], right[0]])
    side = float(np.mean(np.linalg.norm(c - np.roll(c, 1, axis=0), axis=1)))
    return c.mean(axis=0), float(np.arctan2(fwd[1], fwd[0])), side
