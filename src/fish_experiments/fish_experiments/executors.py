"""Where the episodes of an experiment run: make_executor(spec, jobs) gives an executor, chosen by option
(`--executor`):

    local              this machine's own pool (the default): `jobs` spawned worker processes, or `jobs`
                       threads for tasks that wait on episode processes (graph episodes), or this process
                       itself when jobs is 1
    ray                a Ray instance started here for the run, on loopback only (127.0.0.1, no dashboard,
                       no usage report), with `jobs` CPUs; shut down at the end
    ray://HOST:PORT    a Ray cluster through Ray Client, or HOST:PORT (an address as `ray start --head`
                       prints it, `auto` for the cluster this node belongs to): the cluster's CPUs, one per task

The interface is small and the same for both:

    with make_executor('ray', jobs=2) as ex:
        for done in ex.as_completed(fn, items, desc='loop episodes', init=(setup, arg)):
            done.index, done.value, done.commit, done.host     # in the order they finish
        values = ex.map(fn, items, desc=...)                    # in the order of items

fn and init's callable are module-level functions of an installed package, passed by name: a Ray worker
imports them from its own install (README, "Running a sweep on a cluster"). init runs once in every worker
process before its first task (a worker's model, torch threads). items and init's arguments are pickled here
and unpickled in the worker only after it has checked its commit: every task runs on the driver's commit
(code_commit()) or refuses with CommitMismatch, and says where it ran (Done.commit, Done.host). A progress
bar counts the tasks. Ctrl-C (KeyboardInterrupt) cancels what has not run and stops what runs: local worker
processes are terminated, Ray tasks get a KeyboardInterrupt of their own.
"""

import concurrent.futures
import contextlib
import functools
import importlib
import multiprocessing
import os
import pickle
import re
import signal
import socket
import subprocess
import threading
from dataclasses import dataclass

from tqdm import tqdm

LOCAL, RAY = 'local', 'ray'
_ADDRESS = re.compile(r'^(ray://)?[A-Za-z0-9_.\-\[\]:]+:\d{1,5}$')


class CommitMismatch(RuntimeError):
    """A worker's code is not the driver's commit: it refuses the task."""


@dataclass(frozen=True)
class Done:
    """A finished task: its index in items, fn's value, and the commit and host it ran on."""
    index: int
    value: object
    commit: str
    host: str


def executor_spec(text):
    """argparse type of --executor: 'local', 'ray', 'ray://HOST:PORT', HOST:PORT or 'auto'."""
    spec = text.strip()
    if spec in (LOCAL, RAY, 'auto') or _ADDRESS.match(spec):
        return spec
    import argparse
    raise argparse.ArgumentTypeError(f"--executor {text!r}: expected 'local', 'ray' (a local Ray), "
                                     "'ray://HOST:PORT' or HOST:PORT (a Ray cluster)")


def make_executor(spec=LOCAL, jobs=2):
    """The executor `spec` names (executor_spec); `jobs` tasks at once on 'local' and 'ray'."""
    spec = executor_spec(spec)
    if spec == LOCAL:
        return LocalExecutor(jobs)
    return RayExecutor(None if spec == RAY else spec, jobs)


