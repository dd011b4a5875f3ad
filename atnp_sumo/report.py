"""The command ``python -m atnp_sumo.report``; its work is in :mod:`atnp_sumo.experiments.report`.

Tabulate a sweep in the paper's layout: ``python -m atnp_sumo.report DIR [--output FILE]``.
"""

import sys

from atnp_sumo.experiments.report import main

if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # every file is written atomically: nothing half-written stays
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
