"""The three-robot comparison of docs/results.md ("Three robots"): G-MPC's objectives (Algorithm 1 with
L = 50 mm and L = 20 mm, and contouring) on the default, slow and fast robots (fish_fdm_sim.plant.ROBOTS),
each on its own FDM sim and on its plant, from the paper's three starts, the 27-start grid and paths of
our own (fish_core.path.NAMED_PATHS).

fish_experiments.results runs it (`--sections robots`, or `robots-loop` for the ROS-free part alone):
- graph_cases(): the paper's three starts through the ROS graph (run_sim.py --robot, one process per node),
  fast mode on every robot, and faithful contouring on the default robot (faithful L = 50 / 20 mm are the
  G-MPC section's own runs);
- run_loop(): every case again without ROS (fish_core.closed_loop, the same controller object and robots), on
  the executor of `--executor` (fish_experiments.executors: the local pool or Ray), from the paper's starts
  (to show the loop gives the graph's numbers), the grid and the own paths;
- section(): the doc's text, tables and verdicts from both.
"""

import csv
import os

import numpy as np

from fish_bringup.cli import STARTS as PAPER_STARTS
from fish_fdm_sim.plant import DEFAULT_ROBOT, ROBOTS, THRUST_SCALE, steady_step

from . import verdicts

PREFIX = 'robots_'
# objective -> gmpc_node parameters (fish_gmpc.controller.GMPC); contouring with its schema defaults
OBJECTIVES = {'L50': {'cost': 'lookahead', 'lookahead': 0.05},
              'L20': {'cost': 'lookahead', 'lookahead': 0.02},
              'contouring': {'cost': 'contouring'}}
LABELS = {'L50': 'L = 50 mm', 'L20': 'L = 20 mm', 'contouring': 'contouring'}
MODELS = ('fdm', 'plant')
MODEL_LABELS = {'fdm': 'FDM sim', 'plant': 'plant'}
STARTS = tuple(PAPER_STARTS)                       # above, on, below
OWN_PATHS = ('s_bend', 'tight_turn')
OWN_STARTS = ('left', 'on', 'right')               # fish_core.path.offset_starts
PLANT_SEED = 0                                     # fdm_sim_node's seed in sim.yaml: the graph's plant noise
AGREE_MM = 0.01                                    # loop and graph agree: RMSE within this, same steps and end
# the targets (FDM sim, contouring): default robot on-path / off-path RMSE, steps against L = 20 mm;
# the variants' on-path / off-path RMSE; the plant within this factor of the FDM sim
TARGETS = {'default_on_mm': 0.6, 'default_off_mm': 11.0, 'steps_factor': 1.10, 'variant_on_mm': 1.0,
           'variant_off_mm': 15.0, 'plant_factor': 1.2}


def gmpc_sets(objective, mode):
    """run_sim.py --set arguments of an objective in a solver mode."""
    values = {'mode': mode, **OBJECTIVES[objective]}
    return [x for k, v in values.items() for x in ('--set', f'gmpc_node.{k}={v}')]


def case_name(robot, objective, model, start, mode='fast'):
    """The graph case of the paper's start `start`. Faithful L = 50 / 20 mm on the default robot are the
    G-MPC section's cases (results.graph_cases), the same episodes."""
    if mode == 'faithful':
        return f'gmpc_{objective}_{model}_{start}' if objective != 'contouring' else \
            f'{PREFIX}faithful_{objective}_{model}_{start}'
    return f'{PREFIX}{robot}_{objective}_{model}_{start}'


def graph_cases():
    """(name, 'robots', run_sim.py arguments) of the section's ROS-graph episodes."""
    for robot in ROBOTS:
        for objective in OBJECTIVES:
            for model in MODELS:
                for start in STARTS:
                    yield (case_name(robot, objective, model, start), 'robots',
                           ['--controller', 'gmpc', '--robot', robot, '--model', model, '--start', start,
                            *gmpc_sets(objective, 'fast')])
    for model in MODELS:
        for start in STARTS:
            yield (case_name(DEFAULT_ROBOT, 'contouring', model, start, 'faithful'), 'robots',
                   ['--controller', 'gmpc', '--robot', DEFAULT_ROBOT, '--model', model, '--start', start,
                    *gmpc_sets('contouring', 'faithful')])


