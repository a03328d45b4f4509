"""Topic-level tests of the simulation graph: every node its own process, own ROS domain,
discovery on loopback only, bounded in time."""

import csv
import io
import json
import math
import os
import subprocess
import sys
import time

import pytest

from ros_probe import the_command_came_from as one_command_from
from ros_probe import the_summary_agrees

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_SIM = os.path.join(ROOT, 'ros2_ws', 'run_sim.py')
pytestmark = pytest.mark.integration

# gmpc_node's default fast mode (the faithful N = 1000 runs are `make results`), look-ahead 20 mm,
# within one step's reach of this robot (docs/results.md).
FAST_GMPC = ['--set', 'gmpc_node.mode=fast', '--set', 'gmpc_node.lookahead=0.02']


def run_sim(tmp_path, colcon_install, domain_id, *extra, timeout=300):
    out = tmp_path / 'run'
    cmd = [sys.executable, RUN_SIM, '--install', colcon_install, '--domain-id', str(domain_id),
           '--out', str(out), '--stall-timeout', '30', '--timeout', str(timeout - 30), '--quiet', *extra]
    from fish_bringup.runner import ros_env
    env = ros_env(colcon_install)    # the script imports the packages of the install under test
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    return r, out


def test_sim_graph_reaches_the_path_end_from_above(tmp_path, colcon_install, domain_id):
    r, out = run_sim(tmp_path, colcon_install, domain_id, '--start', 'above', '--model', 'fdm', *FAST_GMPC)
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['reached_end'] and summary['end_reason'] == 'reached_end'
    assert summary['rmse_mm'] <= 15.0
    assert the_summary_agrees(summary) > 10
    assert summary['sim_s'] > 0.4 * summary['steps']  # each step lasts b + d >= 0.4 s of sim time
    assert (out / 'trajectory.png').stat().st_size > 10_000
    rows = (out / 'trajectory.csv').read_text().strip().splitlines()
    assert len(rows) == summary['steps'] + 2  # header, start, one row per step
    for name in ('fdm_sim_node', 'gmpc_node', 'path_publisher'):
        assert 'Traceback' not in (out / 'logs' / f'{name}.log').read_text()
    # the node and closed_loop run the same controller object: the same actions, the same trajectory
    from fish_core import assets, fdm
    from fish_core.closed_loop import run_episode
    from fish_core.path import bezier_path
    from fish_fdm_sim.simulator import FdmRobot
    from fish_gmpc.controller import GmpcController
    model = fdm.load(assets.shipped(assets.FDM))
    ep = run_episode(GmpcController(model, {'mode': 'fast', 'lookahead': 0.02}), FdmRobot(model), bezier_path(),
                     (0.10, 0.45, 0.0))
    steps = list(csv.DictReader(io.StringIO('\n'.join(rows))))[1:]
    assert len(ep.actions) == len(steps)
    for (b, d), row in zip(ep.actions, steps):
        assert (b, d) == pytest.approx((float(row['left_on_time_s']), float(row['right_on_time_s'])), abs=1e-6)
    assert ep.summary(bezier_path())['rmse_mm'] == pytest.approx(summary['rmse_mm'], abs=0.01)


def test_sim_graph_with_the_ilc_follows_the_paper_case(tmp_path, colcon_install, domain_id):
    r, out = run_sim(tmp_path, colcon_install, domain_id, '--controller', 'ilc', '--start', 'on')
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['controller'] == 'ilc' and summary['reached_end']
    assert summary['rmse_mm'] <= 4.6                # the paper's ILC figure
    assert the_summary_agrees(summary) > 20


def test_real_time_factor_paces_the_plant(tmp_path, colcon_install, domain_id):
    """On the plant, paced at 2x real time: sim time runs at most twice as fast as the wall clock."""
    t0 = time.monotonic()
    r, out = run_sim(tmp_path, colcon_install, domain_id, '--model', 'plant', '--max-steps', '3',
                     '--real-time-factor', '2.0', '--set', 'gmpc_node.iterations=10')
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    # the controller spends the budget itself: no fourth command after the third step (it went out before)
    assert summary['end_reason'] == 'step_budget' and the_summary_agrees(summary) == 3
    assert summary['sim_s'] > 1.2            # three steps of >= 0.4 s
    assert wall > summary['sim_s'] / 2.0


def test_run_sim_rejects_bad_arguments(tmp_path, colcon_install, domain_id):
    r, _ = run_sim(tmp_path, colcon_install, domain_id, '--start', '0.1,nan,0', timeout=60)
    assert r.returncode == 2 and '--start' in r.stderr
    r, _ = run_sim(tmp_path, colcon_install, domain_id, '--path', str(tmp_path / 'missing.csv'), timeout=60)
    assert r.returncode != 0 and 'no such file' in r.stderr


