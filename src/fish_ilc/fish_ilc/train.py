"""Train the ILC: behaviour cloning as in the paper (Table 3), then DAgger (beyond the paper).

    train_ilc --out-dir DIR [--cost lookahead|contouring] [--workers 2] [--rounds 6] [--lookahead 0.02]

1. G-MPC demonstrations from the paper's 27 grid starts on the learned-FDM simulation.
2. Behaviour cloning (BC): AdamW, lr 0.1, batch 32, 1000 epochs, MSE on actions scaled to [0, 1]
   of the on-time range.
3. DAgger: roll the current ILC out (the grid starts and as many seeded random starts), label
   every state it visits with G-MPC's action, add them to the data, retrain; `--rounds` times.
   Of the rounds' policies the one kept is the one whose worst RMSE ratio to G-MPC over the 27
   grid starts (G-MPC's own demonstration episodes) is lowest: DAgger's usual "best policy of
   the sequence", judged on training starts only (the off-grid evaluation starts stay unseen).

`--cost` is the demonstrating G-MPC's objective (gmpc_node's `cost`): Algorithm 1's look-ahead or
the contouring cost (docs/method.md). With either the ILC's input is GetRef's point at `--lookahead`.

Writes DIR/demonstrations.npz (BC data), DIR/dagger_demonstrations.npz (everything DAgger
gathered), DIR/ilc_bc.pt and DIR/ilc_dagger.pt, each model with its training report; with
`--cost contouring` the same names with _contouring (fish_ilc.assets.for_cost). `python -m
fish_experiments.ilc --executor ray ...` runs the same with the G-MPC episodes on Ray. Ctrl-C stops
it and its worker processes at once (one line, exit status 130); the files already written stay.
"""

import os
import sys
import time

import numpy as np
import torch
from tqdm import tqdm

from fish_core import assets, dataset, fdm, startup
from fish_core.path import bezier_path
from fish_gmpc.controller import GMPC

from . import assets as ilc_assets
from . import demonstrations as demos
from .controller import IlcController
from .policy import IlcNet, IlcPolicy

DAGGER_START_SEED = 2000   # rollout starts of DAgger round r use seed 2000 + r (evaluation uses others)


def train_bc(feats, actions_ms, on_time_range_ms=(200.0, 900.0), epochs=1000, batch_size=32, lr=0.1,
             weight_decay=0.01, val_fraction=0.1, seed=0, progress=True):
    """Behaviour cloning on (features, action) pairs: (IlcNet, report)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x = torch.as_tensor(feats, dtype=torch.float32)
    net = IlcNet(*on_time_range_ms)
    y = net.to_unit(torch.as_tensor(actions_ms, dtype=torch.float32)).clamp(0.0, 1.0)
    order = rng.permutation(len(x))
    n_val = int(round(len(x) * val_fraction)) if len(x) > 10 else 0
    val, tr = order[:n_val], order[n_val:]
    net.set_normalization(x[tr])
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)

    def loss_on(idx):
        with torch.no_grad():
            return float(torch.mean((net.forward_unit(x[idx]) - y[idx]) ** 2)) if len(idx) else float('nan')

    initial = loss_on(tr)
    bar = tqdm(range(epochs), desc='training ILC', unit='epoch', disable=not progress, mininterval=0.5)
    for _ in bar:
        perm = torch.as_tensor(rng.permutation(tr))
        for start in range(0, len(perm), batch_size):
            b = perm[start:start + batch_size]
            loss = torch.mean((net.forward_unit(x[b]) - y[b]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
        bar.set_postfix(loss=f'{float(loss.detach()):.4f}')
    net.eval()
    report = {'epochs': epochs, 'batch_size': batch_size, 'lr': lr, 'weight_decay': weight_decay,
              'optimizer': 'AdamW', 'seed': seed, 'n_train': int(len(tr)), 'n_val': int(len(val)),
              'initial_train_mse': initial, 'train_mse': loss_on(tr), 'val_mse': loss_on(val)}
    return net, report


def rollout_states(policy, starts, model, path_m, settings):
    """States (SI) an ILC visits from each start on the FDM sim (where it issued a command), with the
    G-MPC expert's GetRef settings."""
    values = {'lookahead': settings.lookahead_m, 'heading_weight': settings.heading_weight_m2}
    runs = demos.evaluate(lambda: IlcController(policy, values), starts, model, path_m, 'fdm',
                          max_steps=settings.max_steps, goal_tolerance=settings.goal_tolerance)
    return [ep.states[:len(ep.steps)] for _, ep in runs], [s for s, _ in runs]