# --- the ROS-free loop -----------------------------------------------------------------------
def grid_starts():
    from fish_ilc.demonstrations import grid_starts as grid
    return grid()


def loop_items():
    """(key, robot, model, objective, path name, start name, start pose) of every loop episode."""
    from fish_core.path import named_path, offset_starts
    starts = {'paper': [(s, PAPER_STARTS[s]) for s in STARTS] + [(f'g{i:02d}', g) for i, g in enumerate(grid_starts())]}
    for name in OWN_PATHS:
        starts[name] = list(offset_starts(named_path(name)).items())
    for robot in ROBOTS:
        for model in MODELS:
            for objective in OBJECTIVES:
                for path_name, items in starts.items():
                    for start_name, pose in items:
                        yield (loop_key(robot, model, objective, path_name, start_name), robot, model, objective,
                               path_name, start_name, tuple(float(v) for v in pose))


def loop_key(robot, model, objective, path_name, start_name):
    return f'{robot}|{model}|{objective}|{path_name}|{start_name}'


_WORKER = {}


def _init_worker():
    import torch
    torch.set_num_threads(1)


def _model(robot):
    from fish_core import assets, fdm
    if robot not in _WORKER:
        _WORKER[robot] = fdm.load(assets.shipped(assets.fdm_for(robot)))
    return _WORKER[robot]


def loop_episode(item):
    """One fast-mode episode without ROS: (key, summary, trajectory (K + 1, 2) m from the start)."""
    from fish_core.closed_loop import run_episode
    from fish_core.path import named_path
    from fish_fdm_sim.plant import robot_params
    from fish_fdm_sim.simulator import FdmRobot, PlantRobot
    from fish_gmpc.controller import GmpcController
    key, robot, model_name, objective, path_name, _, pose = item
    model = _model(robot)
    sim = FdmRobot(model) if model_name == 'fdm' else PlantRobot(seed=PLANT_SEED, params=robot_params(robot))
    path_m = named_path(path_name)
    ep = run_episode(GmpcController(model, {'mode': 'fast', **OBJECTIVES[objective]}), sim, path_m, pose)
    summary = dict(ep.summary(path_m), sim_s=ep.sim_s)
    return key, summary, [[float(s[0]), float(s[1])] for s in ep.states]


def run_loop(executor, only=('',)):
    """{key: summary} of every loop episode (whose key contains one of the texts `only`), each with the commit
    and host it ran on, and {key: trajectory} of those not on the grid; on `executor`
    (fish_experiments.executors), in the order of loop_items() whichever finishes first."""
    items = [it for it in loop_items() if any(o in it[0] for o in only)]
    done = sorted(executor.as_completed(loop_episode, items, desc='loop episodes', init=(_init_worker,)),
                  key=lambda d: d.index)
    summaries, trajectories = {}, {}
    for d in done:
        key, summary, traj = d.value
        summaries[key] = dict(summary, commit=d.commit, host=d.host)
        if not key.split('|')[-1].startswith('g'):
            trajectories[key] = traj
    return {'summaries': summaries, 'trajectories': trajectories}


def speed_ratios():
    """robot -> steady-speed ratio to the default robot at a repeated (550, 550) ms action (PLANT.md)."""
    ref = steady_step(ROBOTS[DEFAULT_ROBOT], 0.55, 0.55)[1]
    return {robot: steady_step(params, 0.55, 0.55)[1] / ref for robot, params in ROBOTS.items()}


# --- the doc -----------------------------------------------------------------------------------
def fmt(v, digits=2):
    return '-' if v is None or v != v else f'{v:.{digits}f}'


def _triple(cases, field, digits=2):
    return ' / '.join(fmt(c.get(field), digits) if field != 'steps' else str(c.get('steps', '-')) for c in cases)


