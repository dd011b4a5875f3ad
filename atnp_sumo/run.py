"""The command ``python -m atnp_sumo.run``; its work is in :mod:`atnp_sumo.run_command`.

Only the entry point: ``from atnp_sumo import run`` is the API's :func:`atnp_sumo.api.run`, and
a program that imports this module binds it over that name (Python binds every submodule it
imports onto its package). The command's names (``main``, ``get_parser``, ...) are read from
here all the same, for scripts that did.
"""

if __name__ == "__main__":  # before anything else: from here on a signal is a stop request
    from atnp_sumo.lifetime import StopRequest

    StopRequest.install_for_good()

import signal
import sys


def __getattr__(name: str):
    import atnp_sumo.run_command as command

    return getattr(command, name)


if __name__ == "__main__":
    from atnp_sumo.run_command import main

    code = main()
    # The work is done and every file closed. The interpreter's shutdown puts the default
    # handler back for every signal a Python handler caught, so a late Ctrl-C would turn a
    # finished run into a killed one (exit -2): ignored signals stay ignored through it.
    for late in (signal.SIGINT, signal.SIGTERM):
        signal.signal(late, signal.SIG_IGN)
    sys.exit(code)
