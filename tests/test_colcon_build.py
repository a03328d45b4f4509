"""The workspace builds with colcon into the layout `ros2 run <pkg> <exe>` needs."""

import ast
import glob
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PACKAGES = sorted(os.path.basename(os.path.dirname(p))
                  for p in glob.glob(os.path.join(ROOT, 'src', '*', 'package.xml')))


def console_scripts(package):
    """(name, module) of each console_scripts entry declared in a package's setup.cfg."""
    import configparser
    cfg = configparser.ConfigParser(interpolation=None)
    cfg.read(os.path.join(ROOT, 'src', package, 'setup.cfg'))
    for line in cfg.get('options.entry_points', 'console_scripts', fallback='').strip().splitlines():
        name, target = (s.strip() for s in line.split('='))
        yield name, target.split(':')[0]


def test_every_package_is_built_and_indexed(colcon_install):
    assert PACKAGES == ['fish_bridge', 'fish_bringup', 'fish_core', 'fish_emulation', 'fish_experiments',
                        'fish_fdm_sim', 'fish_gmpc', 'fish_ilc', 'fish_record', 'fish_ros', 'fish_tracker', 'fish_viz']
    for pkg in PACKAGES:
        prefix = os.path.join(colcon_install, pkg)
        assert os.path.isfile(os.path.join(prefix, 'share', 'ament_index', 'resource_index', 'packages', pkg))
        assert os.path.isfile(os.path.join(prefix, 'share', pkg, 'package.xml'))


def test_every_console_script_lands_in_lib_pkg(colcon_install, ros_env):
    found = 0
    for pkg in PACKAGES:
        for exe, module in console_scripts(pkg):
            path = os.path.join(colcon_install, pkg, 'lib', pkg, exe)
            assert os.access(path, os.X_OK), f'{path} missing or not executable'
            r = subprocess.run([sys.executable, '-c', f'import {module}'], env=ros_env, capture_output=True,
                               text=True, timeout=60)
            assert r.returncode == 0, f'{module} does not import from the install: {r.stderr[-2000:]}'
            found += 1
    assert found >= 5  # fdm_sim_node, collect_dataset, gmpc_node, path_publisher, train_fdm


def test_shipped_model_is_installed(colcon_install):
    site = glob.glob(os.path.join(colcon_install, 'fish_core', 'lib', 'python3*', 'site-packages',
                                  'fish_core', 'data'))
    assert site and {'fdm.pt', 'transitions.npz'} <= set(os.listdir(site[0]))


def test_the_shipped_params_are_installed_into_share(colcon_install):
    share = os.path.join(colcon_install, 'fish_bringup', 'share', 'fish_bringup', 'params')
    shipped = sorted(os.path.basename(p) for p in glob.glob(os.path.join(ROOT, 'src', 'fish_bringup', 'params', '*')))
    assert shipped and sorted(os.listdir(share)) == shipped


def imported_modules(package):
    """Top-level names every module of src/<package>/<package> imports (absolute imports only)."""
    names = set()
    for path in glob.glob(os.path.join(ROOT, 'src', package, package, '**', '*.py'), recursive=True):
        for node in ast.walk(ast.parse(open(path).read())):
            if isinstance(node, ast.Import):
                names.update(a.name.split('.')[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split('.')[0])
    return names


def exec_depends(package):
    import xml.etree.ElementTree as ET
    root = ET.parse(os.path.join(ROOT, 'src', package, 'package.xml')).getroot()
    return {e.text for e in root.iter('exec_depend')}


def test_fish_core_is_free_of_ros():
    ros = {n for n in imported_modules('fish_core') if n in ('rclpy', 'rosbags') or n.endswith('_msgs')
           or n.endswith('_srvs')}
    assert not ros and not {'rclpy', 'fish_ros'} & exec_depends('fish_core')


def test_the_lab_packages_need_no_simulator():
    """A lab machine installs fish_tracker and fish_bridge without the plant, the emulators or torch."""
    for package in ('fish_tracker', 'fish_bridge'):
        sims = {'fish_fdm_sim', 'fish_emulation', 'torch'}
        assert not sims & imported_modules(package), package
        assert not sims & exec_depends(package), package


def test_every_imported_fish_package_is_declared():
    for package in PACKAGES:
        used = {n for n in imported_modules(package) if n.startswith('fish_') and n != package}
        assert used <= exec_depends(package), (package, used - exec_depends(package))
