#!/usr/bin/env python3
"""G-MPC's two objectives side by side on the ROS-free closed loop: Algorithm 1 with L = 50 mm and
L = 20 mm (cost: lookahead) against cost: contouring with its schema weights, on each robot's FDM sim.

    python bench/gmpc_costs.py [--json FILE] [--quick] [--robots default,slow,fast] [--modes fast,faithful]
                               [--figures DIR] [--workers N]

For every robot (fish_fdm_sim.plant.ROBOTS; its shipped FDM is both the simulation and the model G-MPC
plans with) and objective: the paper's three starts and the 27-start grid (fish_ilc.demonstrations),
fast mode: RMSE, max error, steps, seconds (the robot's time, sum of b + d), reached end, and the sum
of squared errors (RMSE^2 x steps: what the transient costs, whatever the number of steps after it).
--modes faithful (or fast,faithful) runs faithful mode (the eager solver, N = 1000, cold) from the three
starts on the default robot (hours on a busy machine); without fast, no grid and no bound.

The bound: for the above and below starts, the lowest sum of squared cross-track errors over the first
12 steps that an action sequence reaches on the robot's FDM (the contour error alone, optimised over
12 steps, 12 restarts, 4000 iterations each: the best found, so the true minimum may be a little lower),
and what it implies for the RMSE of an episode of N steps: at best sqrt(SSE_min / N), even if every step
after the first 12 were exactly on the path.
--figures DIR draws the bound against the steps, and the per-step errors of the three objectives.

--quick: the three starts only, fast mode, the default robot, no bound (~1 min). --replot JSON --figures DIR
redraws the figures of an earlier run.
"""

import concurrent.futures
import os
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')

import _bench  # noqa: E402
import numpy as np  # noqa: E402

STARTS = {'above': (0.10, 0.45, 0.0), 'on': (0.10, 0.40, 0.0), 'below': (0.10, 0.35, 0.0)}
OBJECTIVES = {'L50': {'cost': 'lookahead', 'lookahead': 0.05},
              'L20': {'cost': 'lookahead', 'lookahead': 0.02},
              'contouring': {'cost': 'contouring'}}
BOUND_STEPS, BOUND_RESTARTS, BOUND_ITERATIONS = 12, 12, 4000
_MODELS = {}


def model(robot):
    from fish_core import assets, fdm
    if robot not in _MODELS:
        _MODELS[robot] = fdm.load(assets.shipped(assets.fdm_for(robot)))
    return _MODELS[robot]


def episode(job):
    """One closed-loop episode: (key, summary with the per-step errors)."""
    import torch
    torch.set_num_threads(1)
    from fish_core.closed_loop import run_episode
    from fish_core.metrics import tracking_errors_mm
    from fish_core.path import bezier_path
    from fish_fdm_sim.simulator import FdmRobot
    from fish_gmpc.controller import GmpcController
    key, robot, objective, mode, start = job
    path = bezier_path()
    m = model(robot)
    t0 = time.perf_counter()
    ep = run_episode(GmpcController(m, {**OBJECTIVES[objective], 'mode': mode}), FdmRobot(m), path, start)
    s = ep.summary(path)
    errors = tracking_errors_mm(path, ep.positions_after_steps())
    s.update(seconds=ep.sim_s, sse_mm2=float(np.sum(errors ** 2)), errors_mm=[round(float(e), 3) for e in errors],
             xy_m=[[round(float(v), 5) for v in p] for p in ep.positions_after_steps()],
             wall_s=time.perf_counter() - t0)
    return key, s


def bound(robot, start):
    """(SSE_min over BOUND_STEPS steps, the errors of that sequence) from `start` at rest (module docstring)."""
    from fish_core.metrics import tracking_errors_mm
    from fish_core.path import bezier_path
    from fish_core.units import pose_si_to_paper
    from fish_gmpc.controller import gmpc_config
    from fish_gmpc.gmpc_fast import FastGmpcSolver
    path = bezier_path()
    solver = FastGmpcSolver(model(robot), gmpc_config({
        'horizon': BOUND_STEPS, 'iterations': BOUND_ITERATIONS, 'tolerance': 0.0, 'cost': 'contouring',
        'contouring_weights': [1.0, 0.0, 0.0, 0.0]}))
    s0 = np.array([start[0] * 1e3, start[1] * 1e3, start[2], 0.0, 0.0, 0.0])
    rng = np.random.default_rng(0)
    best = None
    for r in range(BOUND_RESTARTS):
        res = solver.solve(s0, np.ascontiguousarray(pose_si_to_paper(path)),
                           rng.uniform(200, 900, (BOUND_STEPS, 2)) if r else None)
        if best is None or res.cost < best.cost:
            best = res
    errors = tracking_errors_mm(path, best.plan[1:, :2] / 1e3)
    return float(np.sum(errors ** 2)), [round(float(e), 3) for e in errors]


