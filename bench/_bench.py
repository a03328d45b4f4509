"""What the benchmarks share: the harness (fish_experiments.harness: --json/--quick parser, Session and the
JSON header every bench/results/<name>.json has, stats, busy_load, run) and the commands they run: the
README's lab command and the same controller on the plant simulation. Not a benchmark itself (`make bench`
skips bench/_*.py).
"""

import os
import sys

from fish_experiments.harness import Session, busy_load, machine, np, parser, run, stats, write_json  # noqa: F401

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RUN_REAL = os.path.join(ROOT, 'ros2_ws', 'run_real.py')
RUN_SIM = os.path.join(ROOT, 'ros2_ws', 'run_sim.py')
PYTHON = sys.executable


def lab_command(controller, start, out, domain_id, extra=()):
    """The README's lab command: run_real.py --emulate (its own camera calibration included)."""
    cmd = [PYTHON, RUN_REAL, '--emulate', '--controller', controller, '--start', start]
    if controller == 'gmpc':
        cmd += ['--set', 'gmpc_node.lookahead=0.02']
    return cmd + ['--out', out, '--domain-id', str(domain_id), '--quiet', *extra]


def lab_calibration(tmp):
    """The emulated camera's calibration as run_real.py --emulate makes it (seed 0), made once: --quick passes it to
    every lab run (--calibration) instead of each run repeating the set-up (10 s quiet, up to 100 s loaded)."""
    from fish_emulation.lens import emulated_calibration
    return emulated_calibration(os.path.join(tmp, 'calibration'), seed=0)[0]


def plant_command(controller, start, out, domain_id):
    """The same controller and start on the plant simulation (run_sim.py --model plant)."""
    cmd = [PYTHON, RUN_SIM, '--model', 'plant', '--controller', controller, '--start', start]
    if controller == 'gmpc':
        cmd += ['--set', 'gmpc_node.lookahead=0.02']
    return cmd + ['--out', out, '--domain-id', str(domain_id), '--quiet', '--no-record']
