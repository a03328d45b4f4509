"""ilc_node: the imitation-learning controller on fish/odom and fish/path.

Same topics and planning rule as gmpc_node (fish_ros.controller_node): at each step GetRef picks
p_ref,k+1 with the look-ahead and heading weight the ILC was trained with, and one forward pass
gives the on-times. Publishes fish/coil_cmd, fish/reference and /diagnostics.
"""

from fish_core.units import m_to_mm, ms_to_s, state_si_to_paper
from fish_gmpc.gmpc_fast import BlockGetRef, warm_up
from fish_ros.controller_node import ControllerNode
from fish_ros.ros_node import ConfigError, declare, run

from . import assets
from .policy import ModelError, load


class IlcNode(ControllerNode):
    def __init__(self):
        super().__init__('ilc_node')
        model_file = declare(self, 'model_file', '', 'ILC model file; empty: the shipped DAgger-trained ILC',
                             read_only=True)
        lookahead = declare(self, 'lookahead', 0.0, 'look-ahead L of GetRef (m); 0: the one the ILC was '
                            'trained with', 0.0, 1.0, read_only=True)
        heading_weight = declare(self, 'heading_weight', -1.0, 'w_h of GetRef (m^2/rad^2); negative: the one '
                                 'the ILC was trained with', -1.0, 10.0, read_only=True)
        try:
            _, self.policy = load(model_file or assets.shipped(assets.ILC_DAGGER))
        except ModelError as e:
            raise ConfigError(str(e)) from e
        expert = self.policy.meta.get('expert', {})
        self.lookahead_mm = m_to_mm(lookahead or expert.get('lookahead_m', 0.05))
        self.heading_weight = m_to_mm(m_to_mm(heading_weight if heading_weight >= 0
                                              else expert.get('heading_weight_m2', 1e-4)))
        self.method = self.policy.meta.get('method', 'unknown')
        seconds, compiled = warm_up()
        self.get_logger().info(f'GetRef kernels {"compiled" if compiled else "loaded from cache"} in {seconds:.1f} s')
        self.getref = (None, None)
        self.start_listening()
        self.get_logger().info(f'ILC ({self.method}) from {model_file or "the shipped model"}: L = '
                               f'{self.lookahead_mm:.1f} mm, on-times [{self.policy.lo:.0f}, {self.policy.hi:.0f}] ms')

    def path_changed(self):
        self.getref = (self.path_mm, BlockGetRef(self.path_mm))

    def compute(self, stamp_ns, state_si, path_si, path_mm):
        source, getref = self.getref
        if source is not path_mm:   # the path changed while this step was handed over
            getref = BlockGetRef(path_mm)
        action_ms, i_ref = self.policy.act(state_si_to_paper(state_si), path_mm, self.lookahead_mm,
                                           self.heading_weight, getref)
        left, right = (float(v) for v in ms_to_s(action_ms))
        return left, right, i_ref, {'method': self.method}


def main(args=None):
    return run(IlcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
