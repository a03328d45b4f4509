#!/usr/bin/env python3
"""Time per action of the ILC next to G-MPC fast and faithful, in one run, on one core.

    python bench/ilc_speed.py [--json FILE] [--faithful-states 10]

States: the shipped G-MPC demonstrations (robot states along the 27 grid episodes). The ILC is
timed as in ilc_node: `ilc_forward` is the one forward pass (NumPy), `ilc` adds GetRef (the
compiled block search ilc_node uses) and the robot-frame input:
what a control step costs. G-MPC is timed per control step (one action),
fast warm-starting along the states in order, faithful cold as Algorithm 1. Warm-up excluded.
"""

import argparse
import json
import os
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')

import numpy as np  # noqa: E402
import torch  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
for pkg in ('fish_core', 'fish_fdm_sim', 'fish_gmpc', 'fish_ilc'):
    sys.path.insert(0, os.path.join(ROOT, 'src', pkg))

from fish_core import assets as core_assets  # noqa: E402
from fish_core import fdm  # noqa: E402
from fish_core.path import bezier_path  # noqa: E402
from fish_core.units import pose_si_to_paper  # noqa: E402
from fish_gmpc.gmpc import GmpcSolver  # noqa: E402
from fish_gmpc.gmpc_fast import BlockGetRef, warm_up  # noqa: E402
from fish_gmpc.solvers import make_solver  # noqa: E402
from fish_ilc import assets, demonstrations  # noqa: E402
from fish_ilc.policy import features, load  # noqa: E402


def stats_us(seconds):
    us = np.asarray(seconds) * 1e6
    return {'median_us': float(np.median(us)), 'p95_us': float(np.percentile(us, 95)), 'n': int(len(us))}


def timed(fn, items, repeat=1):
    out = []
    for x in items:
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn(x)
            out.append(time.perf_counter() - t0)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--json', metavar='FILE')
    ap.add_argument('--faithful-states', type=int, default=10, help='faithful solves to time (~7 s each)')
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    data, _, _ = demonstrations.load(assets.shipped(assets.DEMONSTRATIONS))
    states = data['state']
    _, policy = load(assets.shipped(assets.ILC_DAGGER))
    expert = policy.meta['expert']
    look_mm, wh = 1000 * expert['lookahead_m'], 1e6 * expert['heading_weight_m2']
    path_mm = np.ascontiguousarray(pose_si_to_paper(bezier_path()))
    model = fdm.load(core_assets.shipped(core_assets.FDM))
    warm_up()

    x = features(states, data['reference'])
    policy.action_ms(x[0])
    forward = timed(policy.action_ms, x, repeat=5)
    getref = BlockGetRef(path_mm)   # what ilc_node uses: the same indices as fish_core.path.get_ref
    with_getref = timed(lambda s: policy.act(s, path_mm, look_mm, wh, getref), states, repeat=5)

    fast = make_solver('fast', model, lookahead_mm=look_mm, heading_weight=wh)
    previous = [None]

    def fast_step(s):
        init = GmpcSolver.shift(previous[0]) if previous[0] is not None else None
        previous[0] = fast.solve(s, path_mm, init).actions_ms

    fast_step(states[0])
    fast_t = timed(fast_step, states)
    faithful = make_solver('faithful', model, lookahead_mm=look_mm, heading_weight=wh)
    pick = np.linspace(0, len(states) - 1, args.faithful_states).astype(int)
    faithful.solve(states[0], path_mm)
    faithful_t = timed(lambda s: faithful.solve(s, path_mm), states[pick])

    out = {'ilc': stats_us(with_getref), 'ilc_forward': stats_us(forward), 'gmpc_fast': stats_us(fast_t),
           'gmpc_faithful': stats_us(faithful_t), 'states': int(len(states)),
           'model': 'ilc_dagger.pt', 'lookahead_mm': look_mm}
    for k in ('ilc_forward', 'ilc', 'gmpc_fast', 'gmpc_faithful'):
        print(f'{k:14s} median {out[k]["median_us"]:12.1f} us   p95 {out[k]["p95_us"]:12.1f} us   (n={out[k]["n"]})')
    print(f'ILC (with GetRef) is {out["gmpc_fast"]["median_us"] / out["ilc"]["median_us"]:.0f}x faster than '
          f'G-MPC fast and {out["gmpc_faithful"]["median_us"] / out["ilc"]["median_us"]:.0f}x faster than faithful')
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=2)
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