def table(episodes, robot, mode, starts):
    rows = []
    for objective in OBJECTIVES:
        for start in starts:
            s = episodes.get(f'{robot}/{objective}/{mode}/{start}')
            if s:
                rows.append(f'| {robot} | {objective} | {mode} | {start} | {s["rmse_mm"]:.2f} '
                            f'| {s["max_error_mm"]:.2f} | {s["steps"]} | {s["seconds"]:.1f} '
                            f'| {"yes" if s["reached_end"] else "no"} | {s["sse_mm2"]:.0f} |')
    return rows


def grid_summary(episodes, robot, objective):
    runs = [s for k, s in episodes.items() if k.startswith(f'{robot}/{objective}/fast/grid')]
    if not runs:
        return None
    rmse = np.array([s['rmse_mm'] for s in runs])
    steps = np.array([s['steps'] for s in runs])
    return {'starts': len(runs), 'rmse_min': float(rmse.min()), 'rmse_median': float(np.median(rmse)),
            'rmse_max': float(rmse.max()), 'max_error_max': float(max(s['max_error_mm'] for s in runs)),
            'steps_median': float(np.median(steps)), 'steps_max': int(steps.max()),
            'seconds_median': float(np.median([s['seconds'] for s in runs])),
            'reached': int(sum(s['reached_end'] for s in runs))}


def figures(folder, episodes, bounds, robots):
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    os.makedirs(folder, exist_ok=True)
    n = np.arange(10, 121)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, start in zip(axes, ('above', 'below')):
        for robot, colour in zip(robots, ('C0', 'C1', 'C2')):
            key = f'{robot}/{start}'
            if key not in bounds:
                continue
            ax.plot(n, np.sqrt(bounds[key]['sse_mm2'] / n), color=colour, label=f'{robot}: best possible')
            for objective, marker in zip(OBJECTIVES, ('s', '^', 'o')):
                s = episodes.get(f'{robot}/{objective}/fast/{start}')
                if s:
                    ax.plot(s['steps'], s['rmse_mm'], marker, color=colour, mfc='none' if objective != 'contouring'
                            else colour, label=f'{robot}: {objective}')
        ax.axhline(11.0, color='k', ls='--', lw=0.8)
        ax.text(n[-1], 11.2, 'target 11 mm (default)', ha='right', fontsize=8)
        ax.axhline(15.0, color='grey', ls=':', lw=0.8)
        ax.text(n[-1], 15.2, 'target 15 mm (variants)', ha='right', fontsize=8)
        default = episodes.get(f'default/L20/fast/{start}')
        if default:
            ax.axvline(default['steps'] * 1.1, color='k', ls='-.', lw=0.8)
            ax.text(default['steps'] * 1.1 + 1, 5.5, 'default: L = 20 mm steps x 1.1', rotation=90, fontsize=8,
                    va='bottom')
        ax.set_xlabel('steps in the episode, N')
        ax.set_ylabel('RMSE (mm)')
        ax.set_ylim(5, 26)
        ax.set_title(f'{start}: sqrt(SSE_min / N), and the runs')
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, 'contouring_bound.png'), dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(len(robots), 2, figsize=(11, 3.2 * len(robots)), squeeze=False)
    for row, robot in enumerate(robots):
        for ax, start in zip(axes[row], ('above', 'below')):
            for objective in OBJECTIVES:
                s = episodes.get(f'{robot}/{objective}/fast/{start}')
                if s:
                    ax.plot(np.arange(1, len(s['errors_mm']) + 1), s['errors_mm'], '.-',
                            label=f'{objective} ({s["rmse_mm"]:.1f} mm, {s["steps"]} steps)')
            b = bounds.get(f'{robot}/{start}')
            if b:
                ax.plot(np.arange(1, len(b['errors_mm']) + 1), b['errors_mm'], 'k--', label='fastest closing found')
            ax.set_title(f'{robot}, {start}: cross-track error after each step')
            ax.set_xlabel('step')
            ax.set_ylabel('mm')
            ax.set_xlim(0, 30)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(folder, 'contouring_errors.png'), dpi=110)
    plt.close(fig)


