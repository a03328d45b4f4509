#!/usr/bin/env python3
"""Soak of the lab graph: the README's lab command, again and again, quiet or under load.

    python bench/lab_soak.py [--json FILE] [--quick] [--runs 10] [--load]

Run k is `run_real.py --emulate --controller C --start S` (G-MPC with --set gmpc_node.lookahead=0.02,
as README shows; the ILC with the look-ahead it was trained with), its own camera calibration
included, cycling through both controllers and the paper's three starts. Each combination is also
run once on the plant simulation (run_sim.py --model plant, before any load) for the RMSE ratio.
With --load one busy-loop process per core runs during the lab runs (started and stopped here).

Per run: reached_end, end_reason, steps, RMSE and its ratio to the plant simulation from the same
start, wall time, and every node's exit code and seconds from SIGINT to exit. Targets (issue 12):
reaches the end 10/10 quiet and 5/5 loaded, RMSE within 2x of the plant simulation, every node
stopping on SIGINT within 2 s with exit 0. --quick: 2 runs (G-MPC and ILC from above, each next to
its plant simulation), the same checks, with one camera calibration for both lab runs
(_bench.lab_calibration) instead of each run's own.
"""

import contextlib
import itertools
import os
import tempfile

import _bench

COMBOS = list(itertools.product(('above', 'on', 'below'), ('gmpc', 'ilc')))


def parser():
    ap = _bench.parser(__doc__, '2 lab runs instead of 10: G-MPC and ILC from above, each next to its plant sim')
    ap.add_argument('--runs', type=int, default=None, help='lab runs (default 10, --quick 2)')
    ap.add_argument('--load', action='store_true', help='one busy loop per core during the lab runs')
    ap.add_argument('--domain-id', type=int, default=88)
    return ap


def main(argv=None):
    args = parser().parse_args(argv)
    session = _bench.Session('lab_soak', args, argv)
    runs_wanted = args.runs or (2 if args.quick else 10)
    plan = [COMBOS[k % len(COMBOS)] for k in range(runs_wanted)]
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        extra = ('--calibration', _bench.lab_calibration(tmp)) if args.quick else ()
        plant = {}
        for start, controller in sorted(set(plan)):
            code, summary, err = _bench.run(_bench.plant_command(controller, start, os.path.join(
                tmp, f'plant_{controller}_{start}'), args.domain_id), timeout=600)
            plant[(controller, start)] = summary['rmse_mm'] if summary and summary.get('reached_end') else None
            print(f'plant sim {controller} {start}: RMSE {plant[(controller, start)]} mm' +
                  ('' if code == 0 else f' (exit {code})\n{err}'))
        with _bench.busy_load() if args.load else contextlib.nullcontext(0) as loops:
            for k, (start, controller) in enumerate(plan):
                out = os.path.join(tmp, f'lab{k}')
                code, s, err = _bench.run(_bench.lab_command(controller, start, out, args.domain_id, extra),
                                          timeout=900)
                s = s or {}
                ref = plant[(controller, start)]
                row = {'controller': controller, 'start': start, 'exit': code,
                       'reached_end': bool(s.get('reached_end')),
                       'end_reason': s.get('end_reason'), 'steps': s.get('steps'), 'rmse_mm': s.get('rmse_mm'),
                       'plant_rmse_mm': ref, 'wall_s': s.get('wall_s'),
                       'rmse_ratio': round(s['rmse_mm'] / ref, 3) if ref and s.get('rmse_mm') else None,
                       'exit_codes': s.get('exit_codes'), 'stop_seconds': s.get('stop_seconds')}
                stops = (row['stop_seconds'] or {}).values()
                row['max_stop_s'] = max(stops) if stops else None
                row['clean_stop'] = bool(row['exit_codes']) and set(row['exit_codes'].values()) == {0} and \
                    row['max_stop_s'] is not None and row['max_stop_s'] <= 2.0
                runs.append(row)
                print(f'run {k + 1}/{len(plan)} {controller} {start}: reached_end {row["reached_end"]} '
                      f'({row["end_reason"]}), {row["steps"]} steps, RMSE {row["rmse_mm"]} mm (plant {ref}, ratio '
                      f'{row["rmse_ratio"]}), slowest stop {row["max_stop_s"]} s, exit codes '
                      f'{sorted(set((row["exit_codes"] or {}).values()))}' + ('' if code == 0 else f'\n{err}'))
    ratios = [r['rmse_ratio'] for r in runs if r['rmse_ratio'] is not None]
    result = {'load': bool(args.load), 'busy_loops': loops if args.load else 0, 'runs': runs,
              'reached_end': sum(r['reached_end'] for r in runs), 'of': len(runs),
              'worst_rmse_ratio': max(ratios) if ratios else None,
              'within_2x': sum(r is not None and r <= 2.0 for r in (x['rmse_ratio'] for x in runs)),
              'clean_stops': sum(r['clean_stop'] for r in runs),
              'slowest_stop_s': max((r['max_stop_s'] for r in runs if r['max_stop_s'] is not None), default=None)}
    print(f'{"loaded" if args.load else "quiet"}: reached the end {result["reached_end"]}/{len(runs)}, RMSE within 2x '
          f'of the plant sim {result["within_2x"]}/{len(runs)} (worst ratio {result["worst_rmse_ratio"]}), clean '
          f'stops (exit 0, <= 2 s) {result["clean_stops"]}/{len(runs)}, slowest stop {result["slowest_stop_s"]} s')
    session.write(args.json, result)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
