"""fdm_sim_node's core: its parameters (SIM) and the lockstep sim time, without ROS."""

import pytest

from fish_fdm_sim.simulator import SIM, Lockstep, PlantRobot, check_on_times, make_robot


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
    check_on_times(0.2, 0.9, values)
    with pytest.raises(ValueError, match='right on-time 1.0 s outside'):
        check_on_times(0.2, 1.0, values)
