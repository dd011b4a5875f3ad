"""Where a result came from: the code's version and git commit, the interpreter, the packages.

Every ``summary.json`` carries :func:`provenance` as its ``provenance`` block, and a sweep's
``results.csv`` carries each run's ``commit`` and ``dirty``, so a table can say which code made
each row and ``python -m atnp_sumo.reproduce`` can tell a changed result from changed code.

``commit`` is the commit of the git checkout this package is imported from (null when it is
installed outside one, or git is missing). ``dirty`` is true when anything that changes a result
differs from that commit: the package's own sources, the derived network and map files, the
scenarios and ``pyproject.toml`` (``RESULT_PATHS``; tracked changes and new
untracked files alike). The results, docs, tests and benchmarks are left out: a sweep that
rewrites its own ``results.csv`` in the checkout must not make its later runs "dirty".
``code_digest`` tells two dirty trees apart: a sweep resumes only the runs whose code matches.
"""

from __future__ import annotations

import functools
import hashlib
import platform
import subprocess
from importlib import metadata
from pathlib import Path

from atnp_sumo import __version__
from atnp_sumo.numpy_pin import numpy_dispatch

#: the paths of a checkout whose changes change a result (see the module docstring)
RESULT_PATHS = ("atnp_sumo", "networks", "scenarios", "pyproject.toml")

#: the distributions a summary names (``sumo`` is libsumo's, the engine that runs the ground)
PACKAGES = {"numpy": "numpy", "scipy": "scipy", "numba": "numba", "sumo": "libsumo",
            "eclipse-sumo": "eclipse-sumo", "sumolib": "sumolib", "traci": "traci",
            "pyproj": "pyproj", "shapely": "shapely", "ortools": "ortools"}


def _git(checkout: Path, *args: str) -> str | None:
    try:
        done = subprocess.run(["git", "-C", str(checkout), *args], capture_output=True,
                              text=True, timeout=30, stdin=subprocess.DEVNULL)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state(package_dir: Path | None = None) -> tuple[str | None, bool | None]:
    """``(commit, dirty)`` of the checkout holding ``package_dir`` (this package by default);
    ``(None, None)`` outside a checkout whose tracked files include the package."""
    state = _checkout(package_dir)
    return (None, None) if state is None else state[1:]


def _checkout(package_dir: Path | None) -> tuple[Path, str, bool | None] | None:
    """``(top folder, commit, dirty)`` of the checkout holding ``package_dir``, or None."""
    package_dir = Path(package_dir or Path(__file__).resolve().parent)
    top = _git(package_dir, "rev-parse", "--show-toplevel")
    if top is None:
        return None
    top_dir = Path(top.strip())
    # the package must be part of that checkout (not a venv that happens to lie inside one)
    if _git(top_dir, "ls-files", "--error-unmatch", "--",
            str(package_dir / "__init__.py")) is None:
        return None
    commit = _git(top_dir, "rev-parse", "HEAD")
    if commit is None:
        return None
    status = _git(top_dir, "status", "--porcelain", "--", *RESULT_PATHS)
    return top_dir, commit.strip(), (None if status is None else bool(status.strip()))


def code_digest(package_dir: Path | None = None) -> str | None:
    """A digest of the code as it is, not as committed: the commit, the changes of the
    ``RESULT_PATHS`` against it and the untracked files among them, so two runs from one dirty
    tree match and runs from two different dirty trees do not. None outside a checkout."""
    return _digest(_checkout(package_dir))


def _digest(state: tuple[Path, str, bool | None] | None) -> str | None:
    if state is None:
        return None
    top, commit, dirty = state
    digest = hashlib.sha256(commit.encode())
    if dirty:
        digest.update((_git(top, "diff", "HEAD", "--binary", "--", *RESULT_PATHS) or "").encode())
        others = _git(top, "ls-files", "--others", "--exclude-standard", "-z", "--",
                      *RESULT_PATHS) or ""
        for name in sorted(filter(None, others.split("\0"))):
            digest.update(name.encode() + b"\0")
            try:
                digest.update((top / name).read_bytes())
            except OSError:
                digest.update(b"(unreadable)")
    return digest.hexdigest()[:16]


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name, distribution in PACKAGES.items():
        try:
            versions[name] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


@functools.cache
def provenance() -> dict:
    """The ``provenance`` block of a summary (computed once per process)."""
    # one look at the checkout for the three fields (git runs are most of this block's cost:
    # every run of a sweep is a process of its own)
    state = _checkout(None)
    commit, dirty = (None, None) if state is None else state[1:]
    return {
        "version": __version__,
        "commit": commit,
        "dirty": dirty,
        "code_digest": _digest(state),
        "python": platform.python_version(),
        "packages": package_versions(),
        "platform": f"{platform.platform()} ({platform.machine()})",
        "numpy_dispatch": numpy_dispatch(),
    }
