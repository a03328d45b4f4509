"""The options the start scripts share (run_sim.py, run_real.py, run_collect.py) and their main():
parse, run, print the summary, exit 0 when the episode ended well, 2 for a start-up error.

A start-up error is one `[fatal] SCRIPT: ...` line and status 2 (fish_core.startup): a bad option, a
params file that is missing, not a params file or without a section for a node of the graph, a --path or
--calibration that is not there, and a node of the graph that could not start (its own [fatal] line, e.g.
`--set gmpc_node.horizon=0`)."""

import argparse
import json
import math
import os
import re
import sys

from fish_core import startup

from .graphs import CONTROLLERS, load_params
from .runner import LaunchError

MAX_DOMAIN_ID = startup.MAX_DOMAIN_ID

STARTS = {'above': (0.10, 0.45, 0.0), 'on': (0.10, 0.40, 0.0), 'below': (0.10, 0.35, 0.0)}  # Sec. 4.2


def parse_start(text):
    """X,Y,YAW (m, m, rad) or one of the paper's starts: above, on, below."""
    if text in STARTS:
        return STARTS[text]
    try:
        values = tuple(float(v) for v in text.split(','))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f'--start needs X,Y,YAW (m, m, rad) or one of {sorted(STARTS)}, '
                                         f'got {text!r}')
    return values


def parse_set(text):
    """NODE.PARAM=VALUE with VALUE in YAML syntax."""
    import yaml
    try:
        key, value = text.split('=', 1)
        node, param = key.split('.', 1)
        return node, param, yaml.safe_load(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f'--set needs NODE.PARAM=VALUE, got {text!r}') from None
    except yaml.YAMLError as e:
        raise argparse.ArgumentTypeError(f'--set {text!r}: the value is not YAML: {" ".join(str(e).split())}') \
            from None


def parse_namespace(text):
    """A ROS namespace for the whole graph: /fish2 (or fish2), tokens of letters, digits and _."""
    name = '/' + text.strip('/')
    if name == '/' or not all(re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', t) for t in name[1:].split('/')):
        raise argparse.ArgumentTypeError(f'--namespace needs a ROS namespace such as /fish2, got {text!r}')
    return name


def parser(doc):
    return startup.parser(doc)


def read_params(option, path):
    """The params file `path` as load_params reads it, or startup.Fatal naming `option` and the file: missing,
    a directory, not YAML, not {node: {ros__parameters: {...}}}, a key for one namespace."""
    import yaml
    problem = startup.file_problem(path)
    if problem:
        raise startup.Fatal(f'{option} {path!r}: {problem}')
    try:
        with open(path, 'rb') as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError, UnicodeDecodeError) as e:
        raise startup.Fatal(f'{option} {path!r}: not YAML: {" ".join(str(e).split())}') from None
    shape = 'a params file is NODE: {ros__parameters: {NAME: VALUE}}'
    if not isinstance(data, dict):
        raise startup.Fatal(f'{option} {path!r}: its top level is a {type(data).__name__}; {shape}')
    for key, body in data.items():
        if body is not None and not (isinstance(body, dict) and isinstance(body.get('ros__parameters') or {}, dict)):
            raise startup.Fatal(f'{option} {path!r}: {key}: {shape}')
    try:
        return load_params(path)
    except ValueError as e:
        raise startup.Fatal(f'{option} {path!r}: {e}') from None


def check_sections(option, path, spec):
    """startup.Fatal when the params file `path` has no section for a node of `spec` (and no /**): that node
    would start on its defaults without a word (use_sim_time false in the simulation: it would stall).
    Keys as load_params reads them: NODE, /NODE, /**/NODE."""
    params = read_params(option, path)
    missing = [n for n in spec.names() if n not in params] if '/**' not in params else []
    if missing:
        raise startup.Fatal(f'{option} {path!r}: no section for {", ".join(missing)} (its sections: '
                            f'{", ".join(params) or "none"}); a section for a node of the {spec.name} graph is '
                            'NODE, /NODE, /**/NODE or /**')


