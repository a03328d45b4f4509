"""Every way an FDM or ILC model file can be wrong gives a ModelError naming the file and what is wrong.

The cases start from a good file's dict and break one thing; the good file itself loads (the other side).
"""

import copy
import pickle

import pytest
import torch

from fish_core import fdm, model_file
from fish_ilc import policy

NAN, INF = float('nan'), float('inf')


def fdm_blob():
    torch.manual_seed(0)
    m = fdm.FDM()
    return {'format': fdm.FORMAT, 'hidden_units': 8, 'state_dict': dict(m.state_dict()),
            'units': copy.deepcopy(fdm.UNITS), 'action_normalization': {'offset_ms': 200.0, 'scale_ms': 700.0},
            'meta': {'val_rmse': {'x': 1.0}}}


def ilc_blob():
    torch.manual_seed(0)
    net = policy.IlcNet(200.0, 900.0)
    return {'format': policy.FORMAT, 'state_dict': dict(net.state_dict()), 'hidden_units': 8,
            'on_time_range_ms': [200.0, 900.0], 'features': list(policy.FEATURES),
            'feature_units': list(policy.FEATURE_UNITS), 'meta': {'method': 'BC'}}


def put(key, value):
    def edit(b):
        b[key] = value
    return edit


def drop(key):
    return lambda b: b.pop(key)


def tensor(name, fn):
    def edit(b):
        b['state_dict'][name] = fn(b['state_dict'][name].clone())
    return edit


def set_at(value, index=0):
    def fn(t):
        t.view(-1)[index] = value
        return t
    return fn


def sd_drop(name):
    return lambda b: b['state_dict'].pop(name)


# (case id, edit of a good dict, words the message must contain)
FDM_CASES = [
    ('no format', drop('format'), 'format None'),
    ('ILC tag', put('format', policy.FORMAT), "format 'fish-ilc/1'"),
    ('no hidden_units', drop('hidden_units'), "no 'hidden_units'"),
    ('hidden_units str', put('hidden_units', '8'), "'hidden_units' must be a int"),
    ('hidden_units bool', put('hidden_units', True), "'hidden_units' must be a int"),
    ('hidden_units 0', put('hidden_units', 0), 'outside [1, 1024]'),
    ('hidden_units huge', put('hidden_units', 10 ** 9), 'outside [1, 1024]'),
    ('hidden_units 16, tensors 8', put('hidden_units', 16), "has shape (8, 8), expected (16, 8)"),
    ('no state_dict', drop('state_dict'), "no 'state_dict'"),
    ('state_dict a list', put('state_dict', [1, 2]), "'state_dict' must be a dict"),
    ('missing tensor', sd_drop('net.2.bias'), "missing ['net.2.bias']"),
    ('extra tensor', lambda b: b['state_dict'].update(extra=torch.zeros(3)), "unexpected ['extra']"),
    ('wrong shape', tensor('net.0.weight', lambda t: t[:, :6]), "shape (8, 6), expected (8, 8)"),
    ('transposed', tensor('net.4.weight', lambda t: t.T.contiguous()), "shape (8, 6), expected (6, 8)"),
    ('int dtype', tensor('net.0.bias', lambda t: t.to(torch.int64)), 'dtype torch.int64'),
    ('bool dtype', tensor('state_mean', lambda t: t > 0), 'dtype torch.bool'),
    ('not a tensor', lambda b: b['state_dict'].update({'net.0.bias': [0.0] * 8}), 'is a list, not a tensor'),
    ('NaN weight', tensor('net.2.weight', set_at(NAN, 5)), 'net.2.weight has 1 non-finite'),
    ('inf bias', tensor('net.4.bias', set_at(-INF)), 'net.4.bias has 1 non-finite'),
    ('all NaN', tensor('net.0.weight', lambda t: t * NAN), 'net.0.weight has 64 non-finite'),
    ('NaN state_mean', tensor('state_mean', set_at(NAN, 3)), 'state_mean has 1 non-finite'),
    ('inf next_std', tensor('next_std', set_at(INF)), 'next_std has 1 non-finite'),
    ('float64 too large for float32', tensor('net.0.weight', lambda t: set_at(1e300)(t.double())),
     'net.0.weight has 1 non-finite'),
    ('zero state_std', tensor('state_std', set_at(0.0, 4)), 'state_std must be positive'),
    ('negative next_std', tensor('next_std', set_at(-1.0)), 'next_std must be positive'),
    ('no units', drop('units'), "no 'units'"),
    ('units in m', put('units', {'state': ['m', 'm', 'rad', 'm/s', 'm/s', 'rad/s'], 'action': ['s', 's']}),
     "'units'"),
    ('no action_normalization', drop('action_normalization'), "no 'action_normalization'"),
    ('other action_normalization', put('action_normalization', {'offset_ms': 0.0, 'scale_ms': 1000.0}),
     "'action_normalization'"),
    ('meta a list', put('meta', ['x']), "'meta' must be a dict"),
    ('val_rmse a string', put('meta', {'val_rmse': {'x': 'big'}}), "'val_rmse'"),
    ('val_rmse NaN', put('meta', {'val_rmse': {'x': NAN}}), "'val_rmse'"),
    ('val_rmse not a dict', put('meta', {'val_rmse': 3.0}), "'val_rmse'"),
]

