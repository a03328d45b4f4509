"""Start-up errors of every node and command-line tool: one line `[fatal] ...` naming the parameter,
option or file, exit status 2, never a Traceback (docs: README, the code rules).

ROS-free: the nodes' shell (fish_ros.ros_node.run) and the plain CLIs both use it.

    ap = startup.parser(__doc__)                      # argparse errors: usage, then one [fatal] line, exit 2
    ap.add_argument('--data', type=startup.existing_file)
    ...
    raise startup.Fatal('--out /x/y.npz: directory /x does not exist')   # main() -> startup.fatal(e)
"""

import argparse
import math
import os
import sys

EXIT_STATUS = 2
INTERRUPTED = 130        # the shell's status for a command ended by SIGINT (128 + 2)
MAX_DOMAIN_ID = 232      # Fast DDS: a higher ROS_DOMAIN_ID overflows its port numbers (and it exits with 1)


class Fatal(ValueError):
    """A start-up input a tool cannot run with; its message names the option or file."""


def fatal_line(message):
    """`[fatal] message` as one line (newlines folded)."""
    return '[fatal] ' + ' '.join(str(message).split())


def fatal(message, status=EXIT_STATUS, details=''):
    """Print the one [fatal] line on stderr (then `details`, e.g. a log tail, indented, so that a node's own
    [fatal] line in it does not start a line); return the exit status (2) for main() to return."""
    print(fatal_line(message), file=sys.stderr, flush=True)
    for line in details.splitlines():
        print('  ' + line, file=sys.stderr, flush=True)
    return status


def number(kind=float, lo=None, hi=None, above=None, below=None):
    """argparse type: a finite int or float, at least `lo`, at most `hi`, more than `above`, less than
    `below`."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'needs {"an integer" if kind is int else "a number"}, got {text!r}') \
                from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f'needs a finite number, got {text!r}')
        for bad, words, bound in ((lo is not None and value < lo, 'at least', lo),
                                  (above is not None and value <= above, 'more than', above),
                                  (hi is not None and value > hi, 'at most', hi),
                                  (below is not None and value >= below, 'less than', below)):
            if bad:
                raise argparse.ArgumentTypeError(f'must be {words} {bound:g}, got {text}')
        return value
    parse.__name__ = kind.__name__
    return parse


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the project's start-up error: the usage, then `[fatal] PROG: message`, exit 2."""

    def error(self, message):
        self.print_usage(sys.stderr)
        self.exit(EXIT_STATUS, fatal_line(f'{self.prog}: {message}') + '\n')


def parser(description, **kwargs):
    """An ArgumentParser with the module docstring as its description (raw formatting)."""
    kwargs.setdefault('formatter_class', argparse.RawDescriptionHelpFormatter)
    return ArgumentParser(description=description, **kwargs)


def file_problem(path, kind='file'):
    """Why `path` cannot be read as a file (None if it can): missing, a directory, unreadable, empty."""
    if not path:
        return 'no file given'
    if not os.path.exists(path):
        return 'no such file'
    if os.path.isdir(path):
        return 'is a directory, not a file' if kind == 'file' else None
    if kind == 'dir':
        return 'is not a directory'
    if not os.access(path, os.R_OK):
        return 'permission denied'
    if os.path.getsize(path) == 0:
        return 'is empty'
    return None


def output_problem(path, makes_folders=False, kind='file'):
    """Why `path` cannot be written (None if it can): a file where a folder is needed or the other way
    round, its folder missing (unless the tool makes it: makes_folders) or not writable. Writable is
    tried, not asked of os.access (root passes every access check, /proc and a read-only mount still
    refuse): a temporary file is made and removed in the folder the output goes into (a dir output:
    itself), or in the nearest existing folder above, where the tool would make the missing ones;
    an existing output file is opened for appending (nothing written)."""
    if not path:
        return f'no {kind} given'
    if kind == 'file' and os.path.isdir(path):
        return 'is a directory'
    if kind == 'dir' and os.path.exists(path) and not os.path.isdir(path):
        return 'is a file, not a directory'
    target = os.path.abspath(path)
    folder = target if kind == 'dir' else os.path.dirname(target)
    if not makes_folders and kind == 'file' and not os.path.isdir(folder):
        return f'folder {folder} does not exist' if not os.path.exists(folder) else f'{folder} is not a directory'
    while not os.path.exists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        return f'{folder} is a file, not a directory'
    problem = write_probe(folder)
    if problem:
        return f'cannot make a file in {folder} ({problem})'
    if kind == 'file' and os.path.isfile(target):
        try:
            with open(target, 'ab'):
                pass
        except OSError as e:
            return f'cannot write it: {e.strerror}'
    return None


def write_probe(folder):
    """None if a file can be made in `folder` (one is made and removed), else the system's reason."""
    import tempfile
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix='.write-probe-')
    except OSError as e:
        return e.strerror or str(e)
    os.close(fd)
    try:
        os.remove(name)
    except OSError:
        pass
    return None


def write_error(option, path, error):
    """The [fatal] message of an OSError while writing the output `path` of `option`, after the work."""
    reason = getattr(error, 'strerror', None) or ' '.join(str(error).split())
    return f'{option} {path!r}: cannot write it: {reason}'


def existing_file(path):
    """argparse type: a readable, non-empty file."""
    problem = file_problem(path)
    if problem:
        raise argparse.ArgumentTypeError(f'{path!r}: {problem}')
    return path


def writable_file(path):
    """argparse type: a file that can be written, in a folder that exists."""
    problem = output_problem(path)
    if problem:
        raise argparse.ArgumentTypeError(f'{path!r}: {problem}')
    return path


def writable_dir(path):
    """argparse type: a folder that exists or can be made."""
    problem = output_problem(path, makes_folders=True, kind='dir')
    if problem:
        raise argparse.ArgumentTypeError(f'{path!r}: {problem}')
    return path
