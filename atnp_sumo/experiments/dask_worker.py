"""Preloaded into each Dask worker a sweep starts itself (``--dask-local``): the worker dies
with the sweep (SIGKILL when the process that started it goes, ``PR_SET_PDEATHSIG``), so a
killed sweep leaves no worker behind; the run a worker had started then receives SIGTERM
through :func:`atnp_sumo.lifetime.die_with_parent` and stops on a whole step."""

from __future__ import annotations

import os
import signal

from atnp_sumo.lifetime import die_with_parent


def dask_setup(worker=None) -> None:  # Dask's preload hook
    die_with_parent(os.getppid(), signal.SIGKILL)