def _reached(cases):
    """'reached/run' over the cases that ran ('-': none did)."""
    ran = [c for c in cases if c]
    return f"{sum(bool(c.get('reached_end')) for c in ran)}/{len(ran)}" if ran else '-'



def _seconds(c):
    return c.get('sim_s')


def paper_start_rows(graph, robot, mode='fast'):
    rows = []
    for objective in OBJECTIVES:
        for model in MODELS:
            cases = [graph.get(case_name(robot, objective, model, s, mode), {}) for s in STARTS]
            if mode == 'faithful' and objective != 'contouring' and not any(cases):
                rows.append(f'| {LABELS[objective]} | {MODEL_LABELS[model]} | in the G-MPC section (its runs are '
                            'not in this results.json) | | | | |')
                continue
            rows.append(f"| {LABELS[objective]} | {MODEL_LABELS[model]} | {_triple(cases, 'rmse_mm')} "
                        f"| {_triple(cases, 'max_error_mm')} | {_triple(cases, 'steps')} "
                        f"| {' / '.join(fmt(_seconds(c), 1) for c in cases)} | {_reached(cases)} |")
    return rows


def grid_rows(summaries, robot):
    rows = []
    for objective in OBJECTIVES:
        for model in MODELS:
            cases = grid_cases(summaries, robot, model, objective)
            if not cases:
                continue
            rmse = np.array([c['rmse_mm'] for c in cases])
            steps = np.array([c['steps'] for c in cases])
            rows.append(f"| {LABELS[objective]} | {MODEL_LABELS[model]} | {fmt(rmse.min())} / {fmt(np.median(rmse))} "
                        f"/ {fmt(rmse.max())} | {fmt(max(c['max_error_mm'] for c in cases))} "
                        f"| {int(np.median(steps))} ({int(steps.max())}) "
                        f"| {fmt(float(np.median([c['sim_s'] for c in cases])), 1)} | {_reached(cases)} |")
    return rows


def own_path_rows(summaries, path_name):
    rows = []
    for robot in ROBOTS:
        for objective in OBJECTIVES:
            for model in MODELS:
                cases = [summaries.get(loop_key(robot, model, objective, path_name, s), {}) for s in OWN_STARTS]
                rows.append(f"| {robot} | {LABELS[objective]} | {MODEL_LABELS[model]} | {_triple(cases, 'rmse_mm')} "
                            f"| {_triple(cases, 'max_error_mm')} | {_triple(cases, 'steps')} "
                            f"| {' / '.join(fmt(c.get('sim_s'), 1) for c in cases)} | {_reached(cases)} |")
    return rows


def agreement(graph, summaries):
    """(cases compared, cases that agree, largest RMSE difference mm, the names that do not agree)."""
    compared, bad, worst = 0, [], 0.0
    for robot in ROBOTS:
        for objective in OBJECTIVES:
            for model in MODELS:
                for start in STARTS:
                    g = graph.get(case_name(robot, objective, model, start))
                    s = summaries.get(loop_key(robot, model, objective, 'paper', start))
                    if not g or not s:
                        continue
                    compared += 1
                    diff = abs(g['rmse_mm'] - s['rmse_mm'])
                    worst = max(worst, diff)
                    if diff > AGREE_MM or g['steps'] != s['steps'] or bool(g['reached_end']) != s['reached_end']:
                        bad.append(case_name(robot, objective, model, start))
    return compared, compared - len(bad), worst, bad


