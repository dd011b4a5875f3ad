"""The command ``python -m atnp_sumo.plot``; its work is in :mod:`atnp_sumo.experiments.plot`.

Figures of one finished run, drawn from its output folder.
"""

import signal
import sys

from atnp_sumo.experiments.plot import main


def _stop(signum, frame):
    raise KeyboardInterrupt  # SIGTERM and SIGHUP as Ctrl-C: the file being written is removed


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGHUP, _stop)  # a closed terminal, like SIGTERM
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # every file is written atomically: nothing half-written stays
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
