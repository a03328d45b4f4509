"""The transition data set file: (s_k, a_k, s_{k+1}) tuples in the robot coordinate (Sec. 3.1-3.2).

Format: a NumPy .npz archive (`numpy.load` reads it) with these arrays, N tuples:

| array              | shape  | units                        | meaning                                      |
|--------------------|--------|------------------------------|----------------------------------------------|
| state              | (N, 6) | mm, mm, rad, mm/s, mm/s, rad/s | s_k in robot coordinate k: (0, 0, 0, v_x, v_y, omega) |
| action             | (N, 2) | ms                           | a_k = (b_k, d_k), left and right coil on-time |
| next_state         | (N, 6) | as state                     | s_{k+1} in robot coordinate k                |
| world_state        | (N, 6) | mm, rad, mm/s (tank frame)   | s^W_k as measured                            |
| next_world_state   | (N, 6) | as world_state               | s^W_{k+1} as measured                        |
| duration_ms        | (N,)   | ms                           | measured length of the control step          |
| episode            | (N,)   | -                            | index of the chained episode the tuple is in |
| meta               | ()     | JSON string                  | source, seed, on-time range, plant parameters |

The file hash in a trained model's metadata is the SHA-256 of the file's bytes.
"""

import hashlib
import json
import math

import numpy as np

FORMAT = 'fish-transitions/1'
ARRAYS = ('state', 'action', 'next_state', 'world_state', 'next_world_state', 'duration_ms', 'episode')
_SHAPES = {'state': (6,), 'action': (2,), 'next_state': (6,), 'world_state': (6,),
           'next_world_state': (6,), 'duration_ms': (), 'episode': ()}


class DatasetError(ValueError):
    pass


def file_sha256(filename):
    h = hashlib.sha256()
    with open(filename, 'rb') as f:
        for chunk in iter(lambda: f.read(1 << 20), b''):
            h.update(chunk)
    return h.hexdigest()


def save(filename, arrays, meta):
    """Write the data set; `arrays` maps every name in ARRAYS to an array, `meta` is JSON-able."""
    data = {k: np.asarray(arrays[k]) for k in ARRAYS}
    _check(data, filename)
    meta = dict(meta, format=FORMAT, count=int(len(data['state'])))
    with open(filename, 'wb') as f:
        np.savez(f, meta=np.array(json.dumps(meta, sort_keys=True)), **data)


def load(filename):
    """Read a data set: (dict of arrays, meta dict). Raises DatasetError with the reason: not a data set,
    a shape, a non-finite value, or a value no robot gives (check_values)."""
    try:
        with np.load(filename, allow_pickle=False) as z:
            missing = [k for k in ARRAYS + ('meta',) if k not in z.files]
            if missing:
                raise DatasetError(f'{filename}: not a transition data set, missing {missing}')
            data = {k: z[k] for k in ARRAYS}
            meta = json.loads(str(z['meta']))
    except (OSError, ValueError) as e:
        if isinstance(e, DatasetError):
            raise
        raise DatasetError(f'cannot read data set {filename!r}: {e}') from e
    _check(data, filename)
    check_values(data, filename)
    return data, meta


def physical_bounds():
    """The bounds a measured tuple lies within, in the data set's units (mm, ms, rad): on-times of the
    firmware's range (fish_core.limits), positions inside the tank plus the odometry rules' margin, speeds
    and turn rates within the odometry rules' max_speed and max_turn_rate (fish_core.validation: what the
    controllers refuse as odometry, they would not learn from either)."""
    from .limits import FIRMWARE_ON_TIME_MAX_S, FIRMWARE_ON_TIME_MIN_S
    from .tank import TANK_SIZE_M
    from .units import m_to_mm, s_to_ms
    from .validation import ODOMETRY_RULES
    margin = m_to_mm(ODOMETRY_RULES['tank_margin'].default)
    return {'on_time_ms': (s_to_ms(FIRMWARE_ON_TIME_MIN_S), s_to_ms(FIRMWARE_ON_TIME_MAX_S)),
            'position_mm': (-margin, m_to_mm(TANK_SIZE_M) + margin),
            'speed_mm_s': m_to_mm(ODOMETRY_RULES['max_speed'].default),
            'turn_rate_rad_s': ODOMETRY_RULES['max_turn_rate'].default}


