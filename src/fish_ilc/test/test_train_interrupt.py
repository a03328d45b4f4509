"""Ctrl-C stops train_ilc and its worker pool: the workers ignore SIGINT (a terminal sends it to the whole
process group), the parent stops the pool, prints one line and exits with 130; no Traceback, no worker left.
(Before: a KeyboardInterrupt Traceback from the parent and every worker, or the pool's shutdown waiting for
every queued episode.)"""

import glob
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
TIMEOUT_S = 600.0       # generous: a loaded machine; the failure this guards against is a hang or a Traceback


def default_sigint():
    """As a shell starts a command: SIGINT neither ignored nor blocked, whatever this test process inherited."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


class Run:
    """train_ilc as a process of its own session (so a signal to its group is what a terminal's Ctrl-C is)."""

    def __init__(self, out_dir):
        source = os.pathsep.join(glob.glob(os.path.join(ROOT, 'src', 'fish_*')))
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'fish_ilc.train', '--out-dir', str(out_dir), '--rounds', '0', '--epochs', '1',
             '--workers', '2'], env={**os.environ, 'PYTHONPATH': source}, stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE, text=True, start_new_session=True, preexec_fn=default_sigint)
        self.err = []
        self.reader = threading.Thread(target=lambda: self.err.extend(iter(lambda: self.proc.stderr.read(1), '')),
                                       daemon=True)
        self.reader.start()

    def children(self):
        try:
            with open(f'/proc/{self.proc.pid}/task/{self.proc.pid}/children') as f:
                return [int(p) for p in f.read().split()]
        except OSError:
            return []

    def wait_for(self, condition, what):
        deadline = time.monotonic() + TIMEOUT_S
        while not condition():
            assert self.proc.poll() is None, f'train_ilc exited before {what}:\n{"".join(self.err)}'
            assert time.monotonic() < deadline, f'no {what} after {TIMEOUT_S} s:\n{"".join(self.err)}'
            time.sleep(0.05)


def gone(pid):
    try:
        with open(f'/proc/{pid}/stat') as f:
            return f.read().split(') ', 1)[1].startswith('Z')     # a zombie has ended
    except OSError:
        return True


# (who gets SIGINT, when)
CASES = [('group', 'workers spawned'), ('parent', 'workers spawned'), ('group', 'first episode done')]


@pytest.mark.integration        # a train_ilc process and its worker pool per row (~10 s)
@pytest.mark.parametrize('target, when', CASES, ids=[f'{t}-{w.replace(" ", "_")}' for t, w in CASES])
def test_ctrl_c_stops_train_ilc_and_its_workers(tmp_path, target, when):
    run = Run(tmp_path / 'ilc')
    try:
        run.wait_for(lambda: len(run.children()) >= 2, 'worker processes')
        if when == 'first episode done':
            run.wait_for(lambda: '1/27' in ''.join(run.err), 'finished episode')
        workers = run.children()
        before = len(''.join(run.err))
        if target == 'group':
            os.killpg(run.proc.pid, signal.SIGINT)
        else:
            run.proc.send_signal(signal.SIGINT)
        status = run.proc.wait(timeout=TIMEOUT_S)
        run.reader.join(timeout=TIMEOUT_S)
    finally:
        if run.proc.poll() is None:
            os.killpg(run.proc.pid, signal.SIGKILL)
    err = ''.join(run.err)
    after = [line for line in err[before:].replace('\r', '\n').splitlines()
             if line.strip() and 'G-MPC demonstrations' not in line]      # the progress bar's last state
    assert status == 130 and 'Traceback' not in err and len(after) == 1, f'status {status}:\n{err}'
    assert after[0].startswith('train.py: interrupted (SIGINT)') and str(tmp_path / 'ilc') in after[0]
    deadline = time.monotonic() + TIMEOUT_S
    while not all(gone(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(gone(p) for p in workers), [p for p in workers if not gone(p)]
    assert not os.path.exists(tmp_path / 'ilc' / 'demonstrations.npz')