# --- what every worker does --------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def code_commit():
    """The git commit of the checkout this module was installed from (ros2_ws/install sits in it), with
    '+dirty' when tracked files differ from it; 'unknown' outside a git checkout."""
    here = os.path.dirname(os.path.abspath(__file__))
    try:
        head = subprocess.run(['git', '-C', here, 'rev-parse', 'HEAD'], capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(['git', '-C', here, 'status', '--porcelain', '--untracked-files=no'],
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'
    return head + ('+dirty' if dirty else '')


def host():
    return socket.gethostname()


def check_commit(driver_commit):
    """Refuse (CommitMismatch) when this worker's code is not the driver's commit."""
    mine = code_commit()
    if mine != driver_commit:
        raise CommitMismatch(f'worker {host()} (pid {os.getpid()}) runs commit {mine}, the driver {driver_commit}: '
                             f'check out {driver_commit.removesuffix("+dirty")} on that node and run `make build` '
                             'there, then restart its Ray worker (`ray stop; ray start ...`), README "Running a sweep '
                             'on a cluster"')


def _name(fn):
    if fn is None:
        return None
    if '<' in fn.__qualname__:
        raise ValueError(f'{fn.__qualname__}: an executor runs module-level functions only (a worker imports them '
                         'by name)')
    return f'{fn.__module__}:{fn.__qualname__}'


def _resolve(name):
    module, _, qualname = name.partition(':')
    obj = importlib.import_module(module)
    for part in qualname.split('.'):
        obj = getattr(obj, part)
    return obj


_INITIALISED = set()
_INIT_LOCK = threading.Lock()


def _ensure_init(init):
    """Run init (name, pickled args) once in this process (each worker process; threads share it)."""
    if init is None:
        return
    with _INIT_LOCK:
        if init in _INITIALISED:
            return
        _resolve(init[0])(*pickle.loads(init[1]))
        _INITIALISED.add(init)


def run_task(fn_name, item, init, driver_commit):
    """One task in a worker: the commit check, init once, then fn(item); (value, commit, host)."""
    check_commit(driver_commit)
    _ensure_init(init)
    return _resolve(fn_name)(pickle.loads(item)), code_commit(), host()


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)      # Ctrl-C is the driver's: it stops the pool


class _Executor:
    jobs = 1

    def as_completed(self, fn, items, desc='tasks', unit='episode', init=None, threads=False):
        """Done for every item as its task finishes. threads: fn mostly waits on processes it starts
        (graph episodes), so the local executor runs it in threads of this process."""
        items = list(items)
        packed = (_name(fn), [pickle.dumps(x) for x in items],
                  None if init is None else (_name(init[0]), pickle.dumps(tuple(init[1:]))), code_commit())
        bar = tqdm(total=len(items), desc=desc, unit=unit)
        try:
            for done in self._run(*packed, threads=threads):
                bar.update(1)
                yield done
        finally:
            bar.close()

    def map(self, fn, items, desc='tasks', unit='episode', init=None, threads=False):
        """fn's values for items, in their order."""
        items = list(items)
        out = [None] * len(items)
        for done in self.as_completed(fn, items, desc, unit, init, threads):
            out[done.index] = done.value
        return out

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


class LocalExecutor(_Executor):
    """This machine's pool: `jobs` spawned processes (threads for threads=True tasks); jobs 1 runs here."""

    def __init__(self, jobs=2):
        if jobs < 1:
            raise ValueError(f'jobs must be at least 1, not {jobs}')
        self.jobs = jobs

    def _run(self, fn_name, items, init, commit, threads):
        if self.jobs == 1:
            for i, item in enumerate(items):
                yield Done(i, *run_task(fn_name, item, init, commit))
            return
        if threads:
            pool = concurrent.futures.ThreadPoolExecutor(self.jobs)
        else:
            pool = concurrent.futures.ProcessPoolExecutor(self.jobs, mp_context=multiprocessing.get_context('spawn'),
                                                          initializer=_ignore_sigint)
        try:
            futures = {pool.submit(run_task, fn_name, item, init, commit): i for i, item in enumerate(items)}
            for fut in concurrent.futures.as_completed(futures):
                yield Done(futures[fut], *fut.result())
        except BaseException:        # Ctrl-C or a failed task: stop now, not after the rest
            for process in list((getattr(pool, '_processes', None) or {}).values()):
                process.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()


class RayExecutor(_Executor):
    """Tasks on Ray, one CPU each: a local instance on loopback (address None) or a cluster."""

    def __init__(self, address=None, jobs=2):
        os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')      # no usage report leaves this machine
        if address is None:
            # a single-machine Ray: its node address is 127.0.0.1 (else Ray swaps a given 127.0.0.1 for the
            # host's address), so every server binds to loopback only; its processes inherit the setting
            os.environ['RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER'] = '0'
        import ray
        import ray._private.ray_constants as ray_constants
        self.address, self.jobs, self._ray = address, jobs, ray
        if address is None:
            ray_constants.ENABLE_RAY_CLUSTER = False                  # (read when ray was imported before)
            # a new instance for this run, every process on 127.0.0.1, no dashboard
            ray.init(address='local', num_cpus=jobs, include_dashboard=False, _node_ip_address='127.0.0.1',
                     log_to_driver=False, configure_logging=False)
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
            self.jobs = int(ray.cluster_resources().get('CPU', 1))
        self._task = ray.remote(num_cpus=1, max_retries=0)(run_task)

    def _run(self, fn_name, items, init, commit, threads):
        ray = self._ray
        refs = {self._task.remote(fn_name, item, init, commit): i for i, item in enumerate(items)}
        pending = list(refs)
        try:
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    yield Done(refs[ref], *ray.get(ref))
        except BaseException:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref)        # a running task gets KeyboardInterrupt; a queued one never starts
            raise

    def close(self):
        if self._ray.is_initialized():
            self._ray.shutdown()
