"""fish_core.limits, the one place of the robot's on-time limits, and every schema, constant and params file
that has an on-time: the controllers' ranges lie inside what the firmware accepts, the robot's stand-ins and
the bridge accept exactly that, and the range check says what is wrong on both sides of each bound. No ROS."""

import math
import pathlib
import re

import pytest
import yaml

from fish_core import limits
from fish_core.limits import check_on_time_range, check_on_times

CONTROL_ON_TIME_MIN_S, FIRMWARE_ON_TIME_MIN_S = limits.CONTROL_ON_TIME_MIN_S, limits.FIRMWARE_ON_TIME_MIN_S
FIRMWARE_ON_TIME_MAX_S, FIRMWARE_ON_TIME_MAX_MS = limits.FIRMWARE_ON_TIME_MAX_S, limits.FIRMWARE_ON_TIME_MAX_MS

SRC = pathlib.Path(__file__).resolve().parents[2]


def schemas():
    """(name, Schema, 'controller' | 'robot') of every component with an on-time range."""
    from fish_bridge.link import BRIDGE
    from fish_fdm_sim.simulator import SIM
    from fish_gmpc.controller import GMPC
    from fish_record.excitation import EXCITATION
    return [('gmpc', GMPC, 'controller'), ('excitation', EXCITATION, 'controller'),
            ('fdm_sim', SIM, 'robot'), ('bridge', BRIDGE, 'robot')]


SCHEMAS = {name: (schema, role) for name, schema, role in schemas()}


def test_the_limits_themselves():
    assert FIRMWARE_ON_TIME_MIN_S == 0.0 < CONTROL_ON_TIME_MIN_S < FIRMWARE_ON_TIME_MAX_S == 1.5
    assert FIRMWARE_ON_TIME_MAX_MS == 1500


@pytest.mark.parametrize('name', sorted(SCHEMAS))
def test_each_schema_range_and_default_sits_inside_the_firmware_limits(name):
    schema, role = SCHEMAS[name]
    lo_p, hi_p = schema['on_time_min'], schema['on_time_max']
    lowest = CONTROL_ON_TIME_MIN_S if role == 'controller' else FIRMWARE_ON_TIME_MIN_S
    for p in (lo_p, hi_p):
        assert (p.lo, p.hi) == (lowest, FIRMWARE_ON_TIME_MAX_S), (p.name, p.lo, p.hi)
        assert p.unit == 's'
    # the defaults form a range the check takes; the robot's stand-ins and the bridge accept all the firmware does
    check_on_time_range(lo_p.default, hi_p.default, controller=role == 'controller')
    if role == 'robot':
        assert (lo_p.default, hi_p.default) == (FIRMWARE_ON_TIME_MIN_S, FIRMWARE_ON_TIME_MAX_S)
    # the most a parameter can be set to is still accepted downstream
    check_on_time_range(lo_p.lo, hi_p.hi, controller=role == 'controller')


@pytest.mark.parametrize('controller', [n for n, (_, r) in SCHEMAS.items() if r == 'controller'])
@pytest.mark.parametrize('robot', [n for n, (_, r) in SCHEMAS.items() if r == 'robot'])
def test_no_controller_default_is_refused_by_a_robot_default(controller, robot):
    c, r = SCHEMAS[controller][0].defaults(), SCHEMAS[robot][0].defaults()
    assert r['on_time_min'] <= c['on_time_min'] <= c['on_time_max'] <= r['on_time_max']


def test_gmpc_cold_start_is_inside_the_limits():
    from fish_gmpc.controller import GMPC
    p = GMPC['initial_on_time']
    assert (p.lo, p.hi) == (CONTROL_ON_TIME_MIN_S, FIRMWARE_ON_TIME_MAX_S)
    assert all(GMPC['on_time_min'].default <= v <= GMPC['on_time_max'].default for v in p.default)


def test_the_firmware_emulator_and_plant_take_their_limit_from_limits():
    from fish_emulation.emulator import EMULATOR, Firmware
    from fish_fdm_sim.plant import PlantParams
    p = EMULATOR['max_on_time']
    assert p.default == FIRMWARE_ON_TIME_MAX_S and p.hi == FIRMWARE_ON_TIME_MAX_S and p.lo == FIRMWARE_ON_TIME_MIN_S
    assert Firmware().max_on_time_ms == FIRMWARE_ON_TIME_MAX_MS
    assert PlantParams().max_on_time_s == FIRMWARE_ON_TIME_MAX_S


