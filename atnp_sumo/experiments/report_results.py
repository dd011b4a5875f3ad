"""The input of a report: the ``[report]`` section of a sweep's ``sweep.toml`` (its settings,
checked) and its ``results.csv``, read as runs.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from atnp_sumo.errors import InputError, read_toml
from atnp_sumo.experiments import paper

REQUIRED_COLUMNS = ("run_id", "status", "error", "wall_time_s")
CODE_COLUMNS = ("commit", "dirty")
# The first metric columns the sweep writes; the swept keys sit between these and wall_time_s.
FIRST_METRIC_COLUMNS = ("sim_time_s", "real_time_factor")

REPORT_KEYS = ("title", "paper", "rows", "columns", "metrics", "plot_x", "plot_series",
               "plot_panels")
DEFAULT_PLOT_X = "air.agents"
DEFAULT_PLOT_PANELS = "control.trajectory"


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


