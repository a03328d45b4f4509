"""Bag -> data set: the cut at command boundaries, each drop reason, and the same from a real bag file."""

import math

import numpy as np
import pytest

from fish_core.episode import Command, measure
from fish_core.frames import body_twist_to_world_state
from fish_core.transitions import CutSettings, cut
from fish_core.units import state_si_to_paper
from fish_record.bag import BagError, BagWriter
from fish_record.bag_dataset import extract, main
from synthetic_bags import RELIABLE, command_cdr, odom_cdr, sent_cdr

V = 0.02            # m/s along the heading
YAW = math.pi / 2   # heading +y: the robot's forward (its x) is the tank's y
RATE = 30.0


def straight_track(t_end=6.0, x=0.3, y0=0.2):
    """30 Hz odometry of a robot swimming straight along +y: stamps (ns) and world states (SI)."""
    t = np.arange(0.0, t_end, 1.0 / RATE)
    ns = np.round(t * 1e9).astype(np.int64)
    states = np.array([body_twist_to_world_state((x, y0 + V * ti, YAW), (V, 0.0, 0.0)) for ti in t])
    return ns, states


def cmd(t, b=0.2, d=0.3, acked=True):
    return Command(int(round(t * 1e9)), b, d, 'acked' if acked else 'failed')


def test_one_step_in_the_robot_coordinate():
    ns, states = straight_track()
    arrays, report = cut([cmd(0.51)], ns, states)
    assert report['tuples'] == 1 and report['dropped'] == 0
    # start: the last frame at or before 0.51 s is frame 15 (0.500 s); end: the first at or after
    # 0.51 + 0.5 - tolerance = 1.005 s is frame 31 (1.0333 s)
    dt = 31 / RATE - 15 / RATE
    np.testing.assert_allclose(arrays['state'][0], [0, 0, 0, V * 1e3, 0, 0], atol=1e-9)
    np.testing.assert_allclose(arrays['next_state'][0], [V * dt * 1e3, 0, 0, V * 1e3, 0, 0], atol=1e-6)
    np.testing.assert_allclose(arrays['action'][0], [200.0, 300.0])
    assert arrays['duration_ms'][0] == pytest.approx((31 / RATE - 0.51) * 1e3, abs=1e-3)
    np.testing.assert_allclose(arrays['world_state'][0][:3], [300.0, 200.0 + V * 0.5 * 1e3, YAW], atol=1e-6)


def test_chained_steps_share_states_and_one_episode():
    ns, states = straight_track()
    commands = [cmd(0.5 + 0.55 * k) for k in range(6)]
    arrays, report = cut(commands, ns, states)
    assert report['tuples'] == 6 and report['episodes'] == 1 and report['placements'] == 0
    assert np.all(arrays['episode'] == 0)


def test_the_cut_ends_each_step_where_the_episode_measure_does():
    ns, states = straight_track()
    commands = [cmd(0.5 + 0.55 * k) for k in range(6)]
    arrays, _ = cut(commands, ns, states)
    result = measure(commands, ns, states, np.array([[0.3, 0.1, YAW], [0.3, 0.5, YAW]]))
    assert result.steps == 6
    np.testing.assert_allclose(arrays['next_world_state'], state_si_to_paper(result.positions), atol=1e-9)
    np.testing.assert_allclose(arrays['world_state'][0], state_si_to_paper(result.start_state), atol=1e-9)


def drop_reason(commands, ns, states, **settings):
    _, report = cut(commands, ns, states, CutSettings(**settings))
    return [d['reason'] for d in report['dropped_steps']]


def test_each_drop_reason():
    ns, states = straight_track()
    assert drop_reason([cmd(1.0, acked=False)], ns, states) == ['not_acked']
    assert drop_reason([cmd(-1.0)], ns, states) == ['no_start_state']
    assert drop_reason([cmd(5.8)], ns, states) == ['no_end_state']
    assert drop_reason([cmd(1.0), cmd(1.2)], ns, states) == ['overlapped']
    gap_before = (ns < 0.6e9) | (ns > 1.0e9)          # tracker lost for 0.4 s before the command
    assert drop_reason([cmd(1.0)], ns[gap_before], states[gap_before]) == ['stale_start_state']
    gap_after = (ns < 1.4e9) | (ns > 1.8e9)           # lost around the step end (1.5 s)
    assert drop_reason([cmd(1.0)], ns[gap_after], states[gap_after]) == ['late_end_state']
    near, near_states = straight_track(x=0.02)
    assert drop_reason([cmd(1.0)], near, near_states) == ['near_wall']
    glitch = states.copy()
    glitch[ns > 1.2e9, 0] += 0.2                       # a 20 cm jump inside the step: not a swim
    assert drop_reason([cmd(1.0)], ns, glitch) == ['implausible']


def test_a_placement_starts_an_episode_and_drops_nothing():
    ns, states = straight_track()
    moved = states.copy()
    moved[ns > 2.2e9, 0] += 0.1                        # put 10 cm aside between two steps
    arrays, report = cut([cmd(0.5), cmd(1.2), cmd(2.5), cmd(3.2)], ns, moved)
    assert report['dropped'] == 0 and report['placements'] == 1
    assert list(arrays['episode']) == [0, 0, 1, 1]


# --- the same from bag files --------------------------------------------------------------------
def session_bag(path, commands, with_sent, namespaces=('',)):
    """A recorded session; with several namespaces, the same session of each robot in one bag."""
    ns, states = straight_track()
    w = BagWriter(str(path))
    for robot in namespaces:
        write_session(w, robot, ns, states, commands, with_sent)
    w.close()
    return ns, states