def _schema_number(name):
    """argparse type of a G-MPC parameter: a finite number in its schema's range."""
    return startup.number(lo=GMPC[name].lo, hi=GMPC[name].hi)


def main(argv=None, make_executor=None):
    """The command line; make_executor(workers), when given, is the executor the G-MPC episodes run on
    (fish_experiments.ilc passes --executor's); else --workers local processes."""
    ap = startup.parser(__doc__)
    ap.add_argument('--out-dir', required=True, type=startup.writable_dir)
    ap.add_argument('--fdm', default=assets.shipped(assets.FDM), type=startup.existing_file,
                    help='FDM of the simulation (default: shipped)')
    expert = GMPC.check(demos.EXPERT_GMPC)
    ap.add_argument('--mode', choices=GMPC['mode'].choices, default=expert['mode'],
                    help='G-MPC mode that demonstrates')
    ap.add_argument('--cost', choices=GMPC['cost'].choices, default=expert['cost'],
                    help="the demonstrating G-MPC's objective (default: Algorithm 1's look-ahead)")
    ap.add_argument('--lookahead', type=_schema_number('lookahead'), default=expert['lookahead'],
                    help='G-MPC look-ahead L (m); the default is within one step of this robot, see docs/results.md')
    ap.add_argument('--heading-weight', type=_schema_number('heading_weight'), default=expert['heading_weight'],
                    help='w_h of GetRef (m^2/rad^2)')
    ap.add_argument('--workers', type=startup.number(int, lo=1), default=2,
                    help='worker processes for G-MPC episodes')
    ap.add_argument('--rounds', type=startup.number(int, lo=0), default=6, help='DAgger rounds (0: BC only)')
    ap.add_argument('--epochs', type=startup.number(int, lo=1), default=1000)
    ap.add_argument('--seed', type=startup.number(int, lo=0), default=0)
    args = ap.parse_args(argv)
    try:
        try:
            model = fdm.load(args.fdm)
        except fdm.ModelError as e:
            ap.error(f'--fdm {e}')
        if make_executor is None:
            return run(args, model)
        with make_executor(args.workers) as executor:
            return run(args, model, executor)
    except startup.Fatal as e:
        return startup.fatal(f'{ap.prog}: {e}')
    except KeyboardInterrupt:       # Ctrl-C: the worker pool is stopped (demonstrations.parallel_map), then leave
        print(f'{ap.prog}: interrupted (SIGINT); the files written so far in {args.out_dir} stay', file=sys.stderr,
              flush=True)
        return startup.INTERRUPTED



def _write(path, save):
    """save(path); an OSError (or torch's RuntimeError for a file it cannot open) is startup.Fatal naming it."""
    try:
        save(path)
    except (OSError, RuntimeError) as e:
        raise startup.Fatal(startup.write_error('--out-dir', path, e)) from None


