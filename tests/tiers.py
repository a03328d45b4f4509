"""What the in-process tier may not start (the root conftest.py's refuse_slow_processes): node processes, the
start scripts, ROS 2 tools, colcon, a Ray cluster."""

import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the fixtures that start them (tests/conftest.py, src/fish_experiments/test): their tests are marked integration
SLOW_FIXTURES = {'colcon_install', 'ros_env', 'lone_controller', 'ray_executor'}


RUNS_A_NODE = re.compile(r'from fish_ros\.ros_node import[^\n]*\brun\b')


def _node_modules():
    """The modules of the project's node executables (console_scripts whose module imports fish_ros.ros_node.run)."""
    import configparser
    modules = set()
    for pkg in os.listdir(os.path.join(ROOT, 'src')):
        cfg = configparser.ConfigParser()
        cfg.read(os.path.join(ROOT, 'src', pkg, 'setup.cfg'))
        scripts = cfg.get('options.entry_points', 'console_scripts', fallback='')
        for module in re.findall(r'=\s*([\w.]+):main', scripts):
            source = os.path.join(ROOT, 'src', pkg, *module.split('.')) + '.py'
            if os.path.exists(source) and RUNS_A_NODE.search(open(source).read()):
                modules.add(module)
    return modules


NODE_MODULES = _node_modules()
# what starts nodes or clusters: the start scripts (fish_bringup.sim/real/collect, ros2_ws/run_*.py), results
STARTERS = {'fish_bringup.sim', 'fish_bringup.real', 'fish_bringup.collect', 'fish_experiments.results'}


def slow_process(args):
    """Why `args` (a Popen argument list) is a process of the slow tier, or None."""
    argv = [str(a) for a in ([args] if isinstance(args, (str, bytes, os.PathLike)) else list(args))]
    if not argv:
        return None
    first = os.path.basename(argv[0])
    if first in ('ros2', 'colcon') or f'{os.sep}lib{os.sep}fish_' in argv[0]:
        return f'{first}: a ROS 2 tool, colcon or an installed node executable'
    if 'ray' in argv[0].split(os.sep) or first in ('raylet', 'gcs_server'):
        return f'{first}: a Ray cluster'
    for i, a in enumerate(argv[:-1]):
        if a == '-m' and (argv[i + 1] in NODE_MODULES or argv[i + 1] in STARTERS):
            return f'python -m {argv[i + 1]}: a node or a start script'
    if any(os.path.basename(a) in ('run_sim.py', 'run_real.py', 'run_collect.py', 'results.py') for a in argv[:3]):
        return 'a start script'
    return None
