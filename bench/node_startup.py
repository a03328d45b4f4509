#!/usr/bin/env python3
"""gmpc_node start-up time, with an empty Numba cache (the first-ever start) and with it warm.

    python bench/node_startup.py [--json FILE] [--quick] [--runs 3]

Start-up is the wall time from starting the process to the node logging that it is configured
(FDM loaded, kernels compiled or loaded, topics created). Uses the colcon install (make build).
"""

import os
import re
import statistics
import sys
import tempfile
import time

import _bench

from fish_bringup import runner

READY = re.compile(r'G-MPC fast: H=')


def start_once(env, log_dir, name, timeout=120.0):
    t0 = time.monotonic()
    with runner.Graph(env, log_dir) as graph:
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


def parser():
    ap = _bench.parser(__doc__, 'one warm start instead of three (the first-ever start and a warm one, side by side)')
    ap.add_argument('--runs', type=int, default=None, help='warm starts to take the median of (default 3, --quick 1)')
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('node_startup', args, argv)
    runs = args.runs or (1 if args.quick else 3)
    with tempfile.TemporaryDirectory() as tmp:
        env = runner.ros_env(domain_id=99)
        env['NUMBA_CACHE_DIR'] = os.path.join(tmp, 'numba-cache')
        cold, compiled = start_once(env, tmp, 'cold')
        warm = [start_once(env, tmp, f'warm{i}') for i in range(runs)]
    out = {'cold_start_s': round(cold, 3), 'cold_compiled': compiled,
           'warm_start_s_median': round(statistics.median(w for w, _ in warm), 3),
           'warm_start_s': [round(w, 3) for w, _ in warm], 'warm_compiled': any(c for _, c in warm),
           'cold_over_warm': round(cold / statistics.median(w for w, _ in warm), 2)}
    print(f'gmpc_node start-up: first ever (empty cache, compiles: {compiled}) {cold:.2f} s; '
          f'warm cache median {out["warm_start_s_median"]:.2f} s over {runs} starts')
    session.write(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
