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
import csv
import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from atnp_sumo.errors import CommandLineParser, InputError, os_error_line, read_toml
from atnp_sumo.experiments import paper
from atnp_sumo.experiments.sweep import RESULTS, SWEEP_COPY  # the files the sweep writes
from atnp_sumo.files import atomic_write_text, recording
from atnp_sumo.output.plots import _pyplot, _save_atomic

REPORT = "report.md"
PLOTS = "plots"

REQUIRED_COLUMNS = ("run_id", "status", "error", "wall_time_s")
CODE_COLUMNS = ("commit", "dirty")
# The first metric columns the sweep writes; the swept keys sit between these and wall_time_s.
FIRST_METRIC_COLUMNS = ("sim_time_s", "real_time_factor")
SEED = "seed"

REPORT_KEYS = ("title", "paper", "rows", "columns", "metrics", "plot_x", "plot_series",
               "plot_panels")
DEFAULT_PLOT_X = "air.agents"
DEFAULT_PLOT_PANELS = "control.trajectory"

#: How scenario keys are named in table headings and plot labels.
KEY_LABELS = {
    "control.assignment": "Assignment",
    "control.trajectory": "Trajectory",
    "control.flight_level": "Flight-level selection",
    "air.agents": "Agents",
    "air.flight_levels": "Flight levels",
    "map.vertiports": "Vertiports",
    "region": "Region",
    "mode": "Mode",
}

#: Decimals as the paper prints them: rates and the trip ratio 3, passengers per hour 1,
#: seconds 0. Other metrics: 0 for seconds (``*_s``), else 3.
METRIC_DECIMALS = {
    paper.NMAC: 3, paper.LOS: 3, paper.PASSENGERS: 1,
    paper.WAIT_MEAN: 0, paper.WAIT_MAX: 0, paper.TRIP_RATIO: 3,
}
# A paper-rule metric is printed like the paper's row it reproduces.
METRIC_DECIMALS.update({metric: METRIC_DECIMALS[rule.published]
                        for metric, rule in paper.PAPER_RULE_METRICS.items()})

PAPER_RULE, OUR_RULE, BOTH_RULES = "paper's rule", "our rule", "both rules"

#: How each tabulated metric is counted, one line each in the report: (rule, description).
#: The paper-rule counts are facts of the authors' public code (see atnp_sumo.air.metrics).
RULES: dict[str, tuple[str, str]] = {
    paper.NMAC_PAPER: (PAPER_RULE, "NMAC events counted at step ends over ordered pairs with "
                                   "the authors' 60 s pair cooldown, halved, divided by the "
                                   "number of agents (per agent per run, not per hour)"),
    paper.LOS_PAPER: (PAPER_RULE, "LOS events counted the same way: at step ends over ordered "
                                  "pairs with the 60 s pair cooldown, halved, divided by the "
                                  "number of agents (not by hours)"),
    paper.PASSENGERS: (BOTH_RULES, "passengers delivered per agent per simulated hour"),
    paper.WAIT_MEAN: (BOTH_RULES, "mean wait from a passenger's arrival at its vertiport to its "
                                  "pickup (one still waiting at the end counts with its wait "
                                  "so far)"),
    paper.WAIT_MAX: (BOTH_RULES, "the longest of those waits"),
    paper.TRIP_RATIO_PAPER: (PAPER_RULE, "cruise speed × time with the passenger on board "
                                         "(holding included, as the authors count it) over "
                                         "(straight distance between the vertiports − 2 × "
                                         "landing radius)"),
    paper.NMAC: (OUR_RULE, "NMAC encounters in continuous time (closest approach inside each "
                           "step; a pair counts once until it separates again), per agent per "
                           "simulated hour"),
    paper.LOS: (OUR_RULE, "LOS encounters in continuous time, counted the same way, per agent "
                          "per simulated hour"),
    paper.TRIP_RATIO: (OUR_RULE, "time on board over the shortest possible flight time in this "
                                 "model"),
}

PAPER_RULES_HEADING = "Under the paper's rules"
OUR_RULES_HEADING = "Under our rules"

# A y axis goes logarithmic when its positive values span more than this ratio (two decades).
LOG_SPAN = 100.0


# ---------------------------------------------------------------------------------------------
# Input


@dataclass(frozen=True)
class ReportSettings:
    """The ``[report]`` section of a sweep file, with defaults filled in."""

    source: Path
    title: str
    paper: str | None
    rows: tuple[str, ...]
    columns: tuple[str, ...]
    metrics: tuple[str, ...]
    metrics_given: bool  # False: the paper's six by default
    plot_x: str
    plot_x_given: bool
    plot_series: str | None
    plot_panels: str | None
    scenario: str | None
    seeds: object


def _key_list(section: Mapping, key: str, path: Path, *, required: bool) -> tuple[str, ...]:
    if key not in section:
        if required:
            raise InputError(f"[report] needs {key!r} (a list of dotted scenario keys)",
                             file=path)
        return ()
    value = section[key]
    if (not isinstance(value, list) or not value
            or not all(isinstance(item, str) and item for item in value)):
        raise InputError("must be a non-empty list of strings", file=path,
                         key=f"report.{key}", value=value)
    if len(set(value)) != len(value):
        raise InputError("names a key twice", file=path, key=f"report.{key}", value=value)
    return tuple(value)


