"""How a run ends when it is asked to: signals, and the death of the sweep that started it.

:class:`StopRequest` turns SIGINT and SIGTERM into a request the run reads between steps.
``python -m atnp_sumo.run`` installs it before anything else is imported, so a signal at any
moment of the command is a request, never a traceback.

A run started by a sweep dies with the process that started it.

A sweep sets ``ATNP_SUMO_PARENT_PID`` in a run's environment; :func:`die_with_parent` (called
first thing by ``python -m atnp_sumo.run``) asks Linux to send the run SIGTERM when that parent
goes (``PR_SET_PDEATHSIG``), so a killed sweep or Dask worker leaves no orphan run writing into
a folder a resumed sweep is about to reuse. SIGTERM makes the run stop on a whole step and write
an interrupted summary. Done in the run itself rather than between fork and exec, which is not
safe in a threaded parent.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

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


class StopRequest:
    """Ctrl-C and SIGTERM ask the run to stop after the current step, so every file holds whole
    steps. Further signals change nothing: the run is already on its way out, and breaking off
    while it closes its files would leave them invalid (one line on stderr says so)."""

    def __init__(self):
        self.requested = False
        self.signals = 0

    @classmethod
    def current(cls) -> StopRequest | None:
        """The request catching SIGINT now, if any (a SUMO tool's wait polls it)."""
        handler = signal.getsignal(signal.SIGINT)
        return handler if isinstance(handler, StopRequest) else None

    @classmethod
    def install_for_good(cls) -> StopRequest:
        """A command's handler, from its first line to its exit."""
        request = cls()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, request)
        return request

    def __call__(self, signum, frame):
        self.signals += 1
        if self.requested:
            os.write(2, b"\nalready stopping: finishing the step and closing the files\n")
        self.requested = True

    @contextlib.contextmanager
    def installed(self):
        """Catch SIGINT and SIGTERM in the block (main thread only: elsewhere, as on a Dask
        worker's thread, there is nothing to catch). Inside a block that already catches them
        (the command line's, around loading and the run), that block's request is the one."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        current = StopRequest.current()
        if current is not None:
            yield current
            return
        previous = {sig: signal.signal(sig, self) for sig in (signal.SIGTERM, signal.SIGINT)}
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
