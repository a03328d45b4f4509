#!/usr/bin/env python3
"""Regenerate docs/results.md: the paper's G-MPC table (Sec. 4.2) reproduced with the ROS graph.

    python ros2_ws/results.py [--jobs 2] [--out out/results] [--doc docs/results.md]

Every case is one run_sim.py episode (separate node processes, its own ROS domain), G-MPC as in
Algorithm 1 (cold start, N = 1000), on the learned-FDM simulation and on the reference plant,
from the paper's three starts, with Table 2's look-ahead L = 50 mm and with L = 20 mm.
"""

import argparse
import concurrent.futures
import json
import os
import shutil
import subprocess
import sys
import time

from tqdm import tqdm

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
RUN_SIM = os.path.join(HERE, 'run_sim.py')
PAPER_GMPC_MM = {'above': 13.16, 'on': 0.62, 'below': 11.13}
STARTS = ('above', 'on', 'below')
MODELS = ('fdm', 'plant')
LOOKAHEADS = {'L50': 0.05, 'L20': 0.02}


def cases():
    for look in LOOKAHEADS:
        for model in MODELS:
            for start in STARTS:
                yield f'gmpc_{look}_{model}_{start}', look, model, start


def run_case(name, look, model, start, out_root, domain_id, extra):
    out = os.path.join(out_root, name)
    cmd = [sys.executable, RUN_SIM, '--controller', 'gmpc', '--model', model, '--start', start, '--out', out,
           '--domain-id', str(domain_id), '--quiet', '--set', 'gmpc_node.mode=faithful',
           '--set', f'gmpc_node.lookahead={LOOKAHEADS[look]}', *extra]
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    summary_file = os.path.join(out, 'summary.json')
    if not os.path.exists(summary_file):
        raise RuntimeError(f'{name} wrote no summary (exit {r.returncode}):\n{r.stderr[-3000:]}')
    with open(summary_file) as f:
        summary = json.load(f)
    summary['case_wall_s'] = time.monotonic() - t0
    return name, summary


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
              'stops paying and the cross-track error goes. The paper does not give its robot\'s per-step '
              'travel; its 0.62 mm on-path result suggests its robot reached L within a step.', '']
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--jobs', type=int, default=2, help='episodes run at once (default 2: one per core)')
    ap.add_argument('--out', default=os.path.join(ROOT, 'out', 'results'))
    ap.add_argument('--doc', default=os.path.join(ROOT, 'docs', 'results.md'))
    ap.add_argument('--only', default='', help='run only cases whose name contains this text')
    ap.add_argument('--domain-base', type=int, default=60, help='first ROS_DOMAIN_ID used')
    ap.add_argument('--set', action='append', default=[], help='extra run_sim.py --set for every case')
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    todo = [c for c in cases() if args.only in c[0]]
    extra = [x for s in args.set for x in ('--set', s)]
    results = {}
    results_file = os.path.join(args.out, 'results.json')
    if os.path.exists(results_file) and args.only:
        with open(results_file) as f:
            results = json.load(f)   # a partial rerun keeps the other cases
    t0 = time.monotonic()
    with concurrent.futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(run_case, *c, args.out, args.domain_base + i, extra) for i, c in enumerate(todo)]
        for fut in tqdm(concurrent.futures.as_completed(futures), total=len(futures), desc='episodes'):
            name, summary = fut.result()
            results[name] = summary
            tqdm.write(f"{name}: RMSE {fmt(summary['rmse_mm'])} mm, {summary['steps']} steps, "
                       f"reached {summary['reached_end']}, {summary['case_wall_s']:.0f} s")
    with open(results_file, 'w') as f:
        json.dump(results, f, indent=2)
    fig_dir = os.path.join(os.path.dirname(args.doc), 'results')
    os.makedirs(fig_dir, exist_ok=True)
    for name in results:
        png = os.path.join(args.out, name, 'trajectory.png')
        if os.path.exists(png):
            shutil.copy(png, os.path.join(fig_dir, f'{name}.png'))
    lines = ['# Results', '',
             f'Generated by `make results` ({time.strftime("%Y-%m-%d")}, {len(todo)} episodes in '
             f'{(time.monotonic() - t0) / 60:.1f} min on this machine). Every number below comes from '
             '`ros2_ws/run_sim.py` runs of the ROS graph; per-run summaries are in out/results/.', '']
    lines += gmpc_section(results, 'results')
    with open(args.doc, 'w') as f:
        f.write('\n'.join(lines))
    print(f'wrote {args.doc}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
