"""What a sweep's fork server loads once, so that each run forked from it starts with it loaded.

The fork launcher (:mod:`atnp_sumo.experiments.sweep_launch`) names this module in
``set_forkserver_preload``: the server imports it, then forks every run from that state. It
imports what ``python -m atnp_sumo.run`` imports (numpy, numba, scipy, pyproj, shapely, the air
model, the controllers) and loads the numba kernels a run calls from numba's cache (their
modules' ``warm_up()``). It runs no simulation, draws no random number and writes nothing a run
would not (a kernel missing from the cache is compiled and cached, as the run's own
``warm_up()`` would do).

Never ``atnp_sumo.run`` itself: the child runs that module as ``__main__`` (runpy), and a copy
imported beforehand would make runpy warn. Never libsumo: a run loads it when it needs SUMO.
"""

from __future__ import annotations

import importlib

#: the modules a run imports, heaviest first (their own imports follow)
MODULES = (
    "numpy", "numba", "scipy.sparse", "scipy.spatial", "pyproj", "shapely", "shapely.geometry",
    "atnp_sumo.run_command", "atnp_sumo.api", "atnp_sumo.runs.airrun", "atnp_sumo.runs.pipeline",
    "atnp_sumo.air.sim", "atnp_sumo.air.conflicts", "atnp_sumo.air.conflicts_kernel",
    "atnp_sumo.control.registry", "atnp_sumo.control.assignment", "atnp_sumo.control.proposed",
    "atnp_sumo.control.density", "atnp_sumo.control.holding", "atnp_sumo.control.mcts",
    "atnp_sumo.control.transport", "atnp_sumo.control.transport_grouped",
    "atnp_sumo.control.flightlevels",
    "atnp_sumo.maps.vertiport_map", "atnp_sumo.maps.vertiports", "atnp_sumo.output.summary",
)

#: the modules whose ``warm_up()`` loads the kernels a run calls
KERNELS = (
    "atnp_sumo.control.assignment_kernel", "atnp_sumo.control.transport_kernel",
    "atnp_sumo.control.transport_grouped_kernel", "atnp_sumo.control.density_kernel",
    "atnp_sumo.control.mcts_kernel", "atnp_sumo.control.holding_kernel",
)


def preload() -> list[str]:
    """Import :data:`MODULES` and warm :data:`KERNELS` up; returns the names that failed (any
    error: the server must live, and the run that needs the module reports the error itself,
    in its own log)."""
    missing = []
    for name in MODULES:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - the run that needs it reports the error itself
            missing.append(name)
    for name in KERNELS:
        try:
            importlib.import_module(name).warm_up()
        except Exception:  # noqa: BLE001 - a broken cache or kernel: the run reports it
            missing.append(name)
    return missing


preload()
