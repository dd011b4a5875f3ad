"""The command ``python -m atnp_sumo.plot``; its work is in :mod:`atnp_sumo.experiments.plot`.

Figures of one finished run, drawn from its output folder.
"""

import signal
import sys

from atnp_sumo.experiments.plot import main


def _stop(signum, frame):
    raise KeyboardInterrupt  # SIGTERM as Ctrl-C: the file being written is removed


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, _stop)
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # every file is written atomically: nothing half-written stays
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