def _optional_str(section: Mapping, key: str, path: Path) -> str | None:
    value = section.get(key)
    if value is not None and (not isinstance(value, str) or not value):
        raise InputError("must be a non-empty string", file=path, key=f"report.{key}",
                         value=value)
    return value


def load_report_settings(path: str | Path) -> ReportSettings:
    """Read and check the ``[report]`` section of the sweep file ``path``.

    Raises InputError for a missing or unreadable file, a missing section, unknown keys or
    values of the wrong kind. Whether the keys are swept is checked against results.csv later.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("missing (DIR must be a sweep results directory)", file=path)
    data = read_toml(path)
    section = data.get("report")
    if not isinstance(section, dict):
        raise InputError("has no [report] section", file=path)
    unknown = sorted(set(section) - set(REPORT_KEYS))
    if unknown:
        raise InputError(f"unknown [report] key {unknown[0]!r} (expected one of: "
                         f"{', '.join(REPORT_KEYS)})", file=path)
    title = _optional_str(section, "title", path) or "Sweep results"
    paper_table = _optional_str(section, "paper", path)
    if paper_table is not None and paper_table not in paper.TABLES:
        raise InputError(f"unknown paper table (expected one of: {', '.join(paper.TABLES)})",
                         file=path, key="report.paper", value=paper_table)
    rows = _key_list(section, "rows", path, required=True)
    columns = _key_list(section, "columns", path, required=True)
    both = [key for key in rows if key in columns]
    if both:
        raise InputError(f"{both[0]!r} is in both [report] rows and columns", file=path)
    metrics = _key_list(section, "metrics", path, required=False)
    plot_x = _optional_str(section, "plot_x", path)
    plot_series = _optional_str(section, "plot_series", path) or rows[0]
    plot_panels = _optional_str(section, "plot_panels", path)
    if plot_panels is None and DEFAULT_PLOT_PANELS in columns:
        plot_panels = DEFAULT_PLOT_PANELS
    plot_keys = [key for key in (plot_x or DEFAULT_PLOT_X, plot_series, plot_panels) if key]
    if len(set(plot_keys)) != len(plot_keys):
        if not any(key in section for key in ("plot_x", "plot_series", "plot_panels")):
            # Only the defaults collide (e.g. rows = ["air.agents"]): the x axis comes first.
            plot_series, plot_panels = None, None
        else:
            raise InputError(f"plot_x, plot_series and plot_panels must differ (got "
                             f"{', '.join(plot_keys)})", file=path)
    scenario = data.get("scenario")
    return ReportSettings(
        source=path, title=title, paper=paper_table, rows=rows, columns=columns,
        metrics=metrics or tuple(paper.PAPER_METRICS), metrics_given=bool(metrics),
        plot_x=plot_x or DEFAULT_PLOT_X, plot_x_given=plot_x is not None,
        plot_series=plot_series, plot_panels=plot_panels,
        scenario=scenario if isinstance(scenario, str) else None, seeds=data.get("seeds"))


@dataclass(frozen=True)
class Run:
    """One row of results.csv: swept settings as typed values, metrics as the cells' text."""

    run_id: str
    status: str
    error: str
    settings: dict[str, object]
    metrics: dict[str, str]
    line: int
    commit: str | None = None  # the code that made the run; None: unknown (no provenance)
    dirty: bool | None = None


@dataclass(frozen=True)
class Results:
    source: Path
    swept_keys: tuple[str, ...]
    metric_columns: tuple[str, ...]
    runs: tuple[Run, ...]


_INT = re.compile(r"[+-]?\d+")


def parse_setting(text: str) -> object:
    """A swept key's cell as written by the sweep: ints as ints, true/false as bools, other
    numbers as floats, anything else as text; an empty cell is None."""
    if text == "":
        return None
    if text in ("true", "false"):
        return text == "true"
    if _INT.fullmatch(text):
        return int(text)
    try:
        return float(text)
    except ValueError:
        return text


