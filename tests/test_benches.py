"""The benches' shared parts, without running a bench: every bench/*.py (not bench/_*.py) parses --quick and
--json, and bench/_bench.py writes the header every bench/results/*.json has, with the figures beneath."""

import glob
import importlib.util
import json
import math
import os
import sys
from unittest import mock

import pytest

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'bench')
BENCHES = ('bag_fdm', 'bridge', 'gmpc_costs', 'gmpc_revisions', 'gmpc_speed', 'ilc_speed', 'lab_soak', 'latency',
           'node_startup', 'tracker')


def load(name):
    """bench/<name>.py as a module, by path (as `python bench/<name>.py` sees it: _bench importable)."""
    if '_bench' not in sys.modules:
        _load('_bench', '_bench')
    return sys.modules['_bench'] if name == '_bench' else _load(name, f'bench_{name}')


def _load(name, module_name):
    spec = importlib.util.spec_from_file_location(module_name, os.path.join(BENCH, f'{name}.py'))
    module = importlib.util.module_from_spec(spec)
    with mock.patch.dict(os.environ):          # tracker.py sets OMP_NUM_THREADS for its own process
        sys.modules[module_name] = module
        spec.loader.exec_module(module)
    return module


def test_every_bench_is_listed():
    found = {os.path.basename(p)[:-3] for p in glob.glob(os.path.join(BENCH, '*.py'))} - {'_bench'}
    assert set(BENCHES) == found              # a new bench joins the list (and takes --quick)


@pytest.mark.parametrize('name', BENCHES)
def test_bench_parses_quick_and_json(name):
    module = load(name)
    args = module.parser().parse_args(['--quick', '--json', 'out.json'])
    assert args.quick is True and args.json == 'out.json'
    full = module.parser().parse_args([])
    assert full.quick is False and full.json is None


def test_session_writes_the_header_and_the_figures(tmp_path):
    _bench = load('_bench')
    args = _bench.parser('doc', 'fewer').parse_args(['--quick', '--json', str(tmp_path / 'x' / 'r.json')])
    session = _bench.Session('demo', args, ['--quick', '--json', args.json])
    session.write(args.json, {'median_ms': 1.5, 'missing': math.nan, 'count': _bench.np.int64(3)})
    data = json.loads((tmp_path / 'x' / 'r.json').read_text())
    assert set(data) == {'bench', 'date', 'command', 'args', 'quick', 'machine', 'wall_s', 'figures'}
    assert data['bench'] == 'demo' and data['quick'] is True
    assert data['command'] == ['bench/demo.py', '--quick', '--json', args.json]
    assert data['args'] == {'json': args.json, 'quick': True}
    assert data['machine']['cpu_count'] == os.cpu_count()
    assert len(data['machine']['load_average_start']) == len(data['machine']['load_average_end']) == 3
    assert data['figures']['median_ms'] == 1.5 and data['figures']['count'] == 3
    assert math.isnan(data['figures']['missing'])


def test_stats_leave_out_missing_values():
    _bench = load('_bench')
    s = _bench.stats([3.0, None, 1.0, math.nan, 2.0])
    assert (s['n'], s['median'], s['min'], s['max']) == (3, 2.0, 1.0, 3.0)
    assert 2.9 < s['p99'] <= 3.0
    assert _bench.stats([])['n'] == 0 and math.isnan(_bench.stats([])['median'])


def test_results_live_section_reads_the_figures_under_the_header(tmp_path):
    from fish_experiments.results import live_section
    _bench = load('_bench')
    wire = {'n': 12, 'median': 41.5, 'p99': 77.0, 'min': 30.0, 'max': 78.0}
    column = {'stamp_to_wire_ms': wire, 'stages': {'solve_ms': dict(wire, median=9.5)}}
    run = {'controller': 'ilc', 'start': 'on', 'reached_end': True, 'end_reason': 'end', 'steps': 30,
           'rmse_mm': 0.86, 'plant_rmse_mm': 0.9, 'rmse_ratio': 0.956, 'max_stop_s': 1.23}
    soak = {'of': 1, 'reached_end': 1, 'within_2x': 1, 'worst_rmse_ratio': 0.956, 'clean_stops': 1,
            'slowest_stop_s': 1.23, 'runs': [run]}
    args = _bench.parser('doc', 'fewer').parse_args([])
    _bench.Session('latency', args, []).write(str(tmp_path / 'latency.json'),
                                              {'quiet': dict(column, controllers={'gmpc': column})})
    _bench.Session('lab_soak', args, []).write(str(tmp_path / 'lab_soak.json'), soak)
    text = '\n'.join(live_section(str(tmp_path)))
    assert '| quiet | G-MPC | 41.5 | 77.0 | 12 |' in text
    assert '| solve | 9.5 / ' in text
    assert 'Soak, quiet: reached the end 1/1' in text and '| 1 | ILC | on | yes | 30 |' in text
