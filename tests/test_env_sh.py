"""ros2_ws/env.sh makes the whole environment in one file (issue 13): after sourcing it from any
directory, the venv's python imports rclpy and the installed fish_* packages, ament_index finds the
venv's message packages and ours, an installed executable resolves, and discovery stays on loopback."""

import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV_SH = os.path.join(ROOT, 'ros2_ws', 'env.sh')

CHECK = r'''
from ament_index_python.packages import get_package_prefix, get_package_share_directory
import os, fish_bringup, rclpy
print('share', get_package_share_directory('nav_msgs'))
print('prefix', get_package_prefix('fish_gmpc'))
print('module', fish_bringup.__file__)
print('range', os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'])
print('profile', os.path.isfile(os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']))
exe = os.path.join(get_package_prefix('fish_fdm_sim'), 'lib', 'fish_fdm_sim', 'fdm_sim_node')   # as ros2 run finds it
print('executable', os.access(exe, os.X_OK))
print('distro', os.environ['ROS_DISTRO'], os.environ['ROS_VERSION'], os.environ['ROS_PYTHON_VERSION'])
'''


def test_sourcing_env_sh_gives_the_whole_environment(tmp_path):
    assert os.path.isfile(os.path.join(ROOT, 'ros2_ws', 'install', 'setup.sh')), 'run `make build` first'
    env = {k: v for k, v in os.environ.items() if k not in ('AMENT_PREFIX_PATH', 'PYTHONPATH', 'VIRTUAL_ENV',
                                                            'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                            'FASTRTPS_DEFAULT_PROFILES_FILE', 'ROS_DISTRO',
                                                            'ROS_VERSION', 'ROS_PYTHON_VERSION')}
    env['PATH'] = '/usr/bin:/bin'
    r = subprocess.run(['bash', '-c', f'source {ENV_SH} && python -c "$CHECK"'], cwd=tmp_path,
                       env=dict(env, CHECK=CHECK), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = dict(line.split(' ', 1) for line in r.stdout.splitlines() if ' ' in line)
    assert out['share'] == os.path.join(ROOT, '.venv', 'share', 'nav_msgs')
    assert out['prefix'] == os.path.join(ROOT, 'ros2_ws', 'install', 'fish_gmpc')
    assert out['module'].startswith(os.path.join(ROOT, 'ros2_ws', 'install'))
    assert out['range'] == 'LOCALHOST' and out['profile'] == 'True' and out['executable'] == 'True'
    assert out['distro'] == 'jazzy 2 3'             # as a sourced distribution sets them (ros2 doctor reads them)


def test_env_sh_says_what_to_do_without_a_build(tmp_path):
    fake = tmp_path / 'ros2_ws'
    fake.mkdir()
    (fake / 'env.sh').write_text(open(ENV_SH).read())
    r = subprocess.run(['bash', '-c', f'source {fake / "env.sh"}; echo sourced'], capture_output=True, text=True,
                       timeout=60)
    assert "run 'make build'" in r.stderr and 'sourced' in r.stdout
