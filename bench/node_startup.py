#!/usr/bin/env python3
"""gmpc_node start-up time, with an empty Numba cache (the first-ever start) and with it warm.

    python bench/node_startup.py [--json FILE] [--runs 3]

Start-up is the wall time from starting the process to the node logging that it is configured
(FDM loaded, kernels compiled or loaded, topics created). Uses the colcon install (make build).
"""

import argparse
import json
import os
import re
import statistics
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
from fish_bringup import launch as fish_launch  # noqa: E402  (after the bench path set-up)

READY = re.compile(r'G-MPC fast: H=')


def start_once(env, log_dir, name, timeout=120.0):
    t0 = time.monotonic()
    with fish_launch.Graph(env, log_dir) as graph:
        node = graph.start('fish_gmpc', 'gmpc_node', name=name)
        while time.monotonic() - t0 < timeout:
            text = open(node.log_path, errors='replace').read() if os.path.exists(node.log_path) else ''
            if READY.search(text):
                seconds = time.monotonic() - t0
                compiled = 'kernels compiled' in text
                return seconds, compiled
            if not node.alive():
                raise RuntimeError(f'gmpc_node exited:\n{node.log_tail()}')
            time.sleep(0.01)
    raise RuntimeError('gmpc_node did not get ready in time')


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--json', metavar='FILE')
    ap.add_argument('--runs', type=int, default=3, help='warm starts to take the median of')
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        env = fish_launch.ros_env(domain_id=99)
        env['NUMBA_CACHE_DIR'] = os.path.join(tmp, 'numba-cache')
        cold, compiled = start_once(env, tmp, 'cold')
        warm = [start_once(env, tmp, f'warm{i}') for i in range(args.runs)]
    out = {'cold_start_s': cold, 'cold_compiled': compiled,
           'warm_start_s_median': statistics.median(w for w, _ in warm),
           'warm_start_s': [w for w, _ in warm], 'warm_compiled': any(c for _, c in warm)}
    print(f'gmpc_node start-up: first ever (empty cache, compiles: {compiled}) {cold:.2f} s; '
          f'warm cache median {out["warm_start_s_median"]:.2f} s over {args.runs} starts')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=2)
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
