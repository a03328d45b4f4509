"""A closed-loop episode without ROS: a controller and a robot stand-in, step by step.

For benchmarks and data generation that need many episodes fast. The node graph does the same
through topics (ros2_ws/run_sim.py); on the deterministic FDM both give the same trajectory.
The robot is any object with reset(pose, twist) -> (pose, twist) and step(b_s, d_s) -> a result
with .pose, .twist and .duration_s (fish_fdm_sim.simulator.FdmRobot or PlantRobot). The controller is the
object the nodes run (fish_core.control: GmpcController, IlcController), called as
controller.step(state_world_si, path_m) -> Step, exactly as the controller shell calls it.
"""

from dataclasses import dataclass, field

import numpy as np

from .episode import score
from .frames import body_twist_to_world_state
from .path import reached_end
from .planning import SHELL


@dataclass
class Episode:
    states: list = field(default_factory=list)     # world states (SI) the controller saw, s_0 .. s_K
    actions: list = field(default_factory=list)    # (b, d) in s, one per step
    steps: list = field(default_factory=list)      # the controller's fish_core.control.Step per step
    reached_end: bool = False
    durations: list = field(default_factory=list)  # s, how long each step lasted on the robot

    @property
    def sim_s(self):
        """The robot's time from the first command to the last step end (s): the summary's sim_s of a
        lockstep graph run (fdm_sim_node's sim time advances only while a step runs)."""
        return float(sum(self.durations))

    def positions_after_steps(self):
        return np.array([s[:2] for s in self.states[1:]]).reshape(-1, 2)

    def summary(self, path_m):
        """fish_core.episode's measure of the states after the steps (here each one is its step end);
        reached_end as run_episode decided it (its goal_tolerance; the start may already be at the end)."""
        _, rmse_mm, max_error_mm, _ = score(path_m, self.positions_after_steps())
        return {'rmse_mm': rmse_mm, 'max_error_mm': max_error_mm, 'steps': len(self.actions),
                'reached_end': self.reached_end}


MAX_STEPS = 150      # an episode that has not reached the path end after this many steps ends


def run_episode(controller, robot, path_m, start_pose, max_steps=MAX_STEPS,
                goal_tolerance=SHELL['goal_tolerance'].default):
    """Reset the controller, place the robot at start_pose (at rest) and step until the path end is
    within goal_tolerance, max_steps were sent, or the controller sends nothing (step() None)."""
    controller.reset()
    pose, twist = robot.reset(tuple(start_pose), (0.0, 0.0, 0.0))
    episode = Episode()
    state = body_twist_to_world_state(pose, twist)
    episode.states.append(state)
    for _ in range(max_steps):
        if reached_end(path_m, state[:2], goal_tolerance):
            episode.reached_end = True
            break
        step = controller.step(state, path_m)
        if step is None:
            break
        moved = robot.step(*step.action)
        state = body_twist_to_world_state(moved.pose, moved.twist)
        episode.actions.append(step.action)
        episode.steps.append(step)
        episode.states.append(state)
        episode.durations.append(float(moved.duration_s))
    else:
        episode.reached_end = reached_end(path_m, state[:2], goal_tolerance)
    return episode