ILC_CASES = [
    ('FDM tag', put('format', fdm.FORMAT), "format 'fish-fdm/1'"),
    ('no on_time_range_ms', drop('on_time_range_ms'), "no 'on_time_range_ms'"),
    ('range of 3', put('on_time_range_ms', [1.0, 2.0, 3.0]), 'must be 2 finite numbers'),
    ('range NaN', put('on_time_range_ms', [NAN, 900.0]), 'must be 2 finite numbers'),
    ('range str', put('on_time_range_ms', '200,900'), "'on_time_range_ms' must be a list/tuple"),
    ('range reversed', put('on_time_range_ms', [900.0, 200.0]), 'is not a range'),
    ('range negative', put('on_time_range_ms', [-100.0, 900.0]), 'is not a range'),
    ('no hidden_units', drop('hidden_units'), "no 'hidden_units'"),
    ('hidden 4, tensors 8', put('hidden_units', 4), 'expected (4, 6)'),
    ('missing x_std', sd_drop('x_std'), "missing ['x_std']"),
    ('wrong shape', tensor('net.2.weight', lambda t: t[:1]), 'shape (1, 8), expected (2, 8)'),
    ('int dtype', tensor('x_mean', lambda t: t.to(torch.int32)), 'dtype torch.int32'),
    ('NaN weight', tensor('net.0.weight', set_at(NAN, 7)), 'net.0.weight has 1 non-finite'),
    ('inf x_mean', tensor('x_mean', set_at(INF)), 'x_mean has 1 non-finite'),
    ('zero x_std', tensor('x_std', set_at(0.0)), 'x_std must be positive'),
    ('other features', put('features', ['a', 'b', 'c', 'd', 'e', 'f']), "'features'"),
    ('meta a str', put('meta', 'BC'), "'meta' must be a dict"),
]


def write(tmp_path, blob, name='m.pt'):
    f = tmp_path / name
    torch.save(blob, str(f))
    return str(f)


@pytest.mark.parametrize('loader, make', [(fdm.load, fdm_blob), (lambda f: policy.load(f)[1], ilc_blob)],
                         ids=['fdm', 'ilc'])
def test_the_good_file_loads(tmp_path, loader, make):
    assert loader(write(tmp_path, make())) is not None


BROKEN = [(fdm_blob, fdm.load, *c) for c in FDM_CASES] + [(ilc_blob, policy.load, *c) for c in ILC_CASES]
BROKEN_IDS = [f'fdm-{c[0]}' for c in FDM_CASES] + [f'ilc-{c[0]}' for c in ILC_CASES]


@pytest.mark.parametrize('make, loader, case, edit, words', BROKEN, ids=BROKEN_IDS)
def test_a_model_file_with_a_wrong_structure_or_values_is_refused(tmp_path, make, loader, case, edit, words):
    blob = make()
    edit(blob)
    f = write(tmp_path, blob)
    with pytest.raises(model_file.ModelError) as e:
        loader(f)
    assert f in str(e.value) and words in str(e.value), str(e.value)


class Opaque:
    """Not plain data: weights_only refuses to unpickle it (no code from a model file runs)."""


def unreadable_files(tmp_path):
    """name -> a file that is no model file at all (or not there)."""
    good = tmp_path / 'good.pt'
    torch.save(fdm_blob(), str(good))
    data = good.read_bytes()
    files = {'missing': tmp_path / 'missing.pt', 'a folder': tmp_path}
    contents = {
        'empty': b'', 'garbage bytes': bytes(range(256)) * 4, 'text': b'this is not a model\n',
        'truncated': data[:len(data) // 2], 'one byte flipped in the header': bytes([data[0] ^ 0xFF]) + data[1:],
        'a plain pickle': pickle.dumps({'format': fdm.FORMAT}), 'a pickled object': pickle.dumps(Opaque()),
        'csv': b'x,y\n0.1,0.2\n', 'npz-like zip': b'PK\x03\x04' + b'\0' * 60,
    }
    for name, content in contents.items():
        f = tmp_path / (name.replace(' ', '_') + '.pt')
        f.write_bytes(content)
        files[name] = f
    torch.save([1, 2, 3], str(tmp_path / 'list.pt'))
    files['a list'] = tmp_path / 'list.pt'
    torch.save(torch.zeros(3), str(tmp_path / 'tensor.pt'))
    files['a tensor'] = tmp_path / 'tensor.pt'
    torch.save(fdm.FDM(), str(tmp_path / 'module.pt'))        # a whole nn.Module: needs code to unpickle
    files['a pickled nn.Module'] = tmp_path / 'module.pt'
    return files


UNREADABLE = ['missing', 'a folder', 'empty', 'garbage bytes', 'text', 'truncated', 'one byte flipped in the header',
              'a plain pickle', 'a pickled object', 'csv', 'npz-like zip', 'a list', 'a tensor', 'a pickled nn.Module']


@pytest.mark.parametrize('loader, error', [(fdm.load, fdm.ModelError), (policy.load, policy.ModelError)],
                         ids=['fdm', 'ilc'])
@pytest.mark.parametrize('case', UNREADABLE)
def test_unreadable_or_garbage_files_are_refused(tmp_path, loader, error, case):
    f = str(unreadable_files(tmp_path)[case])
    with pytest.raises(error) as e:
        loader(f)
    text = str(e.value)
    assert f in text and '\n' not in text, text        # one line that names the file


def test_one_error_class():
    """The nodes catch fish_core.fdm.ModelError and fish_ilc.policy.ModelError: the same ValueError subclass."""
    assert fdm.ModelError is model_file.ModelError is policy.ModelError
    assert issubclass(model_file.ModelError, ValueError)
