"""How a sweep starts a local run: a fresh ``python -m atnp_sumo.run`` process (``process``) or
a fork of a preloaded server (``fork``, the default where Python has a fork server).

A fresh interpreter spends seconds of CPU before the run's first step (the imports of numpy,
scipy, numba, pyproj, shapely; numba's kernels loaded from its cache): more, over the paper's
short runs, than their simulations. The fork launcher pays that once per sweep. Its server (the
standard library's ``forkserver``) imports :mod:`atnp_sumo.experiments.run_preload` and forks
each run from that state; the child makes itself what the command would have been
(:func:`_child`) and runs ``atnp_sumo.run`` as ``__main__`` with runpy, so the run's signal
handling, exit codes and files are the command's.

Lifetimes. The server exits when the sweep's end of its "alive" pipe closes: when the sweep
stops it (:func:`stop_fork_server`) or dies, SIGKILL included. Each child closes its copies of
the server's pipes (else it would keep the server alive) and names the server as its parent
(``ATNP_SUMO_PARENT_PID``: Linux sends it SIGTERM when the server goes), so a run dies with the
sweep as a ``process`` run does. The Dask path always starts processes.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading

from atnp_sumo.lifetime import PARENT_ENV

LAUNCHERS = ("fork", "process")
PRELOAD = "atnp_sumo.experiments.run_preload"

#: a forked run's process name (``pgrep atnp_sumo.run``, ``ps -o comm``): its command line is
#: the server's, ``python -c from multiprocessing.forkserver import main ...``
RUN_NAME = "atnp_sumo.run"
PR_SET_NAME = 15

_lock = threading.Lock()


def _name_process(name: str) -> None:
    if sys.platform.startswith("linux"):
        import ctypes

        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_NAME, name.encode()[:15], 0, 0, 0)


def fork_available() -> bool:
    """Whether this platform has Python's fork server (POSIX), with the internals the child
    and :func:`stop_fork_server` use (CPython 3.11's; another Python falls back to processes)."""
    import multiprocessing
    from multiprocessing import forkserver, resource_tracker

    server = getattr(forkserver, "_forkserver", None)
    tracker = getattr(resource_tracker, "_resource_tracker", None)
    return ("forkserver" in multiprocessing.get_all_start_methods()
            and all(hasattr(server, name) for name in ("_forkserver_alive_fd", "_stop"))
            and all(hasattr(tracker, name) for name in ("_fd", "_stop")))


def default_launcher() -> str:
    """``process``: ``fork`` is opt-in until the limits in docs/experiments.md are lifted (a
    signal to the sweep's whole process group reaches the server; a program calling the API
    without a ``__main__`` guard re-runs itself; a commit landing mid-sweep mixes code)."""
    return "process"


def _context():
    import multiprocessing

    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload([PRELOAD])
    return context


def start_forked(argv: list[str], log_path: str, env: dict[str, str]):
    """Start ``python -m atnp_sumo.run *argv`` as a fork of the preloaded server, its output
    (stdout and stderr) into ``log_path`` and its environment ``env``; returns the
    :class:`multiprocessing.Process` (its ``exitcode``: the run's, or minus a signal)."""
    with _lock:  # one server started, however many workers ask at once
        process = _context().Process(target=_child, args=(argv, log_path, env, os.getcwd()),
                                     name="atnp_sumo.run", daemon=False)
        process.start()
        # Only the worker thread that started it may poll it: a forkserver child's exit code
        # is read once from a pipe, and the next start()'s clean-up of multiprocessing's child
        # list would otherwise read it in another thread and leave this one EOF (code 255).
        from multiprocessing import process as registry

        registry._children.discard(process)
    return process


def stop_fork_server() -> None:
    """Stop the fork server and the resource tracker it started, if they run (end of a sweep):
    no helper process outlives the sweep, even inside a program that goes on."""
    from multiprocessing import forkserver, resource_tracker

    with _lock:
        with contextlib.suppress(OSError, ChildProcessError):
            forkserver._forkserver._stop()
        with contextlib.suppress(OSError, ChildProcessError):
            resource_tracker._resource_tracker._stop()


def _child(argv: list[str], log_path: str, env: dict[str, str], cwd: str) -> None:
    """In the forked child: become what ``subprocess.Popen([python, "-m", "atnp_sumo.run",
    *argv], stdout=log, stderr=STDOUT, env=env, start_new_session=True)`` would have started,
    then run the command."""
    import atexit
    import io
    import runpy
    from multiprocessing import forkserver, resource_tracker

    # the server's pipes: a copy held here would keep the server (and the tracker) alive
    for fd in (forkserver._forkserver._forkserver_alive_fd, resource_tracker._resource_tracker._fd):
        if fd is not None:
            with contextlib.suppress(OSError):
                os.close(fd)
    forkserver._forkserver._forkserver_alive_fd = None
    resource_tracker._resource_tracker._fd = None
    _name_process(RUN_NAME)
    os.setsid()  # a session of its own: a Ctrl-C at the terminal reaches the sweep alone
    null = os.open(os.devnull, os.O_RDONLY)
    log = os.open(log_path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
    os.dup2(null, 0)
    os.dup2(log, 1)
    os.dup2(log, 2)
    os.close(null)
    os.close(log)
    # as a fresh interpreter writing to a file: stdout block-buffered, stderr line-buffered
    # (multiprocessing flushes both when the target returns or exits)
    encoding = getattr(sys.stdout, "encoding", None) or "utf-8"
    errors = getattr(sys.stdout, "errors", None) or "strict"
    sys.stdout = io.TextIOWrapper(io.BufferedWriter(io.FileIO(1, "w", closefd=False)),
                                  encoding=encoding, errors=errors)
    sys.stderr = io.TextIOWrapper(io.BufferedWriter(io.FileIO(2, "w", closefd=False)),
                                  encoding=encoding, errors="backslashreplace",
                                  line_buffering=True)
    os.chdir(cwd)
    os.environ.clear()
    os.environ.update(env)
    # the run's parent is the server, not the sweep: it dies with the server, which dies
    # with the sweep
    os.environ[PARENT_ENV] = str(os.getppid())
    sys.argv = [sys.executable, *argv]  # runpy puts the module's path first, as -m does
    try:
        runpy.run_module("atnp_sumo.run", run_name="__main__", alter_sys=True)
    finally:
        # what the interpreter's exit would run (multiprocessing ends the child with _exit):
        # the libraries' exit handlers (temporary folders, SUMO's connections, ...)
        atexit._run_exitfuncs()

