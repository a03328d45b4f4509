"""The planning rule every controller node follows (docs/interfaces.md, "control step").

A controller plans from the first odometry whose stamp is at or after the end of its previous
command: send time + b + d. In simulation fdm_sim_node publishes exactly that message when the
step ends; with the camera tracker it is the first frame after the step. One rule, both worlds.
"""


class StepGate:
    """settle_s waits that much longer after b + d: on a real robot the radio and firmware start the
    coils a little after the command is sent (the emulated link: 20-30 ms), so the step ends later."""

    def __init__(self, tolerance_s=0.005, settle_s=0.0):
        self.tolerance_ns = int(round(tolerance_s * 1e9))
        self.settle_ns = int(round(settle_s * 1e9))
        self.step_end_ns = None

    def ready(self, stamp_ns):
        """True when odometry stamped stamp_ns may start the next plan."""
        return self.step_end_ns is None or stamp_ns >= self.step_end_ns - self.tolerance_ns

    def commanded(self, send_ns, left_s, right_s):
        """Record a command sent at send_ns; the step it starts ends b + d later."""
        self.step_end_ns = int(send_ns) + int(round((left_s + right_s) * 1e9)) + self.settle_ns
        return self.step_end_ns
