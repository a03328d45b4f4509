"""The in-process tier starts no slow process: an unmarked test that starts a node, a start script, colcon or a
Ray cluster fails (conftest.py's refuse_slow_processes, tiers.slow_process), and a test that takes a fixture
which starts them is marked integration."""

import os
import subprocess
import sys

import pytest
from tiers import NODE_MODULES, SLOW_FIXTURES, slow_process

INSTALLED = os.path.join(os.sep, 'x', 'install', 'fish_gmpc', 'lib', 'fish_gmpc', 'path_publisher')


def test_the_node_modules_are_the_nodes():
    assert {'fish_gmpc.path_publisher', 'fish_gmpc.gmpc_node', 'fish_record.player_node',
            'fish_bridge.bridge_node', 'fish_viz.live_view'} <= NODE_MODULES
    assert not {'fish_core.fdm_train', 'fish_record.bag_dataset'} & NODE_MODULES      # CLIs, not nodes


@pytest.mark.parametrize('argv', [
    [INSTALLED, '--ros-args'],
    [sys.executable, '-m', 'fish_record.player_node', '--ros-args'],
    [sys.executable, '-m', 'fish_bringup.sim', '--out', 'o'],
    [sys.executable, 'ros2_ws/run_sim.py'],
    ['ros2', 'topic', 'list'],
    ['/usr/bin/colcon', 'build'],
    ['/v/site-packages/ray/core/src/ray/gcs/gcs_server'],
])
def test_an_in_process_test_cannot_start_a_slow_process(argv):
    assert slow_process(argv)
    with pytest.raises(AssertionError, match='mark it @pytest.mark.integration'):
        subprocess.Popen(argv)


def test_an_in_process_test_can_start_a_plain_process():
    argv = [sys.executable, '-m', 'fish_core.fdm_train', '--help']
    assert slow_process(argv) is None
    assert subprocess.run(argv, capture_output=True, timeout=300,
                          env={**os.environ, 'PYTHONPATH': os.pathsep.join(sys.path)}).returncode == 0


def test_every_test_with_a_process_fixture_is_of_the_slow_tier(request):
    """The marks conftest.py adds before -m deselects: no test of this session takes colcon_install, ros_env,
    lone_controller or ray_executor unmarked (in `make test-fast` such a test would be deselected)."""
    items = request.session.items
    assert request.node in items
    assert [i.nodeid for i in items if SLOW_FIXTURES & set(getattr(i, 'fixturenames', ()))
            and not i.get_closest_marker('integration')] == []
