#!/usr/bin/env python3
"""G-MPC speed: fast against faithful (Algorithm 1) in one run, on one core, same FDM, same states.

    python bench/gmpc_speed.py [--json FILE] [--quick]

Both modes are fish_gmpc.controller.GmpcController, the object gmpc_node runs, with Table 2's
parameters; only `mode` differs.

Full run (~25 min, faithful dominates):
1. Closed-loop episodes with the faithful controller from the paper's three starts, on the FDM
   simulation and on the reference plant: the states it planned from are the benchmark's states,
   with the faithful solver's time, iterations and final cost at each.
2. The fast controller along the same recorded states, in order (so its warm start is the one it
   would have in the loop): time, iterations and final cost at each state.
3. Closed-loop episodes with the fast controller from the same starts, for its own RMSE.

--quick (~2-3 min): the same comparison on fewer states, still faithful N = 1000: fast closed-loop
episodes from the three starts on the FDM simulation (their RMSE, and their states, fast solving
each with the warm start it has in the loop), and the faithful controller cold on QUICK_STATES of
those states, spread over the three episodes. Time and cost side by side on exactly those states.

Both runs then compare the fast mode's two objectives (`cost`: lookahead, Algorithm 1's, against
contouring, fish_gmpc.contouring), fast mode only: closed-loop episodes of each from the three starts on
the FDM simulation (time per step in its own loop), and the contouring controller along the look-ahead
episodes' states (the same states, in order, warm-starting as in a loop); `contouring` in the JSON, the
ratio of the median times is the figure (target <= 2).

Single thread (torch.set_num_threads(1); the Numba kernels are serial). Time per control step is
wall time of step(); the first step of each mode is a warm-up and not counted; Numba's compile
(or cache load) time is reported separately as compile_s.
"""

import os
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')

import _bench  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from fish_core import assets, fdm  # noqa: E402
from fish_core.closed_loop import run_episode  # noqa: E402
from fish_core.path import bezier_path  # noqa: E402
from fish_fdm_sim.simulator import FdmRobot, PlantRobot  # noqa: E402
from fish_gmpc.controller import GmpcController  # noqa: E402
from fish_gmpc.gmpc_fast import warm_up  # noqa: E402

STARTS = {'above': (0.10, 0.45, 0.0), 'on': (0.10, 0.40, 0.0), 'below': (0.10, 0.35, 0.0)}
QUICK_STATES = 15


class Timed:
    """A controller that times every step and keeps the state it planned from (for run_episode too)."""

    def __init__(self, controller):
        self.controller = controller
        self.records = []

    def reset(self):
        self.controller.reset()

    def step(self, state, path):
        t0 = time.perf_counter()
        step = self.controller.step(state, path)
        ms = (time.perf_counter() - t0) * 1e3
        self.records.append({'state': state, 'ms': ms, 'iterations': step.diagnostics['iterations'],
                             'cost': step.diagnostics['cost']})
        return step


def robot(model_name, fdm_model, seed):
    return FdmRobot(fdm_model) if model_name == 'fdm' else PlantRobot(seed=seed)


def stats(records):
    ms = np.array([r['ms'] for r in records])
    return {'median_ms': float(np.median(ms)), 'p95_ms': float(np.percentile(ms, 95)),
            'iterations_median': float(np.median([r['iterations'] for r in records])),
            'cost_median': float(np.median([r['cost'] for r in records])), 'solves': int(len(ms))}


def full(model, path_m, seed):
    """(faithful records, fast records along the same states, RMSE by mode and start)."""
    faithful_records, fast_records = [], []
    rmse = {'faithful': {}, 'fast': {}}
    for model_name in ('fdm', 'plant'):
        for start_name, start in STARTS.items():
            key = start_name if model_name == 'fdm' else f'{start_name}_plant'
            faithful = Timed(GmpcController(model, {'mode': 'faithful'}))
            rmse['faithful'][key] = run_episode(faithful, robot(model_name, model, seed), path_m,
                                                start).summary(path_m)['rmse_mm']
            faithful_records += faithful.records
            # fast along the faithful episode's states, warm-starting from its own previous solution
            along = Timed(GmpcController(model))
            for r in faithful.records:
                along.step(r['state'], path_m)
            fast_records += along.records
            rmse['fast'][key] = run_episode(GmpcController(model), robot(model_name, model, seed), path_m,
                                            start).summary(path_m)['rmse_mm']
            print(f'{model_name:5s} {start_name:5s}: faithful RMSE {rmse["faithful"][key]:6.2f} mm '
                  f'({len(faithful.records)} steps), fast RMSE {rmse["fast"][key]:6.2f} mm', flush=True)
    return faithful_records, fast_records, rmse


