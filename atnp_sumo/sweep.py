"""The command ``python -m atnp_sumo.sweep``; its work is in :mod:`atnp_sumo.experiments.sweep`.

Parameter sweeps: many runs of one scenario, on this machine's cores or on a Dask cluster.
"""

import sys

from atnp_sumo.experiments.sweep import main

if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # every file is written atomically: nothing half-written stays
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
