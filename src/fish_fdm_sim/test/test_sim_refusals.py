"""fdm_sim_node's core never hands out a non-finite state, refuses bad placements and command floods, and says
so: table-driven, no ROS (the node's topic-level behaviour: tests/test_fdm_sim_refusals.py)."""

import math

import numpy as np
import pytest
import torch

from fish_core import fdm
from fish_fdm_sim.simulator import (
    MAX_QUEUED_COMMANDS,
    SIM,
    FdmRobot,
    Lockstep,
    NonFiniteState,
    PlantRobot,
    check_placement,
    coil_failed_values,
    make_robot,
    validate_start,
)
from fish_fdm_sim.walls import inner_range

NAN, INF = float('nan'), float('inf')
LO, HI = inner_range()
START = (0.3, 0.3, 0.2)


def blowup_fdm(threshold_ms=830.0):
    """A loadable FDM (finite weights) that stands still for a left on-time up to threshold_ms and overflows to
    NaN beyond it: one hidden unit opens past the threshold, two huge ones follow it, and the output takes their
    difference (inf - inf in float32)."""
    m = fdm.FDM()
    with torch.no_grad():
        for p in m.net.parameters():
            p.zero_()
        cut = float(fdm.normalize_action(threshold_ms))
        m.net[0].weight[0, 6] = 1e20           # input 6: the normalised left on-time
        m.net[0].bias[0] = -1e20 * cut
        m.net[2].weight[0, 0] = m.net[2].weight[1, 0] = 1e20
        m.net[4].weight[0, 0], m.net[4].weight[0, 1] = 1.0, -1.0
    m.meta = {}
    return m.eval()


# (case, the FDM's next world state (x, y, yaw, v_x^W, v_y^W, omega) in SI, the names the error gives)
NON_FINITE = [
    ('NaN x', (NAN, 0.3, 0.0, 0.0, 0.0, 0.0), 'x'),
    ('inf y', (0.3, INF, 0.0, 0.0, 0.0, 0.0), 'y'),
    ('-inf yaw', (0.3, 0.3, -INF, 0.0, 0.0, 0.0), 'yaw'),
    ('NaN velocity', (0.3, 0.3, 0.0, NAN, 0.01, 0.0), 'v_x^W'),
    ('inf turn rate', (0.3, 0.3, 0.0, 0.0, 0.0, INF), 'omega'),
    ('all NaN', (NAN,) * 6, 'x, y, yaw, v_x^W, v_y^W, omega'),
]


@pytest.mark.parametrize('case, nxt, names', NON_FINITE, ids=[c[0] for c in NON_FINITE])
def test_a_non_finite_fdm_step_is_refused_and_the_state_kept(case, nxt, names, fixed_step_fdm):
    robot = FdmRobot(fixed_step_fdm(nxt))
    robot.reset(START, (0.01, 0.0, 0.0))
    before = robot.state_paper.copy()
    with pytest.raises(NonFiniteState) as e:
        robot.step(0.5, 0.4)
    assert f'gave a non-finite {names};' in str(e.value) and 'on-times (0.5, 0.4) s' in str(e.value)
    assert np.array_equal(robot.state_paper, before)


def test_finite_large_output_is_not_refused(fixed_step_fdm):
    """The other side: a finite step is taken (and the walls keep it in the tank)."""
    step = FdmRobot(fixed_step_fdm((1e30, 0.3, 0.0, 1e30, 0.0, 0.0))).step(0.5, 0.5)
    assert step.pose[0] == HI and step.wall_contact and np.all(np.isfinite(step.twist))