def read_results(path: str | Path) -> Results:
    """Read results.csv. The swept keys are the columns between ``wall_time_s`` and the first
    metric column (``sim_time_s`` or ``real_time_factor``); every later column is a metric. A
    metric that repeats a swept key's name (``air.agents``) is read from its metric column.

    Raises InputError for a missing file, missing required columns or a ragged row.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            table = list(csv.reader(handle))
    except FileNotFoundError:
        raise InputError("missing (DIR must be a sweep results directory)", file=path) from None
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise InputError(f"cannot read: {err}", file=path) from None
    if not table:
        raise InputError("is empty (no header row)", file=path)
    header = table[0]
    missing = [name for name in REQUIRED_COLUMNS if name not in header]
    if missing:
        raise InputError(f"missing column(s) {', '.join(missing)} (a sweep's results.csv starts "
                         f"with {', '.join(REQUIRED_COLUMNS)})", file=path)
    # the code columns (``commit``, ``dirty``) stand after ``wall_time_s`` where a sweep wrote
    # them; a table from before provenance has none
    code = {name: header.index(name) for name in CODE_COLUMNS if name in header}
    first_key = max([header.index("wall_time_s"), *code.values()]) + 1
    metric_start = min((header.index(name) for name in FIRST_METRIC_COLUMNS if name in header),
                       default=len(header))
    key_positions = {name: i for i, name in enumerate(header[first_key:metric_start], first_key)}
    metric_positions = {name: i for i, name in enumerate(header) if i >= metric_start}
    fixed = {name: header.index(name) for name in REQUIRED_COLUMNS}
    runs = []
    for line, cells in enumerate(table[1:], start=2):
        if not cells:
            continue
        if len(cells) != len(header):
            raise InputError(f"line {line}: {len(cells)} cells for {len(header)} columns",
                             file=path)
        runs.append(Run(
            run_id=cells[fixed["run_id"]], status=cells[fixed["status"]],
            error=cells[fixed["error"]],
            settings={name: parse_setting(cells[i]) for name, i in key_positions.items()},
            metrics={name: cells[i] for name, i in metric_positions.items()}, line=line,
            commit=cells[code["commit"]] or None if "commit" in code else None,
            dirty={"true": True, "false": False}.get(cells[code["dirty"]])
            if "dirty" in code else None))
    return Results(source=path, swept_keys=tuple(key_positions),
                   metric_columns=tuple(metric_positions), runs=tuple(runs))


# ---------------------------------------------------------------------------------------------
# Statistics


@dataclass(frozen=True)
class Stats:
    """Mean and population standard deviation (ddof = 0) of ``n`` seeds."""

    mean: float
    std: float
    n: int

    @classmethod
    def of(cls, values: Sequence[float]) -> Stats | None:
        if not values:
            return None
        array = np.asarray(values, float)
        return cls(float(array.mean()), float(array.std(ddof=0)), len(array))


@dataclass
class Group:
    """The ok runs that share every swept key except the seed: one table cell."""

    settings: dict[str, object]
    runs: list[Run] = field(default_factory=list)
    stats: dict[str, Stats | None] = field(default_factory=dict)

    @property
    def seeds(self) -> list[object]:
        return [run.settings.get(SEED) for run in self.runs]

    def count(self, metric: str) -> int:
        """How many of the runs have a value for ``metric``."""
        stats = self.stats.get(metric)
        return 0 if stats is None else stats.n


def _metric_value(run: Run, metric: str, source: Path) -> float | None:
    text = run.metrics[metric]
    if text == "":
        return None
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"line {run.line} ({run.run_id}): {metric} = {text!r} is not a number",
                         file=source) from None
    return value if math.isfinite(value) else None


def group_runs(results: Results, metrics: Sequence[str]) -> list[Group]:
    """Groups of ok runs in order of first appearance, with the stats of ``metrics`` (those
    that are columns of results.csv; a missing value leaves that run out of that metric)."""
    groups: dict[tuple, Group] = {}
    keys = [key for key in results.swept_keys if key != SEED]
    for run in results.runs:
        if run.status != "ok":
            continue
        identity = tuple(run.settings[key] for key in keys)
        group = groups.setdefault(identity, Group({key: run.settings[key] for key in keys}))
        group.runs.append(run)
    for group in groups.values():
        for metric in metrics:
            if metric in results.metric_columns:
                values = [_metric_value(run, metric, results.source) for run in group.runs]
                group.stats[metric] = Stats.of([v for v in values if v is not None])
        if paper.TRIP_RATIO_PAPER in metrics:
            pooled = pooled_trip_stats(group.runs, results)
            if pooled is not None:
                group.stats[paper.TRIP_RATIO_PAPER] = pooled
    return list(groups.values())


#: the columns that pool the paper-rule trip ratio over trips (see pooled_trip_stats)
TRIP_SPREAD, TRIP_COUNT = f"{paper.TRIP_RATIO_PAPER}_std", f"{paper.TRIP_RATIO_PAPER}_trips"


def pooled_trip_stats(runs: Sequence[Run], results: Results) -> Stats | None:
    """The paper-rule trip ratio the authors' way: the mean and standard deviation (ddof 0) of
    every trip of every seed pooled together, as their ``np.std(trip_ratios)`` over the trips of
    all runs; ``n`` stays the number of seeds. Rebuilt from each run's mean, spread and trip
    count; None when a run lacks them (a table from before they were written), and the cell
    then shows the spread over seeds."""
    if TRIP_SPREAD not in results.metric_columns or TRIP_COUNT not in results.metric_columns:
        return None
    total = first = second = 0.0
    seeds = 0
    for run in runs:
        mean = _metric_value(run, paper.TRIP_RATIO_PAPER, results.source)
        spread = _metric_value(run, TRIP_SPREAD, results.source)
        count = _metric_value(run, TRIP_COUNT, results.source)
        if count == 0:
            continue  # no trip counted: nothing to pool
        if mean is None or spread is None or count is None:
            return None
        total += count
        first += count * mean
        second += count * (spread ** 2 + mean ** 2)
        seeds += 1
    if total == 0:
        return None
    mean = first / total
    return Stats(mean, math.sqrt(max(second / total - mean ** 2, 0.0)), seeds)


def _ordered_values(groups: Sequence[Group], key: str) -> list[object]:
    """The values ``key`` takes, numbers ascending, anything else in order of first appearance
    (which is the sweep file's order: results.csv lists runs in sweep order)."""
    seen = list(dict.fromkeys(group.settings[key] for group in groups))
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in seen)
    return sorted(seen) if numeric else seen


