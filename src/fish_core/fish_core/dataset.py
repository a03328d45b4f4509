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
    """Read a data set: (dict of arrays, meta dict). Raises DatasetError with the reason."""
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
    return data, meta


def _check(data, filename):
    n = len(data['state'])
    for k, shape in _SHAPES.items():
        if data[k].shape != (n,) + shape:
            raise DatasetError(f'{filename}: {k} has shape {data[k].shape}, expected {(n,) + shape}')
        if not np.all(np.isfinite(data[k])):
            raise DatasetError(f'{filename}: {k} has NaN or infinite values')
    if n == 0:
        raise DatasetError(f'{filename}: the data set is empty')
