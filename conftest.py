"""Test set-up shared by the unit tests in src/*/test and the integration tests in tests/.

Unit tests import the packages from the source tree (src/<pkg>), so they need no build; the
integration tests start nodes from a colcon install (tests/conftest.py builds one).
"""

import os
import sys

ROOT = os.path.dirname(os.path.abspath(__file__))
for pkg in sorted(os.listdir(os.path.join(ROOT, 'src'))):
    path = os.path.join(ROOT, 'src', pkg)
    if os.path.isfile(os.path.join(path, 'package.xml')) and path not in sys.path:
        sys.path.insert(0, path)
# shared test helpers: tests/ros_probe.py (the topic-level probes), src/fish_record/test/synthetic_bags.py
for path in (os.path.join(ROOT, 'tests'), os.path.join(ROOT, 'src', 'fish_record', 'test')):
    if path not in sys.path:
        sys.path.insert(0, path)
# DDS discovery never leaves loopback in tests; each integration test picks its own domain
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


# --- the two tiers (README, "Run the tests"): `make test-fast` runs `-m "not integration"`, the in-process tier;
# a test is of the slow tier (integration) when it starts processes that take seconds each: node processes, the
# start scripts, colcon builds, a Ray cluster. Marked here by the fixtures that start them, else by hand
# (@pytest.mark.integration); an unmarked test that starts one fails (refuse_slow_processes).
import pytest  # noqa: E402
from tiers import SLOW_FIXTURES, slow_process  # noqa: E402  (tests/tiers.py)


@pytest.hookimpl(tryfirst=True)       # before -m deselects
def pytest_collection_modifyitems(config, items):
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, 'fixturenames', ())) and not item.get_closest_marker('integration'):
            item.add_marker(pytest.mark.integration)


@pytest.fixture(autouse=True)
def refuse_slow_processes(request, monkeypatch):
    """In the in-process tier, subprocess.Popen refuses what slow_process names: a test that starts one needs
    @pytest.mark.integration (or a fixture of SLOW_FIXTURES)."""
    if request.node.get_closest_marker('integration'):
        yield
        return
    import subprocess
    real = subprocess.Popen

    class Refusing(real):
        def __init__(self, args, *a, **kw):
            why = slow_process(args)
            if why:
                raise AssertionError(f'an in-process test started {why}: mark it @pytest.mark.integration')
            super().__init__(args, *a, **kw)

    monkeypatch.setattr(subprocess, 'Popen', Refusing)
    yield
