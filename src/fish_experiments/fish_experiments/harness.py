"""The bench harness (bench/*.py through bench/_bench.py, and results.py's live section): the argument parser
(--json, --quick), the JSON writer with the header every result file has, percentile summaries, a CPU load
generator, and running a start script as a subprocess for its summary.json. The commands themselves (the
README's lab command, the plant simulation) are bench/_bench.py's.

Every bench/results/<name>.json is one object:

    bench     the bench's name (its file name without .py)
    date      when it started (UTC, ISO 8601)
    command   the command line, as a list (bench/<name>.py and its arguments)
    args      every option after parsing, defaults included
    quick     true for a --quick run (fewer repetitions, the same comparison), false for the full one
    machine   cpu count, the cpus this process may use, platform, python, load average at start and end
    wall_s    seconds from start to the write
    figures   the bench's own results (bench/README.md says what each holds)
"""

import argparse
import contextlib
import datetime
import json
import math
import multiprocessing
import os
import platform
import subprocess
import sys
import time

import numpy as np


def parser(doc, quick):
    """An argument parser with the options every bench has: --json FILE and --quick (`quick` says what it does)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--json', metavar='FILE', help='write the results here (the header of bench/_bench.py, the '
                                                   'figures under "figures")')
    ap.add_argument('--quick', action='store_true', help=quick)
    return ap


class Session:
    """One bench run: its name, start, arguments and machine, for the header of its JSON."""

    def __init__(self, name, args, argv=None):
        self.t0 = time.monotonic()
        argv = sys.argv[1:] if argv is None else list(argv)
        self.header = {'bench': name,
                       'date': datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds'),
                       'command': [f'bench/{name}.py', *argv], 'args': vars(args),
                       'quick': bool(getattr(args, 'quick', False)), 'machine': machine()}

    def elapsed(self):
        return time.monotonic() - self.t0

    def write(self, path, figures):
        """The header, the wall time so far and `figures` as JSON to `path` (nothing when path is empty)."""
        data = dict(self.header, wall_s=round(self.elapsed(), 1), figures=figures)
        data['machine'] = dict(data['machine'], load_average_end=[round(v, 2) for v in os.getloadavg()])
        write_json(path, data)
        return data


def machine():
    """What the figures depend on: cores, the ones this process may use, platform, python, current load."""
    return {'cpu_count': os.cpu_count(), 'cpus_usable': len(os.sched_getaffinity(0)),
            'processor': platform.processor() or platform.machine(), 'platform': platform.platform(),
            'python': platform.python_version(), 'load_average_start': [round(v, 2) for v in os.getloadavg()]}


def figures(data):
    """The figures of a bench result file's data (under the header), or the data of an old headerless one."""
    return data['figures'] if 'bench' in data and 'figures' in data else data


def write_json(path, data):
    """Write a bench's result (NaN allowed, as JSON's NaN; NumPy scalars as numbers) and say so."""
    if not path:
        return
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        json.dump(data, f, indent=2, allow_nan=True, default=_plain)
        f.write('\n')
    print(f'wrote {path}')


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    raise TypeError(f'not JSON: {type(v).__name__}')


def stats(values):
    """{'n', 'median', 'p99', 'min', 'max'} of a list, None and NaN left out (NaN when empty), in its own unit."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if not len(v):
        return {'n': 0, 'median': math.nan, 'p99': math.nan, 'min': math.nan, 'max': math.nan}
    return {'n': int(len(v)), 'median': round(float(np.median(v)), 3), 'p99': round(float(np.percentile(v, 99)), 3),
            'min': round(float(v.min()), 3), 'max': round(float(v.max()), 3)}


def _spin():
    while True:
        pass


@contextlib.contextmanager
def busy_load(processes=None):
    """One busy-loop process per core (or `processes`) for the duration of the block; stopped after."""
    n = os.cpu_count() if processes is None else processes
    procs = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(n)]
    for p in procs:
        p.start()
    try:
        yield n
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=5)


def run(cmd, timeout):
    """Run a start script; (exit code, summary dict or None, stderr tail)."""
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out = cmd[cmd.index('--out') + 1]
    try:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        code, err = r.returncode, r.stderr[-2000:]
    except subprocess.TimeoutExpired:
        code, err = None, f'timed out after {timeout} s'
    path = os.path.join(out, 'summary.json')
    summary = None
    if os.path.exists(path):
        with open(path) as f:
            summary = json.load(f)
    return code, summary, err
