"""A ROS domain id of its own for each graph episode, picked where the episode runs: the first id of
first .. first + count - 1 that no other process on this host holds, held (an flock on
<tmp>/fish_ros_domains-<uid>/<id>.lock) for the episode. So episodes of any executor, threads of one
results.py or tasks of several Ray workers on one node, never share a domain, and nothing is arranged
between them beforehand."""

import contextlib
import fcntl
import os
import tempfile


def lock_dir():
    return os.path.join(tempfile.gettempdir(), f'fish_ros_domains-{os.getuid()}')


@contextlib.contextmanager
def claimed(first, count):
    """The id held for the block; when all are held, waits for the first (count >= the tasks a host runs at
    once never waits)."""
    if count < 1:
        raise ValueError(f'count must be at least 1, not {count}')
    folder = lock_dir()
    os.makedirs(folder, exist_ok=True)
    files = []
    try:
        for domain in range(first, first + count):
            f = open(os.path.join(folder, f'{domain}.lock'), 'w')
            files.append(f)
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue
            yield domain
            return
        fcntl.flock(files[0], fcntl.LOCK_EX)        # every id held: wait for the first
        yield first
    finally:
        for f in files:
            f.close()                                 # (closing releases the lock)
