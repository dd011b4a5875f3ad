"""The SUMO release the project supports, and a one-line warning when the installed SUMO
packages are not all of it.

``pyproject.toml`` pins eclipse-sumo (sumo, netconvert, SUMO's tools), libsumo, sumolib, traci
and sumo-data (SUMO_HOME's data) to one release. An environment installed otherwise can mix
them (libsumo 1.28 runs the co-simulation while ``sumo -c`` of the run's folder is 1.29): the
command lines say so at start-up, once, instead of letting results differ between the two.
"""

from __future__ import annotations

import functools
from importlib import metadata

#: the release every SUMO package is pinned to (PyPI's libsumo stops at 1.28.0)
SUPPORTED = "1.28.0"
PACKAGES = ("eclipse-sumo", "libsumo", "sumolib", "traci", "sumo-data")


def installed_versions() -> dict[str, str | None]:
    """Each SUMO package's installed version (None: not installed)."""
    found = {}
    for name in PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = None
    return found


def mismatch(versions: dict[str, str | None]) -> str | None:
    """One line when the installed SUMO packages are not all of one release, else None.
    Packages that are absent (SUMO found through SUMO_HOME, say) are not counted."""
    present = {name: v for name, v in versions.items() if v is not None}
    if len(set(present.values())) <= 1:
        return None
    listed = ", ".join(f"{name} {v}" for name, v in present.items())
    return (f"warning: the SUMO packages are of different releases ({listed}); the project "
            f"supports {SUPPORTED} for all: pip install -e . installs it")


@functools.cache
def release_warning() -> str | None:
    """:func:`mismatch` of this environment, looked up once per process."""
    return mismatch(installed_versions())
