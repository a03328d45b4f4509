"""The robot's limits, in one place: what the firmware accepts and what a controller may ask for. No ROS.

An on-time is how long one coil is powered in a step (s; the wire carries whole ms). The firmware
runs on-times in [FIRMWARE_ON_TIME_MIN_S, FIRMWARE_ON_TIME_MAX_S] and refuses longer ones (ACK
OUT_OF_RANGE, nothing executed). So the robot's stand-ins (robot_emulator's firmware, fdm_sim_node,
the reference plant) and the bridge in front of it accept exactly that range by default, and every
controller's range (G-MPC, the ILC's trained range, the excitation of data collection) lies inside
it, with a positive minimum: a step lasts b + d, and a controller that could choose 0 for both
would ask for a step of no duration (at least CONTROL_ON_TIME_MIN_S, one wire ms, so that the
shortest on-time survives rounding to the wire's ms).

    lo, hi = check_on_time_range(values['on_time_min'], values['on_time_max'])          # a controller's
    lo, hi = check_on_time_range(values['on_time_min'], values['on_time_max'], controller=False)  # a robot's
    b, d, note = check_on_times(b, d, lo, hi, clamp=False)     # one command against a range (ValueError)

PAPER_ON_TIME_RANGE_S is the range the paper's controllers choose from (Table 2: 200-900 ms), the
default of G-MPC and of the excitation that collects the FDM's data.
"""

import math

FIRMWARE_ON_TIME_MIN_S = 0.0          # an on-time is a duration; 0 leaves that coil off for the step
FIRMWARE_ON_TIME_MAX_S = 1.5          # longer: ACK OUT_OF_RANGE, nothing executed
ON_TIME_RESOLUTION_S = 0.001          # the wire carries whole milliseconds
CONTROL_ON_TIME_MIN_S = ON_TIME_RESOLUTION_S   # the lowest on_time_min a controller may have
FIRMWARE_ON_TIME_MAX_MS = int(round(FIRMWARE_ON_TIME_MAX_S / ON_TIME_RESOLUTION_S))   # 1500, on the wire
PAPER_ON_TIME_RANGE_S = (0.2, 0.9)    # Table 2: G-MPC's bounds; the excitation draws from the same range


def check_on_time_range(lo_s, hi_s, names=('on_time_min', 'on_time_max'), controller=True):
    """(lo_s, hi_s) as floats when [lo_s, hi_s] s is a usable on-time range, else ValueError saying what is
    wrong, naming the two parameters (`names`). controller=True: the range a controller chooses from (its
    minimum at least CONTROL_ON_TIME_MIN_S); False: what a robot or the bridge accepts (minimum >= 0)."""
    lo_name, hi_name = names
    try:
        lo, hi = float(lo_s), float(hi_s)
    except (TypeError, ValueError):
        raise ValueError(f'{lo_name} and {hi_name} must be numbers (s), got {lo_s!r}, {hi_s!r}') from None
    for name, v in ((lo_name, lo), (hi_name, hi)):
        if not math.isfinite(v):
            raise ValueError(f'{name} must be finite, got {v!r} s')
        if v < FIRMWARE_ON_TIME_MIN_S:
            raise ValueError(f'{name} {v} s is negative: an on-time is a duration (>= {FIRMWARE_ON_TIME_MIN_S} s)')
    if controller and lo < CONTROL_ON_TIME_MIN_S:
        raise ValueError(f'{lo_name} {lo} s is too short for a controller: it must be at least '
                         f'{CONTROL_ON_TIME_MIN_S} s (one wire ms), as a step lasts left + right on-time and '
                         f'a 0 s step has no duration')
    if hi > FIRMWARE_ON_TIME_MAX_S:
        raise ValueError(f"{hi_name} {hi} s is above the firmware's limit {FIRMWARE_ON_TIME_MAX_S} s: the robot "
                         f'refuses longer on-times (ACK OUT_OF_RANGE)')
    if lo > hi:
        raise ValueError(f'the on-time range is empty: {lo_name} {lo} s > {hi_name} {hi} s (need {lo_name} <= '
                         f'{hi_name})')
    return lo, hi


def check_on_times(left_s, right_s, on_time_min, on_time_max, clamp=False):
    """One command's on-times (b, d) in s against [on_time_min, on_time_max] s: (left_s, right_s, note).

    note is '' when both were in range; with clamp, an out-of-range one is clamped into the range and note
    says what changed; without, ValueError names the side and the value. A non-finite on-time is a
    ValueError either way (clamping never applies to NaN or inf)."""
    values = (float(left_s), float(right_s))
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f'on-times must be finite, got {list(values)}')
    out, notes = [], []
    for side, v in zip(('left', 'right'), values):
        if on_time_min <= v <= on_time_max:
            out.append(v)
            continue
        if not clamp:
            raise ValueError(f'{side} on-time {v} s outside [{on_time_min}, {on_time_max}] s')
        c = min(max(v, on_time_min), on_time_max)
        notes.append(f'{side} {v} s clamped to {c} s')
        out.append(c)
    return out[0], out[1], '; '.join(notes)


def on_time_range_rule(values):
    """The schema rule of a controller's on_time_min and on_time_max (fish_core.schema: GMPC, EXCITATION)."""
    check_on_time_range(values['on_time_min'], values['on_time_max'])