def _combinations(groups: Sequence[Group], keys: Sequence[str]) -> list[tuple]:
    """The value combinations of ``keys`` that occur, sorted key by key in value order."""
    rank = {key: {v: i for i, v in enumerate(_ordered_values(groups, key))} for key in keys}
    combos = {tuple(group.settings[key] for key in keys) for group in groups}
    return sorted(combos, key=lambda combo: [rank[k][v] for k, v in zip(keys, combo, strict=True)])


@dataclass
class Layout:
    """The table: ``rows`` and ``columns`` value combinations and the group of each cell."""

    row_keys: tuple[str, ...]
    column_keys: tuple[str, ...]
    rows: list[tuple]
    columns: list[tuple]
    cells: dict[tuple[tuple, tuple], Group]


def build_layout(groups: Sequence[Group], settings: ReportSettings) -> Layout:
    """Place each group in its cell; raises InputError when two groups land in one cell (they
    differ in a swept key that is neither a row nor a column key)."""
    cells: dict[tuple[tuple, tuple], Group] = {}
    for group in groups:
        row = tuple(group.settings[key] for key in settings.rows)
        column = tuple(group.settings[key] for key in settings.columns)
        other = cells.get((row, column))
        if other is not None:
            differing = [key for key in group.settings
                         if group.settings[key] != other.settings[key]]
            which = "it" if len(differing) == 1 else "one of them"
            raise InputError(
                f"runs of one table cell differ in {', '.join(differing)}: add {which} to "
                f"[report] rows or columns", file=settings.source)
        cells[(row, column)] = group
    return Layout(settings.rows, settings.columns, _combinations(groups, settings.rows),
                  _combinations(groups, settings.columns), cells)


@dataclass(frozen=True)
class MetricTable:
    """One table of the report: its heading and a line on how to read it (None when it is the
    only table), its metrics (columns of results.csv, in row order) and the paper table whose
    values go beside its cells (None: no paper values)."""

    heading: str | None
    intro: str | None
    metrics: tuple[str, ...]
    paper: str | None


def _missing_note(metric: str) -> str:
    return f"`{metric}` is not in {RESULTS} (no run reported it)"


def report_tables(settings: ReportSettings, metric_columns: Sequence[str],
                  ) -> tuple[list[MetricTable], list[str]]:
    """The tables to print, each with the metrics that are columns of results.csv, and one
    note per table or metric left out for lack of its columns."""
    def present(metrics):
        return tuple(m for m in metrics if m in metric_columns)

    if settings.metrics_given or settings.paper is None:
        return ([MetricTable(None, None, present(settings.metrics), settings.paper)],
                [_missing_note(m) for m in settings.metrics if m not in metric_columns])
    published = paper.TABLES[settings.paper]
    tables, notes = [], []
    # Passengers and waits count alike under both rules; the other paper-rule metrics are what
    # tell a results.csv written since they were counted.
    paper_only = [m for m in paper.PAPER_RULE_METRICS if m not in paper.PAPER_METRICS]
    if any(m in metric_columns for m in paper_only):
        tables.append(MetricTable(
            PAPER_RULES_HEADING,
            f"Counted as the authors' public code counts, so comparable with the paper: "
            f"\"(paper m ± s)\" is the published value for the same setting in the paper's "
            f"table \"{published.caption}\" ({published.label}); cells the paper did not run "
            f"have none.",
            present(paper.PAPER_RULE_METRICS), settings.paper))
        notes += [_missing_note(m) for m in paper.PAPER_RULE_METRICS if m not in metric_columns]
    else:
        absent = ", ".join(f"`{m}`" for m in paper_only)
        notes.append(f"No table \"{PAPER_RULES_HEADING}\": {RESULTS} has none of {absent} "
                     f"(runs from before they were counted), so no cell has the paper's value "
                     f"beside it.")
    tables.append(MetricTable(
        OUR_RULES_HEADING,
        "Counted our way (see above); the paper's values are not beside these cells, since its "
        "rows count by the authors' rules, not ours.",
        present(paper.PAPER_METRICS), None))
    notes += [_missing_note(m) for m in paper.PAPER_METRICS
              if m not in metric_columns and _missing_note(m) not in notes]
    return tables, notes


def table_metrics(tables: Sequence[MetricTable]) -> list[str]:
    """Every metric of the tables once, in the order they first appear."""
    return list(dict.fromkeys(m for table in tables for m in table.metrics))


def plot_papers(tables: Sequence[MetricTable]) -> dict[str, str | None]:
    """Per metric, the paper table whose points its plot shows: that of a table that prints the
    paper's values beside the metric, else None."""
    papers: dict[str, str | None] = {}
    for table in tables:
        for metric in table.metrics:
            if papers.get(metric) is None:
                papers[metric] = table.paper
    return papers


# ---------------------------------------------------------------------------------------------
# Markdown


def key_label(key: str) -> str:
    return KEY_LABELS.get(key, key)


