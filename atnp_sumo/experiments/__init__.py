"""Many runs and what is made of them: sweeps on local cores or Dask
(:mod:`~atnp_sumo.experiments.sweep`), reports in the paper's layout
(:mod:`~atnp_sumo.experiments.report`, with the paper's own tables in
:mod:`~atnp_sumo.experiments.paper`), and figures of a finished run
(:mod:`~atnp_sumo.experiments.plot`).

May import: everything but the command-line modules. Their commands are
``python -m atnp_sumo.sweep``, ``atnp_sumo.report`` and ``atnp_sumo.plot``.
"""
