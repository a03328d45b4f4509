"""Data collection on the reference plant, as in Sec. 4.1: random on-times, chained episodes.

The robot swims on from step to step as a real one does; when it comes within `wall_margin` of a
wall (or an episode reaches its step cap) it is picked up and put back at a random pose away from
the walls, at rest. Every state is what the tracker measures (the plant's measurement noise), and
tuples whose step touched a wall are dropped. Output: the data set format of fish_core.dataset.

    collect_dataset --out dataset.npz --tuples 300 --on-time-range 0.2,0.9 --seed 0 [--robot slow]

--robot picks the plant variant (fish_fdm_sim.plant.ROBOTS, PLANT.md); the data set's meta names it.
"""

import argparse
import math
import sys

import numpy as np
from tqdm import tqdm

from fish_core import dataset, startup
from fish_core.frames import body_twist_to_world_state, relative_state, world_to_robot
from fish_core.limits import PAPER_ON_TIME_RANGE_S, check_on_time_range
from fish_core.tank import TANK_SIZE_M, near_wall, random_pose_away_from_walls
from fish_core.units import s_to_ms, state_si_to_paper

from .plant import DEFAULT_ROBOT, ROBOTS, Plant, PlantParams


def collect(n_tuples=300, on_time_range_s=PAPER_ON_TIME_RANGE_S, seed=0, wall_margin_m=0.08,
            max_episode_steps=60, params=None, progress=True):
    """Run the plant with random actions; return (arrays for fish_core.dataset.save, meta)."""
    lo, hi = check_on_time_range(*on_time_range_s, names=('on-time min', 'on-time max'))
    params = params or PlantParams()
    if hi > params.max_on_time_s:
        raise ValueError(f'on-time max {hi} s exceeds the plant limit {params.max_on_time_s} s')
    rng = np.random.default_rng(seed)
    plant = Plant(params, seed=int(rng.integers(2**31)))
    rows = {k: [] for k in dataset.ARRAYS}
    episode, steps_in_episode, dropped = -1, max_episode_steps, 0
    pose = twist = None
    bar = tqdm(total=n_tuples, desc='collecting', unit='tuple', disable=not progress)
    while len(rows['state']) < n_tuples:
        if steps_in_episode >= max_episode_steps or near_wall(pose, wall_margin_m, params.tank_size_m):
            episode += 1
            steps_in_episode = 0
            pose, twist = plant.reset(random_pose_away_from_walls(rng, wall_margin_m, params.tank_size_m))
        action = rng.uniform(lo, hi, size=2)
        result = plant.step(*action)
        steps_in_episode += 1
        world = state_si_to_paper(body_twist_to_world_state(pose, twist))
        pose, twist = result.measured_pose, result.measured_twist
        if result.wall_contact:
            dropped += 1
            continue
        next_world = state_si_to_paper(body_twist_to_world_state(pose, twist))
        for k, v in (('state', world_to_robot(world)), ('action', s_to_ms(action)),
                     ('next_state', relative_state(world, next_world)), ('world_state', world),
                     ('next_world_state', next_world), ('duration_ms', s_to_ms(result.duration_s)),
                     ('episode', episode)):
            rows[k].append(v)
        bar.update(1)
    bar.close()
    arrays = {k: np.array(v) for k, v in rows.items()}
    meta = {'source': 'reference plant (fish_fdm_sim.plant)', 'seed': seed,
            'on_time_range_ms': [s_to_ms(lo), s_to_ms(hi)], 'wall_margin_m': wall_margin_m,
            'max_episode_steps': max_episode_steps, 'episodes': episode + 1,
            'dropped_wall_contact': dropped, 'plant_params': params.as_dict(),
            'robot': next((name for name, p in ROBOTS.items() if p == params), None)}
    return arrays, meta


def _range(text):
    try:
        lo, hi = (float(v) for v in text.split(','))
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected MIN,MAX in seconds, got {text!r}') from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise argparse.ArgumentTypeError(f'expected finite MIN,MAX in seconds, got {text!r}')
    return lo, hi


def main(argv=None):
    ap = startup.parser(__doc__)
    ap.add_argument('--out', required=True, type=startup.writable_file, help='data set file to write (.npz)')
    ap.add_argument('--tuples', type=startup.number(int, lo=1), default=300,
                    help='number of (s, a, s\') tuples (default 300)')
    ap.add_argument('--on-time-range', type=_range, default=PAPER_ON_TIME_RANGE_S, metavar='MIN,MAX',
                    help='uniform on-time range per coil in seconds (default %s,%s)' % PAPER_ON_TIME_RANGE_S)
    ap.add_argument('--seed', type=startup.number(int, lo=0), default=0)
    # a restart pose is drawn at least wall_margin + 5 cm from every wall (tank.random_pose_away_from_walls)
    ap.add_argument('--wall-margin', type=startup.number(lo=0.0, below=TANK_SIZE_M / 2 - 0.05), default=0.08,
                    help='restart closer than this to a wall (m)')
    ap.add_argument('--max-episode-steps', type=startup.number(int, lo=1), default=60)
    ap.add_argument('--robot', choices=tuple(ROBOTS), default=DEFAULT_ROBOT,
                    help='plant variant (PLANT.md, Robot variants; default: the reference plant)')
    args = ap.parse_args(argv)
    try:
        arrays, meta = collect(args.tuples, args.on_time_range, args.seed, args.wall_margin,
                               args.max_episode_steps, ROBOTS[args.robot])
    except ValueError as e:          # the on-time range (empty, or beyond the plant's limit)
        ap.error(f'--on-time-range {e}')
    try:
        dataset.save(args.out, arrays, meta)
    except OSError as e:
        return startup.fatal(f'{ap.prog}: {startup.write_error("--out", args.out, e)}')
    print(f'wrote {len(arrays["state"])} tuples of the {args.robot} robot from {meta["episodes"]} episodes to '
          f'{args.out} (sha256 {dataset.file_sha256(args.out)[:12]}, {meta["dropped_wall_contact"]} dropped at walls)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