def metric_label(metric: str) -> str:
    """A metric's row label: the paper's row label for its metrics under either rule."""
    rule = paper.PAPER_RULE_METRICS.get(metric)
    return rule.label if rule is not None else paper.PAPER_METRICS.get(metric, metric)


def metric_title(metric: str) -> str:
    """The row label plus the rule when the two rules count the metric differently, so that
    plots and notes outside a table's heading tell them apart."""
    rule = RULES.get(metric, (BOTH_RULES, ""))[0]
    return metric_label(metric) + ("" if rule == BOTH_RULES else f", {rule}")


def metric_decimals(metric: str) -> int:
    if metric in METRIC_DECIMALS:
        return METRIC_DECIMALS[metric]
    return 0 if metric.endswith("_s") else 3


def format_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return "" if value is None else str(value)


def format_stat(mean: float, std: float, decimals: int) -> str:
    # + 0.0 turns a rounded -0.0 into 0.0.
    return f"{round(mean, decimals) + 0.0:.{decimals}f} ± {round(std, decimals) + 0.0:.{decimals}f}"


def _escape(text: str) -> str:
    return text.replace("\\", "\\\\").replace("|", "\\|").replace("\n", " ")


def _markdown_row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _describe(keys: Sequence[str], values: Sequence[object]) -> str:
    return ", ".join(f"{key_label(k).lower()} {format_value(v)}"
                     for k, v in zip(keys, values, strict=True))


def _seed_list(seeds: object) -> str:
    """``1–10`` for a run of consecutive seeds, else the seeds (or the value) as given."""
    if isinstance(seeds, list) and seeds and all(isinstance(s, int) for s in seeds):
        if seeds == list(range(seeds[0], seeds[0] + len(seeds))) and len(seeds) > 2:
            return f"{seeds[0]}–{seeds[-1]}"
        return ", ".join(str(s) for s in seeds)
    return "" if seeds is None else str(seeds)


def cell_text(group: Group | None, metric: str, paper_table: str | None, full_n: int,
              cell_settings: Mapping[str, object]) -> str:
    """``mean ± std`` of our runs (``—`` for none), ``[n=k]`` when fewer than ``full_n`` seeds
    contribute, then ``(paper mean ± std)`` when the paper has the cell. The paper's cell is
    looked up with the group's settings, or ``cell_settings`` (the row and column values) when
    no run of the cell finished."""
    decimals = metric_decimals(metric)
    stats = None if group is None else group.stats.get(metric)
    parts = ["—" if stats is None else format_stat(stats.mean, stats.std, decimals)]
    if stats is not None and stats.n < full_n:
        parts.append(f"[n={stats.n}]")
    if paper_table is not None:
        published = paper.paper_value(paper_table, metric,
                                      cell_settings if group is None else group.settings)
        if published is not None:
            parts.append(f"(paper {format_stat(*published, decimals)})")
    return " ".join(parts)


def render_markdown(settings: ReportSettings, results: Results, groups: Sequence[Group],
                    layout: Layout | None, tables: Sequence[MetricTable],
                    plot_links: Mapping[str, str], notes: Sequence[str]) -> str:
    """The whole report.md text."""
    counts: dict[str, int] = {}
    for run in results.runs:
        counts[run.status] = counts.get(run.status, 0) + 1
    shown_metrics = table_metrics(tables)
    full_n = max((len(group.runs) for group in groups), default=0)
    lines = [f"# {settings.title}", ""]
    where = [f"scenario `{settings.scenario}`"] if settings.scenario else []
    # The seeds that were run (``--seeds N`` may have run fewer than the file lists).
    run_seeds = sorted({run.settings[SEED] for run in results.runs
                        if isinstance(run.settings.get(SEED), int)})
    listed = _seed_list(settings.seeds)
    if run_seeds:
        seeds_text = f"seeds {_seed_list(run_seeds)}"
        if listed and run_seeds != settings.seeds:
            seeds_text += f" (the file lists {listed})"
        where.append(seeds_text)
    elif listed:
        where.append(f"seeds {listed}")
    ok_first = sorted(counts.items(), key=lambda item: (item[0] != "ok", item[0]))
    status_text = ", ".join(f"{n} {status}" for status, n in ok_first)
    lines += [f"Sweep `{SWEEP_COPY}`" + (f": {', '.join(where)}" if where else "")
              + f". {len(results.runs)} runs in `{RESULTS}`: {status_text or 'none'}.", ""]
    if layout is None:
        lines += ["No run finished with status ok: there is nothing to tabulate.", ""]
    else:
        explain = (f"Each cell is our mean ± std over seeds (population standard deviation, "
                   f"ddof = 0, as the paper's tables appear to use) of the runs with status ok; "
                   f"{full_n} seeds per cell unless marked [n=k].")
        lone_paper = tables[0].paper if len(tables) == 1 else None
        if lone_paper is not None:
            table = paper.TABLES[lone_paper]
            explain += (f" \"(paper m ± s)\" is the published value for the same setting in "
                        f"the paper's table \"{table.caption}\" ({table.label}); cells the "
                        f"paper did not run have none.")
        if paper.TRIP_RATIO_PAPER in shown_metrics and TRIP_SPREAD in results.metric_columns:
            explain += (f" The {metric_label(paper.TRIP_RATIO_PAPER).lower()} under the "
                        f"paper's rule is instead the mean ± std of every trip of every seed "
                        f"pooled, as the authors' np.std(trip_ratios) computes it.")
        explain += (" Decimals as in the paper: 3 for rates and the trip ratio, 1 for "
                    "passengers per hour, 0 for seconds.")
        lines += [explain, ""]
        lines += _rule_lines(tables, shown_metrics)
        for metric_table in tables:
            if metric_table.heading is not None:
                lines += [f"## {metric_table.heading}", ""]
            if metric_table.intro is not None:
                lines += [metric_table.intro, ""]
            lines += _table_lines(layout, metric_table.metrics, metric_table.paper, full_n)
            lines += ["", *code_lines([run for group in groups for run in group.runs]), ""]
    lines += [f"- {note}" for note in notes]
    if notes:
        lines.append("")
    if plot_links:
        lines += ["## Plots", ""]
        for metric, link in plot_links.items():
            lines += [f"![{metric_title(metric)}]({link})", ""]
    if layout is not None:
        lines += ["## Cells with fewer seeds", ""]
        short = _short_cells(layout, shown_metrics, full_n,
                             [run for run in results.runs if run.status != "ok"])
        lines += short or [f"None: every cell has {full_n} seeds for every metric."]
        lines.append("")
    # Pending runs (a sweep still going, or stopped) are only counted: they have no error.
    unfinished = [run for run in results.runs if run.status not in ("ok", "pending")]
    pending = counts.get("pending", 0)
    lines += ["## Runs that did not finish", ""]
    if pending:
        runs_are = "1 run is" if pending == 1 else f"{pending} runs are"
        lines += [f"{runs_are} pending (not run yet) and left out.", ""]
    if not unfinished and not pending:
        lines += ["None.", ""]
    elif unfinished:
        lines += [_markdown_row(["run_id", "status", "error"]), "|:--|:--|:--|"]
        lines += [_markdown_row([f"`{run.run_id}`", run.status, _escape(run.error) or "—"])
                  for run in unfinished]
        lines.append("")
    return "\n".join(lines)