def parser():
    ap = _bench.parser(__doc__, 'the three starts only, fast mode, the default robot, no bound (~1 min)')
    ap.add_argument('--robots', default='default,slow,fast', help='comma-separated robot variants')
    ap.add_argument('--modes', default='fast', help="'fast' (every robot: starts, grid, bound), 'faithful' (the three "
                    "starts on the default robot) or both, comma-separated")
    ap.add_argument('--figures', metavar='DIR', help='write contouring_bound.png and contouring_errors.png here')
    ap.add_argument('--workers', type=int, default=1, help='episodes in parallel (processes)')
    ap.add_argument('--replot', metavar='JSON', help='only draw the --figures of an earlier run\'s JSON')
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    if args.replot:
        import json
        with open(args.replot) as f:
            data = json.load(f)['figures']
        figures(args.figures, data['episodes'], data['bounds'], args.robots.split(','))
        return 0
    session = _bench.Session('gmpc_costs', args, argv)
    from fish_ilc.demonstrations import grid_starts
    robots = ['default'] if args.quick else args.robots.split(',')
    modes = args.modes.split(',')
    jobs = []
    if 'faithful' in modes:      # the long ones first
        jobs += [(f'default/{objective}/faithful/{name}', 'default', objective, 'faithful', start)
                 for objective in ('contouring', 'L20', 'L50') for name, start in STARTS.items()]
    for robot in robots if 'fast' in modes else ():
        for objective in OBJECTIVES:
            for name, start in STARTS.items():
                jobs.append((f'{robot}/{objective}/fast/{name}', robot, objective, 'fast', start))
            if not args.quick:
                for k, start in enumerate(grid_starts()):
                    jobs.append((f'{robot}/{objective}/fast/grid{k:02d}', robot, objective, 'fast', start))
    episodes = {}
    with concurrent.futures.ProcessPoolExecutor(max(1, args.workers)) as pool:
        for key, s in pool.map(episode, jobs):
            episodes[key] = s
            if '/grid' not in key:
                print(f'{key:32s} RMSE {s["rmse_mm"]:6.2f} mm, max {s["max_error_mm"]:6.2f}, {s["steps"]:3d} steps, '
                      f'{s["seconds"]:5.1f} s, {"reached" if s["reached_end"] else "NOT reached"}', flush=True)
    bounds = {}
    full = 'fast' in modes and not args.quick
    if full:
        for robot in robots:
            for start in ('above', 'below'):
                sse, errors = bound(robot, STARTS[start])
                bounds[f'{robot}/{start}'] = {'sse_mm2': sse, 'errors_mm': errors}
                print(f'bound {robot:8s} {start:5s}: SSE_min {sse:7.0f} mm^2 over {BOUND_STEPS} steps; errors '
                      f'{", ".join(f"{e:.1f}" for e in errors[:6])} ...', flush=True)
    print('\n| robot | objective | mode | start | RMSE (mm) | max (mm) | steps | seconds | reached | SSE (mm^2) |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    for robot in robots:
        for mode in ('fast', 'faithful'):
            print('\n'.join(table(episodes, robot, mode, STARTS)))
    grids = {}
    if full:
        print('\n| robot | objective | RMSE min / median / max (mm) | max error (mm) | steps median / max | '
              'seconds median | reached |')
        print('|---|---|---|---|---|---|---|')
        for robot in robots:
            for objective in OBJECTIVES:
                g = grid_summary(episodes, robot, objective)
                grids[f'{robot}/{objective}'] = g
                print(f'| {robot} | {objective} | {g["rmse_min"]:.2f} / {g["rmse_median"]:.2f} / {g["rmse_max"]:.2f} '
                      f'| {g["max_error_max"]:.2f} | {g["steps_median"]:.0f} / {g["steps_max"]} '
                      f'| {g["seconds_median"]:.1f} | {g["reached"]}/{g["starts"]} |')
        at = {start: 1.1 * episodes[f'default/L20/fast/{start}']['steps'] for start in ('above', 'below')}
        print('\nbest possible RMSE sqrt(SSE_min / N) at N = the L = 20 mm steps x 1.1 (default robot): ' + ', '.join(
            f'{start} (N = {n:.1f}) {np.sqrt(bounds[f"default/{start}"]["sse_mm2"] / n):.2f} mm'
            for start, n in at.items() if f'default/{start}' in bounds))
    if args.figures:
        figures(args.figures, episodes, bounds, robots)
    session.write(args.json, {'episodes': episodes, 'grid': grids, 'bounds': bounds,
                              'bound_setup': {'steps': BOUND_STEPS, 'restarts': BOUND_RESTARTS,
                                              'iterations': BOUND_ITERATIONS}})
    return 0


if __name__ == '__main__':
    sys.exit(main())
