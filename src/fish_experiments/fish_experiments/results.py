#!/usr/bin/env python3
"""Regenerate docs/results.md: the paper's G-MPC and ILC results reproduced with this project.

    python ros2_ws/results.py [--sections gmpc,ilc] [--jobs 2] [--executor local|ray|ray://HOST:PORT]
                              [--out out/results] [--doc docs/results.md]

The graph episodes (gmpc, robots, ilc) and the robots section's loop episodes run on the executor of
`--executor` (fish_experiments.executors): this machine's pool (default), a Ray started here on loopback
(`ray`), or a Ray cluster (README, "Running a sweep on a cluster"); the numbers and the doc are the same.
Each graph episode takes a ROS domain of its own where it runs (fish_experiments.domains); this process
never imports rclpy. results.json records the commit and host of every episode.

- gmpc: every case is one run_sim.py episode (separate node processes, its own ROS domain), G-MPC as
  in Algorithm 1 (cold start, N = 1000), on the learned-FDM simulation and on the reference plant,
  from the paper's three starts, with Table 2's look-ahead L = 50 mm and with L = 20 mm (~25 min).
- ilc: the paper's ILC case through the ROS graph (ilc_node, BC and DAgger), and G-MPC, BC and
  DAgger in closed loop without ROS from the 27 grid starts and 20 starts off the grid (~2 min).
- real: the lab graph (run_real.py) against the emulated robot and camera, G-MPC (fast, L = 20 mm)
  and the ILC from the paper's three starts, next to the same controllers on the plant simulation
  (run_sim.py --model plant); real time, one episode at a time (~6 min).
- robots: three robots (default, slow, fast; PLANT.md) x {FDM sim, plant} x G-MPC with L = 50 mm, L = 20 mm and
  contouring (fish_experiments.three_robots): the paper's three starts through the ROS graph (fast mode; faithful
  contouring on the default robot), and without ROS the same starts, the 27-start grid and two paths of our own
  (~40 min; `--sections robots-loop` reruns only the ROS-free part, ~5 min, keeping the graph runs).
- live: the latency and soak figures of the lab graph, from bench/latency.py and bench/lab_soak.py's last
  JSON in bench/results/ (the benches are not rerun here; run them first, bench/README.md).
A section not asked for keeps its last results (out/results/results.json), which is rewritten after
every graph episode, so an interrupted or failed run loses nothing that finished. Ctrl-C or SIGTERM
stops the running episodes (SIGINT: they stop their nodes) and queues no more; exit status 130.
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time

import numpy as np
from tqdm import tqdm

from fish_bringup.cli import MAX_DOMAIN_ID
from fish_bringup.runner import ros_env
from fish_core import startup
from fish_ilc.assets import EXPERT_COSTS, ILC_BC, ILC_DAGGER, for_cost, tag
from fish_ilc.assets import shipped as ilc_file

from . import domains, harness, three_robots, verdicts
from .executors import code_commit, executor_spec, host, make_executor

RUN_SIM = 'fish_bringup.sim'      # run as python -m, so each episode is a process of its own
RUN_REAL = 'fish_bringup.real'

PAPER_GMPC_MM = {'above': 13.16, 'on': 0.62, 'below': 11.13}
STARTS = ('above', 'on', 'below')
MODELS = ('fdm', 'plant')
LOOKAHEADS = {'L50': 0.05, 'L20': 0.02}
PAPER_ILC_MM = 4.60
PAPER_ILC_START = (0.10, 0.40, 0.0)   # fish_ilc.demonstrations.PAPER_CASE (docs/method.md)


def graph_cases(sections):
    """(name, section, run_sim.py arguments) of every ROS-graph episode of the chosen sections."""
    if 'gmpc' in sections:
        for look, lookahead in LOOKAHEADS.items():
            for model in MODELS:
                for start in STARTS:
                    yield (f'gmpc_{look}_{model}_{start}', 'gmpc',
                           ['--controller', 'gmpc', '--model', model, '--start', start,
                            '--set', 'gmpc_node.mode=faithful', '--set', f'gmpc_node.lookahead={lookahead}'])
    if 'robots' in sections:
        yield from three_robots.graph_cases()
    if 'ilc' in sections:
        for cost in EXPERT_COSTS:
            for method, model_file in (('bc', ILC_BC), ('dagger', ILC_DAGGER)):
                model_file = for_cost(model_file, cost)
                for model in MODELS:
                    yield (f'ilc_{method}{tag(cost)}_{model}_paper', 'ilc',
                           ['--controller', 'ilc', '--model', model, '--start', ','.join(map(str, PAPER_ILC_START)),
                            '--set', f'ilc_node.model_file={ilc_file(model_file)}'])


def real_cases(calibration):
    """(name, script, arguments): the emulated lab graph and the plant simulation, same controllers."""
    controllers = {'gmpc': ['--controller', 'gmpc', '--set', 'gmpc_node.lookahead=0.02'],
                   'ilc': ['--controller', 'ilc']}
    for ctrl, arguments in controllers.items():
        for start in STARTS:
            sim_extra = ['--set', 'gmpc_node.mode=fast'] if ctrl == 'gmpc' else []
            yield f'real_{ctrl}_plantsim_{start}', RUN_SIM, [*arguments, *sim_extra, '--model', 'plant',
                                                              '--start', start]
            yield f'real_{ctrl}_emulated_{start}', RUN_REAL, [*arguments, '--emulate', '--start', start,
                                                               '--calibration', calibration]


class Interrupted(Exception):
    """The run is being stopped: no episode starts, and one that was stopped has no result."""


class Episodes:
    """The episode processes running now, so that a stop reaches every one of them."""

    def __init__(self):
        self._lock = threading.Lock()
        self._running = set()
        self._stopping = False

    def run(self, cmd, env=None):
        """Run cmd (in env, default this process's) to its end, output captured: (exit status, stderr).
        Interrupted if the run is stopping, before it starts or because stop() ended it."""
        with self._lock:
            if self._stopping:
                raise Interrupted()
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
            self._running.add(proc)
        try:
            _, stderr = proc.communicate()
        finally:
            with self._lock:
                self._running.discard(proc)
        if self._stopping:
            raise Interrupted()
        return proc.returncode, stderr

    def stop(self, grace_s=60.0):
        """SIGINT to every running episode (run_sim.py and run_real.py stop their nodes on it, as on Ctrl-C),
        SIGKILL to one still running after grace_s; no episode starts after this."""
        with self._lock:
            self._stopping = True
            procs = list(self._running)
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + grace_s
        for proc in procs:
            try:
                proc.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()


EPISODES = Episodes()


def run_case(name, arguments, out_root, domain_id, extra, script=None, env=None):
    out = os.path.join(out_root, name)
    cmd = [sys.executable, '-m', script or RUN_SIM, *arguments, '--out', out, '--domain-id', str(domain_id), '--quiet',
           *extra]
    t0 = time.monotonic()
    returncode, stderr = EPISODES.run(cmd, env)
    summary_file = os.path.join(out, 'summary.json')
    if not os.path.exists(summary_file):
        raise RuntimeError(f'{name} wrote no summary (exit {returncode}):\n{stderr[-3000:]}')
    with open(summary_file) as f:
        summary = json.load(f)
    summary['case_wall_s'] = time.monotonic() - t0
    return name, summary


DOMAINS_PER_HOST = 40        # graph episodes one host runs at once, at most: domain_base .. + 39
EPISODE_FILES = ('summary.json', 'trajectory.csv', 'trajectory.png')   # what comes back to the driver's --out


def warm_up_kernels():
    """The fast G-MPC kernels into Numba's cache of this worker's install, once, before its first graph
    episode (on a fresh install two gmpc_nodes compiling at once can take longer than an episode's start-up
    allows)."""
    from fish_gmpc.gmpc_fast import warm_up
    warm_up()


def graph_episode(task):
    """One graph episode where it runs (a thread of results.py, a Ray worker): a ROS domain of its own on this
    host from `first` .. first + count - 1, discovery on loopback and this host's install (runner.ros_env),
    then run_sim.py or run_real.py as a process of its own (rclpy is imported there, not here).
    (name, summary, {file name: bytes} of EPISODE_FILES), so a driver on another host gets them too."""
    name, arguments, out_root, first, count, extra, script = task
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    with domains.claimed(first, count) as domain:
        env = ros_env(domain_id=domain)
        try:
            name, summary = run_case(name, arguments, out_root, domain, extra, script, env)
        except KeyboardInterrupt:        # (a cancelled Ray task): stop the episode's nodes first
            EPISODES.stop()
            raise
    files = {}
    for f in EPISODE_FILES:
        path = os.path.join(out_root, name, f)
        if os.path.exists(path):
            with open(path, 'rb') as fh:
                files[f] = fh.read()
    return name, summary, files


def keep_files(out_root, name, files):
    """Write an episode's returned files into this host's --out, where they are not yet (another host's)."""
    folder = os.path.join(out_root, name)
    os.makedirs(folder, exist_ok=True)
    for f, data in files.items():
        path = os.path.join(folder, f)
        if not os.path.exists(path):
            with open(path, 'wb') as fh:
                fh.write(data)


def fmt(v, digits=2):
    return '-' if v is None or v != v else f'{v:.{digits}f}'


def median(values):
    v = sorted(values)
    return v[len(v) // 2] if v else float('nan')


def gmpc_section(results, fig_rel):
    lines = ['## G-MPC (Sec. 4.2, Fig. 6)', '',
             'RMSE is the cross-track distance of the robot after each control step to the target path '
             '(docs/method.md). G-MPC as in Algorithm 1: cold start at (550, 550) ms, N = 1000 AdamW '
             'iterations, H = 10, W = diag(5, 5, 1), on-times 200-900 ms. "reached" means the robot came '
             'within 25 mm of the path end inside the 150-step budget.', '']
    for look, label in (('L50', 'Table 2 look-ahead, L = 50 mm'), ('L20', 'look-ahead L = 20 mm')):
        lines += [f'### {label}', '',
                  '| start | paper RMSE (mm) | FDM sim RMSE (mm) | FDM sim max (mm) | FDM sim steps / reached '
                  '| plant RMSE (mm) | plant max (mm) | plant steps / reached | median solve (ms) |',
                  '|---|---|---|---|---|---|---|---|---|']
        for start in STARTS:
            f = results.get(f'gmpc_{look}_fdm_{start}', {})
            p = results.get(f'gmpc_{look}_plant_{start}', {})
            lines.append(f"| {start} | {PAPER_GMPC_MM[start]} | {fmt(f.get('rmse_mm'))} | {fmt(f.get('max_error_mm'))} "
                         f"| {f.get('steps', '-')} / {'yes' if f.get('reached_end') else 'no'} "
                         f"| {fmt(p.get('rmse_mm'))} | {fmt(p.get('max_error_mm'))} "
                         f"| {p.get('steps', '-')} / {'yes' if p.get('reached_end') else 'no'} "
                         f"| {fmt(median(f.get('solve_ms', []) + p.get('solve_ms', [])), 0)} |")
        lines.append('')
        for model in MODELS:
            imgs = ' '.join(f'![{look} {model} {s}]({fig_rel}/gmpc_{look}_{model}_{s}.png)' for s in STARTS)
            lines += [f'{model} ({", ".join(STARTS)}):', '', imgs, '']
    lines += ['### Reading the table', '',
              'This robot moves at most about 26 mm in one step (900/900 ms), so a point L = 50 mm ahead is '
              'never reached within a step. Each term of the cost then rewards travel along the path, and on '
              'this robot a turn costs travel (the shorter stroke of an asymmetric action pushes less and the '
              'step is shorter), so with L = 50 mm the optimiser trades cross-track error in the turn for '
              'distance and the robot cuts inside the curve. With L = 20 mm, within a step\'s reach, speed '
              'stops paying. ' + gmpc_lookahead_reading(results) + ' The paper does not give its robot\'s '
              'per-step travel; its 0.62 mm on-path result suggests its robot reached L within a step.', '']
    return lines


def gmpc_lookahead_reading(results):
    """L = 20 mm against L = 50 mm over the cases both have, in words decided by the numbers."""
    pairs = [(results[f'gmpc_L20_{m}_{s}']['rmse_mm'], results[f'gmpc_L50_{m}_{s}']['rmse_mm'])
             for m in MODELS for s in STARTS if f'gmpc_L20_{m}_{s}' in results and f'gmpc_L50_{m}_{s}' in results]
    if not pairs:
        return ''
    return verdicts.lookahead_reading([a for a, _ in pairs], [b for _, b in pairs])


def ilc_in_process(fig_dir):
    """G-MPC, BC and DAgger from the paper's case, the grid and off-grid starts; plots and a CSV."""
    from fish_core.plot import plot_compare, plot_rmse_scatter
    from fish_ilc import assets
    from fish_ilc.demonstrations import load as load_demos
    from fish_ilc.evaluate import run_all, start_sets
    from fish_ilc.policy import load as load_ilc

    runs, settings, path_m = run_all()
    out = {'expert': {'mode': settings.mode, 'lookahead_m': settings.lookahead_m}, 'summary': {}}
    starts = start_sets()
    rows = ['model,controller,set,x_m,y_m,yaw_rad,rmse_mm,max_error_mm,steps,reached_end']
    for model, by_ctrl in runs.items():
        for ctrl, by_set in by_ctrl.items():
            for set_name, items in by_set.items():
                out['summary'].setdefault(model, {}).setdefault(ctrl, {})[set_name] = [s for s, _ in items]
                for start, (summ, _) in zip(starts[set_name], items):
                    rows.append(f'{model},{ctrl},{set_name},{start[0]:.4f},{start[1]:.4f},{start[2]:.4f},'
                                f'{summ["rmse_mm"]:.3f},{summ["max_error_mm"]:.3f},{summ["steps"]},'
                                f'{summ["reached_end"]}')
        plot_compare(os.path.join(fig_dir, f'ilc_paper_case_{model}.png'), path_m,
                     {ILC_LABELS[c]: by_ctrl[c]['paper'][0][1] for c in by_ctrl},
                     f'paper ILC case {PAPER_ILC_START} on {model}')
        def rmse(ctrl):
            return [s['rmse_mm'] for s, _ in by_ctrl[ctrl]['grid'] + by_ctrl[ctrl]['off_grid']]
        for cost in EXPERT_COSTS:
            plot_rmse_scatter(os.path.join(fig_dir, f'ilc_vs_gmpc{tag(cost)}_{model}.png'), rmse('gmpc' + tag(cost)),
                              {ILC_LABELS[c + tag(cost)]: rmse(c + tag(cost)) for c in ('bc', 'dagger')},
                              ILC_LABELS['gmpc' + tag(cost)], f'47 starts (27 grid + 20 off-grid), {model}')
    with open(os.path.join(fig_dir, 'ilc_per_start.csv'), 'w') as f:
        f.write('\n'.join(rows) + '\n')
    demos, _, _ = load_demos(assets.shipped(assets.DEMONSTRATIONS))
    out['demonstrations'] = int(len(demos['state']))
    for cost in EXPERT_COSTS:
        _, dagger = load_ilc(ilc_file(for_cost(ILC_DAGGER, cost)))
        out['dagger' + tag(cost)] = {
            'rounds': len(dagger.meta.get('rounds', [])), 'demonstrations': dagger.meta.get('demonstrations'),
            'chosen_round': dagger.meta.get('chosen_round'),
            'grid_worst_ratio': [r.get('grid_worst_ratio') for r in dagger.meta.get('rounds', [])]}
    return out


ILC_LABELS = {'gmpc': 'G-MPC', 'bc': 'BC', 'dagger': 'DAgger', 'gmpc_contouring': 'G-MPC, contouring',
              'bc_contouring': 'BC, contouring demos', 'dagger_contouring': 'DAgger, contouring demos'}


def ilc_section(graph, ilc, fig_rel):
    s = ilc['summary']

    def agg(model, ctrl, set_name):
        v = np.array([x['rmse_mm'] for x in s[model][ctrl][set_name]])
        reached = sum(x['reached_end'] for x in s[model][ctrl][set_name])
        return v, reached

    lines = ['## ILC (Sec. 4.3)', '',
             f"Demonstrations: G-MPC ({ilc['expert']['mode']} mode, L = {ilc['expert']['lookahead_m'] * 1000:.0f} mm) "
             f"in closed loop on the FDM sim from the paper's 27 grid starts: {ilc['demonstrations']} "
             f"(s_k, p_ref,k+1, a*_k) tuples. BC: Table 3 (2 layers, 8 units, AdamW lr 0.1, batch 32, 1000 "
             f"epochs). DAgger: {ilc['dagger']['rounds']} rounds, each rolling the current ILC out from the grid "
             f"and 27 seeded random starts and labelling every visited state with G-MPC, retraining on all of "
             f"it; the policy kept is the round whose worst RMSE ratio to G-MPC over the grid is lowest (round "
             f"{ilc['dagger']['chosen_round']}, trained on {ilc['dagger']['demonstrations']} tuples; worst ratios by "
             f"round: {', '.join(fmt(v) for v in ilc['dagger']['grid_worst_ratio'])}). The look-ahead is 20 mm "
             'because the ILC imitates G-MPC: with Table 2\'s 50 mm G-MPC itself is ~10 mm off on the path '
             '(G-MPC section).', '',
             '### The paper\'s case', '',
             'The paper gives its ILC example (Fig. 7, 4.60 mm) without the start; we take the on-path start '
             f'{PAPER_ILC_START} (the only one of the paper\'s starts where a 4.6 mm RMSE is possible: the '
             'others begin 50 mm off the path). "graph" is ilc_node in the ROS graph (run_sim.py), "loop" the '
             'same controller without ROS; on the deterministic FDM sim they agree.', '',
             '| controller | FDM sim RMSE, graph (mm) | FDM sim, loop (mm) | plant, graph (mm) | plant, loop (mm) '
             '| paper (mm) |', '|---|---|---|---|---|---|']
    for ctrl, label in ILC_LABELS.items():
        g_f = graph.get(f'ilc_{ctrl}_fdm_paper', {}).get('rmse_mm')
        g_p = graph.get(f'ilc_{ctrl}_plant_paper', {}).get('rmse_mm')
        paper = '-' if ctrl.startswith('gmpc') else PAPER_ILC_MM
        label = f'{label} (demonstrator)' if ctrl.startswith('gmpc') else f'ILC, {label}'
        lines.append(f"| {label} | {fmt(g_f)} | {fmt(agg('fdm', ctrl, 'paper')[0][0])} | {fmt(g_p)} "
                     f"| {fmt(agg('plant', ctrl, 'paper')[0][0])} | {paper} |")
    lines += ['', f'![paper case, FDM sim]({fig_rel}/ilc_paper_case_fdm.png) '
              f'![paper case, plant]({fig_rel}/ilc_paper_case_plant.png)', '',
              '### 27 grid starts and 20 starts off the grid', '',
              'Off the grid: 20 seeded starts (seed 1000) in x 40-200 mm, y 320-480 mm, yaw ±20° (the grid spans '
              'x 50-150, y 350-450, yaw ±10°); DAgger\'s own rollouts used other seeds. RMSE in mm.', '',
              '| model | starts | controller | min | median | max | reached end | worst ratio to G-MPC |',
              '|---|---|---|---|---|---|---|---|']
    for model in MODELS:
        for set_name, label in (('grid', 'grid (27)'), ('off_grid', 'off grid (20)')):
            for group in map(tag, EXPERT_COSTS):
                ref, _ = agg(model, 'gmpc' + group, set_name)
                for ctrl in ('gmpc', 'bc', 'dagger'):
                    v, reached = agg(model, ctrl + group, set_name)
                    ratio = '-' if ctrl == 'gmpc' else f'{np.max(v / ref):.2f}'
                    lines.append(f'| {model} | {label} | {ILC_LABELS[ctrl + group]} | {fmt(v.min())} '
                                 f'| {fmt(np.median(v))} | {fmt(v.max())} | {reached}/{len(v)} | {ratio} |')
    lines += ['', 'DAgger against BC, start by start:', '']
    for model in MODELS:
        for set_name in ('grid', 'off_grid'):
            bc, _ = agg(model, 'bc', set_name)
            dg, _ = agg(model, 'dagger', set_name)
            worse = dg > bc
            lines.append(f'- {model}, {set_name.replace("_", " ")}: DAgger lower on {int(np.sum(dg < bc))}/{len(bc)} '
                         f'starts, higher on {int(np.sum(worse))} (by at most {fmt(np.max(dg - bc))} mm); mean '
                         f'{fmt(dg.mean())} against {fmt(bc.mean())} mm.')
    fdm_bc, _ = agg('fdm', 'bc', 'grid')
    fdm_dg, _ = agg('fdm', 'dagger', 'grid')
    ref, _ = agg('fdm', 'gmpc', 'grid')
    off_bc, _ = agg('fdm', 'bc', 'off_grid')
    off_dg, _ = agg('fdm', 'dagger', 'off_grid')
    off_ref, _ = agg('fdm', 'gmpc', 'off_grid')
    paper_ok = all(agg('fdm', c, 'paper')[0][0] <= PAPER_ILC_MM for c in ('bc', 'dagger'))
    lines += ['', 'Against the targets (FDM sim):', ''] + ilc_targets(
        paper_ok, list(fdm_bc), list(fdm_dg), list(ref), list(off_bc), list(off_dg), list(off_ref))
    lines += ['', f'![ILC against G-MPC, FDM sim]({fig_rel}/ilc_vs_gmpc_fdm.png) '
              f'![ILC against G-MPC, plant]({fig_rel}/ilc_vs_gmpc_plant.png)', '']
    lines += contouring_ilc_lines(agg, ilc) + [
              f'![ILC against the contouring G-MPC, FDM sim]({fig_rel}/ilc_vs_gmpc_contouring_fdm.png) '
              f'![ILC against the contouring G-MPC, plant]({fig_rel}/ilc_vs_gmpc_contouring_plant.png)', '',
              f'Every start: [{fig_rel}/ilc_per_start.csv]({fig_rel}/ilc_per_start.csv).', '']
    return lines


def contouring_ilc_lines(agg, ilc):
    """Issue 14, item 4: the ILC trained on the contouring G-MPC's demonstrations against the one trained on
    Algorithm 1's (L = 20 mm), on the grid and off it; the shipped default is the better on the FDM sim's grid."""
    lines = ['### Imitating the contouring G-MPC', '',
             'The same pipeline (`train_ilc --cost contouring`: demonstrations from the 27 grid starts, BC, '
             f"{ilc['dagger_contouring']['rounds']} DAgger rounds, round {ilc['dagger_contouring']['chosen_round']} "
             "kept) with the contouring G-MPC as the expert. The ILC's input is the same either way, GetRef's "
             'point 20 mm ahead (the contouring cost has no point ahead; the ILC still steers by one). '
             'Mean / median RMSE in mm, and the grid starts that reached the end:', '',
             '| model | starts | DAgger, L = 20 mm demos | DAgger, contouring demos | BC, L = 20 mm demos '
             '| BC, contouring demos |', '|---|---|---|---|---|---|']
    for model in MODELS:
        for set_name in ('paper', 'grid', 'off_grid'):
            cells = []
            for ctrl in ('dagger', 'dagger_contouring', 'bc', 'bc_contouring'):
                v, reached = agg(model, ctrl, set_name)
                cells.append(f'{fmt(v.mean())} / {fmt(np.median(v))} ({reached}/{len(v)})')
            lines.append(f"| {model} | {set_name.replace('_', ' ')} | " + ' | '.join(cells) + ' |')
    from fish_ilc.policy import load as load_ilc
    default_cost = load_ilc(ilc_file(ILC_DAGGER))[1].meta['expert'].get('cost', 'lookahead')   # ilc_node's default
    look, _ = agg('fdm', 'dagger', 'grid')
    cont, reached = agg('fdm', 'dagger_contouring', 'grid')
    better = reached == len(cont) and cont.mean() < look.mean()
    lower, _, _ = verdicts.count_lower(list(cont), list(look))
    lines += ['', f'On the FDM sim\'s grid the contouring demonstrations give a DAgger ILC that is '
              f"{'better' if better else 'not better'} (mean {fmt(cont.mean())} against {fmt(look.mean())} mm, lower "
              f"on {lower} of {len(cont)} starts). ilc_node loads `{ILC_DAGGER}` unless told otherwise: the ILC "
              f"trained on the {default_cost} G-MPC's demonstrations. BC as Table 3 "
              "trains it, on Algorithm 1's demonstrations, stays the reference row.", '']
    return lines


def ilc_targets(paper_ok, bc, dagger, gmpc, off_bc, off_dagger, off_gmpc):
    """The ILC target lines (grid: bc, dagger, gmpc; off the grid: off_*; RMSE in mm, start by start)."""
    dg_ratio, dg_where = verdicts.worst_ratio(dagger, gmpc)
    bc_ratio, bc_where = verdicts.worst_ratio(bc, gmpc)
    _, dg_higher, dg_excess = verdicts.count_lower(dagger, bc)
    _, ref_higher, ref_excess = verdicts.count_lower(gmpc, bc)
    off_lower, _, _ = verdicts.count_lower(off_dagger, off_bc)
    imitation = (f'The demonstrator itself, G-MPC, is higher than BC on {ref_higher} of {len(bc)} grid starts (by '
                 f'at most {fmt(ref_excess)} mm): a perfect imitation of G-MPC would miss this target too.'
                 if ref_higher else 'G-MPC is nowhere higher than BC.')
    return [
        f"- ≤ {PAPER_ILC_MM} mm on the paper's case: {verdicts.met(paper_ok)} by BC and DAgger.",
        f'- within 1.5× of G-MPC and reaching the end on every grid start: DAgger {verdicts.met(dg_ratio <= 1.5)} '
        f'(worst {dg_ratio:.2f}×, where G-MPC has {fmt(dg_where)} mm), BC {verdicts.met(bc_ratio <= 1.5)} (worst '
        f'{bc_ratio:.2f}×, where G-MPC has {fmt(bc_where)} mm).',
        f'- DAgger no worse than BC on any grid start: {verdicts.met(dg_higher == 0)} (higher on {dg_higher} of '
        f'{len(bc)}, by at most {fmt(dg_excess)} mm). ' + imitation,
        f"- DAgger better off the grid (G-MPC's own mean there is {fmt(float(np.mean(off_gmpc)))} mm, about the best "
        f'an imitator can do): mean {fmt(float(np.mean(off_dagger)))} against {fmt(float(np.mean(off_bc)))} mm, '
        f'median {fmt(float(np.median(off_dagger)))} against {fmt(float(np.median(off_bc)))} mm, lower on '
        f'{off_lower} of {len(off_bc)} starts: {verdicts.compare(off_dagger, off_bc)}.']


def real_section(graph, fig_rel):
    lines = ['## The lab graph against the emulated robot', '',
             'tracker_node → controller → bridge_node as in the lab, against robot_emulator (the robot\'s '
             'firmware on a pty, swimming the reference plant in real time) and camera_emulator (the synthetic '
             'overhead camera rendering the plant at 30 Hz; lens and tank calibrated as in a lab, from rendered '
             'checkerboards and the corner markers). G-MPC in fast mode with L = 20 mm; the shipped DAgger ILC. '
             '"plant sim" is the same controller on run_sim.py\'s plant simulation (lockstep, the plant\'s own '
             'measurement noise instead of the camera). Target: the emulated graph reaches the end from every '
             'start with an RMSE within 2× of the plant sim.', '',
             '| controller | start | plant sim RMSE (mm) | emulated RMSE (mm) | ratio | emulated steps / reached '
             '| emulated wall (s) |', '|---|---|---|---|---|---|---|']
    for ctrl in ('gmpc', 'ilc'):
        for start in STARTS:
            sim = graph.get(f'real_{ctrl}_plantsim_{start}', {})
            emu = graph.get(f'real_{ctrl}_emulated_{start}', {})
            ratio = (emu.get('rmse_mm', float('nan')) / sim['rmse_mm']) if sim.get('rmse_mm') else float('nan')
            lines.append(f"| {'G-MPC' if ctrl == 'gmpc' else 'ILC'} | {start} | {fmt(sim.get('rmse_mm'))} "
                         f"| {fmt(emu.get('rmse_mm'))} | {fmt(ratio)} | {emu.get('steps', '-')} / "
                         f"{'yes' if emu.get('reached_end') else 'no'} | {fmt(emu.get('wall_s'), 0)} |")
    pairs = [(graph[f'real_{c}_emulated_{s}'], graph[f'real_{c}_plantsim_{s}']) for c in ('gmpc', 'ilc')
             for s in STARTS
             if f'real_{c}_emulated_{s}' in graph and graph.get(f'real_{c}_plantsim_{s}', {}).get('rmse_mm')]
    if pairs:
        lines += ['', verdicts.within([e['rmse_mm'] / p['rmse_mm'] for e, p in pairs], 2.0,
                                      [bool(e.get('reached_end')) for e, _ in pairs])]
    lines.append('')
    for ctrl in ('gmpc', 'ilc'):
        imgs = ' '.join(f'![{ctrl} emulated {s}]({fig_rel}/real_{ctrl}_emulated_{s}.png)' for s in STARTS)
        lines += [f'{"G-MPC" if ctrl == "gmpc" else "ILC"}, emulated lab graph ({", ".join(STARTS)}):', '', imgs, '']
    stops = [max(graph[k]['stop_seconds'].values()) for k in graph
             if k.startswith('real_') and 'stop_seconds' in graph[k]]
    if stops:
        lines += [f'Every node of every emulated run stopped on SIGINT in at most {max(stops):.2f} s.', '']
    return lines


def live_section(bench_dir):
    """The lab graph live: bench/latency.py and bench/lab_soak.py's last JSON (not rerun here)."""
    def load(name):
        path = os.path.join(bench_dir, f'{name}.json')
        if not os.path.exists(path):
            return None
        with open(path) as f:
            data = json.load(f)
        return harness.figures(data)

    latency, quiet, loaded = load('latency'), load('lab_soak'), load('lab_soak_loaded')
    if not (latency or quiet or loaded):
        return []
    lines = ['## Live: latency and soak of the lab graph', '',
             'The emulated lab graph in real time, from the README\'s lab command (`run_real.py --emulate`, its '
             'own camera calibration included). Figures from the last runs of `bench/latency.py --json '
             'bench/results/latency.json` and `bench/lab_soak.py --json bench/results/lab_soak.json [--runs 5 '
             '--load --json bench/results/lab_soak_loaded.json]`; "loaded" is one busy-loop process per core.', '']
    if latency:
        lines += ['| condition | controller | stamp → wire median (ms) | p99 (ms) | steps |', '|---|---|---|---|---|']
        for cond, r in latency.items():
            for ctrl, c in r.get('controllers', {'gmpc': r}).items():
                w = c['stamp_to_wire_ms']
                lines.append(f"| {cond} | {'G-MPC' if ctrl == 'gmpc' else 'ILC'} | {fmt(w['median'], 1)} "
                             f"| {fmt(w['p99'], 1)} | {w['n']} |")
        lines += ['', 'Per stage, median / p99 in ms (G-MPC; bench/README.md says what each stage holds):', '',
                  '| stage | ' + ' | '.join(latency) + ' |', '|---|' + '---|' * len(latency)]
        names = list(next(iter(latency.values()))['stages'])
        for name in names:
            cells = [f"{fmt(r['stages'][name]['median'], 1)} / {fmt(r['stages'][name]['p99'], 1)}"
                     for r in latency.values()]
            lines.append(f"| {name.removesuffix('_ms')} | " + ' | '.join(cells) + ' |')
        q = latency.get('quiet', {}).get('stamp_to_wire_ms')
        if q:
            met = q['median'] <= 20 and q['p99'] <= 50
            lines += ['', f"Target, quiet: stamp → wire median ≤ 20 ms and p99 ≤ 50 ms: "
                          f"{verdicts.met(met)} (G-MPC {fmt(q['median'], 1)} / {fmt(q['p99'], 1)} ms)."]
        lines.append('')
    for name, soak, target in (('quiet', quiet, 10), ('loaded', loaded, 5)):
        if not soak:
            continue
        n = soak['of']
        lines += [f"Soak, {name}: reached the end {soak['reached_end']}/{n} (target {target}/{target}), RMSE within "
                  f"2× of the plant simulation from the same start {soak['within_2x']}/{n} (worst ratio "
                  f"{fmt(soak['worst_rmse_ratio'])}), every node stopped on SIGINT with exit 0 within 2 s in "
                  f"{soak['clean_stops']}/{n} runs (slowest stop {fmt(soak['slowest_stop_s'])} s).", '',
                  '| run | controller | start | reached | steps | RMSE (mm) | plant sim (mm) | ratio '
                  '| slowest stop (s) |',
                  '|---|---|---|---|---|---|---|---|---|']
        for k, r in enumerate(soak['runs'], 1):
            lines.append(f"| {k} | {'G-MPC' if r['controller'] == 'gmpc' else 'ILC'} | {r['start']} | "
                         f"{'yes' if r['reached_end'] else 'no (' + str(r['end_reason']) + ')'} | {r['steps']} | "
                         f"{fmt(r['rmse_mm'])} | {fmt(r['plant_rmse_mm'])} | {fmt(r['rmse_ratio'])} | "
                         f"{fmt(r['max_stop_s'])} |")
        lines.append('')
    return lines


def previous_sections(doc):
    """{heading prefix: lines} of the '## ' sections of an existing results doc."""
    if not os.path.exists(doc):
        return {}
    out, current = {}, None
    for line in open(doc).read().splitlines():
        if line.startswith('## '):
            current = next((p for p in ('## G-MPC', '## Three robots', '## ILC', '## The lab graph', '## Live')
                            if line.startswith(p)), None)
            if current:
                out[current] = []
        if current:
            out[current].append(line)
    for block in out.values():
        if block[-1] != '':
            block.append('')
    return out


def render(results, doc, header, sections, bench_dir):
    """The text of docs/results.md from the results (results.json's dict): each section from its data,
    else (no data) the section as the current doc has it; 'live' from bench_dir when asked for."""
    lines = ['# Results', '', header, '']
    kept = previous_sections(doc)
    if any(name in results['graph'] for name, *_ in graph_cases(['gmpc'])):
        lines += gmpc_section(results['graph'], 'results')
    else:
        lines += kept.get('## G-MPC', [])
    if results.get('robots') or any(k.startswith(three_robots.PREFIX) for k in results['graph']):
        lines += three_robots.section(results['graph'], results.get('robots'), 'results')
    else:
        lines += kept.get('## Three robots', [])
    if results.get('ilc'):
        lines += ilc_section(results['graph'], results['ilc'], 'results')
    else:
        lines += kept.get('## ILC', [])
    if any(k.startswith('real_') for k in results['graph']):
        lines += real_section(results['graph'], 'results')
    else:
        lines += kept.get('## The lab graph', [])
    lines += live_section(bench_dir) if 'live' in sections else kept.get('## Live', [])
    return '\n'.join(lines)


def previous_header(doc):
    """The 'Generated by' line of the current doc (what was run when), or None."""
    if not os.path.exists(doc):
        return None
    return next((line for line in open(doc).read().splitlines() if line.startswith('Generated by')), None)


def main(argv=None):
    ap = startup.parser(__doc__)
    ap.add_argument('--sections', default='gmpc,robots,ilc,real,live',
                    help='comma-separated: gmpc, robots (robots-loop: its ROS-free part only), ilc, real, live')
    ap.add_argument('--jobs', type=startup.number(int, lo=1), default=2,
                    help='episodes run at once (default 2: one per core; on a Ray cluster: its CPUs)')
    ap.add_argument('--executor', type=executor_spec, default='local',
                    help="where the episodes run: 'local' (this machine's pool, default), 'ray' (a Ray started "
                         "here, loopback only), 'ray://HOST:PORT' or HOST:PORT (a Ray cluster)")
    ap.add_argument('--out', default=os.path.join('out', 'results'), type=startup.writable_dir)
    ap.add_argument('--doc', default=os.path.join('docs', 'results.md'), type=startup.writable_file)
    ap.add_argument('--only', default='', help='run only graph cases whose name contains this text or one of these '
                    "comma-separated texts (and robots loop episodes whose key robot|model|objective|path|start does, "
                    "e.g. 'slow|plant|')")
    # the cases take domains domain_base + 0 .. + 39 (DOMAINS_PER_HOST), the lab graph's + 40 .. + 59
    ap.add_argument('--domain-base', type=startup.number(int, lo=0, hi=MAX_DOMAIN_ID - 60), default=60,
                    help='first ROS_DOMAIN_ID used')
    ap.add_argument('--set', action='append', default=[], help='extra run_sim.py --set for every case')
    ap.add_argument('--no-run', action='store_true',
                    help='run nothing: rewrite --doc from --out/results.json and the bench JSON (the text, with '
                         'its verdicts, from the data as it is)')
    args = ap.parse_args(argv)
    sections = [x.strip() for x in args.sections.split(',') if x.strip()]
    unknown = set(sections) - {'gmpc', 'robots', 'robots-loop', 'ilc', 'real', 'live'}
    if unknown:
        ap.error(f'unknown sections {sorted(unknown)}')
    results_file = os.path.join(args.out, 'results.json')
    if args.no_run and not os.path.isfile(results_file):
        ap.error(f'--no-run rewrites --doc from {results_file}, which does not exist (run without --no-run, or '
                 'give --out)')
    results = {'graph': {}, 'ilc': None, 'robots': None}
    if os.path.exists(results_file):
        with open(results_file) as f:
            old = json.load(f)             # sections not rerun keep their last results
        results.update(old if 'graph' in old else {'graph': old})
    bench_dir = os.path.join('bench', 'results')
    if args.no_run:
        header = previous_header(args.doc) or 'Generated by `make results`. Per-run summaries are in out/results/.'
        text = render(results, args.doc, header, ['live'], bench_dir)   # (reads the doc it replaces)
        with open(args.doc, 'w') as f:
            f.write(text)
        print(f'wrote {args.doc} (from {results_file}; nothing rerun)')
        return 0
    signal.signal(signal.SIGTERM, _interrupt)        # as Ctrl-C: stop the episodes, keep what finished
    try:
        return run(args, sections, results, results_file, bench_dir)
    except KeyboardInterrupt:
        EPISODES.stop()
        print(f'{ap.prog}: interrupted; the graph episodes that finished are in {results_file} (`--no-run` '
              f'rewrites {args.doc} from them), their files in {args.out}', file=sys.stderr, flush=True)
        return startup.INTERRUPTED



def _interrupt(signum, frame):
    raise KeyboardInterrupt


def save(results, results_file):
    """results.json, replaced whole (never half-written)."""
    tmp = results_file + '.tmp'
    with open(tmp, 'w') as f:
        json.dump(results, f, indent=2)
    os.replace(tmp, results_file)


def run(args, sections, results, results_file, bench_dir):
    """Run the chosen sections, saving results.json after every graph episode; then the plots and the doc."""
    with make_executor(args.executor, args.jobs) as executor:
        return run_on(executor, args, sections, results, results_file, bench_dir)


def run_on(executor, args, sections, results, results_file, bench_dir):
    ros_env()                           # (a clear error here when there is no install)
    out_root = os.path.abspath(args.out)
    os.makedirs(out_root, exist_ok=True)
    fig_dir = os.path.join(os.path.dirname(args.doc), 'results')
    os.makedirs(fig_dir, exist_ok=True)
    only = args.only.split(',')
    todo = [c for c in graph_cases(sections) if any(o in c[0] for o in only)]
    extra = [x for s in args.set for x in ('--set', s)]
    t0 = time.monotonic()

    def finished(name, summary, files, commit, host):
        keep_files(out_root, name, files)
        results['graph'][name] = dict(summary, commit=commit, host=host)
        save(results, results_file)
        tqdm.write(f"{name}: RMSE {fmt(summary['rmse_mm'])} mm, {summary['steps']} steps, "
                   f"reached {summary['reached_end']}, {summary['case_wall_s']:.0f} s")

    tasks = [(name, arguments, out_root, args.domain_base, DOMAINS_PER_HOST, extra, None)
             for name, _, arguments in todo]
    for done in executor.as_completed(graph_episode, tasks, desc='episodes', init=(warm_up_kernels,), threads=True):
        finished(*done.value, done.commit, done.host)
    if 'real' in sections:              # real time, one at a time, on this machine
        from fish_emulation.lens import emulated_calibration
        calibration, _ = emulated_calibration(os.path.join(out_root, 'calibration'), seed=0)
        todo_real = [c for c in real_cases(calibration) if any(o in c[0] for o in only)]
        local = make_executor('local', 1)
        real_tasks = [(name, arguments, out_root, args.domain_base + 40, 20, [], script)
                      for name, script, arguments in todo_real]
        for done in local.as_completed(graph_episode, real_tasks, desc='lab-graph episodes'):
            finished(*done.value, done.commit, done.host)
        todo += todo_real
    if 'robots' in sections or 'robots-loop' in sections:
        loop = three_robots.run_loop(executor, only)
        if args.only and results.get('robots'):          # a part rerun: the other episodes keep their results
            for k in ('summaries', 'trajectories'):
                loop[k] = {**results['robots'][k], **loop[k]}
        results['robots'] = dict(loop, speed_ratios=three_robots.speed_ratios())
        three_robots.write_csv(results['robots']['summaries'],
                               os.path.join(fig_dir, f'{three_robots.PREFIX}per_start.csv'))
    if 'ilc' in sections:
        results['ilc'] = ilc_in_process(fig_dir)
    minutes = (time.monotonic() - t0) / 60
    # where and how long: results.json only (the doc is the same from any executor or host)
    results['last_run'] = {'sections': sections, 'graph_episodes': len(todo), 'minutes': round(minutes, 1),
                           'executor': args.executor, 'jobs': executor.jobs, 'commit': code_commit(), 'host': host()}
    save(results, results_file)
    if results.get('robots'):
        three_robots.plots(args.out, results['robots'], fig_dir)
    for name in results['graph']:
        if name.startswith(three_robots.PREFIX):
            continue        # the section draws its objectives together (three_robots.plots)
        png = os.path.join(args.out, name, 'trajectory.png')
        if os.path.exists(png):
            shutil.copy(png, os.path.join(fig_dir, f'{name}.png'))
    header = (f'Generated by `make results` (last run {time.strftime("%Y-%m-%d")}: sections {", ".join(sections)}, '
              f'{len(todo)} graph episodes'
              + ('' if set(sections) >= {'gmpc', 'ilc', 'real'} else '; the other sections are from earlier runs')
              + '). Per-run summaries are in out/results/.')
    text = render(results, args.doc, header, sections, bench_dir)   # (reads the doc it replaces)
    with open(args.doc, 'w') as f:
        f.write(text)
    print(f'wrote {args.doc} ({len(todo)} graph episodes in {minutes:.1f} min, --executor {args.executor})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