def target_lines(graph, summaries):
    """The issue's targets for contouring, met or missed, from the figures."""
    t = TARGETS
    met = verdicts.met

    def fig(robot, start, model='fdm', field='rmse_mm', objective='contouring'):
        return graph.get(case_name(robot, objective, model, start), {}).get(field)

    if fig(DEFAULT_ROBOT, 'on') is None:
        return ['- no contouring runs yet.']
    on, above, below = (fig(DEFAULT_ROBOT, s) for s in ('on', 'above', 'below'))
    steps_c = [fig(DEFAULT_ROBOT, s, field='steps') for s in STARTS]
    steps_20 = [fig(DEFAULT_ROBOT, s, field='steps', objective='L20') for s in STARTS]
    ok_steps = all(c is not None and r is not None and c <= t['steps_factor'] * r for c, r in zip(steps_c, steps_20))
    lines = [f"- default robot, FDM sim: on-path ≤ {t['default_on_mm']} mm: {met(on <= t['default_on_mm'])} "
             f"({fmt(on)}); above and below ≤ {t['default_off_mm']} mm: "
             f"{met(max(above, below) <= t['default_off_mm'])} ({fmt(above)} / {fmt(below)}); steps to the end "
             f"≤ {t['steps_factor']:.2f} × L = 20 mm's: {met(ok_steps)} ({' / '.join(map(str, steps_c))} against "
             f"{' / '.join(map(str, steps_20))})."]
    ratios = []
    for robot in (r for r in ROBOTS if r != DEFAULT_ROBOT):
        on, above, below = (fig(robot, s) for s in ('on', 'above', 'below'))
        if on is None:
            continue
        grid = [summaries[k] for k in summaries if k.startswith(f'{robot}|fdm|contouring|paper|g')]
        reached = sum(c['reached_end'] for c in grid)
        lines.append(f"- {robot} robot, FDM sim: on-path ≤ {t['variant_on_mm']} mm: {met(on <= t['variant_on_mm'])} "
                     f"({fmt(on)}); above and below ≤ {t['variant_off_mm']} mm: "
                     f"{met(max(above, below) <= t['variant_off_mm'])} ({fmt(above)} / {fmt(below)}); every grid "
                     f"start reaches the end: {met(bool(grid) and reached == len(grid))} ({reached}/{len(grid)}).")
        for start in STARTS:
            f, p = fig(robot, start), fig(robot, start, 'plant')
            if f and p is not None:
                ratios.append((p / f, robot, start))
    if ratios:
        worst = max(ratios)
        within = sum(r <= t['plant_factor'] for r, *_ in ratios)
        lines.append(f"- slow and fast robots on the plant within {t['plant_factor']}× of the FDM sim's RMSE (paper's "
                     f"starts): {met(within == len(ratios))} ({within}/{len(ratios)}; worst {worst[0]:.2f}×, the "
                     f"{worst[1]} robot from {worst[2]}).")
    return lines


def grid_cases(summaries, robot, model, objective):
    return [summaries[k] for k in sorted(summaries) if k.startswith(f'{robot}|{model}|{objective}|paper|g')]


def reading_lines(summaries, model='fdm'):
    """Contouring against L = 20 mm on the grid, robot by robot: the RMSE verdict, the steps and the seconds."""
    lines = []
    for robot in ROBOTS:
        c, r = grid_cases(summaries, robot, model, 'contouring'), grid_cases(summaries, robot, model, 'L20')
        if not c or len(c) != len(r):
            continue
        med = {k: [float(np.median([x[k] for x in cases])) for cases in (c, r)] for k in ('rmse_mm', 'steps', 'sim_s')}
        lines.append(f"- {robot} robot: contouring against L = 20 mm on the grid, {MODEL_LABELS[model]}: "
                     f"{verdicts.compare([x['rmse_mm'] for x in c], [x['rmse_mm'] for x in r])} (median RMSE "
                     f"{fmt(med['rmse_mm'][0])} against {fmt(med['rmse_mm'][1])} mm), "
                     f"{med['steps'][0] / med['steps'][1]:.2f}× the steps (median {med['steps'][0]:.0f} against "
                     f"{med['steps'][1]:.0f}) and {med['sim_s'][0] / med['sim_s'][1]:.2f}× the seconds "
                     f"({fmt(med['sim_s'][0], 1)} against {fmt(med['sim_s'][1], 1)} s).")
    return lines


