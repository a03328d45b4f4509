"""G-MPC demonstrations for the ILC (Sec. 4.3), and the closed-loop rollouts DAgger needs. No ROS.

G-MPC runs in closed loop on the learned-FDM simulation from a set of starts on the target path;
at every step it records s_k (world, paper units), p_ref,k+1 (the GetRef point of s_k) and the
first optimised action a*_k. Episodes run in parallel worker processes, or on an executor passed in
(fish_experiments.executors: the local pool or Ray; this package does not import it).

Demonstration file (.npz, N records):

| array     | shape  | units                       | meaning                                        |
|-----------|--------|-----------------------------|------------------------------------------------|
| state     | (N, 6) | mm, mm, rad, mm/s, mm/s, rad/s (tank frame) | s^W_k                             |
| reference | (N, 3) | mm, mm, rad (tank frame)    | p_ref,k+1 chosen by GetRef at s_k               |
| features  | (N, 6) | see fish_ilc.policy.FEATURES | the ILC's robot-frame input                   |
| action    | (N, 2) | ms                          | a*_k, G-MPC's first action                      |
| episode   | (N,)   | -                           | index into `starts`                             |
| round     | (N,)   | -                           | 0: G-MPC's own episodes; r >= 1: DAgger round r |
| starts    | (E, 3) | m, m, rad                   | the start pose of each episode                  |
| meta      | ()     | JSON                        | FDM file and hash, G-MPC settings, path, seeds  |
"""

import concurrent.futures
import contextlib
import json
import math
import multiprocessing
import signal
import threading
from dataclasses import asdict, dataclass, field

import numpy as np
from tqdm import tqdm

from fish_core import dataset, fdm
from fish_core.closed_loop import MAX_STEPS, run_episode
from fish_core.path import bezier_path, get_ref
from fish_core.planning import SHELL
from fish_core.units import getref_si_to_paper, pose_si_to_paper, s_to_ms, state_si_to_paper
from fish_fdm_sim.simulator import FdmRobot, PlantRobot
from fish_gmpc.controller import GMPC, GmpcController

from .policy import features

FORMAT = 'fish-ilc-demos/1'
# the paper's grid (Sec. 4.3): x 50-150 mm, y 350-450 mm in 50 mm steps, yaw -pi/18, 0, pi/18
GRID_X = (0.05, 0.10, 0.15)
GRID_Y = (0.35, 0.40, 0.45)
GRID_YAW = (-math.pi / 18, 0.0, math.pi / 18)
# starts off the grid: a wider box around it (m, m, rad)
OFF_GRID_BOX = ((0.04, 0.20), (0.32, 0.48), (-math.pi / 9, math.pi / 9))
PAPER_CASE = (0.10, 0.40, 0.0)   # the ILC example we compare with the paper's 4.60 mm (docs/method.md)
# how the demonstrating G-MPC differs from gmpc_node's defaults (fish_gmpc.controller.GMPC): a look-ahead
# within one step of this robot (docs/results.md)
EXPERT_GMPC = {'lookahead': 0.02}


def grid_starts():
    return [(x, y, yaw) for x in GRID_X for y in GRID_Y for yaw in GRID_YAW]


def random_starts(n, seed, box=OFF_GRID_BOX):
    rng = np.random.default_rng(seed)
    return [tuple(float(rng.uniform(lo, hi)) for lo, hi in box) for _ in range(n)]


@dataclass(frozen=True)
class ExpertSettings:
    """The G-MPC that demonstrates: its SI parameters (fish_gmpc.controller.GMPC, as on gmpc_node) and the
    episodes it runs."""
    fdm_file: str
    gmpc: dict = field(default_factory=lambda: dict(EXPERT_GMPC))
    max_steps: int = MAX_STEPS
    goal_tolerance: float = SHELL['goal_tolerance'].default

    def values(self):
        """All G-MPC parameter values, checked (ValueError if bad)."""
        return GMPC.check(self.gmpc)

    @property
    def mode(self):
        return self.values()['mode']

    @property
    def lookahead_m(self):
        return self.values()['lookahead']

    @property
    def heading_weight_m2(self):
        return self.values()['heading_weight']


def record(path_mm, state_si, step, getref):
    """(s^W_k, p_ref,k+1, a*_k) of one step in the paper's units, as the demonstration file stores them.

    p_ref,k+1 is GetRef's point at s_k with the expert's L and w_h (getref: (L mm, w_h mm^2), its solver
    config's): the input the ILC will see (fish_ilc.controller). With the look-ahead cost it is the
    expert's own reference; with the contouring cost, which has no point ahead, it is still the point the
    ILC steers by."""
    state_mm = state_si_to_paper(state_si)
    _, i_ref = get_ref(path_mm, state_mm[:3], *getref)
    return state_mm, path_mm[i_ref], s_to_ms(np.asarray(step.action))


# --- worker processes --------------------------------------------------------------------
_WORKER = {}


def _init_pool_worker(settings):
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # Ctrl-C is the parent's: it stops the pool (parallel_map)
    _init_worker(settings)


def _init_worker(settings):
    import torch
    torch.set_num_threads(1)
    model = fdm.load(settings.fdm_file)
    path_m = bezier_path()
    expert = GmpcController(model, settings.gmpc)
    getref = getref_si_to_paper(expert.values['lookahead'], expert.values['heading_weight'])
    _WORKER.update(settings=settings, model=model, path_m=path_m, path_mm=pose_si_to_paper(path_m),
                   expert=expert, getref=getref)


def _demo_episode(start):
    """One G-MPC episode on the FDM sim from `start`: list of (state, reference, action) records."""
    w = _WORKER
    ep = run_episode(w['expert'], FdmRobot(w['model']), w['path_m'], start, w['settings'].max_steps,
                     w['settings'].goal_tolerance)
    return ([record(w['path_mm'], s, step, w['getref']) for s, step in zip(ep.states, ep.steps)],
            ep.summary(w['path_m']))


