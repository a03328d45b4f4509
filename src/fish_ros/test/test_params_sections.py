"""A --params-file with no section for the node is a start-up error (fish_ros.ros_node.check_params_files_apply):
which sections apply is rcl's rule, so every row is checked against rclpy itself too (a node made with the
file, and whether rclpy gave it the file's parameter)."""

import json
import os
import random

import pytest
import yaml

from fish_ros.ros_node import ConfigError, check_params_files_apply, params_sections, section_applies

SECTION = {'ros__parameters': {'x': 1}}

# (params file content, the node's namespace, whether a section applies to gmpc_node there)
CASES = [
    ({'gmpc_node': SECTION}, '/', True),
    ({'/gmpc_node': SECTION}, '/', True),
    ({'/**': SECTION}, '/', True),
    ({'/**': SECTION}, '/a/b', True),
    ({'/**/gmpc_node': SECTION}, '/', True),
    ({'/**/gmpc_node': SECTION}, '/fish2', True),
    ({'/**/gmpc_node': SECTION}, '/a/b', True),
    ({'/*/gmpc_node': SECTION}, '/fish2', True),
    ({'/*/gmpc_node': SECTION}, '/', False),          # * is exactly one namespace token
    ({'/*/gmpc_node': SECTION}, '/a/b', False),
    ({'/*': SECTION}, '/', True),
    ({'/*': SECTION}, '/fish2', False),
    ({'/**/*': SECTION}, '/a/b', True),
    ({'/fish2/gmpc_node': SECTION}, '/fish2', True),
    ({'/fish2/gmpc_node': SECTION}, '/', False),
    ({'fish2/gmpc_node': SECTION}, '/fish2', True),
    ({'/fish2/**': SECTION}, '/fish2', True),
    ({'/a/**/gmpc_node': SECTION}, '/a/b', True),
    ({'/a/*/gmpc_node': SECTION}, '/a/b', True),
    ({'/**/b/gmpc_node': SECTION}, '/a/b', True),
    ({'/**/b/gmpc_node': SECTION}, '/fish2', False),
    ({'fish2': {'gmpc_node': SECTION}}, '/fish2', True),     # nested keys are namespaces
    ({'fish2': {'gmpc_node': SECTION}}, '/', False),
    ({'a': {'b': {'gmpc_node': SECTION}}}, '/a/b', True),
    ({'/**': {'gmpc_node': SECTION}}, '/fish2', True),
    ({'gmpc_node': SECTION, 'other_node': SECTION}, '/', True),
    ({'gmpc_node': SECTION}, '/fish2', False),                # a plain name is the root namespace's node
    ({'nobody_node': SECTION}, '/', False),
    ({'/gmpc_nod': SECTION}, '/', False),
    ({'/gmpc_node_2': SECTION}, '/', False),
    ({'gmpc': SECTION}, '/', False),
    ({}, '/', False),
]


class Node:
    """What check_params_files_apply asks of a node."""

    def __init__(self, fqn):
        self.fqn = fqn

    def get_fully_qualified_name(self):
        return self.fqn


def rclpy_applies(tmp_path, content, namespace):
    """(whether rclpy gives gmpc_node in `namespace` the parameter of a params file with `content`, the node's
    fully qualified name)."""
    import rclpy
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(json.loads(json.dumps(content))))   # no YAML aliases: rcl refuses them
    context = rclpy.Context()
    domain = int(os.environ.get('ROS_DOMAIN_ID') or random.Random(os.getpid()).randrange(1, 102))
    rclpy.init(args=['node', '--ros-args', '--params-file', str(path)], context=context, domain_id=domain)
    try:
        node = rclpy.create_node('gmpc_node', namespace=namespace, context=context)
        try:
            return 'x' in node._parameter_overrides, node.get_fully_qualified_name()
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize('content, namespace, applies', CASES, ids=[f'{i}-{next(iter(c[0]), "empty")}-{c[1]}'
                                                                   for i, c in enumerate(CASES)])
def test_a_params_file_applies_to_a_node_as_rcl_says(tmp_path, monkeypatch, content, namespace, applies):
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    fqn = namespace.rstrip('/') + '/gmpc_node'
    assert any(section_applies(n, fqn) for n in params_sections(content)) == applies
    by_rclpy, node_fqn = rclpy_applies(tmp_path, content, namespace)
    assert by_rclpy == applies and node_fqn == fqn, f'rclpy says {by_rclpy} for {content} in {namespace}'
    node = Node(fqn)
    if applies:
        check_params_files_apply(node, {'p.yaml': content})
    else:
        with pytest.raises(ConfigError) as e:
            check_params_files_apply(node, {'p.yaml': content})
        names = params_sections(content)
        assert str(e.value).startswith(f'--params-file p.yaml: no section applies to {fqn} (its sections: '
                                       f'{", ".join(names) or "none"})'), e.value
        assert '/**/gmpc_node' in str(e.value)


def test_every_params_file_given_must_apply():
    """Two files: one for this node and one for another is still an error, naming the other file."""
    check_params_files_apply(Node('/gmpc_node'), {'a.yaml': {'/**/gmpc_node': SECTION}})
    with pytest.raises(ConfigError, match='b.yaml: no section applies to /gmpc_node'):
        check_params_files_apply(Node('/gmpc_node'), {'a.yaml': {'/**/gmpc_node': SECTION},
                                                      'b.yaml': {'tracker_node': SECTION}})