def trajectory_csv(out_root, name):
    """(K + 1, 2) positions in m of a graph case's trajectory.csv (start first), or None."""
    path = os.path.join(out_root, name, 'trajectory.csv')
    if not os.path.exists(path):
        return None
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return np.array([[float(r['x_m']), float(r['y_m'])] for r in rows]).reshape(-1, 2) if rows else None


def plots(graph_out, loop, fig_dir):
    """Fig.-6-style plots: per robot, model and paper's start the three objectives (the graph's
    trajectories; the loop's where a graph case is missing), and per own path and robot on the FDM sim."""
    from fish_core.path import named_path
    from fish_core.plot import plot_compare
    written = []
    paper = named_path('paper')
    for robot in ROBOTS:
        for model in MODELS:
            for start in STARTS:
                trajs = {}
                for objective in OBJECTIVES:
                    t = trajectory_csv(graph_out, case_name(robot, objective, model, start))
                    if t is None:          # (an episode that failed to start has no trajectory)
                        t = loop['trajectories'].get(loop_key(robot, model, objective, 'paper', start))
                    if t is not None and len(t):
                        trajs[LABELS[objective]] = t
                if trajs:
                    name = f'{PREFIX}{robot}_{model}_{start}.png'
                    plot_compare(os.path.join(fig_dir, name), paper, trajs, f'{robot} robot, {MODEL_LABELS[model]}, '
                                 f'start {start}')
                    written.append(name)
    for path_name in OWN_PATHS:
        path_m = named_path(path_name)
        for robot in ROBOTS:
            for start in OWN_STARTS:
                trajs = {LABELS[o]: loop['trajectories'][k] for o in OBJECTIVES
                         if (k := loop_key(robot, 'fdm', o, path_name, start)) in loop['trajectories']}
                if trajs:
                    name = f'{PREFIX}{path_name}_{robot}_{start}.png'
                    plot_compare(os.path.join(fig_dir, name), path_m, trajs,
                                 f'{path_name.replace("_", " ")}, {robot} robot, FDM sim, start {start}')
                    written.append(name)
    return written


def write_csv(summaries, filename):
    with open(filename, 'w') as f:
        f.write('robot,model,objective,path,start,rmse_mm,max_error_mm,steps,sim_s,reached_end\n')
        for key in sorted(summaries):
            s = summaries[key]
            f.write(','.join(key.split('|')) + f",{s['rmse_mm']:.3f},{s['max_error_mm']:.3f},{s['steps']},"
                    f"{s['sim_s']:.3f},{s['reached_end']}\n")


