"""The planning rule every controller node follows (docs/interfaces.md, "control step").

A controller plans from the first odometry whose stamp is at or after the end of its previous
command: send time + b + d. In simulation fdm_sim_node publishes exactly that message when the
step ends; with the camera tracker it is the first frame after the step. One rule, both worlds.

The first step has no previous command to wait for; it is planned from an odometry message only
if that message is fresh on arrival (at most max_start_age old), so a start state that reached
the controller late (discovery at start-up, a stalled tracker) is not acted on: the next one is.
"""


class StepGate:
    """settle_s waits that much longer after b + d: on a real robot the radio and firmware start the
    coils a little after the command is sent (the emulated link: 20-30 ms), so the step ends later.
    max_start_age_s bounds the age of the first step's odometry (0: no bound)."""

    def __init__(self, tolerance_s=0.005, settle_s=0.0, max_start_age_s=0.0):
        self.tolerance_ns = int(round(tolerance_s * 1e9))
        self.settle_ns = int(round(settle_s * 1e9))
        self.max_start_age_ns = int(round(max_start_age_s * 1e9))
        self.step_end_ns = None

    def ready(self, stamp_ns, now_ns):
        """True when odometry stamped stamp_ns, arriving at now_ns, may start the next plan."""
        if self.step_end_ns is None:
            return not self.max_start_age_ns or now_ns - stamp_ns <= self.max_start_age_ns
        return stamp_ns >= self.step_end_ns - self.tolerance_ns

    def commanded(self, send_ns, left_s, right_s):
        """Record a command sent at send_ns; the step it starts ends b + d later."""
        self.step_end_ns = int(send_ns) + int(round((left_s + right_s) * 1e9)) + self.settle_ns
        return self.step_end_ns
