"""A closed-loop episode without ROS: a controller and a robot stand-in, step by step.

For benchmarks and data generation that need many episodes fast. The node graph does the same
through topics (ros2_ws/run_sim.py); on the deterministic FDM both give the same trajectory.
The robot is any object with reset(pose, twist) -> (pose, twist) and step(b_s, d_s) -> a result
with .pose and .twist (fish_fdm_sim.simulator.FdmRobot or PlantRobot). The controller is called
as controller(state_world_si) -> (b_s, d_s, info dict).
"""

from dataclasses import dataclass, field

import numpy as np

from .episode import score
from .frames import body_twist_to_world_state
from .path import reached_end


@dataclass
class Episode:
    states: list = field(default_factory=list)     # world states (SI) the controller saw, s_0 .. s_K
    actions: list = field(default_factory=list)    # (b, d) in s, one per step
    infos: list = field(default_factory=list)      # what the controller returned per step
    reached_end: bool = False

    def positions_after_steps(self):
        return np.array([s[:2] for s in self.states[1:]]).reshape(-1, 2)

    def summary(self, path_m):
        """fish_core.episode's measure of the states after the steps (here each one is its step end);
        reached_end as run_episode decided it (its goal_tolerance; the start may already be at the end)."""
        _, rmse_mm, max_error_mm, _ = score(path_m, self.positions_after_steps())
        return {'rmse_mm': rmse_mm, 'max_error_mm': max_error_mm, 'steps': len(self.actions),
                'reached_end': self.reached_end}


def run_episode(controller, robot, path_m, start_pose, max_steps=150, goal_tolerance=0.025):
    pose, twist = robot.reset(tuple(start_pose), (0.0, 0.0, 0.0))
    episode = Episode()
    state = body_twist_to_world_state(pose, twist)
    episode.states.append(state)
    for _ in range(max_steps):
        if reached_end(path_m, state[:2], goal_tolerance):
            episode.reached_end = True
            break
        left, right, info = controller(state)
        step = robot.step(left, right)
        state = body_twist_to_world_state(step.pose, step.twist)
        episode.actions.append((left, right))
        episode.infos.append(info)
        episode.states.append(state)
    else:
        episode.reached_end = reached_end(path_m, state[:2], goal_tolerance)
    return episode