def test_the_lockstep_reports_the_failed_command_keeps_time_and_state_and_takes_the_next():
    """A real, loadable FDM that overflows only for extreme input: that command gives no step, the next one does."""
    sim = Lockstep(FdmRobot(blowup_fdm()), START, (0.0, 0.0, 0.0))
    sim.submit(0.5, 0.5)
    sim.advance()
    ns, pose = sim.sim_ns, tuple(sim.pose)
    assert sim.steps == 1 and ns > 0
    sim.submit(1.5, 1.5)                                   # past the model's threshold
    [(kind, at_ns, (left, right, detail, seq))] = sim.advance()
    assert (kind, at_ns, left, right, seq) == ('failed', ns, 1.5, 1.5, 2)
    assert 'FDM step with on-times (1.5, 1.5) s gave a non-finite x, y' in detail
    assert (sim.steps, sim.sim_ns, tuple(sim.pose), sim.non_finite) == (1, ns, pose, 1)
    assert sim.status(detail)[:2] == ('ERROR', detail)
    sim.submit(0.8, 0.8)
    kinds = [e[0] for e in sim.advance()]
    assert kinds == ['sent', 'done'] and sim.steps == 2 and sim.commands == 3 and sim.sim_ns > ns
    assert np.all(np.isfinite(sim.pose)) and np.all(np.isfinite(sim.twist))


def test_a_failed_command_reads_back_as_no_step():
    from diagnostic_msgs.msg import DiagnosticArray

    from fish_core.episode import Command
    from fish_ros.msg_conv import coil_sent_to_commands, diagnostic_status
    values = coil_failed_values(1.5, 1.5, 'the FDM step ... gave a non-finite x', 7)
    msg = DiagnosticArray(status=[diagnostic_status('fdm_sim_node: command', 'fdm', 2, 'failed: x', values)])
    assert coil_sent_to_commands(msg) == [Command(None, 1.5, 1.5, 'failed')]
    assert values['seq'] == 7 and values['detail'].endswith('non-finite x')


def test_a_non_finite_plant_step_puts_the_plant_back(monkeypatch):
    robot = PlantRobot(seed=0)
    robot.reset(START, (0.0, 0.0, 0.0))
    robot.step(0.5, 0.5)
    before, time_s = vars(robot.plant.state).copy(), robot.plant.time_s
    real = robot.plant.step

    def poisoned(*args):
        r = real(*args)
        robot.plant.state.u = NAN
        r.twist[0] = NAN
        return r

    monkeypatch.setattr(robot.plant, 'step', poisoned)
    with pytest.raises(NonFiniteState, match=r'plant step with on-times \(0.5, 0.5\) s gave a non-finite v_x'):
        robot.step(0.5, 0.5)
    assert vars(robot.plant.state) == before and robot.plant.time_s == time_s


def test_a_flood_of_commands_during_a_step_is_capped():
    sim = Lockstep(PlantRobot(seed=0), START, (0.0, 0.0, 0.0), real_time_factor=1.0, tick_period_s=0.1)
    sim.submit(0.5, 0.5)
    sim.advance()                                          # running
    for _ in range(MAX_QUEUED_COMMANDS):
        assert sim.submit(0.3, 0.3) is True
    with pytest.raises(ValueError, match=f'{MAX_QUEUED_COMMANDS} commands already wait'):
        sim.submit(0.3, 0.3)
    assert len(sim.queue) == MAX_QUEUED_COMMANDS


def q_yaw(yaw):
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


