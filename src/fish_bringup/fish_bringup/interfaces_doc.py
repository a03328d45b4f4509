"""The generated tables of docs/interfaces.md: each node's parameters from its module's PARAMETERS (a fish_core
Schema); the topics by node and the /diagnostics statuses and keys from fish_bringup.interfaces.

    python -m fish_bringup.interfaces_doc --write docs/interfaces.md     # rewrite the tables in place
    python -m fish_bringup.interfaces_doc --check docs/interfaces.md     # status 1 when they differ

Only the text between `<!-- parameters: NODE -->` and `<!-- /parameters -->`, `<!-- topics by node -->` and
`<!-- /topics by node -->`, `<!-- diagnostics keys -->` and `<!-- /diagnostics keys -->` is rewritten; the prose
around the tables is the document's own. tests/test_interfaces_doc.py checks that the document is what
this writes, that the hand-written topic and service tables name the same topics, types and servers, and
that the params files agree with the schemas; tests/test_node_interfaces.py that the running nodes have
the interfaces written here.
"""

import argparse
import importlib
import re
import sys

from fish_core.schema import format_value

from . import interfaces

# node name -> the module whose PARAMETERS it declares
NODES = {
    'fdm_sim_node': 'fish_fdm_sim.fdm_sim_node',
    'path_publisher': 'fish_gmpc.path_publisher',
    'gmpc_node': 'fish_gmpc.gmpc_node',
    'ilc_node': 'fish_ilc.ilc_node',
    'bridge_node': 'fish_bridge.bridge_node',
    'robot_emulator': 'fish_emulation.robot_emulator',
    'camera_emulator': 'fish_emulation.camera_emulator',
    'tracker_node': 'fish_tracker.tracker_node',
    'recorder_node': 'fish_record.recorder_node',
    'player_node': 'fish_record.player_node',
    'excitation_node': 'fish_record.excitation_node',
    'live_view': 'fish_viz.live_view',
    'foxglove_relay': 'fish_viz.foxglove_relay',
}
ROS_TYPES = {'bool': 'bool', 'int': 'int', 'float': 'double', 'str': 'string'}
BLOCK = re.compile(r'(<!-- parameters: (\S+) -->\n)(.*?)(<!-- /parameters -->)', re.S)


def schema_of(node):
    return importlib.import_module(NODES[node]).PARAMETERS


def ros_type(param):
    kind = param.kind
    if kind.endswith('[]'):
        size = len(param.default) if param.default and not param.any_length else ''
        return f'{ROS_TYPES[kind[:-2]]}[{size}]'
    return ROS_TYPES[kind]


def unit_range(param):
    rng = param.range_text()
    parts = [p for p in ((rng if rng != '-' else ''), param.unit) if p]
    return (' '.join(parts) or '-').replace('|', '\\|')


def table(schema):
    rows = ['| parameter | type | default | unit / range | read-only | meaning |', '|---|---|---|---|---|---|']
    for p in schema:
        rows.append(f'| {p.name} | {ros_type(p)} | `{format_value(p.default)}` | {unit_range(p)} | '
                    f'{"yes" if p.read_only else "no"} | {p.description.replace("|", chr(92) + "|")} |')
    return '\n'.join(rows) + '\n'


def short_type(type_):
    """nav_msgs/msg/Odometry -> nav_msgs/Odometry, as the docs write types."""
    return type_.replace('/msg/', '/').replace('/srv/', '/')


def qos_text(qos):
    reliability, durability, depth = qos
    return f'{reliability}, {durability.replace("_", " ")}, depth {depth}'


def topics_table():
    rows = ['| node | direction | topic | type | QoS |', '|---|---|---|---|---|']
    for node, itf in interfaces.NODES.items():
        for t in sorted(itf.topics, key=lambda t: (t.direction, t.name)):
            rows.append(f'| {node} | {"publishes" if t.direction == "pub" else "subscribes"} | `{t.name}` | '
                        f'{short_type(t.type)} | {qos_text(t.qos)} |')
        for name, type_ in itf.services:
            rows.append(f'| {node} | serves | `{name}` | {short_type(type_)} | service |')
        if itf.dynamic:
            rows.append(f'| {node} | also | - | - | {itf.dynamic} |')
    return '\n'.join(rows) + '\n'


def diagnostics_table():
    rows = ['| status name | when | level idle, alone | keys |', '|---|---|---|---|']
    for node, itf in interfaces.NODES.items():
        for st in itf.statuses:
            idle = ' / '.join(itf.levels) if st.periodic else '-'
            rows.append(f'| `{st.name}` | {st.when} | {idle} | {", ".join(f"`{k}`" for k in st.keys)} |')
    return '\n'.join(rows) + '\n'


GENERATED = {'topics by node': topics_table, 'diagnostics keys': diagnostics_table}
GENERATED_BLOCK = re.compile(r'(<!-- (topics by node|diagnostics keys) -->\n)(.*?)(<!-- /\2 -->)', re.S)


def render(text):
    """`text` with every marked table rewritten; KeyError for a marker naming no known node."""
    text = BLOCK.sub(lambda m: m.group(1) + table(schema_of(m.group(2))) + m.group(4), text)
    return GENERATED_BLOCK.sub(lambda m: m.group(1) + GENERATED[m.group(2)]() + m.group(4), text)


def section(text, heading):
    """The rows of the first table under `## heading` (each a list of cells)."""
    body = text.split(f'\n## {heading}\n', 1)[1].split('\n## ', 1)[0]
    rows = [line for line in body.splitlines() if line.startswith('|')][2:]
    out = []
    for row in rows:
        cells = re.split(r'(?<!\\)\|', row.strip())[1:-1]
        out.append([c.strip() for c in cells])
        if not body.split(row, 1)[1].lstrip(' ').startswith('\n|'):
            break           # the first table only
    return out


def documented_topics(text):
    """{(topic, type)} of the hand-written Topics table."""
    return {(cells[0].strip('`'), cells[1]) for cells in section(text, 'Topics')}


def declared_topics():
    return {(t.name, short_type(t.type)) for itf in interfaces.NODES.values() for t in itf.topics}


def documented_services(text):
    """{(service, type, server)} of the hand-written Services table."""
    return {(cells[0].strip('`'), cells[1], cells[2]) for cells in section(text, 'Services')}


def declared_services():
    return {(name.replace('~/', f'{node}/'), short_type(type_), node)
            for node, itf in interfaces.NODES.items() for name, type_ in itf.services}


def marked_nodes(text):
    return [m.group(2) for m in BLOCK.finditer(text)]


def main(argv=None):
    ap = argparse.ArgumentParser(prog='interfaces_doc', description=__doc__.split('\n\n')[0])
    ap.add_argument('doc', help='docs/interfaces.md')
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument('--write', action='store_true', help='rewrite the tables in place')
    mode.add_argument('--check', action='store_true', help='exit 1 when the tables are not what --write writes')
    a = ap.parse_args(argv)
    with open(a.doc) as f:
        text = f.read()
    missing = sorted(set(NODES) - set(marked_nodes(text)))
    missing += [f'<!-- {name} -->' for name in GENERATED if f'<!-- {name} -->' not in text]
    if missing:
        print(f'[fatal] {a.doc} has no table marker for {", ".join(missing)}', file=sys.stderr)
        return 2
    new = render(text)
    if a.check:
        if new != text:
            print(f'{a.doc}: generated tables differ from the schemas and interfaces; run --write', file=sys.stderr)
            return 1
        return 0
    if new != text:
        with open(a.doc, 'w') as f:
            f.write(new)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
