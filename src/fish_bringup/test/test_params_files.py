"""The shipped params files set only what differs from a node's schema: a restated default would be a second place
that writes it (and would silently stay behind when the schema's default changes)."""

import glob
import os

import pytest
import yaml

from fish_bringup.interfaces_doc import NODES, schema_of

PARAMS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'params')
FILES = sorted(glob.glob(os.path.join(PARAMS, '*.yaml')))
ROS_OWN = {'use_sim_time'}


def restated(path):
    """(node, parameter) of every value in the file equal to that node's default; and the unknown ones."""
    same, unknown = [], []
    for key, body in yaml.safe_load(open(path)).items():
        node = key.rsplit('/', 1)[-1]
        assert node in NODES, f'{os.path.basename(path)}: section {key!r} names no node of ours'
        schema = schema_of(node)
        for name, value in ((body or {}).get('ros__parameters') or {}).items():
            if name in ROS_OWN:
                continue
            if name not in schema:
                unknown.append((node, name))
            elif schema[name].check(value) == schema.defaults()[name]:
                same.append((node, name))
    return same, unknown


def test_the_params_files_are_found():
    assert {os.path.basename(f) for f in FILES} >= {'sim.yaml', 'real.yaml', 'bridge.yaml', 'tracker.yaml'}


@pytest.mark.parametrize('path', FILES, ids=os.path.basename)
def test_a_params_file_restates_no_default(path):
    assert restated(path) == ([], [])


def test_a_restated_default_is_found(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**/gmpc_node:\n  ros__parameters:\n    lookahead: 0.05\n    horizon: 12\n    look_ahead: 1.0\n')
    assert restated(str(f)) == ([('gmpc_node', 'lookahead')], [('gmpc_node', 'look_ahead')])