def write_session(w, robot, ns, states, commands, with_sent):
    w.add_topic(f'{robot}/fish/odom', 'nav_msgs/msg/Odometry', [RELIABLE])
    w.add_topic(f'{robot}/fish/coil_cmd', 'std_msgs/msg/Float64MultiArray', [RELIABLE])
    if with_sent:
        w.add_topic(f'{robot}/fish/coil_sent', 'diagnostic_msgs/msg/DiagnosticArray', [RELIABLE])
    events = [(int(n) + 2_000_000, 'odom', (int(n), s)) for n, s in zip(ns, states)]   # received 2 ms late
    events += [(c.sent_ns + 1_000_000, 'cmd', c) for c in commands]
    for t, kind, item in sorted(events, key=lambda e: e[0]):
        if kind == 'odom':
            w.write(f'{robot}/fish/odom', t, odom_cdr(*item))
            continue
        w.write(f'{robot}/fish/coil_cmd', t, command_cdr(item.left_s, item.right_s))
        if with_sent:
            w.write(f'{robot}/fish/coil_sent', t + 500_000, sent_cdr(item.sent_ns, {
                'kind': 'command', 'result': item.result, 'sent_ns': item.sent_ns,
                'left_on_time_s': item.left_s, 'right_on_time_s': item.right_s}))
    if with_sent:   # a stop is not a step
        w.write(f'{robot}/fish/coil_sent', ns[-1] + 10**6, sent_cdr(ns[-1], {'kind': 'stop', 'result': 'acked',
                                                                   'sent_ns': int(ns[-1])}))


def test_bag_with_coil_sent_gives_the_expected_tuples(tmp_path):
    commands = [cmd(0.5 + 0.6 * k) for k in range(5)] + [cmd(3.6, acked=False)]
    ns, states = session_bag(tmp_path / 'bag', commands, with_sent=True)
    arrays, meta, summary = extract([str(tmp_path / 'bag')])
    expected, _ = cut(commands, ns, states)
    assert summary['tuples'] == 5 and summary['dropped_by_reason']['not_acked'] == 1
    assert meta['command_topics'] == ['/fish/coil_sent']
    np.testing.assert_allclose(arrays['next_state'], expected['next_state'], atol=1e-9)
    np.testing.assert_allclose(arrays['state'], expected['state'], atol=1e-9)


def test_a_robot_recorded_under_a_namespace_is_found_and_two_need_naming(tmp_path, capsys):
    commands = [cmd(0.5 + 0.6 * k) for k in range(5)]
    ns, states = session_bag(tmp_path / 'one', commands, with_sent=True, namespaces=('/fish1',))
    arrays, meta, summary = extract([str(tmp_path / 'one')])
    assert meta['command_topics'] == ['/fish1/fish/coil_sent'] and summary['tuples'] == 5
    assert summary['bags'][0]['namespace'] == '/fish1'
    session_bag(tmp_path / 'two', commands, with_sent=True, namespaces=('/fish1', '/fish2'))
    with pytest.raises(BagError, match='robots under /fish1, /fish2.*--namespace'):
        extract([str(tmp_path / 'two')])
    arrays2, meta2, _ = extract([str(tmp_path / 'two')], namespace='fish2')
    assert meta2['command_topics'] == ['/fish2/fish/coil_sent']
    np.testing.assert_allclose(arrays2['next_state'], arrays['next_state'], atol=1e-12)


def test_bag_without_coil_sent_uses_the_receive_time(tmp_path):
    commands = [cmd(0.5 + 0.6 * k) for k in range(5)]
    session_bag(tmp_path / 'bag', commands, with_sent=False)
    arrays, meta, summary = extract([str(tmp_path / 'bag')])
    assert meta['command_topics'] == ['/fish/coil_cmd'] and summary['tuples'] == 5
    shifted = [Command(c.sent_ns + 1_000_000, c.left_s, c.right_s) for c in commands]
    ns, states = straight_track()
    np.testing.assert_allclose(arrays['next_state'], cut(shifted, ns, states)[0]['next_state'], atol=1e-9)


def test_two_bags_number_episodes_across(tmp_path):
    commands = [cmd(0.5 + 0.6 * k) for k in range(3)]
    session_bag(tmp_path / 'a', commands, with_sent=True)
    session_bag(tmp_path / 'b', commands, with_sent=True)
    arrays, meta, _ = extract([str(tmp_path / 'a'), str(tmp_path / 'b')])
    assert list(arrays['episode']) == [0, 0, 0, 1, 1, 1] and meta['episodes'] == 2


def test_cli_writes_a_loadable_data_set(tmp_path, capsys):
    from fish_core import dataset
    session_bag(tmp_path / 'bag', [cmd(0.5 + 0.6 * k) for k in range(4)], with_sent=True)
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'ds.npz')]) == 0
    data, meta = dataset.load(str(tmp_path / 'ds.npz'))
    assert len(data['state']) == 4 and meta['source'].startswith('rosbag2')
    assert (tmp_path / 'ds.report.json').exists()


def test_cli_missing_or_truncated_bag_is_a_clear_error(tmp_path, capsys):
    assert main([str(tmp_path / 'nothing'), '--out', str(tmp_path / 'ds.npz')]) == 2
    assert 'no such bag' in capsys.readouterr().err
    session_bag(tmp_path / 'bag', [cmd(0.5)], with_sent=True)
    (tmp_path / 'bag' / 'metadata.yaml').unlink()
    assert main([str(tmp_path / 'bag'), '--out', str(tmp_path / 'ds.npz')]) == 2
    assert 'never closed' in capsys.readouterr().err
    assert not (tmp_path / 'ds.npz').exists()
