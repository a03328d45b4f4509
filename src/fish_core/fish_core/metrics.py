"""Path-following metrics (the episode measure that applies them to a run: fish_core.episode).

RMSE (the paper's Sec. 4.1 metric): the root mean square, over the robot's positions after each
control step, of the cross-track distance to the target path, i.e. the distance to the nearest
point of the densified path taken as a polyline. The paper words it as the deviation "between the
reference point on the target path and the robot's actual position"; the reference point of
G-MPC lies a look-ahead L = 50 mm ahead, which could not give its 0.62 mm, so the nearest path
point is what is measured (docs/method.md).
"""

import numpy as np

from .path import cross_track_distance
from .units import m_to_mm


def tracking_errors_mm(path_m, positions_m):
    """Cross-track distance (mm) of each position (K, >=2) in m to the path (M, >=2) in m."""
    positions_m = np.asarray(positions_m, dtype=float)
    if len(positions_m) == 0:
        return np.zeros(0)
    return m_to_mm(cross_track_distance(np.asarray(path_m, float), positions_m[:, :2]))


def tracking_summary(path_m, positions_m):
    """{'rmse_mm', 'max_error_mm'} over the given positions (NaN when there are none)."""
    return error_summary(tracking_errors_mm(path_m, positions_m))


def error_summary(errors_mm):
    """{'rmse_mm', 'max_error_mm'} of per-step errors (NaN when there are none)."""
    e = np.asarray(errors_mm, dtype=float)
    if len(e) == 0:
        return {'rmse_mm': float('nan'), 'max_error_mm': float('nan')}
    return {'rmse_mm': float(np.sqrt(np.mean(e ** 2))), 'max_error_mm': float(np.max(e))}