# (case, frame_id, position (x, y), quaternion (x, y, z, w), the pose or the words of the refusal)
PLACEMENTS = [
    ('good', 'tank', (0.2, 0.25), q_yaw(1.0), (0.2, 0.25, 1.0)),
    ('on the inner line', 'tank', (LO, HI), q_yaw(-2.0), (LO, HI, -2.0)),
    # within quaternion_tolerance; the yaw is read from the unnormalised quaternion (fish_core.validation), ~5 mrad off
    ('slightly unnormalised quaternion', 'tank', (0.2, 0.2), tuple(1.005 * v for v in q_yaw(0.5)), (0.2, 0.2, 0.505)),
    ('another frame', 'map', (0.2, 0.25), q_yaw(0.0), "header.frame_id = 'map': expected 'tank'"),
    ('no frame', '', (0.2, 0.25), q_yaw(0.0), "header.frame_id = '': expected 'tank'"),
    ('zero quaternion', 'tank', (0.2, 0.25), (0.0, 0.0, 0.0, 0.0), 'quaternion norm 0 is not 1'),
    ('quaternion of norm 2', 'tank', (0.2, 0.25), (0.0, 0.0, 0.0, 2.0), 'quaternion norm 2 is not 1'),
    ('tilted on its side', 'tank', (0.2, 0.25), (math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)), 'out of the plane'),
    ('NaN x', 'tank', (NAN, 0.25), q_yaw(0.0), 'pose.position = (nan, 0.25): not finite'),
    ('inf orientation', 'tank', (0.2, 0.25), (0.0, 0.0, INF, 1.0), 'pose.orientation'),
    ('outside the tank', 'tank', (0.9, 0.25), q_yaw(0.0), 'outside the 0.6 m tank'),
    ('in millimetres', 'tank', (200.0, 250.0), q_yaw(0.0), 'look like millimetres'),
    ('in the tank, inside the body radius', 'tank', (0.01, 0.3), q_yaw(0.0), 'x = 0.01 m is outside [0.025, 0.575]'),
    ('just beyond the inner line', 'tank', (0.3, HI + 1e-6), q_yaw(0.0), 'y = 0.575001 m is outside'),
]


@pytest.mark.parametrize('case, frame, position, quaternion, expected', PLACEMENTS, ids=[c[0] for c in PLACEMENTS])
def test_placements(case, frame, position, quaternion, expected):
    if isinstance(expected, tuple):
        assert check_placement(frame, position, quaternion) == pytest.approx(expected, abs=1e-3)
        return
    with pytest.raises(ValueError) as e:
        check_placement(frame, position, quaternion)
    assert expected in str(e.value), str(e.value)


def test_a_refused_placement_leaves_the_robot_where_it_is():
    sim = Lockstep(PlantRobot(seed=0), START, (0.0, 0.0, 0.0))
    before = tuple(sim.true_pose)
    with pytest.raises(ValueError):
        sim.place((0.01, 0.3, 0.0))
    assert tuple(sim.true_pose) == before


# (case, initial_pose, initial_twist, words of the refusal or None)
STARTS = [
    ('default', [0.10, 0.45, 0.0], [0.0, 0.0, 0.0], None),
    ('on the inner line', [LO, HI, 0.0], [0.1, 0.0, 1.0], None),
    ('at the speed limit', [0.3, 0.3, 0.0], [0.3, 0.4, 10.0], None),
    ('NaN yaw', [0.3, 0.3, NAN], [0.0, 0.0, 0.0], 'initial_pose must be finite'),      # the schema's check
    ('inf twist', [0.3, 0.3, 0.0], [INF, 0.0, 0.0], 'initial_twist must be finite'),
    ('x 0 (the old rule let it through)', [0.0, 0.3, 0.0], [0.0, 0.0, 0.0], 'x = 0.0 m is outside'),
    ('outside the tank', [0.3, 0.7, 0.0], [0.0, 0.0, 0.0], 'y = 0.7 m is outside'),
    ('too fast', [0.3, 0.3, 0.0], [0.5, 0.1, 0.0], 'faster than the odometry rules allow'),
    ('spinning', [0.3, 0.3, 0.0], [0.0, 0.0, -10.5], 'faster than the odometry rules allow'),
]


@pytest.mark.parametrize('case, pose, twist, words', STARTS, ids=[c[0] for c in STARTS])
def test_start_states(case, pose, twist, words):
    if words is None:
        validate_start(pose, twist)
        make_robot(SIM.check({'model': 'plant', 'initial_pose': pose, 'initial_twist': twist}))
        return
    with pytest.raises(ValueError, match=words):
        make_robot(SIM.check({'model': 'plant', 'initial_pose': pose, 'initial_twist': twist}))