def _label_states(states_si):
    """G-MPC labels for a sequence of visited states, warm-starting along it."""
    w = _WORKER
    w['expert'].reset()
    return [record(w['path_mm'], s, w['expert'].step(s, w['path_m']), w['getref']) for s in states_si]


def parallel_map(fn, items, settings, workers, desc, executor=None):
    """fn over items in `workers` spawned processes (in this process when workers <= 1), in order; on
    `executor` instead when given (its map(fn, items, desc=..., init=(callable, *args)))."""
    if executor is not None:
        return executor.map(fn, items, desc=desc, init=(_init_worker, settings))
    if workers <= 1:
        _init_worker(settings)
        return [fn(x) for x in tqdm(items, desc=desc, unit='episode')]
    ctx = multiprocessing.get_context('spawn')
    pool = concurrent.futures.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_pool_worker,
                                                  initargs=(settings,))
    try:
        with _sigint_held():        # the workers are spawned in submit(): they start with SIGINT blocked
            futures = [pool.submit(fn, x) for x in items]
        for _ in tqdm(concurrent.futures.as_completed(futures), total=len(futures), desc=desc, unit='episode'):
            pass
        results = [f.result() for f in futures]
    except BaseException:           # Ctrl-C (KeyboardInterrupt) or a failed item: stop now, not after the rest
        for process in list((getattr(pool, '_processes', None) or {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown()
    return results


@contextlib.contextmanager
def _sigint_held():
    """SIGINT blocked in this thread meanwhile (the main thread only; elsewhere nothing changes): a process
    spawned meanwhile inherits the blocked signal through exec (and threads it starts, the pool's manager
    among them), so a Ctrl-C at the terminal reaches the parent only, even while a worker still imports
    (then _init_pool_worker ignores it). One that comes meanwhile is held, not lost: it is delivered (a
    KeyboardInterrupt) when the block ends. One another thread of this process takes meanwhile (the mask is
    per thread) is noted and delivered then too, not raised in the middle of a spawn (the child would be left
    without its start-up data)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    noted = []
    previous_handler = signal.signal(signal.SIGINT, lambda signum, frame: noted.append(signum))
    previous_mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous_handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, previous_mask)     # a held one is delivered here
        if noted and callable(previous_handler):
            previous_handler(signal.SIGINT, None)


def collect_demonstrations(starts, settings, workers=2, executor=None):
    """G-MPC episodes from every start: (records dict of arrays, per-episode summaries)."""
    results = parallel_map(_demo_episode, starts, settings, workers, 'G-MPC demonstrations', executor)
    rows = [(ep, *r) for ep, (records, _) in enumerate(results) for r in records]
    return to_arrays(rows, round_index=0), [s for _, s in results]


def label_rollouts(state_sequences, settings, workers=2, executor=None):
    """DAgger's labelling: G-MPC's action at every state the ILC visited (SI world states)."""
    results = parallel_map(_label_states, state_sequences, settings, workers, 'G-MPC labels', executor)
    return [(ep, *r) for ep, records in enumerate(results) for r in records]


def to_arrays(rows, round_index):
    """[(episode, state, reference, action)] -> dict of arrays of the demonstration file."""
    ep = np.array([r[0] for r in rows], dtype=np.int64)
    state = np.array([r[1] for r in rows], dtype=float).reshape(-1, 6)
    ref = np.array([r[2] for r in rows], dtype=float).reshape(-1, 3)
    action = np.array([r[3] for r in rows], dtype=float).reshape(-1, 2)
    return {'state': state, 'reference': ref, 'features': features(state, ref).reshape(-1, 6),
            'action': action, 'episode': ep, 'round': np.full(len(rows), round_index, dtype=np.int64)}


def concat(a, b, episode_offset):
    out = {k: np.concatenate([a[k], b[k]]) for k in a if k != 'episode'}
    out['episode'] = np.concatenate([a['episode'], b['episode'] + episode_offset])
    return out


def save(filename, arrays, starts, settings, extra_meta=None):
    meta = {'format': FORMAT, 'expert': asdict(settings), 'fdm_sha256': dataset.file_sha256(settings.fdm_file),
            'path': 'paper_bezier', 'count': int(len(arrays['state'])), **(extra_meta or {})}
    meta['expert']['fdm_file'] = settings.fdm_file.rsplit('/', 1)[-1]
    with open(filename, 'wb') as f:
        np.savez(f, starts=np.asarray(starts, dtype=float), meta=np.array(json.dumps(meta, sort_keys=True)),
                 **arrays)


def load(filename):
    try:
        with np.load(filename, allow_pickle=False) as z:
            arrays = {k: z[k] for k in ('state', 'reference', 'features', 'action', 'episode', 'round')}
            return arrays, z['starts'], json.loads(str(z['meta']))
    except (OSError, KeyError, ValueError) as e:
        raise ValueError(f'cannot read ILC demonstrations {filename!r}: {e}') from e


def evaluate(controller_factory, starts, model, path_m, model_name='fdm', seed=0, max_steps=MAX_STEPS,
             goal_tolerance=SHELL['goal_tolerance'].default):
    """Closed-loop episodes of a controller (fish_core.control protocol) from each start: list of
    (summary, episode). controller_factory() gives a fresh controller per episode."""
    out = []
    for i, start in enumerate(starts):
        robot = FdmRobot(model) if model_name == 'fdm' else PlantRobot(seed=seed + i)
        ep = run_episode(controller_factory(), robot, path_m, start, max_steps, goal_tolerance)
        out.append((ep.summary(path_m), ep))
    return out
