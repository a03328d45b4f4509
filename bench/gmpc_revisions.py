#!/usr/bin/env python3
"""Fast-mode G-MPC of this tree against another revision's, in one run: time per solve and the same actions.

    python bench/gmpc_revisions.py [--against REV] [--rounds R] [--json FILE] [--quick]

For a change of the solver's structure that must not change its numbers or its speed (issue 23: the
solver takes a model and a cost object; target: median solve within 5 % of before). REV (default
HEAD; any revision `git rev-parse` takes) is exported with `git archive` into a temporary folder;
each round runs one worker process per tree, alternating (old, new, old, new, ...) so that both see
the same machine. A worker runs GmpcController (fast mode, Table 2 parameters, the shipped FDM)
in closed loop on the FDM simulation from the paper's three starts, once per cost (lookahead,
contouring), and times every step() after a warm-up step; the figures are the medians over rounds
of each worker's median, their ratio (new / old) and whether the two trees chose the same actions
(bit for bit: the same arithmetic in the same order).

--quick: 2 rounds of 15 steps per start (~2 min with the old tree's first compile); the full run:
5 rounds of 40 steps.
"""

import json
import os
import subprocess
import sys
import tempfile

import _bench
import numpy as np

ROOT = _bench.ROOT
WORKER = r'''
import json, os, sys, time
os.environ.setdefault('OMP_NUM_THREADS', '1')
import numpy as np, torch
torch.set_num_threads(1)
from fish_core import assets, fdm
from fish_core.closed_loop import run_episode
from fish_core.path import bezier_path
from fish_fdm_sim.simulator import FdmRobot
from fish_gmpc.controller import GmpcController
from fish_gmpc.gmpc_fast import warm_up


class Timed:
    def __init__(self, controller):
        self.controller, self.times, self.actions = controller, [], []

    def reset(self):
        self.controller.reset()

    def step(self, state, path):
        t0 = time.perf_counter()
        step = self.controller.step(state, path)
        self.times.append(time.perf_counter() - t0)
        self.actions.append(list(step.action))
        return step


steps = int(sys.argv[1])
warm_up()
model = fdm.load(assets.shipped(assets.FDM))
path = bezier_path()
out = {}
for cost in ('lookahead', 'contouring'):
    timed = Timed(GmpcController(model, {'cost': cost}))
    timed.controller.step(np.array([0.1, 0.45, 0, 0, 0, 0]), path)      # warm-up: not timed
    for start in ((0.10, 0.45, 0.0), (0.10, 0.40, 0.0), (0.10, 0.35, 0.0)):
        run_episode(timed, FdmRobot(model), path, start, max_steps=steps)
    out[cost] = {'times': timed.times, 'actions': timed.actions}
print(json.dumps(out))
'''


def export(rev, folder):
    """The tree of `rev` (its src/) into folder; the commit it names."""
    commit = subprocess.run(['git', 'rev-parse', rev], cwd=ROOT, check=True, capture_output=True,
                            text=True).stdout.strip()
    archive = subprocess.run(['git', 'archive', commit, 'src'], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', folder], input=archive, check=True)
    return commit


def run_worker(tree, steps):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sorted(
        os.path.join(tree, 'src', d) for d in os.listdir(os.path.join(tree, 'src')))))
    r = subprocess.run([sys.executable, '-c', WORKER, str(steps)], env=env, capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f'worker on {tree} failed:\n{r.stderr[-3000:]}')
    return json.loads(r.stdout.strip().splitlines()[-1])


def parser():
    ap = _bench.parser(__doc__, '2 rounds of 15 steps per start (~2 min)')
    ap.add_argument('--against', default='HEAD', metavar='REV', help='the revision to compare with (default HEAD: '
                                                                      'the working tree against its last commit)')
    ap.add_argument('--rounds', type=int, default=None, help='rounds of (old, new) workers (default 5; --quick 2)')
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('gmpc_revisions', args, argv)
    rounds = args.rounds or (2 if args.quick else 5)
    steps = 15 if args.quick else 40
    with tempfile.TemporaryDirectory(prefix='gmpc_rev_') as old_tree:
        commit = export(args.against, old_tree)
        print(f'old: {args.against} = {commit[:12]} (exported to {old_tree}); new: the working tree {ROOT}')
        medians = {'old': {}, 'new': {}}
        same = {}
        for r in range(rounds):
            runs = {'old': run_worker(old_tree, steps), 'new': run_worker(ROOT, steps)}
            for cost in runs['new']:
                for tree in runs:
                    medians[tree].setdefault(cost, []).append(1e3 * float(np.median(runs[tree][cost]['times'])))
                same[cost] = same.get(cost, True) and runs['old'][cost]['actions'] == runs['new'][cost]['actions']
            print(f'round {r + 1}/{rounds}: ' + ', '.join(
                f'{cost} old {medians["old"][cost][-1]:.2f} ms new {medians["new"][cost][-1]:.2f} ms'
                for cost in medians['new']))
    figures = {'against': args.against, 'commit': commit, 'rounds': rounds, 'steps_per_start': steps}
    for cost in medians['new']:
        old, new = float(np.median(medians['old'][cost])), float(np.median(medians['new'][cost]))
        figures[cost] = {'old_median_ms': old, 'new_median_ms': new, 'ratio_new_old': new / old,
                         'same_actions': same[cost]}
        print(f'{cost:10s} median solve: old {old:.3f} ms, new {new:.3f} ms, new/old {new / old:.3f}; '
              f'same actions: {same[cost]}')
    session.write(args.json, figures)
    return 0


if __name__ == '__main__':
    sys.exit(main())
