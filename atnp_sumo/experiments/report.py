"""Tabulate a sweep in the paper's layout: ``python -m atnp_sumo.report DIR [--output FILE]``.

DIR is what ``python -m atnp_sumo.sweep`` writes: ``DIR/sweep.toml`` (a copy of the sweep file;
only its ``[report]`` section, ``scenario`` and ``seeds`` are read) and ``DIR/results.csv`` (one
row per run: ``run_id, status, error, wall_time_s``, the swept scenario keys, then the metrics
``sim_time_s``/``real_time_factor``/``air.*``/``ground.*``). The report is DIR/report.md (or
FILE) and one PNG per metric in DIR/plots/.

The ``[report]`` section::

    title = "New York City"
    paper = "nyc"                 # optional: a table of atnp_sumo.experiments.paper to print
    beside ours rows = ["control.assignment"] # row groups inside each metric block
    columns = ["control.trajectory", "air.agents", "map.vertiports"]  # one header row each
    metrics = [...]               # optional: results.csv columns, one table of them; default
                                  # the paper's six (twice, by both rules, when paper is set)
    plot_x = "air.agents"         # optional: x axis of the plots
    plot_series = "..."           # optional: one line per value; default the first of rows
    plot_panels = "..."           # optional: one panel per value; default control.trajectory
                                  # when it is among columns

Runs with status ``ok`` are grouped by every swept key except ``seed``; a group is one table
cell (its rows and columns values must pick one group) and holds the mean, the population
standard deviation (ddof = 0) and the number of seeds of each metric. report.md holds, in order:

- a title and one line naming the scenario, the seeds and the runs per status;
- one line per metric row saying how it is counted (:data:`RULES`);
- markdown tables in the paper's layout: a header row per ``columns`` key (its label, an
  empty cell, then the key's value in each column), a ``*Metric* | *Assignment*`` row, then per
  metric a block of one row per ``rows`` value. A cell is ``0.180 ± 0.024 (paper 0.182 ±
  0.053)``: ours, then the paper's value for the same setting (atnp_sumo.experiments.paper) when
  the table shows the paper's values and the paper has the cell; ``[n=2]`` after ours when fewer
  seeds contribute than to the fullest cell; ``—`` when no run of the cell finished. Decimals as in
  the paper (3 for rates and the trip ratio, 1 for passengers per hour, 0 for seconds).

  With ``paper`` set and no ``metrics``, two tables: "Under the paper's rules" (the
  ``paper.PAPER_RULE_METRICS``, counted as the authors' code counts, each cell beside the
  paper's value of the row it reproduces) and "Under our rules" (the paper's six metric keys,
  counted our way, without the paper's values: they count differently). A results.csv from
  before the paper-rule metrics has only the second, and a note says so. Otherwise one table
  (of ``metrics``, or the paper's six), the paper's values beside the metrics it has;
- links to the plots (``plots/<metric>.png``, relative to report.md), one per tabulated metric,
  the paper's points on those of a table that shows the paper's values;
- the cells with fewer seeds, and metrics some seeds left empty;
- the runs that did not finish (run_id, status, error).

Columns and rows are ordered by value for numbers and by first appearance in results.csv (the
sweep file's order) otherwise. Plots: one line per ``plot_series`` value with ± std error bars,
the paper's values as hollow squares on dashed lines, one panel per ``plot_panels`` value; the
y axis is logarithmic when the values span more than two decades (symmetric-log when some are
zero), the x axis when it spans a decade or more.

Nothing is written until all input has been read and checked: bad input is one line
``error: <file>: <what>`` on stderr and exit code 2, as in ``atnp_sumo.run``.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

from atnp_sumo.errors import CommandLineParser, InputError, os_error_line
from atnp_sumo.experiments.report_markdown import (
    BOTH_RULES,
    KEY_LABELS,
    OUR_RULE,
    PAPER_RULE,
    RULES,
    cell_text,
    code_lines,
    format_stat,
    format_value,
    key_label,
    metric_decimals,
    metric_label,
    metric_title,
    render_markdown,
)
from atnp_sumo.experiments.report_plots import (
    LOG_SPAN,
    Line,
    draw_metric_plot,
    plot_file_name,
    plot_lines,
)
from atnp_sumo.experiments.report_results import (
    CODE_COLUMNS,
    DEFAULT_PLOT_PANELS,
    DEFAULT_PLOT_X,
    FIRST_METRIC_COLUMNS,
    REPORT_KEYS,
    REQUIRED_COLUMNS,
    ReportSettings,
    Results,
    Run,
    load_report_settings,
    parse_setting,
    read_results,
)
from atnp_sumo.experiments.report_stats import (
    METRIC_DECIMALS,
    OUR_RULES_HEADING,
    PAPER_RULES_HEADING,
    SEED,
    TRIP_COUNT,
    TRIP_SPREAD,
    Group,
    Layout,
    MetricTable,
    Stats,
    build_layout,
    group_runs,
    plot_papers,
    pooled_trip_stats,
    report_tables,
    table_metrics,
)
from atnp_sumo.experiments.sweep import RESULTS, SWEEP_COPY  # the files the sweep writes
from atnp_sumo.files import atomic_write_text, recording

__all__ = [
    "BOTH_RULES", "CODE_COLUMNS", "DEFAULT_PLOT_PANELS", "DEFAULT_PLOT_X",
    "FIRST_METRIC_COLUMNS", "Group", "KEY_LABELS", "LOG_SPAN", "Layout", "Line",
    "METRIC_DECIMALS", "MetricTable", "OUR_RULE", "OUR_RULES_HEADING", "PAPER_RULE",
    "PAPER_RULES_HEADING", "REPORT_KEYS", "REQUIRED_COLUMNS", "RULES", "ReportSettings",
    "Results", "Run", "SEED", "Stats", "TRIP_COUNT", "TRIP_SPREAD", "build_layout",
    "cell_text", "code_lines", "draw_metric_plot", "format_stat", "format_value", "group_runs",
    "key_label", "load_report_settings", "metric_decimals", "metric_label", "metric_title",
    "parse_setting", "plot_file_name", "plot_lines", "plot_papers", "pooled_trip_stats",
    "read_results", "render_markdown", "report_tables", "table_metrics",
]


REPORT = "report.md"
PLOTS = "plots"


def _check_keys(settings: ReportSettings, results: Results) -> None:
    swept = results.swept_keys
    expected = f"(swept keys in {results.source.name}: {', '.join(swept) or 'none'})"
    for name in ("rows", "columns"):
        for key in getattr(settings, name):
            if key not in swept:
                raise InputError(f"is not a swept key {expected}", file=settings.source,
                                 key=f"report.{name}", value=key)
    for name in ("plot_series", "plot_panels"):
        key = getattr(settings, name)
        if key is not None and key not in swept:
            raise InputError(f"is not a swept key {expected}", file=settings.source,
                             key=f"report.{name}", value=key)
    if settings.plot_x_given and settings.plot_x not in swept:
        raise InputError(f"is not a swept key {expected}", file=settings.source,
                         key="report.plot_x", value=settings.plot_x)
    # Without any metric column no run has finished; a named metric cannot be checked then.
    if settings.metrics_given and results.metric_columns:
        for metric in settings.metrics:
            if metric not in results.metric_columns:
                raise InputError(f"is not a column of {results.source.name}",
                                 file=settings.source, key="report.metrics", value=metric)


def make_report(directory: str | Path, output: str | Path | None = None) -> tuple[Path, list[Path]]:
    """Write the report of the sweep results in ``directory`` and its plots; returns the report
    path and the plot paths. Raises InputError (before writing anything) for bad input."""
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError("no such directory (expected a sweep results directory)",
                         file=directory)
    settings = load_report_settings(directory / SWEEP_COPY)
    results = read_results(directory / RESULTS)
    _check_keys(settings, results)
    report_path = directory / REPORT if output is None else Path(output)
    if not report_path.parent.is_dir() or report_path.is_dir():
        raise InputError("not a file in an existing folder", file=report_path)
    tables, notes = report_tables(settings, results.metric_columns)
    metrics = table_metrics(tables)
    groups = group_runs(results, metrics)
    layout = build_layout(groups, settings) if groups else None
    plot_dir = directory / PLOTS
    plots: dict[str, Path] = {}
    if groups and settings.plot_x in results.swept_keys:
        plots = {metric: plot_dir / plot_file_name(metric) for metric in metrics}
    elif groups:
        notes.append(f"no plots: `{settings.plot_x}` (plot_x) is not a swept key")
    links = {metric: Path(os.path.relpath(path, report_path.parent.resolve())).as_posix()
             for metric, path in ((m, p.resolve()) for m, p in plots.items())}
    text = render_markdown(settings, results, groups, layout, tables, links, notes)
    if plots:
        plot_dir.mkdir(exist_ok=True)
    papers = plot_papers(tables)
    # the report and its plots replace only files this program wrote (each folder's
    # manifest; in a folder from before manifests, the files under the names it writes)
    with contextlib.ExitStack() as recorded:
        if plots:
            recorded.enter_context(recording(plot_dir, adopt=[p.name for p in plots.values()],
                                                      kind="report"))
        recorded.enter_context(recording(report_path.parent, kind="report",
                                         adopt=[REPORT] if output is None else []))
        for metric, path in plots.items():
            draw_metric_plot(path, groups, settings, metric, papers[metric])
        atomic_write_text(report_path, text)
    return report_path, list(plots.values())


def get_parser() -> argparse.ArgumentParser:
    parser = CommandLineParser(
        prog="python -m atnp_sumo.report",
        description="Tabulate a sweep's results.csv in the paper's layout (mean ± std over "
                    "seeds, the paper's values beside ours) and plot each metric.")
    parser.add_argument("directory", type=Path, help="the sweep's output directory")
    parser.add_argument("--output", type=Path, default=None,
                        help=f"the markdown file to write (default DIR/{REPORT}); plots go to "
                             f"DIR/{PLOTS}/ either way")
    return parser


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    try:
        report_path, plot_paths = make_report(args.directory, args.output)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine refused a read or a write
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
    count = f"{len(plot_paths)} plot" + ("s" if len(plot_paths) > 1 else "")
    where = f" and {count} in {plot_paths[0].parent}" if plot_paths else ""
    print(f"report: {report_path}{where}")
    return 0

