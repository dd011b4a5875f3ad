"""A run started by a sweep dies with the process that started it.

A sweep sets ``ATNP_SUMO_PARENT_PID`` in a run's environment; :func:`die_with_parent` (called
first thing by ``python -m atnp_sumo.run``) asks Linux to send the run SIGTERM when that parent
goes (``PR_SET_PDEATHSIG``), so a killed sweep or Dask worker leaves no orphan run writing into
a folder a resumed sweep is about to reuse. SIGTERM makes the run stop on a whole step and write
an interrupted summary. Done in the run itself rather than between fork and exec, which is not
safe in a threaded parent.
"""

from __future__ import annotations

import os
import signal
import sys

PARENT_ENV = "ATNP_SUMO_PARENT_PID"
PR_SET_PDEATHSIG = 1


def die_with_parent() -> None:
    parent = os.environ.get(PARENT_ENV)
    if not parent or not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        return
    if str(os.getppid()) != parent:  # the parent went before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)
