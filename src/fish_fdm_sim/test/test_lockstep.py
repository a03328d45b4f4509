"""fdm_sim_node's core: its parameters (SIM) and the lockstep sim time, without ROS."""

import pytest

from fish_core.limits import check_on_times
from fish_fdm_sim.simulator import (
    SIM,
    Lockstep,
    PlantRobot,
    coil_sent_values,
    make_robot,
    startup_text,
)


def test_unpaced_steps_end_as_they_start_and_queue_in_order():
    values = SIM.check({'model': 'plant', 'seed': 3})
    sim = Lockstep(make_robot(values), values['initial_pose'], values['initial_twist'])
    assert sim.submit(0.3, 0.4) is False
    events = sim.advance()
    assert [e[0] for e in events] == ['sent', 'done']
    (_, start_ns, (left, right, duration_s, seq)), (_, end_ns, step) = events
    assert (start_ns, left, right, seq) == (0, 0.3, 0.4, 1)
    assert end_ns == int(round(duration_s * 1e9)) == sim.sim_ns and sim.steps == 1 and not sim.busy
    assert tuple(sim.pose) == tuple(step.pose)


def test_a_paced_step_ticks_the_clock_until_it_ends_and_the_next_waits():
    sim = Lockstep(PlantRobot(seed=0), (0.3, 0.3, 0.0), (0.0, 0.0, 0.0), real_time_factor=1.0, tick_period_s=0.1)
    sim.submit(0.5, 0.5)
    assert [e[0] for e in sim.advance()] == ['sent'] and sim.busy
    assert sim.submit(0.2, 0.2) is True                  # queued behind the running step
    kinds = []
    while sim.steps < 2:
        kinds += [e[0] for e in sim.advance(tick=True)]
    assert kinds.count('done') == 2 and kinds.count('sent') == 1 and kinds.count('clock') >= 8
    assert kinds.index('sent') == kinds.index('done') + 1    # the second starts when the first ends
    with pytest.raises(ValueError, match='outside'):
        sim.place((0.9, 0.3, 0.0))


def test_placing_between_steps_puts_the_robot_at_rest_but_not_during_one():
    sim = Lockstep(PlantRobot(seed=0), (0.3, 0.3, 0.0), (0.0, 0.0, 0.0), real_time_factor=1.0, tick_period_s=0.1)
    sim.place((0.2, 0.25, 1.0))
    assert tuple(sim.true_pose) == (0.2, 0.25, 1.0) and tuple(sim.true_twist) == (0.0, 0.0, 0.0)
    sim.submit(0.3, 0.3)
    sim.advance()
    with pytest.raises(ValueError, match='a step is running'):
        sim.place((0.2, 0.25, 1.0))


@pytest.mark.parametrize('values, words', [
    ({'model': 'mujoco'}, 'one of fdm, plant'),
    ({'initial_pose': [0.1, 0.2]}, 'must have 3 elements'),
    ({'real_time_factor': -1.0}, 'real_time_factor must be in [0, 100]'),
])
def test_bad_parameters_are_refused_by_the_schema(values, words):
    with pytest.raises(ValueError) as e:
        SIM.check(values)
    assert words in str(e.value)


def test_a_start_outside_the_tank_and_an_out_of_range_command_are_refused():
    with pytest.raises(ValueError, match='outside'):
        make_robot(SIM.check({'model': 'plant', 'initial_pose': [0.7, 0.3, 0.0]}))
    values = SIM.check({'on_time_max': 0.9})
    check_on_times(0.2, 0.9, values['on_time_min'], values['on_time_max'])
    with pytest.raises(ValueError, match='right on-time 1.0 s outside'):
        check_on_times(0.2, 1.0, values['on_time_min'], values['on_time_max'])


def test_the_status_says_stepping_or_the_rejection_with_the_sim_time():
    sim = Lockstep(PlantRobot(seed=0), (0.3, 0.3, 0.0), (0.0, 0.0, 0.0))
    assert sim.status() == ('OK', 'stepping', {'model': 'plant', 'steps': 0, 'sim_time_s': '0.000',
                                               'wall_contact': False})
    sim.submit(0.3, 0.4)
    (_, _, _), (_, _, step) = sim.advance()
    level, message, values = sim.status(last_step_s=step.duration_s)
    assert (level, message, values['steps'], values['last_step_s']) == ('OK', 'stepping', 1, f'{step.duration_s:.3f}')
    assert values['sim_time_s'] == f'{sim.sim_ns * 1e-9:.3f}' != '0.000'
    assert sim.status('rejected command: x')[:2] == ('ERROR', 'rejected command: x')
    assert 'last_step_s' not in sim.status('rejected command: x')[2]


def test_a_step_that_touches_a_wall_is_a_warn_status_and_counted():
    sim = Lockstep(PlantRobot(seed=0), (0.56, 0.3, 0.0), (0.0, 0.0, 0.0))     # 15 mm from the east wall's line
    levels = []
    for _ in range(4):
        sim.submit(0.6, 0.6)
        sim.advance()
        levels.append(sim.status()[0])
    assert 'WARN' in levels and sim.wall_contacts == levels.count('WARN') > 0
    level, message, values = sim.status()
    assert (level == 'WARN') == values['wall_contact'] is True and message.startswith('wall contact: ')
    sim.place((0.3, 0.3, 0.0))
    assert sim.status()[:2] == ('OK', 'stepping')        # placed away from the wall: no contact now


def test_a_started_step_reads_back_as_the_command_the_monitor_measures():
    from diagnostic_msgs.msg import DiagnosticArray

    from fish_core.episode import Command
    from fish_ros.msg_conv import coil_sent_to_commands, diagnostic_status
    sim = Lockstep(PlantRobot(seed=1), (0.3, 0.3, 0.0), (0.0, 0.0, 0.0))
    sim.submit(0.25, 0.5)
    sim.submit(0.5, 0.25)
    started = [(sim_ns, what) for kind, sim_ns, what in sim.advance() if kind == 'sent']
    values = [coil_sent_values(sim_ns, *what) for sim_ns, what in started]
    assert [v['seq'] for v in values] == [1, 2] and values[1]['sent_ns'] == started[1][0] > 0
    msg = DiagnosticArray(status=[diagnostic_status('fdm_sim_node: command', 'plant', 0, 'acked', v) for v in values])
    assert coil_sent_to_commands(msg) == [Command(0, 0.25, 0.5, 'acked'), Command(started[1][0], 0.5, 0.25, 'acked')]


def test_the_start_line_names_the_robot_pose_pace_and_subscribers():
    text = startup_text(SIM.check({'real_time_factor': 1.0, 'min_subscribers': 2}), 'fdm')
    assert text == ('simulating the fdm from pose [0.1, 0.45, 0.0], real_time_factor 1.0; waiting for 2 '
                    'subscriber(s) on fish/odom')
