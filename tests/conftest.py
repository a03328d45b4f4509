"""Fixtures for the topic-level tests: a fresh colcon build of ros2_ws (once per session, into a
temporary folder) and a ROS domain of its own for every test, discovery on loopback only."""

import itertools
import os
import random
import subprocess
import sys

import pytest
import yaml

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WS = os.path.join(ROOT, 'ros2_ws')
COLCON = os.path.join(os.path.dirname(sys.executable), 'colcon')
# domains 1..101 are safe for Fast DDS ports; start at a random point so parallel sessions rarely meet
_domains = itertools.cycle(list(range(1, 102)))
for _ in range(random.Random(os.getpid()).randrange(101)):
    next(_domains)


@pytest.fixture(scope='session')
def colcon_install(tmp_path_factory):
    """Build ros2_ws with colcon into a temporary folder; return the install directory."""
    base = tmp_path_factory.mktemp('colcon')
    cmd = [COLCON, '--log-base', str(base / 'log'), 'build', '--base-paths', 'src',
           '--build-base', str(base / 'build'), '--install-base', str(base / 'install')]
    r = subprocess.run(cmd, cwd=WS, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f'colcon build failed:\n{r.stdout[-4000:]}\n{r.stderr[-4000:]}'
    install = str(base / 'install')
    # compile the G-MPC/GetRef kernels into the install's Numba cache once, as a node's first start would (a
    # minute or more on a loaded machine): the tests then wait for behaviour, not for the compiler
    from fish_bringup.runner import ros_env
    r = subprocess.run([sys.executable, '-c', 'from fish_gmpc.gmpc_fast import warm_up; print(warm_up())'],
                       env=ros_env(install), capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, f'warming the kernel cache failed:\n{r.stderr[-4000:]}'
    return install


@pytest.fixture
def domain_id():
    return next(_domains)


@pytest.fixture
def ros_env(colcon_install, domain_id):
    from fish_bringup import runner
    env = runner.ros_env(colcon_install, domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


@pytest.fixture
def lone_controller(tmp_path, ros_env, request):
    """A controller node alone, named by the test's mark controller(package, executable, params), and a
    ControllerProbe on its domain; both stopped afterwards."""
    from fish_bringup import runner
    from ros_probe import ControllerProbe
    package, executable, values = request.node.get_closest_marker('controller').args
    params = tmp_path / 'p.yaml'
    params.write_text(yaml.safe_dump({executable: {'ros__parameters': dict(values)}}))
    probe = ControllerProbe(ros_env)
    with runner.Graph(ros_env, str(tmp_path / 'logs'), str(params)) as graph:
        graph.start(package, executable)
        probe.wait_for_controller(follows_path=executable != 'excitation_node')
        yield probe, graph
    probe.close()
