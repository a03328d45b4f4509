#!/usr/bin/env python3
"""Time per action of the ILC next to G-MPC fast and faithful, in one run, on one core.

    python bench/ilc_speed.py [--json FILE] [--quick] [--faithful-states 10]

States: the shipped G-MPC demonstrations (robot states along the 27 grid episodes). Every
controller is the object its node runs (fish_ilc.controller.IlcController,
fish_gmpc.controller.GmpcController), timed per control step, step(state, path): `ilc` is what
ilc_node's step costs (compiled GetRef, robot-frame input, forward pass); `ilc_forward` the forward
pass alone (NumPy). G-MPC has the GetRef settings the ILC was trained with; fast warm-starts along
the states in order, faithful runs cold as Algorithm 1 on --faithful-states states spread over them.
Warm-up excluded. --quick: 3 faithful states instead of 10 (the ILC and fast still on every state).
"""

import os
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')

import _bench  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from fish_core import assets as core_assets  # noqa: E402
from fish_core import fdm  # noqa: E402
from fish_core.path import bezier_path  # noqa: E402
from fish_core.units import state_paper_to_si  # noqa: E402
from fish_gmpc.controller import GmpcController  # noqa: E402
from fish_gmpc.gmpc_fast import warm_up  # noqa: E402
from fish_ilc import assets, demonstrations  # noqa: E402
from fish_ilc.controller import IlcController  # noqa: E402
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


def parser():
    ap = _bench.parser(__doc__, '3 faithful states instead of --faithful-states (ILC and fast on every state)')
    ap.add_argument('--faithful-states', type=int, default=10, help='faithful solves to time (~7 s each)')
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('ilc_speed', args, argv)
    torch.set_num_threads(1)
    data, _, _ = demonstrations.load(assets.shipped(assets.DEMONSTRATIONS))
    states = [state_paper_to_si(s) for s in data['state']]
    _, policy = load(assets.shipped(assets.ILC_DAGGER))
    path_m = bezier_path()
    model = fdm.load(core_assets.shipped(core_assets.FDM))
    warm_up()

    ilc = IlcController(policy)
    x = features(data['state'], data['reference'])
    policy.action_ms(x[0])
    forward = timed(policy.action_ms, x, repeat=5)
    ilc.step(states[0], path_m)
    with_getref = timed(lambda s: ilc.step(s, path_m), states, repeat=5)

    getref = {'lookahead': ilc.lookahead, 'heading_weight': ilc.heading_weight}
    fast = GmpcController(model, getref)
    fast.step(states[0], path_m)
    fast.reset()
    fast_t = timed(lambda s: fast.step(s, path_m), states)
    faithful = GmpcController(model, {**getref, 'mode': 'faithful'})
    pick = np.linspace(0, len(states) - 1, 3 if args.quick else args.faithful_states).astype(int)
    faithful.step(states[0], path_m)
    faithful_t = timed(lambda s: faithful.step(s, path_m), [states[i] for i in pick])

    out = {'ilc': stats_us(with_getref), 'ilc_forward': stats_us(forward), 'gmpc_fast': stats_us(fast_t),
           'gmpc_faithful': stats_us(faithful_t), 'states': int(len(states)),
           'model': 'ilc_dagger.pt', 'lookahead_mm': ilc.lookahead_mm}
    for k in ('ilc_forward', 'ilc', 'gmpc_fast', 'gmpc_faithful'):
        print(f'{k:14s} median {out[k]["median_us"]:12.1f} us   p95 {out[k]["p95_us"]:12.1f} us   (n={out[k]["n"]})')
    print(f'ILC (with GetRef) is {out["gmpc_fast"]["median_us"] / out["ilc"]["median_us"]:.0f}x faster than '
          f'G-MPC fast and {out["gmpc_faithful"]["median_us"] / out["ilc"]["median_us"]:.0f}x faster than faithful')
    session.write(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