def run(args, model, executor=None):
    """Demonstrations, BC, DAgger rounds, writing each file into --out-dir as it is done."""
    _write(args.out_dir, lambda p: os.makedirs(p, exist_ok=True))
    settings = demos.ExpertSettings(fdm_file=os.path.abspath(args.fdm), gmpc={
        **demos.EXPERT_GMPC, 'mode': args.mode, 'cost': args.cost, 'lookahead': args.lookahead,
        'heading_weight': args.heading_weight})

    def out(name):
        return os.path.join(args.out_dir, ilc_assets.for_cost(name, args.cost))
    path_m = bezier_path()
    t0 = time.monotonic()
    starts = demos.grid_starts()
    data, summaries = demos.collect_demonstrations(starts, settings, args.workers, executor)
    reached = sum(s['reached_end'] for s in summaries)
    print(f'{len(data["state"])} demonstrations from {len(starts)} G-MPC episodes ({reached} reached the end), '
          f'median RMSE {np.median([s["rmse_mm"] for s in summaries]):.2f} mm')
    demo_meta = {'seed': args.seed, 'starts': 'paper grid (27)'}
    _write(out(ilc_assets.DEMONSTRATIONS), lambda p: demos.save(p, data, starts, settings, demo_meta))
    meta = {'expert': {'mode': settings.mode, 'cost': args.cost, 'lookahead_m': settings.lookahead_m,
                       'heading_weight_m2': settings.heading_weight_m2},
            'fdm_sha256': dataset.file_sha256(args.fdm)}

    net, report = train_bc(data['features'], data['action'], epochs=args.epochs, seed=args.seed)
    bc_meta = {**meta, 'training': report, 'method': 'BC', 'demonstrations': int(len(data['state']))}
    _write(out(ilc_assets.ILC_BC), lambda p: net.save(p, bc_meta))
    print(f'BC: imitation MSE train {report["train_mse"]:.4f} (from {report["initial_train_mse"]:.4f}), '
          f'val {report["val_mse"]:.4f}')
    gmpc_rmse = np.array([s['rmse_mm'] for s in summaries])
    all_starts = list(starts)
    rounds = []
    candidates = []   # (worst grid ratio, mean grid RMSE, round, net, report)

    def judge(r, net_r, report_r, grid_summaries):
        rmse = np.array([s['rmse_mm'] for s in grid_summaries])
        reached = all(s['reached_end'] for s in grid_summaries)
        worst = float(np.max(rmse / gmpc_rmse)) if reached else float('inf')
        candidates.append((worst, float(rmse.mean()), r, net_r, report_r))
        return worst, float(rmse.mean())

    for r in range(1, args.rounds + 1):
        roll_starts = starts + demos.random_starts(len(starts), DAGGER_START_SEED + r)
        visited, roll = rollout_states(IlcPolicy(net), roll_starts, model, path_m, settings)
        if r > 1:   # these rollouts are also the previous round's policy judged on the grid
            rounds[-1]['grid_worst_ratio'], rounds[-1]['grid_mean_rmse_mm'] = judge(r - 1, net, report,
                                                                                    roll[:len(starts)])
        rows = demos.label_rollouts(visited, settings, args.workers, executor)
        new = demos.to_arrays(rows, round_index=r)
        data = demos.concat(data, new, episode_offset=len(all_starts))
        all_starts += roll_starts
        net, report = train_bc(data['features'], data['action'], epochs=args.epochs, seed=args.seed + r)
        rounds.append({'round': r, 'added': int(len(new['state'])), 'total': int(len(data['state'])),
                       'rollout_reached': int(sum(s['reached_end'] for s in roll)),
                       'rollout_median_rmse_mm': float(np.median([s['rmse_mm'] for s in roll])),
                       'train_mse': report['train_mse'], 'val_mse': report['val_mse']})
        print(f'DAgger round {r}: {len(new["state"])} labelled states added ({len(data["state"])} in all); the '
              f'rollouts before it reached the end {rounds[-1]["rollout_reached"]}/{len(roll)} times; '
              f'imitation MSE {report["train_mse"]:.4f}')
    if args.rounds:
        _, last = rollout_states(IlcPolicy(net), starts, model, path_m, settings)
        rounds[-1]['grid_worst_ratio'], rounds[-1]['grid_mean_rmse_mm'] = judge(args.rounds, net, report, last)
        worst, mean, chosen, net, report = min(candidates, key=lambda c: (c[0], c[1]))
        print(f'DAgger keeps round {chosen}: worst RMSE ratio to G-MPC on the grid {worst:.2f}, mean {mean:.2f} mm '
              f'(rounds: ' + ', '.join(f'{x["round"]}: {x["grid_worst_ratio"]:.2f}' for x in rounds) + ')')
        dagger_meta = {**demo_meta, 'rounds': args.rounds, 'dagger_start_seed': DAGGER_START_SEED}
        _write(out(ilc_assets.DAGGER_DEMONSTRATIONS),
               lambda p: demos.save(p, data, all_starts, settings, dagger_meta))
        model_meta = {**meta, 'training': report, 'method': 'DAgger', 'rounds': rounds, 'chosen_round': chosen,
                      'demonstrations': rounds[chosen - 1]['total']}
        _write(out(ilc_assets.ILC_DAGGER), lambda p: net.save(p, model_meta))
    print(f'wrote {args.out_dir} in {time.monotonic() - t0:.0f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
