"""fish_ilc.train (demonstrations, BC, DAgger) with its G-MPC episodes on an executor of `--executor`:

    python -m fish_experiments.ilc [--executor local|ray|ray://HOST:PORT] TRAIN_ILC_OPTIONS...

Every option but --executor is train_ilc's (`python -m fish_ilc.train --help`); --workers is the number of
tasks at once on 'local' and 'ray'. The same seeds give the same files from either executor.
"""

import argparse
import sys

from fish_ilc import train

from .executors import executor_spec, make_executor


def main(argv=None):
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument('--executor', type=executor_spec, default='local')
    known, rest = ap.parse_known_args(sys.argv[1:] if argv is None else argv)
    return train.main(rest, make_executor=lambda workers: make_executor(known.executor, workers))


if __name__ == '__main__':
    sys.exit(main())
