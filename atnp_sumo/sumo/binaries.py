"""Finding SUMO (binaries, tools, schemas) and running its command-line programs.

SUMO is found through the ``eclipse-sumo`` Python package when it is installed, otherwise through
the ``SUMO_HOME`` environment variable. The package is located without being imported, because
importing it edits ``os.environ`` (it sets ``SUMO_HOME`` and ``PROJ_LIB``) as a side effect.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path


class SumoError(Exception):
    """SUMO is missing, or one of its programs failed; ``str(error)`` is one line."""


@functools.cache
def sumo_home() -> Path:
    """The SUMO installation folder (the one holding ``bin/``, ``tools/`` and ``data/``)."""
    spec = importlib.util.find_spec("sumo")
    if spec is not None and spec.submodule_search_locations:
        home = Path(next(iter(spec.submodule_search_locations)))
        if (home / "bin").is_dir():
            return home
    env = os.environ.get("SUMO_HOME")
    if env and (Path(env) / "bin").is_dir():
        return Path(env)
    raise SumoError("SUMO not found: install the eclipse-sumo package or set SUMO_HOME")


def binary(name: str) -> Path:
    """The path of one SUMO program, e.g. ``binary("netconvert")``."""
    bin_dir = sumo_home() / "bin"
    for candidate in (bin_dir / name, bin_dir / f"{name}.exe"):
        if candidate.is_file():
            return candidate
    raise SumoError(f"SUMO program {name!r} not found in {bin_dir}")


def xsd_dir() -> Path:
    """SUMO's XML schemas (``additional_file.xsd``, ``sumoConfiguration.xsd``, ...)."""
    return sumo_home() / "data" / "xsd"


def tools_dir() -> Path:
    """SUMO's Python tools (``randomTrips.py``, ``sumolib``, ...)."""
    return sumo_home() / "tools"


def tool_environment() -> dict[str, str]:
    """The environment SUMO's programs run in: this one, plus ``SUMO_HOME`` and PROJ's data.

    ``SUMO_HOME`` lets netconvert find its type maps and validate XML input against the local
    schemas. SUMO links its own PROJ library, which finds no database of its own: without one it
    prints ``pj_obj_create: Cannot find proj.db`` and cannot project. It is pointed at the copy
    SUMO ships, which matches that library. This PROJ reads ``PROJ_LIB``, newer ones read
    ``PROJ_DATA``; both are set.
    """
    env = dict(os.environ)
    home = sumo_home()
    env["SUMO_HOME"] = str(home)
    proj = home / "data" / "proj"
    if (proj / "proj.db").is_file():
        env["PROJ_LIB"] = env["PROJ_DATA"] = str(proj)
    return env


def _first_error_line(stderr: str) -> str:
    """The line of a SUMO program's error output that says what went wrong."""
    lines = [line.strip() for line in stderr.splitlines() if line.strip()]
    for line in lines:
        if line.startswith("Error:"):
            return line[len("Error:"):].strip()
    if any(line.startswith("Traceback (most recent call last)") for line in lines):
        return lines[-1]  # a Python tool (randomTrips.py, ...) died: its exception says why
    for line in lines:
        if not line.startswith(("Warning:", "Quitting", "pj_obj_create")):
            return line
    return ""


def _run_stoppable(command: list[str], timeout: float | None) -> subprocess.CompletedProcess:
    """Run ``command`` to its end as a helper process (:func:`atnp_sumo.lifetime.start_helper`:
    a process group of its own, which dies with the run); when a signal asks the run to stop
    meanwhile, the tool's whole group is ended and :class:`~atnp_sumo.errors.RunStopped`
    raised."""
    from atnp_sumo.errors import STOPPED_BEFORE_START, RunStopped
    from atnp_sumo.lifetime import StopRequest, start_helper, stop_helper

    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = start_helper(command, stdout=out, stderr=err, text=True, env=tool_environment())
        deadline = None if timeout is None else time.monotonic() + timeout
        try:
            while True:
                try:
                    code = proc.wait(timeout=0.2)
                    break
                except subprocess.TimeoutExpired:
                    stop = StopRequest.current()
                    if deadline is not None and time.monotonic() > deadline:
                        raise
                    if stop is not None and stop.requested:
                        raise RunStopped(STOPPED_BEFORE_START) from None
        except BaseException:  # stopped, timed out, or Ctrl-C without our handler: no orphan
            stop_helper(proc)
            raise
        stop_helper(proc)  # what the tool started and left behind goes with it
        out.seek(0)
        err.seek(0)
        return subprocess.CompletedProcess(command, code, out.read(), err.read())


def run_tool(args: Sequence[str | os.PathLike], *, what: str,
             timeout: float | None = None) -> subprocess.CompletedProcess:
    """Run a SUMO program or tool and return the finished process (output captured as text).

    ``args[0]`` is a program name (``"netconvert"``, ``"sumo"``, ...), a tool script name
    relative to :func:`tools_dir` ending in ``.py`` (run with this Python), or a path. ``what``
    says what the run is for; it goes into the :class:`SumoError` raised when the program exits
    with an error, together with the first error line it printed.
    """
    if not args:
        raise ValueError("run_tool needs at least the program name")
    name = str(args[0])
    if name.endswith(".py"):
        script = Path(name) if Path(name).is_file() else tools_dir() / name
        command = [sys.executable, str(script)]
    elif os.sep in name or (os.altsep and os.altsep in name):
        command = [name]
    else:
        command = [str(binary(name))]
    command += [str(arg) for arg in args[1:]]
    tool = Path(name).name
    try:
        proc = _run_stoppable(command, timeout)
    except subprocess.TimeoutExpired:
        raise SumoError(f"{tool} failed ({what}): no result after {timeout} s") from None
    except OSError as exc:
        raise SumoError(f"{tool} failed ({what}): {exc}") from None
    if proc.returncode != 0:
        detail = _first_error_line(proc.stderr) or _first_error_line(proc.stdout)
        detail = detail or f"exit code {proc.returncode}"
        raise SumoError(f"{tool} failed ({what}): {detail}")
    return proc