def code_lines(runs: Sequence[Run]) -> list[str]:
    """Which code made ``runs`` (a table's): one commit from a clean tree is named plainly;
    several commits, a dirty tree or runs of unknown code are flagged loudly."""
    commits: dict[str, int] = {}
    for run in runs:
        if run.commit:
            commits[run.commit] = commits.get(run.commit, 0) + 1
    unknown = sum(1 for run in runs if not run.commit)
    dirty = sum(1 for run in runs if run.dirty)
    if not runs:
        return []
    if len(commits) == 1 and not unknown and not dirty:
        return [f"Made by commit `{next(iter(commits))[:12]}` (a clean tree), all "
                f"{len(runs)} runs."]
    lines = []
    if len(commits) > 1:
        named = ", ".join(f"`{commit[:12]}` ({n} runs)" for commit, n in
                          sorted(commits.items(), key=lambda item: -item[1]))
        lines.append(f"**Warning: this table mixes runs made by {len(commits)} commits: "
                     f"{named}. Rerun it from one commit before comparing its cells.**")
    elif commits:
        lines.append(f"Made by commit `{next(iter(commits))[:12]}`.")
    if dirty:
        lines.append(f"**Warning: {dirty} of its {len(runs)} runs were made from a dirty tree "
                     f"(code that differs from its commit): they may not reproduce.**")
    if unknown:
        lines.append(f"**Warning: {unknown} of its {len(runs)} runs name no commit (made "
                     f"outside a git checkout, or before summaries had provenance): the code "
                     f"behind them is unknown.**")
    return lines


def _short_cells(layout: Layout, metrics: Sequence[str], full_n: int,
                 unfinished: Sequence[Run]) -> list[str]:
    """One list item per cell with fewer than ``full_n`` ok seeds, or with seeds that left a
    metric empty, in table order. A cell no run of the sweep belongs to is not listed."""
    items = []
    for row in layout.rows:
        for column in layout.columns:
            group = layout.cells.get((row, column))
            where = (f"{_describe(layout.row_keys, row)}; "
                     f"{_describe(layout.column_keys, column)}")
            if group is None:
                tried = [run for run in unfinished
                         if tuple(run.settings[k] for k in layout.row_keys) == row
                         and tuple(run.settings[k] for k in layout.column_keys) == column]
                if tried:
                    items.append(f"- {where}: 0 of {full_n} seeds ok")
                continue
            if len(group.runs) < full_n:
                seeds = ", ".join(format_value(s) for s in group.seeds)
                items.append(f"- {where}: {len(group.runs)} of {full_n} seeds ok "
                             f"(seeds {seeds})")
            gaps = [f"{metric_title(m)} from {group.count(m)}" for m in metrics
                    if group.count(m) < len(group.runs)]
            if gaps:
                # "; " since a title may hold a comma ("Trip ratio, our rule").
                items.append(f"- {where}: {'; '.join(gaps)} of its {len(group.runs)} seeds "
                             f"(the others left the value empty)")
    return items


