"""Reading a model file (the FDM's, the ILC's) so that nothing is computed from a broken one. No ROS.

A model file is a torch.save of a plain dict with a `format` tag, loaded with weights_only=True
(no code runs). read() turns every way a file cannot be read (missing, a folder, empty, truncated,
not a torch file, a pickle of anything but plain data) into a ModelError naming the file; the
loaders (fish_core.fdm.load, fish_ilc.policy.load) then check its structure with the helpers here:
every key present with the right type, the state dict holding exactly the tensors the network
needs (shapes, floating dtypes) and every weight and normalisation constant finite after it is
copied into the network. A node turns ModelError into `[fatal] ...` and exit 2.
"""

import math
import pickle
import re
from collections.abc import Mapping

import torch


class ModelError(ValueError):
    """A model file that cannot be used; the message names the file and what is wrong."""


def _reason(e):
    """One short line for why torch could not load a file (torch's own texts run to paragraphs, and its
    UnpicklingError advises loading with weights_only=False, which would run the file's code)."""
    if isinstance(e, pickle.UnpicklingError):
        return 'not a torch file of plain data (garbage, text, or a pickle that would run code to load)'
    if isinstance(e, EOFError):
        return 'empty or truncated'
    if isinstance(e, OSError):
        return e.strerror or str(e)
    text = re.sub(r'\x1b\[[0-9;]*m', '', str(e)).strip().splitlines()
    first = text[0].split('. ')[0] if text else ''
    what = f'{type(e).__name__}: {first}' if first else type(e).__name__
    return what if isinstance(e, RuntimeError) else f'not a torch file ({what})'


def read(filename, fmt, what):
    """The dict saved in `filename` with format tag `fmt`; ModelError for anything else. what: 'FDM', 'ILC'."""
    try:
        blob = torch.load(filename, map_location='cpu', weights_only=True)
    except Exception as e:  # noqa: BLE001 - torch raises many kinds for garbage (zip, pickle, EOF, Unicode, ...)
        raise ModelError(f'cannot load {what} from {filename!r}: {_reason(e)}') from e
    if not isinstance(blob, dict):
        raise ModelError(f'{filename!r} is not an {what} file: it holds a {type(blob).__name__}, not a dict of '
                         f'format {fmt!r}')
    if blob.get('format') != fmt:
        raise ModelError(f'{filename!r} is not an {what} file: format {blob.get("format")!r}, expected {fmt!r}')
    return blob


def field(filename, blob, key, types, what, default=None, required=True):
    """blob[key], checked to be of `types` (bool is never an int here); ModelError if missing or wrong."""
    if key not in blob:
        if required:
            raise ModelError(f'{filename!r}: the {what} file has no {key!r}')
        return default
    value = blob[key]
    if not isinstance(value, types) or (isinstance(value, bool) and bool not in _as_tuple(types)):
        names = '/'.join(t.__name__ for t in _as_tuple(types))
        raise ModelError(f'{filename!r}: {key!r} must be a {names}, got {type(value).__name__} {_short(value)}')
    return value


def int_in(filename, blob, key, lo, hi, what):
    value = field(filename, blob, key, int, what)
    if not lo <= value <= hi:
        raise ModelError(f'{filename!r}: {key!r} = {value} is outside [{lo}, {hi}]')
    return value


def finite_numbers(filename, key, values, count=None):
    """A list/tuple of `count` finite real numbers (not bools) as floats; ModelError otherwise."""
    ok = isinstance(values, (list, tuple)) and (count is None or len(values) == count) and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in values)
    if not ok:
        n = f'{count} ' if count is not None else ''
        raise ModelError(f'{filename!r}: {key!r} must be {n}finite numbers, got {_short(values)}')
    return [float(v) for v in values]


def check_tensors(filename, state_dict, shapes):
    """The state dict holds exactly the floating-point tensors `shapes` (name -> shape tuple)."""
    if not isinstance(state_dict, Mapping):
        raise ModelError(f"{filename!r}: 'state_dict' must be a dict of tensors, got {type(state_dict).__name__}")
    missing = [k for k in shapes if k not in state_dict]
    unexpected = [k for k in state_dict if k not in shapes]
    if missing or unexpected:
        raise ModelError(f"{filename!r}: 'state_dict' does not fit the network: missing {missing}, "
                         f'unexpected {unexpected}')
    for name, shape in shapes.items():
        t = state_dict[name]
        if not isinstance(t, torch.Tensor):
            raise ModelError(f'{filename!r}: state_dict[{name!r}] is a {type(t).__name__}, not a tensor')
        if not t.dtype.is_floating_point:
            raise ModelError(f'{filename!r}: state_dict[{name!r}] has dtype {t.dtype}, not a floating-point one')
        if tuple(t.shape) != tuple(shape):
            raise ModelError(f'{filename!r}: state_dict[{name!r}] has shape {tuple(t.shape)}, expected {tuple(shape)}')


def check_finite(filename, module, positive=()):
    """Every parameter and buffer of the loaded `module` is finite (as stored in its dtype: a float64 value
    too large for float32 becomes inf there), and the buffers named in `positive` (standard deviations) > 0."""
    for name, t in module.state_dict().items():
        bad = ~torch.isfinite(t)
        if bad.any():
            first = tuple(int(i) for i in bad.nonzero()[0])
            raise ModelError(f'{filename!r}: {name} has {int(bad.sum())} non-finite value(s) of {t.numel()} '
                             f'(first at {first}: {float(t[first])}); the model cannot be used')
        if name in positive and not bool((t > 0).all()):
            raise ModelError(f'{filename!r}: {name} must be positive (a standard deviation), got {t.tolist()}')


def _as_tuple(types):
    return types if isinstance(types, tuple) else (types,)


def _short(value, limit=60):
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + '...'
