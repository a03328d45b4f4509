#!/usr/bin/env python3
"""An FDM learned from recorded bags next to one learned from the directly generated data set.

    python bench/bag_fdm.py [--json FILE] [--quick] [--seeds 0,1,2,3,4] [--steps 300]

For each seed, side by side: (direct) collect_dataset's 300 tuples from the plant, trained with
Table 1; (bag) run_collect.py: excitation_node drives fdm_sim_node (plant) for 300 steps,
recorder_node records, bag_to_dataset cuts the bag, the same trainer. Both use the seed for the
data and the training. Reported: each one's validation MSE (standardised, on its own held-out 20%),
the ratio bag / direct, and each model on the other's held-out tuples. Uses the colcon install.
--quick: seeds 0 and 1 only (each still 300 steps, both methods side by side).
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile

import _bench

from fish_bringup import runner

DOMAIN_ID = 98


def one_seed(seed, steps, tmp, domain_id):
    from fish_core import dataset, fdm
    from fish_core.fdm_train import evaluate, split, train
    from fish_fdm_sim.collect import collect

    direct_data, _ = collect(steps, seed=seed, progress=False)
    direct_model, direct_report = train(direct_data, seed=seed, progress=False)
    out = os.path.join(tmp, f'seed{seed}')
    r = subprocess.run([sys.executable, os.path.join(_bench.ROOT, 'ros2_ws', 'run_collect.py'), '--steps', str(steps),
                        '--seed', str(seed), '--out', out, '--domain-id', str(domain_id), '--quiet'],
                       capture_output=True, text=True, timeout=1800)
    if r.returncode != 0:
        raise RuntimeError(f'run_collect.py failed for seed {seed}:\n{r.stderr[-3000:]}')
    bag_data, _ = dataset.load(os.path.join(out, 'transitions.npz'))
    bag_model = fdm.load(os.path.join(out, 'fdm.pt'))
    report = json.load(open(os.path.join(out, 'transitions.report.json')))
    row = {'seed': seed, 'direct_tuples': int(len(direct_data['state'])), 'bag_commands': report['commands'],
           'bag_tuples': report['tuples'], 'bag_dropped_by_reason': report['dropped_by_reason'],
           'direct_val_mse': direct_report['val_mse'], 'bag_val_mse': bag_model.meta['val_mse'],
           'bag_on_direct_held_out_mse': evaluate(bag_model, **split(direct_data, 0.2, seed)[1])[0],
           'direct_on_bag_held_out_mse': evaluate(direct_model, **split(bag_data, 0.2, seed)[1])[0]}
    row['val_mse_ratio'] = row['bag_val_mse'] / row['direct_val_mse']
    row['cross_ratio_on_direct_held_out'] = row['bag_on_direct_held_out_mse'] / row['direct_val_mse']
    return row


def parser():
    ap = _bench.parser(__doc__, 'seeds 0,1 instead of 0-4 (300 steps each, direct and bag side by side)')
    ap.add_argument('--seeds', default=None, help='comma-separated (default 0,1,2,3,4; --quick 0,1)')
    ap.add_argument('--steps', type=int, default=300)
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('bag_fdm', args, argv)
    seeds = [int(s) for s in (args.seeds or ('0,1' if args.quick else '0,1,2,3,4')).split(',')]
    env = runner.ros_env(domain_id=DOMAIN_ID)
    runner.use_env_here(env)
    import torch
    torch.set_num_threads(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            rows.append(one_seed(seed, args.steps, tmp, DOMAIN_ID))
            r = rows[-1]
            print(f'seed {seed}: val MSE direct {r["direct_val_mse"]:.4f} ({r["direct_tuples"]} tuples), '
                  f'bag {r["bag_val_mse"]:.4f} ({r["bag_tuples"]} of {r["bag_commands"]} steps): '
                  f'ratio {r["val_mse_ratio"]:.2f}; bag FDM on the direct held-out '
                  f'{r["bag_on_direct_held_out_mse"]:.4f} '
                  f'(ratio {r["cross_ratio_on_direct_held_out"]:.2f})', flush=True)
    ratios = [r['val_mse_ratio'] for r in rows]
    out = {'steps': args.steps, 'seeds': rows, 'val_mse_ratio_median': statistics.median(ratios),
           'val_mse_ratio_max': max(ratios),
           'cross_ratio_median': statistics.median(r['cross_ratio_on_direct_held_out'] for r in rows),
           'within_20_percent': [r <= 1.2 for r in ratios]}
    print(f'bag / direct validation MSE: median {out["val_mse_ratio_median"]:.2f}, max {out["val_mse_ratio_max"]:.2f}; '
          f'within 20% on {sum(out["within_20_percent"])} of {len(rows)} seeds')
    session.write(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