def the_command_came_from(probe, stamp):
    """ros_probe's check (one command, from the odometry stamped `stamp`), and its on-times in the controllers'
    default range."""
    one_command_from(probe, stamp)
    b, d = probe.commands[0]
    assert 0.2 <= b <= 0.9 and 0.2 <= d <= 0.9


@pytest.mark.parametrize('controller', [
    pytest.param(None, marks=pytest.mark.controller('fish_gmpc', 'gmpc_node', {'iterations': 5}), id='gmpc'),
    pytest.param(None, marks=pytest.mark.controller('fish_ilc', 'ilc_node', {}), id='ilc')])
def test_malformed_path_or_nan_state_gets_an_error_and_no_command(lone_controller, controller):
    probe, graph = lone_controller
    # an empty path, then a NaN path: both refused, and a state with no valid path gets no command
    probe.publish_path([])
    assert probe.spin(10, lambda: any('rejected path' in e for e in probe.errors))
    from fish_core.path import bezier_path
    bad = bezier_path()
    bad[5, 1] = math.nan
    probe.publish_path(bad)
    assert probe.spin(10, lambda: sum('rejected path' in e for e in probe.errors) >= 2)
    probe.publish_odometry()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: int(s[2].get('odometry', 0)) >= 1))
    # a valid path but a NaN state
    probe.publish_path()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    probe.publish_odometry(y=math.nan)
    assert probe.spin(10, lambda: any('rejected odometry' in e for e in probe.errors))
    # and the next valid state gets the one and only command: the checks above could have failed
    the_command_came_from(probe, probe.publish_odometry())
    assert not graph.dead()


@pytest.mark.controller('fish_ilc', 'ilc_node', {'max_state_age': 0.5})
def test_a_late_state_is_predicted_to_the_command_time_and_a_stale_one_dropped(lone_controller):
    probe, graph = lone_controller
    probe.publish_path()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    probe.publish_odometry(age=2.0)                       # older than max_state_age: not planned from
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: int(s[2].get('stale_dropped', 0)) >= 1))
    stamp = probe.publish_odometry(age=0.25, twist=(0.02, 0.0, 0.0))
    the_command_came_from(probe, stamp)
    ahead = float(probe.solves[0][2]['predicted_s'])
    assert 0.25 <= ahead <= 0.5                           # from the stamp to the command: at most max_state_age
    assert 'not planned from' in graph.nodes[0].log_tail()


@pytest.mark.controller('fish_ilc', 'ilc_node', {'future_hold': 0.5})
def test_odometry_stamped_in_the_future_is_rejected_and_blocks_nothing(lone_controller):
    probe, graph = lone_controller
    probe.publish_path()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    probe.publish_odometry(age=-3600.0)                   # an hour ahead of the clock
    assert probe.spin(10, lambda: any('stamped 3' in e and 'after the clock' in e for e in probe.errors))
    the_command_came_from(probe, probe.publish_odometry())


@pytest.mark.controller('fish_ilc', 'ilc_node', {'stale_timeout': 0.5})
def test_no_usable_odometry_is_reported_and_the_controller_recovers_by_itself(lone_controller):
    probe, graph = lone_controller
    probe.publish_path()
    assert probe.spin(20, lambda: any('no usable odometry' in e for e in probe.errors))
    assert 'no usable odometry' in graph.nodes[0].log_tail()          # and a WARN in the log
    the_command_came_from(probe, probe.publish_odometry())
    assert probe.spin(10, lambda: 'planning resumes' in graph.nodes[0].log_tail())


@pytest.mark.controller('fish_gmpc', 'gmpc_node', {'mode': 'fast'})
def test_diagnostics_report_each_solve(lone_controller):
    probe, _ = lone_controller
    probe.publish_path()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    probe.publish_odometry()
    assert probe.spin(30, lambda: probe.solves)
    level, message, values = probe.solves[0]
    assert values['mode'] == 'fast' and int(values['iterations']) > 0 and float(values['cost']) > 0
    assert float(values['solve_ms']) > 0 and int(values['step']) == 1
    # OK 'solved', or WARN when this (loaded) machine took longer than the step: never an error
    assert (level, message) in ((0, 'solved'), (1, 'solve overran the step'))


@pytest.mark.controller('fish_gmpc', 'gmpc_node',
                        {'mode': 'faithful', 'iterations': 300, 'on_time_min': 0.2, 'on_time_max': 0.25})
def test_a_solve_longer_than_its_step_is_reported(lone_controller):
    """Faithful with 300 iterations takes ~2 s here; the step it plans lasts at most 0.5 s."""
    probe, _ = lone_controller
    probe.publish_path()
    assert probe.spin(10, lambda: probe.status_since(0, lambda s: s[1] == 'running'))
    probe.publish_odometry()
    assert probe.spin(60, lambda: probe.solves)
    level, message, values = probe.solves[0]
    assert level == 1 and message == 'solve overran the step'  # WARN
    assert float(values['solve_ms']) > 500 and len(probe.commands) == 1
