"""results.py's episodes end with the run: a stop sends SIGINT to every running episode process (run_sim.py
and run_real.py stop their nodes on it), kills one that does not end, and starts no more."""

import sys
import threading
import time

import pytest

from fish_experiments.results import Episodes, Interrupted

EPISODE = r'''
import os, signal, sys
folder, on_sigint = sys.argv[1], sys.argv[2]
def stop(signum, frame):
    open(os.path.join(folder, 'stopped'), 'w').close()
    sys.exit(130)
signal.signal(signal.SIGINT, stop if on_sigint == 'stop' else signal.SIG_IGN)
open(os.path.join(folder, 'started'), 'w').close()
while True:
    signal.pause()
'''


def wait_for(condition, what, timeout_s=120.0):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f'{what} did not happen within {timeout_s} s'
        time.sleep(0.01)


def start_episode(episodes, folder, on_sigint):
    outcome = {}

    def run():
        try:
            outcome['result'] = episodes.run([sys.executable, '-c', EPISODE, str(folder), on_sigint])
        except Interrupted as e:
            outcome['result'] = e

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    wait_for(lambda: (folder / 'started').exists(), 'the episode start')
    return thread, outcome


@pytest.mark.parametrize('on_sigint', ['stop', 'ignore'])
def test_a_stop_ends_the_running_episode_and_starts_no_other(tmp_path, on_sigint):
    episodes = Episodes()
    thread, outcome = start_episode(episodes, tmp_path, on_sigint)
    episodes.stop(grace_s=0.5)          # an episode that ignores SIGINT is killed after the grace time
    thread.join(120.0)
    assert not thread.is_alive() and isinstance(outcome['result'], Interrupted)
    assert (tmp_path / 'stopped').exists() == (on_sigint == 'stop')
    later = tmp_path / 'later'
    later.mkdir()
    with pytest.raises(Interrupted):
        episodes.run([sys.executable, '-c', EPISODE, str(later), 'stop'])
    assert not (later / 'started').exists()


def test_an_episode_that_ends_gives_its_status_and_errors(tmp_path):
    episodes = Episodes()
    status, stderr = episodes.run([sys.executable, '-c', 'import sys; sys.stderr.write("no summary"); sys.exit(3)'])
    assert (status, stderr) == (3, 'no summary')