def add_graph_options(ap, out, set_example, quiet_help='do not print the summary'):
    """What every script has: --out, --set, --domain-id, --namespace, --install, --quiet."""
    ap.add_argument('--out', default=out, metavar='DIR', type=startup.writable_dir)
    ap.add_argument('--set', type=parse_set, action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help=f'override one parameter, e.g. {set_example} (repeatable)')
    ap.add_argument('--domain-id', type=startup.number(int, lo=0, hi=MAX_DOMAIN_ID), default=None,
                    help='ROS_DOMAIN_ID (default: environment or 0)')
    ap.add_argument('--namespace', type=parse_namespace, default=None, metavar='NS',
                    help='start every node in namespace NS (e.g. /fish2: -r __ns:=/fish2), so a second robot '
                         'can share the ROS domain (README: Two robots)')
    ap.add_argument('--install', default=None, help='colcon install dir (default: sourced or ros2_ws/install)')
    ap.add_argument('--quiet', action='store_true', help=quiet_help)


def add_episode_options(ap, params, start_help, timeout, stall_timeout):
    """What the path-following scripts (run_sim.py, run_real.py) share besides add_graph_options."""
    ap.add_argument('--controller', choices=sorted(CONTROLLERS), default='gmpc')
    ap.add_argument('--start', type=parse_start, default=STARTS['above'], metavar='X,Y,YAW', help=start_help)
    ap.add_argument('--path', default='', metavar='FILE', help='CSV of x,y waypoints in m (default: paper\'s turn)')
    ap.add_argument('--params', default=params, help='base params YAML (default: the installed one)')
    ap.add_argument('--no-record', dest='record', action='store_false',
                    help='do not record the run (default: a rosbag2 bag in --out/bag, replaced on a rerun)')
    ap.add_argument('--storage', choices=('mcap', 'sqlite3'), default=None, help='bag storage (default: params)')
    ap.add_argument('--max-steps', type=startup.number(int, lo=1), default=150, help='step budget of the episode')
    ap.add_argument('--timeout', type=startup.number(above=0.0), default=timeout, help='wall-clock limit (s)')
    ap.add_argument('--stall-timeout', type=startup.number(above=0.0), default=stall_timeout,
                    help='give up when nothing moves for this long (wall s)')


def check_files(script, **files):
    """startup.Fatal when an option names a file that is not there (or a directory, or an empty one)."""
    for option, path in files.items():
        problem = path and startup.file_problem(path)
        if problem:
            raise startup.Fatal(f'--{option.replace("_", "-")} {path!r}: {problem}')


def check_sets(spec, sets):
    """startup.Fatal for a --set of a node the project does not have (a typo would be dropped without a
    word); a node of another graph (results.py gives every case the same --set) is dropped with a note."""
    from .interfaces_doc import NODES
    names = spec.names()
    for node, param, _ in sets:
        if node in names or node == '/**':
            continue
        if node not in NODES:
            raise startup.Fatal(f'--set {node}.{param}: no node {node} (this graph\'s nodes: {", ".join(names)})')
        print(f'note: --set {node}.{param}: {node} is not in this graph; ignored', file=sys.stderr)


def node_start_failure(summary, out):
    """(node, its [fatal] text) of the first node that could not start (exit status 2 before any step), or
    None: the script's own start-up error then."""
    if summary.get('steps'):
        return None
    for name, code in (summary.get('exit_codes') or {}).items():
        if code == 2:
            log = os.path.join(out, 'logs', f'{name}.log')
            lines = open(log, errors='replace').read().splitlines() if os.path.exists(log) else []
            text = next((line[len('[fatal]'):].strip() for line in lines if line.startswith('[fatal]')),
                        'exit status 2')
            return name, text
    return None


def script_main(name, build_parser, run, argv=None):
    """main() of an episode script: parse, run, print the summary; exit 0 when the episode ended well."""
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, 'params', None):
            read_params('--params', args.params)
        summary = run(args)
    except startup.Fatal as e:
        return startup.fatal(f'{name}: {e}')
    except LaunchError as e:
        first, _, rest = str(e).partition('\n')
        return startup.fatal(f'{name}: {first}', details=rest)
    failed = node_start_failure(summary, args.out)
    if failed:
        return startup.fatal(f'{name}: {failed[0]} could not start: {failed[1]}',
                             details=f'(its log: {os.path.join(args.out, "logs", failed[0] + ".log")})')
    if not args.quiet:
        short = {k: v for k, v in summary.items() if k != 'solve_ms'}
        if summary['solve_ms']:
            short['solve_ms_median'] = sorted(summary['solve_ms'])[len(summary['solve_ms']) // 2]
        print(json.dumps(short, indent=2))
        print(f'wrote {os.path.join(args.out, "summary.json")} and trajectory.png')
    return 0 if summary['end_reason'] in ('reached_end', 'step_budget') else 1