def test_every_on_time_parameter_in_the_source_is_in_this_table():
    """A new on-time parameter somewhere must be added here (and so checked against the limits)."""
    found = set()
    for path in SRC.glob('fish_*/fish_*/*.py'):
        for name in re.findall(r"Param\(\s*'(\w*on_time\w*)'", path.read_text()):
            found.add((path.parent.name, name))
    assert found == {('fish_gmpc', 'on_time_min'), ('fish_gmpc', 'on_time_max'), ('fish_gmpc', 'initial_on_time'),
                     ('fish_record', 'on_time_min'), ('fish_record', 'on_time_max'),
                     ('fish_fdm_sim', 'on_time_min'), ('fish_fdm_sim', 'on_time_max'),
                     ('fish_bridge', 'on_time_min'), ('fish_bridge', 'on_time_max'),
                     ('fish_emulation', 'max_on_time')}, found


@pytest.mark.parametrize('model', ['ilc_bc.pt', 'ilc_dagger.pt'])
def test_the_shipped_ilc_models_act_inside_the_limits(model):
    from fish_ilc import assets
    from fish_ilc.controller import IlcController
    from fish_ilc.policy import load
    _, policy = load(assets.shipped(model))
    check_on_time_range(policy.lo / 1000.0, policy.hi / 1000.0)
    IlcController(policy)


@pytest.mark.parametrize('lo_ms, hi_ms, words', [
    (200.0, 1500.0, None),
    (200.0, 1501.0, "the ILC model's on-time max 1.501 s is above the firmware's limit 1.5 s"),
    (1.0, 900.0, None),
    (0.0, 900.0, "the ILC model's on-time min 0.0 s is too short for a controller"),
])
def test_an_ilc_model_trained_outside_the_limits_is_refused(lo_ms, hi_ms, words):
    from fish_ilc.controller import IlcController
    from fish_ilc.policy import IlcNet, IlcPolicy
    policy = IlcPolicy(IlcNet(lo_ms, hi_ms))
    if words is None:
        IlcController(policy)
        return
    with pytest.raises(ValueError) as e:
        IlcController(policy)
    assert words in str(e.value)


def shipped_params():
    """(file, node) -> the values the node runs with from that file: its schema's defaults and what the file sets."""
    from fish_bringup.interfaces_doc import schema_of
    out = {}
    for path in sorted((SRC / 'fish_bringup' / 'params').glob('*.yaml')):
        for key, section in (yaml.safe_load(path.read_text()) or {}).items():
            node = key.split('/')[-1]
            given = (section or {}).get('ros__parameters') or {}
            out[(path.name, node)] = {**schema_of(node).defaults(), **given}
    return out


def test_the_shipped_params_files_agree_with_the_limits():
    params = shipped_params()
    ranges = {k: (v['on_time_min'], v['on_time_max']) for k, v in params.items() if 'on_time_min' in v}
    assert ranges, 'no on-time range in the params files'
    for (file, node), (lo, hi) in ranges.items():
        controller = node not in ('bridge_node', 'fdm_sim_node')
        check_on_time_range(lo, hi, controller=controller)
        if controller:   # inside what the robot's stand-in or the bridge of the same graph accepts
            for (f, n), (rlo, rhi) in ranges.items():
                if f == file and n in ('bridge_node', 'fdm_sim_node'):
                    assert rlo <= lo <= hi <= rhi, (file, node, n)
    for (file, node), v in params.items():
        if 'max_on_time' in v:
            assert v['max_on_time'] <= FIRMWARE_ON_TIME_MAX_S, (file, node)


# --- the range check: both sides of every bound, and what it says -------------------------------------------
RANGES = [  # lo, hi, controller, the words of the refusal (None: accepted)
    (CONTROL_ON_TIME_MIN_S, 0.9, True, None),
    (0.0009, 0.9, True, 'on_time_min 0.0009 s is too short for a controller: it must be at least 0.001 s'),
    (0.0, 0.9, True, 'on_time_min 0.0 s is too short for a controller'),
    (-0.001, 0.9, True, 'on_time_min -0.001 s is negative'),
    (0.0, 0.9, False, None),
    (-1e-9, 0.9, False, 'on_time_min -1e-09 s is negative'),
    (0.2, 1.5, True, None),
    (0.2, 1.5000001, True, "on_time_max 1.5000001 s is above the firmware's limit 1.5 s"),
    (0.0, 1.5000001, False, "on_time_max 1.5000001 s is above the firmware's limit 1.5 s"),
    (0.2, -0.1, True, 'on_time_max -0.1 s is negative'),
    (0.5, 0.5, True, None),
    (0.5000001, 0.5, True, 'the on-time range is empty: on_time_min 0.5000001 s > on_time_max 0.5 s'),
    (1.6, 1.4, False, 'the on-time range is empty'),
    (math.nan, 0.9, True, 'on_time_min must be finite'),
    (0.2, math.inf, False, 'on_time_max must be finite'),
    ('a', 0.9, True, 'must be numbers'),
    (None, 0.9, False, 'must be numbers'),
]


