"""What the benchmarks share: the JSON writer, percentile summaries, a CPU load generator, and the
README's lab command as a subprocess. Not a benchmark itself (`make bench` skips bench/_*.py)."""

import contextlib
import json
import math
import multiprocessing
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_REAL = os.path.join(ROOT, 'ros2_ws', 'run_real.py')
RUN_SIM = os.path.join(ROOT, 'ros2_ws', 'run_sim.py')
PYTHON = sys.executable


def write_json(path, data):
    """Write a bench's result (NaN allowed, as JSON's NaN) and say so."""
    if not path:
        return
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with open(path, 'w') as f:
        json.dump(data, f, indent=2, allow_nan=True)
        f.write('\n')
    print(f'wrote {path}')


def stats(values):
    """{'median', 'p99', 'n'} of a list (NaN when empty); ms or whatever the values are in."""
    v = np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float)
    if not len(v):
        return {'median': math.nan, 'p99': math.nan, 'n': 0}
    return {'median': round(float(np.median(v)), 3), 'p99': round(float(np.percentile(v, 99)), 3), 'n': int(len(v))}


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


def lab_command(controller, start, out, domain_id, extra=()):
    """The README's lab command: run_real.py --emulate (its own camera calibration included)."""
    cmd = [PYTHON, RUN_REAL, '--emulate', '--controller', controller, '--start', start]
    if controller == 'gmpc':
        cmd += ['--set', 'gmpc_node.lookahead=0.02']
    return cmd + ['--out', out, '--domain-id', str(domain_id), '--quiet', *extra]


def plant_command(controller, start, out, domain_id):
    """The same controller and start on the plant simulation (run_sim.py --model plant)."""
    cmd = [PYTHON, RUN_SIM, '--model', 'plant', '--controller', controller, '--start', start]
    if controller == 'gmpc':
        cmd += ['--set', 'gmpc_node.lookahead=0.02']
    return cmd + ['--out', out, '--domain-id', str(domain_id), '--quiet', '--no-record']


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
