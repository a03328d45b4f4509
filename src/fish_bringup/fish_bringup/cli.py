"""The options the start scripts share (run_sim.py, run_real.py, run_collect.py) and their main():
parse, run, print the summary, exit 0 when the episode ended well, 2 for a start-up error."""

import argparse
import json
import math
import os
import re
import sys

from .graphs import CONTROLLERS
from .runner import LaunchError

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


def parse_namespace(text):
    """A ROS namespace for the whole graph: /fish2 (or fish2), tokens of letters, digits and _."""
    name = '/' + text.strip('/')
    if name == '/' or not all(re.fullmatch(r'[A-Za-z_][A-Za-z0-9_]*', t) for t in name[1:].split('/')):
        raise argparse.ArgumentTypeError(f'--namespace needs a ROS namespace such as /fish2, got {text!r}')
    return name


def parser(doc):
    return argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)


def add_graph_options(ap, out, set_example, quiet_help='do not print the summary'):
    """What every script has: --out, --set, --domain-id, --namespace, --install, --quiet."""
    ap.add_argument('--out', default=out, metavar='DIR')
    ap.add_argument('--set', type=parse_set, action='append', default=[], metavar='NODE.PARAM=VALUE',
                    help=f'override one parameter, e.g. {set_example} (repeatable)')
    ap.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID (default: environment or 0)')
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
    ap.add_argument('--max-steps', type=int, default=150, help='step budget of the episode')
    ap.add_argument('--timeout', type=float, default=timeout, help='wall-clock limit (s)')
    ap.add_argument('--stall-timeout', type=float, default=stall_timeout,
                    help='give up when nothing moves for this long (wall s)')


def check_files(script, **files):
    """Exit with a clear message when an option names a file that is not there."""
    for option, path in files.items():
        if path and not os.path.isfile(path):
            raise SystemExit(f'{script}: --{option.replace("_", "-")} {path!r}: no such file')


def script_main(name, build_parser, run, argv=None):
    """main() of an episode script: parse, run, print the summary; exit 0 when the episode ended well."""
    args = build_parser().parse_args(argv)
    try:
        summary = run(args)
    except LaunchError as e:
        print(f'{name}: {e}', file=sys.stderr)
        return 2
    if not args.quiet:
        short = {k: v for k, v in summary.items() if k != 'solve_ms'}
        if summary['solve_ms']:
            short['solve_ms_median'] = sorted(summary['solve_ms'])[len(summary['solve_ms']) // 2]
        print(json.dumps(short, indent=2))
        print(f'wrote {os.path.join(args.out, "summary.json")} and trajectory.png')
    return 0 if summary['end_reason'] in ('reached_end', 'step_budget') else 1
