"""The one place where topic units (SI, REP 103) meet the paper's units.

Topics, parameters and the reference plant use metres, seconds and radians. The paper's
math (the FDM's data set and weights, the G-MPC cost, GetRef) works in millimetres and
milliseconds, as its Tables 1-2 do (L = 50 mm, on-times 200-900 ms). Everything that
crosses between the two goes through the functions below.

State vectors have six components, in this order (the paper's s = (x, y, theta, v_x, v_y, omega)):
position x, y; heading theta; velocity v_x, v_y; angular velocity omega.
"""

import numpy as np

MM_PER_M = 1000.0
MS_PER_S = 1000.0

# per-component factor SI -> paper for a 6-D state: m->mm, rad, m/s->mm/s, rad/s
_STATE_SCALE = np.array([MM_PER_M, MM_PER_M, 1.0, MM_PER_M, MM_PER_M, 1.0])


def m_to_mm(value):
    return value * MM_PER_M


def mm_to_m(value):
    return value / MM_PER_M


def s_to_ms(value):
    return value * MS_PER_S


def ms_to_s(value):
    return value / MS_PER_S


def getref_si_to_paper(lookahead, heading_weight):
    """GetRef's parameters (L in m, w_h in m^2/rad^2) -> (L in mm, w_h in mm^2/rad^2)."""
    return m_to_mm(lookahead), m_to_mm(m_to_mm(heading_weight))


def state_si_to_paper(state):
    """(..., 6) state in m, rad, m/s, rad/s -> mm, rad, mm/s, rad/s."""
    return np.asarray(state, dtype=float) * _STATE_SCALE


def state_paper_to_si(state):
    """(..., 6) state in mm, rad, mm/s, rad/s -> m, rad, m/s, rad/s."""
    return np.asarray(state, dtype=float) / _STATE_SCALE


def pose_si_to_paper(pose):
    """(..., 3) pose (x, y, theta) in m, rad -> mm, rad (path points p_i = (x_i, y_i, theta_i))."""
    return np.asarray(pose, dtype=float) * _STATE_SCALE[:3]


def pose_paper_to_si(pose):
    """(..., 3) pose in mm, rad -> m, rad."""
    return np.asarray(pose, dtype=float) / _STATE_SCALE[:3]