@pytest.mark.parametrize('lo, hi, controller, words', RANGES)
def test_the_range_check_says_what_is_wrong(lo, hi, controller, words):
    if words is None:
        assert check_on_time_range(lo, hi, controller=controller) == (float(lo), float(hi))
        return
    with pytest.raises(ValueError) as e:
        check_on_time_range(lo, hi, controller=controller)
    assert words in str(e.value)
    assert 'empty' not in str(e.value) or 'empty' in words          # the old misleading message is gone


def test_the_range_check_names_the_parameters_it_is_given():
    with pytest.raises(ValueError, match='MAX 2.0 s is above'):
        check_on_time_range(0.2, 2.0, names=('MIN', 'MAX'))


# --- through each component's own check: the run-time path of a parameter change ----------------------------
COMPONENTS = [  # component, values, the words of the refusal (None: accepted)
    ('gmpc', {'on_time_max': 1.5}, None),
    ('gmpc', {'on_time_max': 1.6}, 'on_time_max must be in [0.001, 1.5] s'),
    ('gmpc', {'on_time_max': 2.0}, 'on_time_max must be in [0.001, 1.5] s'),
    ('gmpc', {'on_time_min': 0.001}, None),
    ('gmpc', {'on_time_min': 0.0}, 'on_time_min must be in [0.001, 1.5] s'),
    ('gmpc', {'on_time_min': 0.9, 'on_time_max': 0.2}, 'the on-time range is empty'),
    ('gmpc', {'initial_on_time': [1.6, 0.5]}, 'initial_on_time must be in [0.001, 1.5] s'),
    ('excitation', {'on_time_max': 1.5}, None),
    ('excitation', {'on_time_max': 1.51}, 'on_time_max must be in [0.001, 1.5] s'),
    ('excitation', {'on_time_min': 0.0}, 'on_time_min must be in [0.001, 1.5] s'),
    ('excitation', {'on_time_min': 0.8, 'on_time_max': 0.5}, 'the on-time range is empty'),
    ('bridge', {'on_time_min': 0.0, 'on_time_max': 1.5}, None),
    ('bridge', {'on_time_max': 1.6}, 'on_time_max must be in [0, 1.5] s'),
    ('bridge', {'on_time_min': -0.1}, 'on_time_min must be in [0, 1.5] s'),
    ('bridge', {'on_time_min': 1.0, 'on_time_max': 0.5}, 'the on-time range is empty: on_time_min 1.0 s'),
    ('fdm_sim', {'on_time_max': 1.6}, 'on_time_max must be in [0, 1.5] s'),
    ('fdm_sim', {'on_time_min': 1.0, 'on_time_max': 0.5}, 'the on-time range is empty'),
]


def component_check(component, values):
    if component == 'gmpc':
        from fish_gmpc.controller import gmpc_config
        return gmpc_config(values)
    if component == 'excitation':
        from fish_record.excitation import ExcitationPolicy
        return ExcitationPolicy(values)
    if component == 'bridge':
        from fish_bridge.link import check_bridge
        return check_bridge(values)
    from fish_fdm_sim.simulator import SIM, make_robot
    return make_robot(SIM.check({'model': 'plant', **values}))


@pytest.mark.parametrize('component, values, words', COMPONENTS)
def test_each_component_refuses_a_range_the_firmware_would_not_take(component, values, words):
    if words is None:
        component_check(component, values)
        return
    with pytest.raises(ValueError) as e:
        component_check(component, values)
    assert words in str(e.value)


def test_a_command_outside_a_range_is_refused_or_clamped():
    """The one on-time check of a command (bridge_node, fdm_sim_node)."""
    assert check_on_times(0.5, 0.3, 0.0, 1.5) == (0.5, 0.3, '')
    with pytest.raises(ValueError, match='left on-time 2.0 s outside'):
        check_on_times(2.0, 0.3, 0.0, 1.5)
    with pytest.raises(ValueError, match='right on-time -0.1 s outside'):
        check_on_times(0.5, -0.1, 0.0, 1.5)
    with pytest.raises(ValueError, match='finite'):
        check_on_times(float('nan'), 0.3, 0.0, 1.5)
    with pytest.raises(ValueError, match='finite'):
        check_on_times(0.3, float('inf'), 0.0, 1.5, clamp=True)   # clamping never applies to NaN / inf
    left, right, note = check_on_times(2.0, -0.1, 0.0, 1.5, clamp=True)
    assert (left, right) == (1.5, 0.0) and note == 'left 2.0 s clamped to 1.5 s; right -0.1 s clamped to 0.0 s'