def _rule_lines(tables: Sequence[MetricTable], metrics: Sequence[str]) -> list[str]:
    """One line per tabulated metric with a known rule, saying how it is counted; with two
    tables, a sentence first on why there are two."""
    known = [m for m in metrics if m in RULES]
    if not known:
        return []
    if len(tables) > 1:
        intro = ("The paper's rows count by its authors' rules (their public code), which differ "
                 "from ours for the NMAC and LOS rates and the trip ratio, so the runs are "
                 "tabulated twice: under the paper's rules beside its published values, then "
                 "under our rules on their own. How each row counts:")
    else:
        intro = "How each row counts:"
    lines = [intro, ""]
    for metric in known:
        rule, description = RULES[metric]
        lines.append(f"- **{metric_label(metric)}**, {rule}: {description}")
    return [*lines, ""]


def _table_lines(layout: Layout, metrics: Sequence[str], paper_table: str | None,
                 full_n: int) -> list[str]:
    width = len(layout.columns)
    lines = []
    for depth, key in enumerate(layout.column_keys):
        values = [format_value(column[depth]) for column in layout.columns]
        lines.append(_markdown_row([f"**{key_label(key)}**", "", *values]))
        if depth == 0:
            lines.append("|:--|:--|" + "--:|" * width)
    rows_label = " / ".join(key_label(key) for key in layout.row_keys)
    lines.append(_markdown_row(["*Metric*", f"*{rows_label}*", *[""] * width]))
    for metric in metrics:
        for i, row in enumerate(layout.rows):
            cells = [cell_text(layout.cells.get((row, column)), metric, paper_table, full_n,
                               {**dict(zip(layout.row_keys, row, strict=True)),
                                **dict(zip(layout.column_keys, column, strict=True))})
                     for column in layout.columns]
            label = f"**{metric_label(metric)}**" if i == 0 else ""
            lines.append(_markdown_row([label, " / ".join(format_value(v) for v in row),
                                        *cells]))
    return lines


# ---------------------------------------------------------------------------------------------
# Plots


