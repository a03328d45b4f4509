"""docs/interfaces.md and the params files agree with the nodes' parameter schemas (each module's PARAMETERS).
A bad parameter at start-up ending a node with [fatal] and status 2: tests/test_startup_errors.py."""

import glob
import os

import pytest
import yaml

from fish_bringup import interfaces_doc
from fish_bringup.graphs import ANY_NAMESPACE, node_of

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, 'docs', 'interfaces.md')
PARAMS = sorted(glob.glob(os.path.join(ROOT, 'src', 'fish_bringup', 'params', '*.yaml')))
ROS_OWN = {'use_sim_time'}


def test_the_parameter_tables_are_what_the_schemas_write():
    with open(DOC) as f:
        text = f.read()
    assert sorted(interfaces_doc.marked_nodes(text)) == sorted(interfaces_doc.NODES)
    assert interfaces_doc.render(text) == text, \
        'docs/interfaces.md: run python -m fish_bringup.interfaces_doc --write docs/interfaces.md'


def test_a_changed_schema_changes_the_table():
    with open(DOC) as f:
        text = f.read()
    edited = text.replace('| spacing | double | `0.001` |', '| spacing | double | `0.002` |')
    assert edited != text and interfaces_doc.render(edited) == text
    assert interfaces_doc.main([DOC, '--check']) == 0


def _entries():
    for path in PARAMS:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        for key, body in data.items():
            yield os.path.basename(path), key, ((body or {}).get('ros__parameters') or {})


@pytest.mark.parametrize('file, key, values', list(_entries()), ids=lambda v: v if isinstance(v, str) else '')
def test_every_params_file_value_is_declared_and_valid(file, key, values):
    # /**/NODE: applies to NODE in any namespace (a bare NODE would only in the root namespace)
    assert key.startswith(ANY_NAMESPACE), f'{file}: key {key!r} does not apply under a namespace'
    node = node_of(key)
    assert node in interfaces_doc.NODES, f'{file}: {node} is not a node of the project'
    schema = interfaces_doc.schema_of(node)
    given = {k: v for k, v in values.items() if k not in ROS_OWN}
    unknown = sorted(set(given) - set(schema.names()))
    assert not unknown, f'{file}: {node} declares no {unknown}'
    schema.check(given)            # raises ValueError with the reason


def test_the_generated_topic_and_diagnostics_tables_are_marked():
    with open(DOC) as f:
        text = f.read()
    for name in interfaces_doc.GENERATED:
        assert f'<!-- {name} -->' in text and f'<!-- /{name} -->' in text


def test_a_changed_interface_changes_the_tables():
    with open(DOC) as f:
        text = f.read()
    row = '| path_publisher | publishes | `fish/path` | nav_msgs/Path | reliable, transient local, depth 1 |'
    key = '`points`, `source`, `frame_id`, `subscribers`'
    assert row in text and key in text
    edited = text.replace(row, row.replace('transient local', 'volatile')).replace(key, '`points`')
    assert edited != text and interfaces_doc.render(edited) == text


def test_the_topic_table_has_every_topic_the_nodes_declare_and_no_other():
    with open(DOC) as f:
        text = f.read()
    documented, declared = interfaces_doc.documented_topics(text), interfaces_doc.declared_topics()
    assert documented == declared, f'only in the docs: {documented - declared}; only declared: {declared - documented}'


def test_the_service_table_has_every_service_the_nodes_serve_and_no_other():
    with open(DOC) as f:
        text = f.read()
    documented, declared = interfaces_doc.documented_services(text), interfaces_doc.declared_services()
    assert documented == declared, f'only in the docs: {documented - declared}; only declared: {declared - documented}'


def test_every_diagnostics_key_of_the_table_is_a_declared_one():
    with open(DOC) as f:
        text = f.read()
    body = text.split('<!-- diagnostics keys -->\n', 1)[1].split('<!-- /diagnostics keys -->', 1)[0]
    names = {line.split('|')[1].strip(' `') for line in body.splitlines()[2:]}
    from fish_bringup.interfaces import NODES
    assert names == {s.name for itf in NODES.values() for s in itf.statuses}
    assert all(any(s.periodic for s in itf.statuses) for itf in NODES.values()), 'a node without a periodic status'
