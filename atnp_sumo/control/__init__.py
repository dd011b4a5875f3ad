"""The three decision phases (assignment, flight level, trajectory), each implementing a
protocol of :mod:`atnp_sumo.air.policy` and chosen by name.

``registry.py`` maps the names used in ``scenario.toml`` and on the command line to classes.

May import: the core modules and :mod:`atnp_sumo.air`.
"""
