"""The statistics of a report: runs grouped by their swept keys (mean, population standard
deviation and seeds per metric), the trip ratio pooled over trips, and the layout of each
metric table (which rows and columns, which metrics, beside which of the paper's tables).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.experiments import paper
from atnp_sumo.experiments.report_results import ReportSettings, Results, Run
from atnp_sumo.experiments.sweep import RESULTS  # the files the sweep writes

SEED = "seed"

#: Decimals as the paper prints them: rates and the trip ratio 3, passengers per hour 1,
#: seconds 0. Other metrics: 0 for seconds (``*_s``), else 3.
METRIC_DECIMALS = {
    paper.NMAC: 3, paper.LOS: 3, paper.PASSENGERS: 1,
    paper.WAIT_MEAN: 0, paper.WAIT_MAX: 0, paper.TRIP_RATIO: 3,
}
# A paper-rule metric is printed like the paper's row it reproduces.
METRIC_DECIMALS.update({metric: METRIC_DECIMALS[rule.published]
                        for metric, rule in paper.PAPER_RULE_METRICS.items()})

PAPER_RULES_HEADING = "Under the paper's rules"
OUR_RULES_HEADING = "Under our rules"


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


