"""The ILC as one controller object (the fish_core.control protocol): GetRef, then one forward pass. No ROS.

ILC is the schema of its parameters: GetRef's look-ahead and heading weight, by default the ones
the ILC was trained with (the G-MPC demonstrator's, in the model file's meta). ilc_node,
closed_loop, the evaluation and DAgger's rollouts all use IlcController.
"""

from fish_core.control import PathController, Step, require_finite
from fish_core.getref import BlockGetRef
from fish_core.limits import check_on_time_range
from fish_core.path import GETREF
from fish_core.schema import Param, Schema
from fish_core.units import getref_si_to_paper, ms_to_s, state_si_to_paper

ILC = Schema('ilc', [
    Param('lookahead', 0.0, 'look-ahead L of GetRef; 0: the one the ILC was trained with', unit='m',
          lo=0.0, hi=1.0, read_only=True),
    Param('heading_weight', -1.0, 'w_h of GetRef; negative: the one the ILC was trained with',
          unit='m^2/rad^2', lo=-1.0, hi=10.0, read_only=True),
])


def trained_getref(policy):
    """(lookahead m, heading weight m^2/rad^2) the ILC was trained with (GetRef's defaults if unrecorded)."""
    expert = policy.meta.get('expert', {})
    return (expert.get('lookahead_m', GETREF['lookahead'].default),
            expert.get('heading_weight_m2', GETREF['heading_weight'].default))


class IlcController(PathController):
    """A trained ILC (fish_ilc.policy.IlcPolicy) configured by SI `values` (ILC)."""

    schema = ILC

    def __init__(self, policy, values=None):
        super().__init__()
        self.policy = policy
        # the trained range is the range of every action: inside the firmware's limits, or no controller
        check_on_time_range(ms_to_s(policy.lo), ms_to_s(policy.hi), names=("the ILC model's on-time min",
                                                                       "the ILC model's on-time max"))
        self.method = policy.meta.get('method', 'unknown')
        self.getref = None
        self.apply(self.prepare(values))

    def prepare(self, values):
        """(values, L m, w_h m^2/rad^2) for apply(): `values` (ILC Values, or a dict checked here; ValueError if
        bad) and GetRef's parameters they select."""
        values = ILC.check(values)
        lookahead, heading_weight = trained_getref(self.policy)
        return (values, values['lookahead'] or lookahead,
                values['heading_weight'] if values['heading_weight'] >= 0 else heading_weight)

    def apply(self, prepared):
        self.values, self.lookahead, self.heading_weight = prepared
        self.lookahead_mm, self.heading_weight_mm2 = getref_si_to_paper(self.lookahead, self.heading_weight)

    def configure(self, changes):
        """Change some values (checked with the current ones; ValueError if bad, nothing changed)."""
        self.apply(self.prepare(ILC.check(changes, base=self.values)))

    def new_path(self, path_mm):
        self.getref = BlockGetRef(path_mm)     # the compiled GetRef: the same indices, ~2 us

    def step(self, state_si, path_si):
        path_mm = self.path_mm(path_si)
        action_ms, i_ref = self.policy.act(state_si_to_paper(state_si), path_mm, self.lookahead_mm,
                                           self.heading_weight_mm2, self.getref)
        require_finite(action=action_ms)          # NonFiniteStep: no command (nothing carried to reset)
        b, d = (float(v) for v in ms_to_s(action_ms))
        return Step(action=(b, d), reference_index=int(i_ref), reference=self.reference(path_si, i_ref),
                    diagnostics={'method': self.method})
