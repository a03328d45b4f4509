"""The parameter tables of docs/interfaces.md, written from each node module's PARAMETERS (a fish_core Schema).

    python -m fish_bringup.interfaces_doc --write docs/interfaces.md     # rewrite the tables in place
    python -m fish_bringup.interfaces_doc --check docs/interfaces.md     # status 1 when they differ

Only the text between `<!-- parameters: NODE -->` and `<!-- /parameters -->` is rewritten; the prose
around the tables is the document's own. tests/test_interfaces_doc.py checks that the document is what
this writes, and that the params files agree with the same schemas.
"""

import argparse
import importlib
import re
import sys

from fish_core.schema import format_value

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


def render(text):
    """`text` with every marked parameter table rewritten; KeyError for a marker naming no known node."""
    return BLOCK.sub(lambda m: m.group(1) + table(schema_of(m.group(2))) + m.group(4), text)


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
    if missing:
        print(f'[fatal] {a.doc} has no parameter table marker for {", ".join(missing)}', file=sys.stderr)
        return 2
    new = render(text)
    if a.check:
        if new != text:
            print(f'{a.doc}: parameter tables differ from the schemas; run with --write', file=sys.stderr)
            return 1
        return 0
    if new != text:
        with open(a.doc, 'w') as f:
            f.write(new)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
