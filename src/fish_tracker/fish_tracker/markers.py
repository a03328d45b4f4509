"""ArUco dictionary access and the layout of the marker on the robot and the corner markers.

No ROS here. Marker corner order is OpenCV's: top-left, top-right, bottom-right, bottom-left of the
printed marker. The robot's marker is mounted with its top edge towards the robot's nose, centred
on the body centre (the pose the plant and the tracker report). Corner markers lie flat with their
top edge towards the tank's +y.
"""

from dataclasses import dataclass

import cv2
import numpy as np


def dictionary(name):
    """cv2.aruco dictionary by name, e.g. 'DICT_4X4_50'; ValueError for an unknown name."""
    code = getattr(cv2.aruco, name, None) if name.startswith('DICT_') else None
    if not isinstance(code, int):
        raise ValueError(f'unknown ArUco dictionary {name!r} (e.g. DICT_4X4_50, DICT_5X5_100, DICT_APRILTAG_16h5)')
    return cv2.aruco.getPredefinedDictionary(code)


def marker_bits(name, marker_id):
    """(n+2, n+2) array of 0/1 cells of a marker, border included (1 = white)."""
    d = dictionary(name)
    cells = d.markerSize + 2
    if not 0 <= marker_id < d.bytesList.shape[0]:
        raise ValueError(f'marker id {marker_id} is not in {name} (0-{d.bytesList.shape[0] - 1})')
    img = cv2.aruco.generateImageMarker(d, int(marker_id), cells, borderBits=1)
    return (img > 127).astype(np.uint8)


@dataclass(frozen=True)
class CornerMarker:
    marker_id: int
    x_m: float          # centre in the tank frame
    y_m: float
    z_m: float          # height of the plane it lies on
    size_m: float       # side of the black square

    def corners(self):
        """(4, 3) tank coordinates of the marker's corners in OpenCV order (top edge towards +y)."""
        h = self.size_m / 2.0
        x, y, z = self.x_m, self.y_m, self.z_m
        return np.array([[x - h, y + h, z], [x + h, y + h, z], [x + h, y - h, z], [x - h, y - h, z]])


# Corner markers of the lab tank (and of the synthetic one): DICT_4X4_50 ids 1-4, 30 mm, on brackets
# at rim height (0.15 m above the floor) left and right of the tank's four corners.
DEFAULT_DICTIONARY = 'DICT_4X4_50'
DEFAULT_CORNER_MARKERS = (
    CornerMarker(1, -0.045, 0.030, 0.15, 0.030),
    CornerMarker(2, 0.645, 0.030, 0.15, 0.030),
    CornerMarker(3, 0.645, 0.570, 0.15, 0.030),
    CornerMarker(4, -0.045, 0.570, 0.15, 0.030),
)


def robot_marker_corners_body(size_m):
    """(4, 2) corners of the robot's marker in the body frame (x forward, y left), OpenCV order."""
    h = size_m / 2.0
    return np.array([[h, h], [h, -h], [-h, -h], [-h, h]])