def section(graph, loop, fig_rel):
    """The lines of docs/results.md's '## Three robots' section."""
    from fish_core.path import min_radius, named_path
    summaries = (loop or {}).get('summaries', {})
    ratios = (loop or {}).get('speed_ratios') or speed_ratios()
    robots_text = ', '.join(f'{r} (the reference plant)' if r == DEFAULT_ROBOT else
                            f"{r} (k_T × {THRUST_SCALE[r]:g}: {ratios[r]:.2f}× the default's steady speed at a "
                            'repeated (550, 550) ms action)' for r in ROBOTS)
    radii = ', '.join(f'{n.replace("_", " ")} {1000 * min_radius(named_path(n)):.0f} mm' for n in ('paper', *OWN_PATHS))
    head = '| objective | model | RMSE above / on / below (mm) | max error (mm) | steps | seconds | reached |'
    lines = ['## Three robots (issue 14)', '',
             f'Robots (src/fish_fdm_sim/PLANT.md, Robot variants): {robots_text}, each with its own 300-tuple data '
             'set and FDM (`make fdm ROBOT=...`). G-MPC plans with the robot\'s own FDM and runs on its FDM sim or '
             'on its plant (plant noise seed 0). Objectives: Algorithm 1 with L = 50 mm (Table 2) and L = 20 mm, '
             'and `cost: contouring` with its schema defaults (fish_gmpc.controller.GMPC, one parameter set for '
             'every robot, start and path). "seconds" is the robot\'s time to the end (the sum of the steps\' '
             'durations, link delay included on the plant); "reached" counts episodes that came within 25 mm of '
             'the path end inside 150 steps.', '',
             '### The paper\'s three starts, ROS graph, fast mode', '',
             'One run_sim.py episode each (`--robot R --model M --start S --set gmpc_node.mode=fast` plus the '
             'objective\'s parameters).', '']
    for robot in ROBOTS:
        lines += [f'{robot} robot:', '', head, '|---|---|---|---|---|---|---|', *paper_start_rows(graph, robot), '']
    compared, agree, worst, bad = agreement(graph, summaries)
    if compared:
        lines += [f'The same episodes without ROS (fish_core.closed_loop, the same controller object and robot): '
                  f'{agree} of {compared} agree with the graph (RMSE within {AGREE_MM} mm, the same steps and end; '
                  f'largest RMSE difference {worst:.4f} mm)' + (f'; not: {", ".join(bad)}' if bad else '') +
                  '. So the grid and the own paths below run in that loop.', '']
    lines += ['### Faithful mode, default robot, the paper\'s starts', '',
              'Algorithm 1 exactly (eager autograd, cold start, all N = 1000 iterations). The L = 50 / 20 mm rows '
              'are the G-MPC section\'s runs.', '', head, '|---|---|---|---|---|---|---|',
              *paper_start_rows(graph, DEFAULT_ROBOT, 'faithful'), '']
    if summaries:
        lines += ['### 27-start grid, fast mode (ROS-free loop)', '',
                  'The paper\'s grid (x 50-150 mm, y 350-450 mm, yaw ±10°) on the paper\'s turn.', '']
        for robot in ROBOTS:
            lines += [f'{robot} robot:', '',
                      '| objective | model | RMSE min / median / max (mm) | worst max error (mm) | steps median (max) '
                      '| seconds median | reached |', '|---|---|---|---|---|---|---|', *grid_rows(summaries, robot), '']
        lines += [f'Tightest radius of the paths: {radii}. Starts like the paper\'s: 50 mm along the path, on it and '
                  '50 mm to its left and right, heading along it (fish_core.path.offset_starts).', '']
        for path_name in OWN_PATHS:
            lines += [f'### {path_name.replace("_", " ")} (fish_core.path.{path_name.upper()}_M), fast mode, '
                      'ROS-free loop', '',
                      '| robot | objective | model | RMSE left / on / right (mm) | max error (mm) | steps | seconds '
                      '| reached |', '|---|---|---|---|---|---|---|---|', *own_path_rows(summaries, path_name), '']
    if summaries:
        lines += ['### Reading the tables', '', *reading_lines(summaries, 'fdm'), *reading_lines(summaries, 'plant'),
                  '', 'Steps and seconds part where the steps\' lengths differ: a step lasts b + d (+ the link delay '
                  'on the plant), so an objective that picks shorter on-times takes more steps for the same time.',
                  '']
    lines += ['### Against the targets (contouring)', '', *target_lines(graph, summaries), '',
              '### Plots', '', 'The three objectives from each of the paper\'s starts (ROS graph, fast mode):', '']
    for robot in ROBOTS:
        for model in MODELS:
            imgs = ' '.join(f'![{robot} {model} {s}]({fig_rel}/{PREFIX}{robot}_{model}_{s}.png)' for s in STARTS)
            lines += [f'{robot} robot, {MODEL_LABELS[model]} (above, on, below):', '', imgs, '']
    if summaries:
        for path_name in OWN_PATHS:
            for robot in ROBOTS:
                imgs = ' '.join(f'![{path_name} {robot} {s}]({fig_rel}/{PREFIX}{path_name}_{robot}_{s}.png)'
                                for s in OWN_STARTS)
                lines += [f'{path_name.replace("_", " ")}, {robot} robot, FDM sim (left, on, right):', '', imgs, '']
        lines += [f'Every loop episode: [{fig_rel}/{PREFIX}per_start.csv]({fig_rel}/{PREFIX}per_start.csv).', '']
    return lines
