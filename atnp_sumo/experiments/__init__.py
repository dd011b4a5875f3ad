"""Many runs and what is made of them: sweeps on local cores or Dask
(:mod:`~atnp_sumo.experiments.sweep`), reports in the paper's layout
(:mod:`~atnp_sumo.experiments.report`, with the paper's own tables in
:mod:`~atnp_sumo.experiments.paper`), and figures of a finished run
(:mod:`~atnp_sumo.experiments.plot`).

Each of the three is its command's module (the names a script imports are all there) over
the modules that do the work, one room each:

* sweep: ``sweep_file`` (the sweep file, read and checked; run ids), ``sweep_run`` (one run,
  locally or on a Dask worker; whether a folder is done), ``sweep_results`` (results.csv),
  ``sweep_schedule`` (resume, the workers or the cluster, a stop passed on);
* report: ``report_results`` (the ``[report]`` settings, results.csv as runs),
  ``report_stats`` (groups over seeds, the pooled trip ratio, the tables' layout),
  ``report_markdown`` (cells, tables, rules, the provenance lines), ``report_plots``;
* plot: ``plot_folder`` (reading a run's folder), ``plot_replay`` (the moment shown),
  ``plot_figures`` (tracks, density, comparison, timeline, noise), ``plot_animation``,
  ``plot_operations`` (pads, charge, door to door).

May import: everything but the command-line modules. Their commands are
``python -m atnp_sumo.sweep``, ``atnp_sumo.report`` and ``atnp_sumo.plot``.
"""
