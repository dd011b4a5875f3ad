"""atnp_sumo: air-taxi networks (the paper's ATNP) over real cities, co-simulated with Eclipse SUMO.

The Python API is two names (``docs/api.md``)::

    from atnp_sumo import load_scenario, run

    result = run(load_scenario("scenarios/nyc"), overrides={"air.agents": 5}, sumo=False)

``run`` is :func:`atnp_sumo.api.run`; the command ``python -m atnp_sumo.run`` runs through it.

The packages, each importing only those before it (``tests/test_layout.py`` checks it):

* core modules ``errors``, ``files``, ``lifetime``, ``config``: errors, atomic files, the
  scenario schema;
* ``maps``: regions, population, land, roads, and the vertiport maps generated from them;
* ``air``: the air model (fleet, kinematics, conflicts, demand, simulator, metrics);
* ``control``: the three decision phases (assignment, flight level, trajectory);
* ``output``: files in SUMO's formats, their readers, figures;
* ``sumo``: the one boundary to SUMO (libsumo, TraCI, sumolib, SUMO's programs);
* ``runs``: how one run happens (:mod:`atnp_sumo.runs.pipeline`), for the API and the CLI;
* ``experiments``: sweeps, reports, the paper's tables, figures of finished runs.

The command-line entry points stay at the top: ``run``, ``scenario``, ``sweep``, ``report``,
``plot``, ``build``, ``config``. Importing this package needs neither SUMO nor ``SUMO_HOME``.
"""

__version__ = "0.2.0"

# Before anything imports numpy: its baseline loops only (atnp_sumo/numpy_pin.py says why).
from atnp_sumo.numpy_pin import pin_numpy  # noqa: E402

pin_numpy()

__all__ = ["load_scenario", "run"]


def __getattr__(name: str):
    # Lazy, so that importing a subpackage (the air model, say) loads nothing else.
    if name == "load_scenario":
        from atnp_sumo.api import load_scenario

        return load_scenario
    if name == "run":
        from atnp_sumo.api import run

        return run
    raise AttributeError(f"module 'atnp_sumo' has no attribute {name!r}")
