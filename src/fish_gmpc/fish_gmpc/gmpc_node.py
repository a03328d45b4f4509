"""gmpc_node: G-MPC on fish/odom and fish/path, publishing fish/coil_cmd, fish/reference, fish/plan.

The controller shell (fish_ros.controller_node) applies the planning rule and runs each step of
the GmpcController (fish_gmpc.controller) on a worker thread. Parameters are SI (m, s, rad): the
shell's (fish_core.planning.SHELL), the G-MPC's (fish_gmpc.controller.GMPC) and fdm_file; the
conversion into the paper's mm and ms happens once, in fish_gmpc.controller.gmpc_config().
"""

from fish_core import assets, fdm
from fish_core.planning import SHELL
from fish_core.schema import Param, Schema
from fish_ros.controller_node import ControllerNode
from fish_ros.ros_node import ConfigError, run

from .controller import GMPC, GmpcController
from .gmpc_fast import kernel_cache, warm_up

PARAMETERS = SHELL + GMPC + Schema('gmpc_node', [
    Param('fdm_file', '', 'FDM model file; empty: the shipped one', read_only=True)])


class GmpcNode(ControllerNode):
    publishes_plan = True

    def __init__(self):
        super().__init__('gmpc_node', PARAMETERS)
        fdm_file = self.params['fdm_file']
        try:
            model = fdm.load(fdm_file or assets.shipped(assets.FDM))
        except fdm.ModelError as e:
            raise ConfigError(str(e)) from e
        try:
            controller = GmpcController(model, GMPC.part(self.params))
        except ValueError as e:
            raise ConfigError(f'invalid G-MPC parameters: {e}') from e
        if controller.values['mode'] == 'fast':
            cached, folder = kernel_cache()
            self.get_logger().info(
                f'loading the fast G-MPC kernels from Numba\'s cache in {folder}' if cached else
                'compiling the fast G-MPC kernels (first start of this install: no Numba cache yet; tens of '
                'seconds, longer on a busy machine; later starts load them in about a second)')
            seconds, compiled = warm_up()
            self.get_logger().info(f'G-MPC kernels {"compiled" if compiled else "loaded from cache"} in '
                                   f'{seconds:.1f} s')
        self.start(controller)
        c, v = controller.config, controller.values
        self.get_logger().info(f'G-MPC {v["mode"]}, cost {v["cost"]}: H={c.horizon} N={c.iterations} '
                               f'L={v["lookahead"]} m, on-times [{c.on_time_min_ms}, {c.on_time_max_ms}] ms, '
                               f'FDM {fdm_file or "shipped"}')


def main(args=None):
    return run(GmpcNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