def quick(model, path_m):
    """(faithful records on QUICK_STATES states, fast records on the same states, RMSE by mode and start)."""
    episodes = []
    rmse = {'faithful': {}, 'fast': {}}
    for start_name, start in STARTS.items():
        fast = Timed(GmpcController(model))
        rmse['fast'][start_name] = run_episode(fast, FdmRobot(model), path_m, start).summary(path_m)['rmse_mm']
        episodes.append(fast.records)
    # QUICK_STATES states spread evenly over the three episodes, in order within each
    counts = np.diff(np.linspace(0, QUICK_STATES, len(episodes) + 1).round().astype(int))
    fast_records = [rec[i] for rec, n in zip(episodes, counts)
                    for i in np.linspace(0, len(rec) - 1, n).round().astype(int)]
    faithful = Timed(GmpcController(model, {'mode': 'faithful'}))
    for k, r in enumerate(fast_records):
        faithful.step(r['state'], path_m)
        print(f'faithful state {k + 1}/{len(fast_records)}: {faithful.records[-1]["ms"]:.0f} ms', flush=True)
    for name, rec in zip(STARTS, episodes):
        print(f'fdm   {name:5s}: fast RMSE {rmse["fast"][name]:6.2f} mm ({len(rec)} steps)', flush=True)
    return faithful.records, fast_records, rmse


def objectives(model, path_m):
    """The fast mode's two objectives side by side (module docstring): their records and the time ratios."""
    runs = {'lookahead': [], 'contouring': [], 'contouring_on_lookahead_states': []}
    rmse = {'lookahead': {}, 'contouring': {}}
    for start_name, start in STARTS.items():
        for cost in ('lookahead', 'contouring'):
            timed = Timed(GmpcController(model, {'cost': cost}))
            rmse[cost][start_name] = run_episode(timed, FdmRobot(model), path_m, start).summary(path_m)['rmse_mm']
            runs[cost] += timed.records
            if cost == 'lookahead':
                states = [r['state'] for r in timed.records]
        along = Timed(GmpcController(model, {'cost': 'contouring'}))
        for state in states:
            along.step(state, path_m)
        runs['contouring_on_lookahead_states'] += along.records
    out = {name: stats(records) for name, records in runs.items()}
    out['rmse_mm'] = rmse
    out['ratio_median'] = out['contouring']['median_ms'] / out['lookahead']['median_ms']
    out['ratio_median_same_states'] = out['contouring_on_lookahead_states']['median_ms'] / out['lookahead']['median_ms']
    print('\nfast mode, objective by objective (FDM sim, the three starts):')
    print(f'{"objective":31s} {"median ms":>10s} {"p95 ms":>9s} {"iterations":>11s} {"solves":>7s}')
    for name in runs:
        o = out[name]
        print(f'{name:31s} {o["median_ms"]:10.2f} {o["p95_ms"]:9.2f} {o["iterations_median"]:11.0f} {o["solves"]:7d}')
    print(f'contouring / lookahead median time: {out["ratio_median"]:.2f} in their own loops, '
          f'{out["ratio_median_same_states"]:.2f} on the look-ahead states (target <= 2)')
    return out


def parser():
    return _bench.parser(__doc__, f'faithful N = 1000 on {QUICK_STATES} states of the fast episodes (FDM sim), '
                         'side by side with fast on the same states; ~2-3 min')


def main(argv=None):
    ap = parser()
    ap.add_argument('--seed', type=int, default=0, help='plant noise seed')
    args = ap.parse_args(argv)
    session = _bench.Session('gmpc_speed', args, argv)
    torch.set_num_threads(1)
    model = fdm.load(assets.shipped(assets.FDM))
    path_m = bezier_path()
    compile_s, compiled = warm_up()
    print(f'numba kernels {"compiled" if compiled else "loaded from cache"} in {compile_s:.2f} s')
    s0 = np.array([0.1, 0.45, 0, 0, 0, 0])
    for values in ({'mode': 'faithful'}, {'mode': 'fast'}, {'cost': 'contouring'}):   # warm-up steps, not counted
        GmpcController(model, values).step(s0, path_m)
    faithful_records, fast_records, rmse = quick(model, path_m) if args.quick else full(model, path_m, args.seed)
    ratios = [f['cost'] / r['cost'] for f, r in zip(fast_records, faithful_records)]

    out = {'faithful': stats(faithful_records), 'fast': stats(fast_records)}
    out['faithful'].update(rmse_mm=rmse['faithful'], compile_s=0.0)
    out['fast'].update(rmse_mm=rmse['fast'], compile_s=compile_s, compiled=compiled)
    out['speedup'] = out['faithful']['median_ms'] / out['fast']['median_ms']
    out['cost_ratio'] = float(np.median(ratios))
    out['cost_ratio_p95'] = float(np.percentile(ratios, 95))
    out['states'] = len(ratios)
    print()
    print(f'{"mode":9s} {"median ms":>10s} {"p95 ms":>9s} {"iterations":>11s} {"cost":>10s}')
    for mode in ('faithful', 'fast'):
        o = out[mode]
        print(f'{mode:9s} {o["median_ms"]:10.2f} {o["p95_ms"]:9.2f} {o["iterations_median"]:11.0f} '
              f'{o["cost_median"]:10.1f}')
    print(f'speedup (faithful/fast median time) {out["speedup"]:.0f}x; cost ratio fast/faithful: median '
          f'{out["cost_ratio"]:.4f}, p95 {out["cost_ratio_p95"]:.4f} over {out["states"]} states')
    print('closed-loop RMSE (mm):', ', '.join(f'{k}: ' + ' / '.join(f'{mode} {rmse[mode][k]:.2f}' for mode in rmse
                                                                    if k in rmse[mode]) for k in rmse['fast']))
    out['contouring'] = objectives(model, path_m)
    session.write(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