def check_values(data, filename):
    """DatasetError naming the file, the array, the first tuple and the bound, for a value no robot gives
    (physical_bounds): an on-time outside the firmware's range (a data set in us or s instead of ms), a
    position outside the tank, a speed or turn rate beyond the odometry rules', a state in robot
    coordinates whose pose is not (0, 0, 0), a step of no duration, an episode that is not a whole number."""
    b = physical_bounds()

    def first(values, bad):
        return float(values[np.flatnonzero(bad)[0]])

    def refuse(name, bad, what):
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(f'{filename}: {name} of tuple {i} {what} ({int(np.count_nonzero(bad))} of '
                           f'{len(bad)} tuples)')

    lo, hi = b['on_time_ms']
    a = data['action']
    bad = np.any((a < lo) | (a > hi), axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        refuse('action', bad, f'= ({a[i, 0]:.6g}, {a[i, 1]:.6g}) ms: outside the firmware\'s on-time range '
                              f'[{lo:g}, {hi:g}] ms (the data set is in ms)')
    lo, hi = b['position_mm']
    for name in ('world_state', 'next_world_state'):
        xy = data[name][:, :2]
        bad = np.any((xy < lo) | (xy > hi), axis=1)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            refuse(name, bad, f'position ({xy[i, 0]:.6g}, {xy[i, 1]:.6g}) mm is outside the tank '
                              f'[{lo:g}, {hi:g}] mm (the data set is in mm)')
    pose = data['state'][:, :3]
    bad = np.any(np.abs(pose) > 1e-6, axis=1)
    if bad.any():
        refuse('state', bad, 'has a pose other than (0, 0, 0): a state is in its own robot coordinate')
    reach = math.hypot(hi - lo, hi - lo)
    step = np.hypot(data['next_state'][:, 0], data['next_state'][:, 1])
    if (step > reach).any():
        refuse('next_state', step > reach, f'moves {first(step, step > reach):.6g} mm in one step, more than '
                                           f'across the tank ({reach:.6g} mm)')
    for name in ('state', 'next_state', 'world_state', 'next_world_state'):
        s = data[name]
        speed = np.hypot(s[:, 3], s[:, 4])
        bad = speed > b['speed_mm_s']
        if bad.any():
            refuse(name, bad, f'speed {first(speed, bad):.6g} mm/s is above max_speed {b["speed_mm_s"]:g} mm/s')
        turn = np.abs(s[:, 5])
        bad = turn > b['turn_rate_rad_s']
        if bad.any():
            refuse(name, bad, f'turn rate {first(s[:, 5], bad):.6g} rad/s is beyond max_turn_rate '
                              f'{b["turn_rate_rad_s"]:g} rad/s')
    d = data['duration_ms']
    if (d <= 0).any():
        refuse('duration_ms', d <= 0, f'= {first(d, d <= 0):.6g} ms: a step lasts more than 0 ms')
    e = data['episode']
    bad = (e < 0) | (e != np.round(e))
    if bad.any():
        refuse('episode', bad, f'= {first(e, bad):g}: an episode is a whole number from 0')


def _check(data, filename):
    n = len(data['state'])
    for k, shape in _SHAPES.items():
        if data[k].shape != (n,) + shape:
            raise DatasetError(f'{filename}: {k} has shape {data[k].shape}, expected {(n,) + shape}')
        if not np.all(np.isfinite(data[k])):
            raise DatasetError(f'{filename}: {k} has NaN or infinite values')
    if n == 0:
        raise DatasetError(f'{filename}: the data set is empty')
