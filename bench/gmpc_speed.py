#!/usr/bin/env python3
"""G-MPC speed: fast against faithful (Algorithm 1) in one run, on one core, same FDM, same states.

    python bench/gmpc_speed.py [--json FILE] [--quick]

1. Closed-loop episodes with the faithful solver from the paper's three starts, on the FDM
   simulation and on the reference plant: the states it planned from are the benchmark's states,
   with the faithful solver's time, iterations and final cost at each.
2. The fast solver along the same recorded states, in order (so its warm start is the one it
   would have in the loop): time, iterations and final cost at each state.
3. Closed-loop episodes with the fast solver from the same starts, for its own RMSE.

Single thread (torch.set_num_threads(1); the Numba kernels are serial). Time per control step is
wall time of solve(); the first solve of each mode is a warm-up and not counted; Numba's compile
(or cache load) time is reported separately as compile_s.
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
for pkg in ('fish_core', 'fish_fdm_sim', 'fish_gmpc'):
    sys.path.insert(0, os.path.join(ROOT, 'src', pkg))

from fish_core import assets, fdm  # noqa: E402
from fish_core.closed_loop import run_episode  # noqa: E402
from fish_core.path import bezier_path  # noqa: E402
from fish_core.units import ms_to_s, pose_si_to_paper, state_paper_to_si, state_si_to_paper  # noqa: E402
from fish_fdm_sim.simulator import FdmRobot, PlantRobot  # noqa: E402
from fish_gmpc.gmpc import GmpcSolver  # noqa: E402
from fish_gmpc.gmpc_fast import warm_up  # noqa: E402
from fish_gmpc.solvers import make_solver  # noqa: E402

STARTS = {'above': (0.10, 0.45, 0.0), 'on': (0.10, 0.40, 0.0), 'below': (0.10, 0.35, 0.0)}


class Recorder:
    """A G-MPC controller for run_episode that times every solve."""

    def __init__(self, solver, path_mm, warm):
        self.solver, self.path_mm, self.warm = solver, path_mm, warm
        self.previous = None
        self.records = []

    def __call__(self, state_si):
        s = state_si_to_paper(state_si)
        init = GmpcSolver.shift(self.previous) if self.warm and self.previous is not None else None
        t0 = time.perf_counter()
        r = self.solver.solve(s, self.path_mm, init)
        dt = time.perf_counter() - t0
        self.previous = r.actions_ms
        self.records.append({'state': s, 'ms': dt * 1e3, 'iterations': r.iterations, 'cost': r.cost})
        b, d = ms_to_s(r.actions_ms[0])
        return float(b), float(d), {}


def robot(model_name, fdm_model, seed):
    return FdmRobot(fdm_model) if model_name == 'fdm' else PlantRobot(seed=seed)


def stats(records):
    ms = np.array([r['ms'] for r in records])
    return {'median_ms': float(np.median(ms)), 'p95_ms': float(np.percentile(ms, 95)),
            'iterations_median': float(np.median([r['iterations'] for r in records])),
            'cost_median': float(np.median([r['cost'] for r in records])), 'solves': int(len(ms))}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--json', metavar='FILE', help='write the results as JSON')
    ap.add_argument('--quick', action='store_true', help='FDM sim only, faithful N = 100 (a smoke run, not the '
                    'benchmark)')
    ap.add_argument('--seed', type=int, default=0, help='plant noise seed')
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    model = fdm.load(assets.shipped(assets.FDM))
    path_m = bezier_path()
    path_mm = np.ascontiguousarray(pose_si_to_paper(path_m))
    overrides = {'iterations': 100} if args.quick else {}
    faithful = make_solver('faithful', model, **overrides)
    fast = make_solver('fast', model)
    compile_s, compiled = warm_up()
    print(f'numba kernels {"compiled" if compiled else "loaded from cache"} in {compile_s:.2f} s')
    models = ('fdm',) if args.quick else ('fdm', 'plant')

    # warm-up solves, not counted
    s0 = state_si_to_paper(np.array([0.1, 0.45, 0, 0, 0, 0]))
    faithful.solve(s0, path_mm)
    fast.solve(s0, path_mm)

    faithful_records, fast_records, ratios = [], [], []
    rmse = {'faithful': {}, 'fast': {}}
    for model_name in models:
        for start_name, start in STARTS.items():
            key = start_name if model_name == 'fdm' else f'{start_name}_plant'
            rec = Recorder(faithful, path_mm, warm=False)
            ep = run_episode(rec, robot(model_name, model, args.seed), path_m, start)
            rmse['faithful'][key] = ep.summary(path_m)['rmse_mm']
            faithful_records += rec.records
            # fast along the faithful episode's states, warm-starting from its own previous solution
            along = Recorder(fast, path_mm, warm=True)
            for r in rec.records:
                along(state_paper_to_si(r['state']))
            fast_records += along.records
            ratios += [f['cost'] / r['cost'] for f, r in zip(along.records, rec.records)]
            ep_fast = run_episode(Recorder(fast, path_mm, warm=True), robot(model_name, model, args.seed),
                                  path_m, start)
            rmse['fast'][key] = ep_fast.summary(path_m)['rmse_mm']
            print(f'{model_name:5s} {start_name:5s}: faithful RMSE {rmse["faithful"][key]:6.2f} mm '
                  f'({len(rec.records)} steps), fast RMSE {rmse["fast"][key]:6.2f} mm', flush=True)

    out = {'faithful': stats(faithful_records), 'fast': stats(fast_records)}
    out['faithful'].update(rmse_mm=rmse['faithful'], compile_s=0.0)
    out['fast'].update(rmse_mm=rmse['fast'], compile_s=compile_s, compiled=compiled)
    out['speedup'] = out['faithful']['median_ms'] / out['fast']['median_ms']
    out['cost_ratio'] = float(np.median(ratios))
    out['cost_ratio_p95'] = float(np.percentile(ratios, 95))
    out['states'] = len(ratios)
    out['quick'] = bool(args.quick)
    print()
    print(f'{"mode":9s} {"median ms":>10s} {"p95 ms":>9s} {"iterations":>11s} {"cost":>10s}')
    for mode in ('faithful', 'fast'):
        o = out[mode]
        print(f'{mode:9s} {o["median_ms"]:10.2f} {o["p95_ms"]:9.2f} {o["iterations_median"]:11.0f} '
              f'{o["cost_median"]:10.1f}')
    print(f'speedup (faithful/fast median time) {out["speedup"]:.0f}x; cost ratio fast/faithful: median '
          f'{out["cost_ratio"]:.4f}, p95 {out["cost_ratio_p95"]:.4f} over {out["states"]} states')
    print('closed-loop RMSE (mm):', ', '.join(f'{k}: faithful {rmse["faithful"][k]:.2f} / fast '
                                              f'{rmse["fast"][k]:.2f}' for k in rmse['faithful']))
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(out, f, indent=2)
        print(f'wrote {args.json}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
