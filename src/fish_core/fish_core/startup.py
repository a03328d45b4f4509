"""Start-up errors of every node and command-line tool: one line `[fatal] ...` naming the parameter,
option or file, exit status 2, never a Traceback (docs: README, the code rules).

ROS-free: the nodes' shell (fish_ros.ros_node.run) and the plain CLIs both use it.

    ap = startup.parser(__doc__)                      # argparse errors: usage, then one [fatal] line, exit 2
    ap.add_argument('--data', type=startup.existing_file)
    ...
    raise startup.Fatal('--out /x/y.npz: directory /x does not exist')   # main() -> startup.fatal(e)
"""

import argparse
import os
import sys

EXIT_STATUS = 2


class Fatal(ValueError):
    """A start-up input a tool cannot run with; its message names the option or file."""


def fatal_line(message):
    """`[fatal] message` as one line (newlines folded)."""
    return '[fatal] ' + ' '.join(str(message).split())


def fatal(message, status=EXIT_STATUS):
    """Print the one [fatal] line on stderr; return the exit status (2) for main() to return."""
    print(fatal_line(message), file=sys.stderr, flush=True)
    return status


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


def output_problem(path):
    """Why a file cannot be written at `path` (None if it can): its directory missing or not writable,
    or the path is a directory."""
    if not path:
        return 'no file given'
    if os.path.isdir(path):
        return 'is a directory'
    folder = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(folder):        # a missing folder is made by the tool (os.makedirs)
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        return f'{folder} is not a directory'
    if not os.access(folder, os.W_OK | os.X_OK):
        return f'cannot write in {folder}'
    return None


def existing_file(path):
    """argparse type: a readable, non-empty file."""
    problem = file_problem(path)
    if problem:
        raise argparse.ArgumentTypeError(f'{path!r}: {problem}')
    return path


def writable_file(path):
    """argparse type: a file that can be written (its folder is made if missing)."""
    problem = output_problem(path)
    if problem:
        raise argparse.ArgumentTypeError(f'{path!r}: {problem}')
    return path
