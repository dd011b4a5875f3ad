"""How a run ends when it is asked to: signals, the death of the sweep that started it, and
the helper processes that end with it.

:class:`StopRequest` turns SIGINT, SIGTERM and SIGHUP (a closed terminal: handled like
SIGTERM) into a request the run reads between steps.
``python -m atnp_sumo.run`` installs it before anything else is imported, so a signal at any
moment of the command is a request, never a traceback.

A run started by a sweep dies with the process that started it.

A sweep sets ``ATNP_SUMO_PARENT_PID`` in a run's environment; :func:`die_with_parent` (called
first thing by ``python -m atnp_sumo.run``) asks Linux to send the run SIGTERM when that parent
goes (``PR_SET_PDEATHSIG``), so a killed sweep or Dask worker leaves no orphan run writing into
a folder a resumed sweep is about to reuse. SIGTERM makes the run stop on a whole step and write
an interrupted summary. Done in the run itself rather than between fork and exec, which is not
safe in a threaded parent.

**Helper processes** (netconvert, randomTrips.py and the duarouter it starts, sumo-gui, ffmpeg)
are started by :func:`start_helper`: each in a process group (a session) of its own, so a
Ctrl-C at the terminal reaches the run alone and :func:`stop_helper` ends the whole group,
grandchildren included. Each runs under a small guard process, the group's leader, which asks
Linux for SIGTERM when the run dies (``PR_SET_PDEATHSIG``, set in the guard's own code, never
between fork and exec) and then kills the whole group: a run killed with SIGKILL takes its
helpers with it, and they write nothing afterwards.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence

PARENT_ENV = "ATNP_SUMO_PARENT_PID"
PR_SET_PDEATHSIG = 1


def die_with_parent(parent: int | None = None, sig: int = signal.SIGTERM) -> None:
    """Ask Linux to send this process ``sig`` when its parent goes: the parent whose pid is
    ``parent``, or (the default) the one ``ATNP_SUMO_PARENT_PID`` names, if any."""
    if parent is None:
        named = os.environ.get(PARENT_ENV)
        if not named:
            return
        parent = int(named) if named.isdigit() else -1
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, sig)
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent went before the request took effect
        os.kill(os.getpid(), sig)


#: the signals that ask a command to stop: SIGHUP (its terminal closed) like SIGTERM
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


class StopRequest:
    """Ctrl-C, SIGTERM and SIGHUP ask the run to stop after the current step, so every file
    holds whole steps. Further signals change nothing: the run is already on its way out, and
    breaking off while it closes its files would leave them invalid (one line on stderr says
    so)."""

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
        for sig in STOP_SIGNALS:
            signal.signal(sig, request)
        return request

    def __call__(self, signum, frame):
        self.signals += 1
        if self.requested:
            os.write(2, b"\nalready stopping: finishing the step and closing the files\n")
        self.requested = True

    @contextlib.contextmanager
    def installed(self):
        """Catch SIGINT, SIGTERM and SIGHUP in the block (main thread only: elsewhere, as on a Dask
        worker's thread, there is nothing to catch). Inside a block that already catches them
        (the command line's, around loading and the run), that block's request is the one."""
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        current = StopRequest.current()
        if current is not None:
            yield current
            return
        previous = {sig: signal.signal(sig, self) for sig in STOP_SIGNALS}
        try:
            yield self
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)


# The guard: the helper's process-group leader. Self-contained (plain ``python -I -S -c``:
# no site, no package import), so that it starts in a few milliseconds.
_GUARD = r"""
import ctypes, os, signal, sys
parent, command = int(sys.argv[1]), sys.argv[2:]
def end_group(*_):
    os.killpg(0, signal.SIGKILL)  # the helper, its children, and this guard
for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
    signal.signal(sig, end_group)
if sys.platform.startswith("linux"):
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
if os.getppid() != parent:  # the run went before the request took effect
    end_group()
pid = os.fork()
if pid == 0:
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        signal.signal(sig, signal.SIG_DFL)
    try:
        os.execvp(command[0], command)
    except OSError as exc:
        os.write(2, f"Error: cannot run {command[0]}: {exc.strerror}\n".encode())
    os._exit(127)
while True:
    try:
        _, status = os.waitpid(pid, 0)
        break
    except InterruptedError:
        continue
code = os.waitstatus_to_exitcode(status)
sys.exit(code if code >= 0 else 128 - code)
"""


def guarded(command: Sequence[str]) -> list[str]:
    """``command`` run under the guard (see the module docstring)."""
    return [sys.executable, "-I", "-S", "-c", _GUARD, str(os.getpid()), *map(str, command)]


def start_helper(command: Sequence[str], **popen) -> subprocess.Popen:
    """Start a helper process (see the module docstring): ``popen`` as for
    :class:`subprocess.Popen` (``start_new_session`` is always set). ``proc.pid`` is the
    group's id."""
    popen.pop("start_new_session", None)
    return subprocess.Popen(guarded(command), start_new_session=True, **popen)


def stop_helper(proc: subprocess.Popen, *, grace_s: float = 0.0) -> int:
    """End the helper's whole process group (after ``grace_s`` for it to finish by itself);
    returns its exit code. Safe to call on a helper that has ended."""
    if grace_s > 0:
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=grace_s)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    return proc.wait()
