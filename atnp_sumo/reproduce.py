"""The command ``python -m atnp_sumo.reproduce``; its work is in
:mod:`atnp_sumo.experiments.reproduce`.

Rerun rows of a sweep and compare: ``python -m atnp_sumo.reproduce RESULTS_DIR [--runs N|all]
[--seed S] [--workers W]``.
"""

import sys

from atnp_sumo.experiments.reproduce import main

if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # the reruns live in a temporary folder, removed on the way out
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
