"""The controller protocol every controller follows (G-MPC, the ILC, the excitation), and its result. No ROS.

A controller is one object, built from its component's parameter schema (fish_core.schema), SI in
and SI out. The node (fish_ros.controller_node), closed_loop.run_episode, the ILC's demonstrations,
its evaluation and the benches all call it the same way, so identical parameters give identical
actions everywhere:

    step(state_si, path_si) -> Step | None
        One control step from the world state (x, y, yaw, v_x^W, v_y^W, omega in m, rad, m/s, rad/s)
        along the path ((M, 3) poses in m, m, rad; None for a controller that follows no path).
        None: send nothing for this state (the excitation while it waits for the robot to be put
        back). The controller keeps what it carries from step to step (G-MPC's warm start).
        NonFiniteStep: the solve gave a non-finite cost, action or plan; nothing is sent, and the
        controller has already dropped what it carries (reset()), so the next good state solves
        clean. The shell reports it (ERROR log and status) like any failed step.
    observe(state_si)                   (optional)
        The measured state the next step is planned from, before the shell predicts it ahead: the
        end of the last step's transition (G-MPC's live model error, fish_core.model_error).
    reset()
        Drop what is carried between steps (the warm start). Called on a new path: step() calls it
        itself when it is handed a path object it has not seen, so a caller passes a new path as a
        new array, and calls reset() between episodes that reuse one path.
    prepare(values) -> prepared
        What apply() needs for the full parameter `values` (the schema's Values, checked once by the
        caller: the node's parameter callback; a plain dict is checked here, ValueError if bad): the
        core's configuration, built once per change. Nothing is applied.
    apply(prepared)
        Run with it from the next step on. The shell prepares a change when it is set and applies it
        on its worker between steps, never during one.
    configure(changes)
        prepare + apply of some values changed (a partial dict by name, checked with the current
        ones; ValueError if bad, and nothing changes): for callers without a node.
    schema
        The component's fish_core.schema.Schema, with its rules.
    done
        True once the controller has nothing more to send (the excitation after `steps`).
"""

from dataclasses import dataclass, field

import numpy as np

from .units import pose_si_to_paper


@dataclass(frozen=True, eq=False)
class Step:
    """What one control step decided."""
    action: tuple                      # (b, d): the left and right on-times, s
    reference_index: int | None = None  # index into the path of the reference point p_ref,k+1
    reference: tuple | None = None      # that point (x, y, yaw) in m, m, rad
    plan: np.ndarray | None = None      # (H + 1, 3) predicted poses s_k .. s_k+H in m, m, rad (G-MPC)
    diagnostics: dict = field(default_factory=dict)   # key -> str or number, for /diagnostics
    warning: str = ''                   # the step went out, but something is wrong (WARN status and log)


class NonFiniteStep(ArithmeticError):
    """A control step whose result is not finite (no command from it); the message names what."""


def require_finite(**values):
    """NonFiniteStep naming each of the named numbers or arrays that holds a NaN or an infinity."""
    bad = []
    for name, value in values.items():
        a = np.asarray(value, dtype=float)
        n = int(a.size - np.count_nonzero(np.isfinite(a)))
        if n:
            bad.append(f'{name} {a.item():g}' if a.size == 1 else f'{name} ({n} of {a.size} values non-finite)')
    if bad:
        raise NonFiniteStep('non-finite solve: ' + ', '.join(bad))


class PathController:
    """What the path-following controllers share: the path in the paper's units (mm, rad), converted
    once per path, and reset() when a path object arrives that the controller has not seen."""

    done = False

    def __init__(self):
        self._path_si = None
        self._path_mm = None

    def reset(self):
        """Drop what is carried between steps (nothing here)."""

    def path_mm(self, path_si):
        """path_si in mm, rad; a new path object resets the controller first."""
        if path_si is not self._path_si:
            self.reset()
            self._path_si, self._path_mm = path_si, np.ascontiguousarray(pose_si_to_paper(path_si))
            self.new_path(self._path_mm)
        return self._path_mm

    def new_path(self, path_mm):
        """Called once per new path (e.g. to build a search structure over it)."""

    def reference(self, path_si, index):
        return tuple(float(v) for v in np.asarray(path_si)[index, :3])
