"""Processes the tests start, found by parentage: a test touches only what it started.

Under pytest-xdist several tests (and other CI jobs on the host) run at once, so a process is
never picked by a pattern over every command line on the machine, and every X server a test
asks for starts its search for a free display at a number of its own.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import psutil

XVFB = shutil.which("xvfb-run")
SCREEN = "-screen 0 1400x1100x24"


def descendants(pid: int) -> list[psutil.Process]:
    """Every living process below ``pid`` (children, grandchildren, ...)."""
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _command_line(process: psutil.Process) -> str:
    try:
        return " ".join(process.cmdline())
    except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
        return ""


def descendants_running(pid: int, *fragments: str) -> list[psutil.Process]:
    """The processes below ``pid`` whose command line holds every one of ``fragments``."""
    return [p for p in descendants(pid)
            if (line := _command_line(p)) and all(f in line for f in fragments)]


def runs_below(pid: int, marker: str) -> list[psutil.Process]:
    """The runs below ``pid`` (a sweep) whose command line holds ``marker``: ``python -m
    atnp_sumo.run`` processes, or runs forked by the sweep's fork launcher (named
    ``atnp_sumo.run``; their command line is the fork server's, their stdout the run's log,
    ``logs/<run-id>.log``)."""
    found = []
    for process in descendants(pid):
        line = _command_line(process)
        if "atnp_sumo.run" in line and marker in line:
            found.append(process)
            continue
        try:
            forked = process.name() == "atnp_sumo.run"
            log = os.readlink(f"/proc/{process.pid}/fd/1") if forked else ""
        except (OSError, psutil.Error):
            continue
        if forked and marker in Path(log).name:
            found.append(process)
    return found


def xvfb_prefix() -> list[str]:
    """``xvfb-run`` with a virtual screen, searching for a free display from a number of this
    process's own (xvfb-run -a alone starts every search at 99: two at once may pick one)."""
    assert XVFB is not None, "xvfb-run is not installed"
    first = 100 + (os.getpid() % 400) * 10
    return [XVFB, "-a", "-n", str(first), "-s", SCREEN]


def absent_display() -> str:
    """A display name no X server on this host answers to (no lock file, no socket)."""
    for number in range(7000 + os.getpid() % 1000, 9000):
        if not (Path(f"/tmp/.X{number}-lock").exists()
                or Path(f"/tmp/.X11-unix/X{number}").exists()):
            return f":{number}"
    raise AssertionError("no free display number")
