"""ilc_node: the imitation-learning controller on fish/odom and fish/path.

Same topics and planning rule as gmpc_node (fish_ros.controller_node): each step of the
IlcController (fish_ilc.controller) picks p_ref,k+1 by GetRef with the look-ahead and heading
weight the ILC was trained with (unless set), and one forward pass gives the on-times. Publishes
fish/coil_cmd, fish/reference and /diagnostics. Parameters: the shell's (fish_core.planning.SHELL),
the ILC's (fish_ilc.controller.ILC) and model_file.
"""

from fish_core.getref import warm_up
from fish_core.planning import SHELL
from fish_core.schema import Param, Schema
from fish_ros.controller_node import ControllerNode
from fish_ros.ros_node import ConfigError, run

from . import assets
from .controller import ILC, IlcController
from .policy import ModelError, load

PARAMETERS = SHELL + ILC + Schema('ilc_node', [
    Param('model_file', '', 'ILC model file; empty: the shipped DAgger-trained ILC', read_only=True)])


class IlcNode(ControllerNode):
    def __init__(self):
        super().__init__('ilc_node', PARAMETERS)
        model_file = self.params['model_file']
        try:
            _, policy = load(model_file or assets.shipped(assets.ILC_DAGGER))
            controller = IlcController(policy, ILC.part(self.params))
        except (ModelError, ValueError) as e:
            raise ConfigError(str(e)) from e
        seconds, compiled = warm_up()
        self.get_logger().info(f'GetRef kernels {"compiled" if compiled else "loaded from cache"} in {seconds:.1f} s')
        self.start(controller)
        self.get_logger().info(f'ILC ({controller.method}) from {model_file or "the shipped model"}: L = '
                               f'{controller.lookahead_mm:.1f} mm, on-times [{policy.lo:.0f}, {policy.hi:.0f}] ms')


def main(args=None):
    return run(IlcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