def plot_file_name(metric: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", metric) + ".png"


@dataclass(frozen=True)
class Line:
    """One plotted line: x values, our stats and the paper's, in x order."""

    label: str
    x: list[object]
    ours: list[Stats]
    published: list[paper.Stat | None]


def plot_lines(groups: Sequence[Group], settings: ReportSettings, metric: str,
               panel_value: object, paper_table: str | None) -> list[Line]:
    """The lines of one panel: one per ``plot_series`` value, split further by any other swept
    key that varies at a fixed x (keys such as vertiports that follow the x value do not). The
    paper's values come from ``paper_table`` (None: none)."""
    x_key, series_key, panel_key = settings.plot_x, settings.plot_series, settings.plot_panels
    members = [g for g in groups if panel_key is None or g.settings[panel_key] == panel_value]
    if not members:
        return []
    series_keys = [] if series_key is None else [series_key]
    splitting = []
    for key in members[0].settings:
        if key in (x_key, series_key, panel_key):
            continue
        seen: dict[tuple, set] = {}
        for g in members:
            at = tuple(g.settings[k] for k in (*series_keys, x_key))
            seen.setdefault(at, set()).add(g.settings[key])
        if any(len(values) > 1 for values in seen.values()):
            splitting.append(key)
    line_keys = [*series_keys, *splitting]
    rank = {key: {v: i for i, v in enumerate(_ordered_values(members, key))}
            for key in (*line_keys, x_key)}
    by_line: dict[tuple, list[Group]] = {}
    for g in sorted(members, key=lambda g: [rank[k][g.settings[k]] for k in line_keys]):
        if g.stats.get(metric) is not None:
            by_line.setdefault(tuple(g.settings[k] for k in line_keys), []).append(g)
    lines = []
    for ident, line_groups in by_line.items():
        line_groups.sort(key=lambda g: rank[x_key][g.settings[x_key]])
        words = [format_value(v) if k == series_key else f"{key_label(k).lower()} "
                 f"{format_value(v)}" for k, v in zip(line_keys, ident, strict=True)]
        published = [None if paper_table is None
                     else paper.paper_value(paper_table, metric, g.settings)
                     for g in line_groups]
        lines.append(Line(", ".join(words) or "ours", [g.settings[x_key] for g in line_groups],
                          [g.stats[metric] for g in line_groups], published))
    return lines


def _error_bars(stats: Sequence[tuple[float, float]]) -> np.ndarray:
    """Asymmetric error bars of ± std, the lower one stopping at zero for a non-negative mean
    (a rate or a time below zero means nothing)."""
    means = np.array([m for m, _ in stats], float)
    stds = np.array([s for _, s in stats], float)
    lower = np.where(means >= 0, np.minimum(stds, means), stds)
    return np.vstack([lower, stds])


def _y_bottom(lines: Sequence[Line], scale: str) -> float | None:
    """Zero for a symmetric-log axis; on a log axis half the smallest positive value drawn, so
    that bars reaching zero end at the bottom edge instead of stretching the axis."""
    if scale == "symlog":
        return 0.0
    if scale != "log":
        return None
    pairs = [(s.mean, s.std) for line in lines for s in line.ours]
    pairs += [p for line in lines for p in line.published if p is not None]
    drawn = [v for m, s in pairs for v in (m, m - s) if v > 0]
    return 0.5 * min(drawn) if drawn else None


def _y_scale(lines: Sequence[Line]) -> tuple[str, dict]:
    """Linear, or logarithmic when the values span more than two decades (symmetric-log when
    some are zero, so zero rates stay on the chart)."""
    values = [s.mean for line in lines for s in line.ours]
    values += [p[0] for line in lines for p in line.published if p is not None]
    positive = [v for v in values if v > 0]
    if not positive or max(positive) / min(positive) <= LOG_SPAN:
        return "linear", {}
    if any(v <= 0 for v in values):
        return "symlog", {"linthresh": 10.0 ** math.floor(math.log10(min(positive)))}
    return "log", {}


def draw_metric_plot(path: Path, groups: Sequence[Group], settings: ReportSettings,
                     metric: str, paper_table: str | None) -> None:
    """One PNG: ``metric`` against ``plot_x``, a line with std error bars per series, one panel
    per ``plot_panels`` value; the values of ``paper_table`` (None: none) as hollow markers on
    dashed lines."""
    plt = _pyplot()
    panels = [None] if settings.plot_panels is None else _ordered_values(
        groups, settings.plot_panels)
    x_values = _ordered_values(groups, settings.plot_x)
    numeric_x = all(isinstance(v, int | float) and not isinstance(v, bool) for v in x_values)
    # Fleet sizes from 10 to 300 crowd a linear axis: a log axis once x spans a decade.
    log_x = numeric_x and min(x_values) > 0 and max(x_values) / min(x_values) >= 10
    if log_x:
        position = {v: math.log10(v) for v in x_values}
    elif numeric_x:
        position = {v: float(v) for v in x_values}
    else:
        position = {v: float(i) for i, v in enumerate(x_values)}
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels) + 0.8, 4.4), dpi=120,
                             squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    series_colour: dict[str, str] = {}
    for ax, panel in zip(axes[0], panels, strict=True):
        lines = plot_lines(groups, settings, metric, panel, paper_table)
        xs_here = sorted({position[x] for line in lines for x in line.x})
        # A lone x value gets a unit-wide axis (a decade's third on a log axis).
        spread = xs_here[-1] - xs_here[0] if len(xs_here) > 1 else (0.6 if log_x else 1.0)
        if xs_here:
            middle = (xs_here[0] + xs_here[-1]) / 2
            ax.set_xlim(middle - 0.58 * spread, middle + 0.58 * spread)
        # Our series and the paper's each get a slot a little apart, so that error bars at the
        # same x do not cover each other.
        slots = 2 * len(lines)
        any_published = False
        for k, line in enumerate(lines):
            colour = series_colour.setdefault(line.label,
                                              colours[len(series_colour) % len(colours)])
            xs = np.array([position[x] for x in line.x])
            ours_nudge, paper_nudge = (0.015 * spread * (slot - (slots - 1) / 2)
                                       for slot in (2 * k, 2 * k + 1))
            ax.errorbar(xs + ours_nudge, [s.mean for s in line.ours],
                        yerr=_error_bars([(s.mean, s.std) for s in line.ours]), color=colour,
                        marker="o", markersize=5, capsize=3, linewidth=1.6, label=line.label)
            paper_points = [(x, p) for x, p in zip(xs, line.published, strict=True)
                            if p is not None]
            if paper_points:
                any_published = True
                ax.errorbar([x + paper_nudge for x, _ in paper_points],
                            [p[0] for _, p in paper_points],
                            yerr=_error_bars([p for _, p in paper_points]), color=colour,
                            marker="s", markersize=6, markerfacecolor="white", capsize=3,
                            linewidth=1.0, linestyle="--", alpha=0.8, label="_nolegend_")
        scale, options = _y_scale(lines)
        ax.set_yscale(scale, **options)
        bottom = _y_bottom(lines, scale)
        if bottom is not None:
            ax.set_ylim(bottom=bottom)
        if not numeric_x:
            ax.set_xticks(list(position.values()), [format_value(v) for v in x_values])
        elif xs_here:
            ax.set_xticks(xs_here, [format_value(v) for v in x_values if position[v] in xs_here])
        ax.set_xlabel(key_label(settings.plot_x) + (" (log scale)" if log_x else ""))
        ax.set_ylabel(metric_title(metric) + ("" if scale == "linear" else f" ({scale} scale)"))
        if panel is not None:
            ax.set_title(f"{key_label(settings.plot_panels)}: {format_value(panel)}")
        ax.grid(True, which="major", alpha=0.35)
        if scale != "linear":
            ax.grid(True, which="minor", alpha=0.12)
        if lines:
            handles, labels = ax.get_legend_handles_labels()
            if any_published:
                from matplotlib.lines import Line2D

                handles.append(Line2D([], [], color="0.4", marker="s", markerfacecolor="white",
                                      linestyle="--", linewidth=1.0))
                labels.append("paper (same colour)")
            ax.legend(handles, labels, fontsize=8, title_fontsize=8, framealpha=0.9,
                      title=None if settings.plot_series is None
                      else key_label(settings.plot_series))
        else:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
    fig.suptitle(f"{settings.title}: {metric_title(metric)} (mean ± std over seeds)")
    fig.tight_layout()
    _save_atomic(fig, path, format="png")


# ---------------------------------------------------------------------------------------------
# The command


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

