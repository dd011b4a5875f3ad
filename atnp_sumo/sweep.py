"""The command ``python -m atnp_sumo.sweep``; its work is in :mod:`atnp_sumo.experiments.sweep`.

Parameter sweeps: many runs of one scenario, on this machine's cores or on a Dask cluster.
"""

import sys

from atnp_sumo.experiments.sweep import main

if __name__ == "__main__":
    sys.exit(main())
