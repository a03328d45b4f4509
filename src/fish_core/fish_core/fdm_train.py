"""Train the FDM on a transition data set (Table 1: AdamW, lr 1e-3, batch 8, 100 epochs, MSE).

    train_fdm --data transitions.npz --out fdm.pt [--epochs 100] [--seed 0]

A seeded share of the tuples is held out; the validation MSE (on standardised outputs) and the
per-component RMSE in the paper's units are printed and saved in the model file.
"""

import os
import sys

import numpy as np
import torch
from tqdm import tqdm

from . import dataset, startup
from .fdm import FDM, UNITS, normalize_action

COMPONENTS = ('x', 'y', 'theta', 'v_x', 'v_y', 'omega')


def split_indices(n, val_fraction, seed):
    """Seeded shuffle split; at least one tuple on each side when n >= 2."""
    order = np.random.default_rng(seed).permutation(n)
    n_val = min(n - 1, max(1, int(round(n * val_fraction)))) if n >= 2 and val_fraction > 0 else 0
    return order[n_val:], order[:n_val]


# the standardisation of inputs and outputs (FDM.set_normalization) is fitted to the training tuples: a
# spread needs two; and with val_fraction > 0 at least one tuple is held out to validate on
MIN_TRAIN_TUPLES = 2


def split_problem(n, val_fraction):
    """Why `n` tuples are too few to train on with `val_fraction` held out (None if they are enough)."""
    def enough(count):
        train_idx, val_idx = split_indices(count, val_fraction, 0)
        return len(train_idx) >= MIN_TRAIN_TUPLES and (len(val_idx) >= 1 or val_fraction == 0)
    if enough(n):
        return None
    minimum = next(m for m in range(n + 1, 1_000_000) if enough(m))
    held = 'at least 1 held out for validation' if val_fraction > 0 else 'none held out'
    return (f'{n} tuple(s) are too few: training needs at least {minimum} at val_fraction {val_fraction:g} '
            f'({MIN_TRAIN_TUPLES} to fit the standardisation to, {held})')


def split(data, val_fraction=0.2, seed=0):
    """(training, held-out) tuples of a loaded data set: dicts of float32 tensors state, action,
    next_state, split as train() splits them (so a model's held-out tuples can be found again)."""
    tensors = {k: torch.as_tensor(data[k], dtype=torch.float32) for k in ('state', 'action', 'next_state')}
    train_idx, val_idx = split_indices(len(tensors['state']), val_fraction, seed)
    return {k: v[train_idx] for k, v in tensors.items()}, {k: v[val_idx] for k, v in tensors.items()}


def evaluate(model, state, action, next_state):
    """(standardised MSE, per-component RMSE in paper units) of the model on the given tuples."""
    with torch.no_grad():
        z = model.forward_normalized(state, normalize_action(action))
        target = (next_state - model.next_mean) / model.next_std
        mse = float(torch.mean((z - target) ** 2))
        pred = z * model.next_std + model.next_mean
        rmse = torch.sqrt(torch.mean((pred - next_state) ** 2, dim=0))
    return mse, dict(zip(COMPONENTS, (float(v) for v in rmse)))


def train(data, epochs=100, batch_size=8, lr=1e-3, weight_decay=0.01, val_fraction=0.2, seed=0,
          progress=True):
    """Train on a loaded data set dict; returns (model, report dict). ValueError for too few tuples
    (split_problem)."""
    problem = split_problem(len(data['state']), val_fraction)
    if problem:
        raise ValueError(problem)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    tr, va = split(data, val_fraction, seed)
    n_train, n_val = len(tr['state']), len(va['state'])
    model = FDM()
    model.set_normalization(tr['state'], tr['next_state'])
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    target = (tr['next_state'] - model.next_mean) / model.next_std
    a_norm = normalize_action(tr['action'])
    history = []
    bar = tqdm(range(epochs), desc='training FDM', unit='epoch', disable=not progress)
    for _ in bar:
        model.train()
        order = torch.as_tensor(rng.permutation(n_train))
        total = 0.0
        for start in range(0, len(order), batch_size):
            b = order[start:start + batch_size]
            loss = torch.mean((model.forward_normalized(tr['state'][b], a_norm[b]) - target[b]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(b)
        model.eval()
        train_mse = total / len(order)
        val_mse = evaluate(model, va['state'], va['action'], va['next_state'])[0] if n_val else float('nan')
        history.append({'train_mse': train_mse, 'val_mse': val_mse})
        bar.set_postfix(train=f'{train_mse:.4f}', val=f'{val_mse:.4f}')
    report = {'epochs': epochs, 'batch_size': batch_size, 'lr': lr, 'weight_decay': weight_decay,
              'optimizer': 'AdamW', 'seed': seed, 'n_train': n_train, 'n_val': n_val,
              'val_fraction': val_fraction,
              'train_mse': history[-1]['train_mse'] if history else float('nan'),
              'initial_train_mse': history[0]['train_mse'] if history else float('nan'),
              'units': UNITS}
    if n_val:
        report['val_mse'], report['val_rmse'] = evaluate(model, va['state'], va['action'], va['next_state'])
        report['val_baseline_mse'] = float(torch.mean(((va['next_state'] - model.next_mean) / model.next_std) ** 2))
    for p in model.parameters():
        p.requires_grad_(False)
    return model, report


def main(argv=None):
    ap = startup.parser(__doc__)
    ap.add_argument('--data', required=True, nargs='+', type=startup.existing_file,
                    help='one or more data set files (.npz)')
    ap.add_argument('--out', required=True, type=startup.writable_file, help='model file to write (.pt)')
    ap.add_argument('--epochs', type=startup.number(int, lo=1), default=100)
    ap.add_argument('--batch-size', type=startup.number(int, lo=1), default=8)
    ap.add_argument('--lr', type=startup.number(above=0.0), default=1e-3)
    ap.add_argument('--weight-decay', type=startup.number(lo=0.0), default=0.01)
    ap.add_argument('--val-fraction', type=startup.number(lo=0.0, below=1.0), default=0.2)
    ap.add_argument('--seed', type=startup.number(int, lo=0), default=0)
    args = ap.parse_args(argv)
    try:
        loaded = [dataset.load(f) for f in args.data]
    except dataset.DatasetError as e:
        ap.error(f'--data {e}')
    data = {k: np.concatenate([d[k] for d, _ in loaded]) for k in dataset.ARRAYS}
    problem = split_problem(len(data['state']), args.val_fraction)
    if problem:
        ap.error(f'--data {" ".join(args.data)}: {problem}')
    model, report = train(data, args.epochs, args.batch_size, args.lr, args.weight_decay,
                          args.val_fraction, args.seed)
    report['datasets'] = [{'file': os.path.basename(f), 'sha256': dataset.file_sha256(f), 'count': m['count']}
                          for f, (_, m) in zip(args.data, loaded)]
    try:
        model.save(args.out, report)
    except (OSError, RuntimeError) as e:     # torch.save: RuntimeError 'open file failed' for a path it cannot open
        return startup.fatal(f'{ap.prog}: {startup.write_error("--out", args.out, e)}')
    if 'val_mse' in report:
        rmse = ', '.join(f'{k} {v:.3g} {u}' for (k, v), u in zip(report['val_rmse'].items(), UNITS['state']))
        print(f'validation MSE {report["val_mse"]:.4f} (standardised; predicting the mean gives '
              f'{report["val_baseline_mse"]:.4f}) on {report["n_val"]} held-out tuples')
        print(f'validation RMSE: {rmse}')
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
