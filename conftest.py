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
