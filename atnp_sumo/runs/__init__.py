"""How one run happens, for the Python API and the command line alike: the air run built from a
scenario (:mod:`~atnp_sumo.runs.airrun`), its files recorded as it goes
(:mod:`~atnp_sumo.runs.recorder`), its summary (:mod:`~atnp_sumo.runs.summary`), and the
pipeline that co-simulates it with SUMO or flies it alone (:mod:`~atnp_sumo.runs.pipeline`).

May import: the core modules, ``maps``, ``air``, ``control``, ``output`` and ``sumo``.
"""
