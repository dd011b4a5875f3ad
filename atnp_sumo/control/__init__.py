"""The three decision phases, each behind a small protocol and chosen by name.

``registry.py`` maps the names used in ``scenario.toml`` and on the command line to classes.
"""
