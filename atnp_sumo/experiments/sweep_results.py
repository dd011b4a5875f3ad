"""A sweep's results table, ``results.csv``: one row per run in sweep order, its status, error,
wall time and code, every swept key and every scalar metric of its summary.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from atnp_sumo.experiments.sweep_file import RESULTS, Sweep

#: ``commit`` and ``dirty``: the code that made the run (its summary's provenance)
FIXED_COLUMNS = ("run_id", "status", "error", "wall_time_s", "commit", "dirty")


def summary_metrics(summary: dict | None) -> dict[str, Any]:
    """The scalar metrics of a summary: ``sim_time_s``, ``real_time_factor``, ``air.*``,
    ``ground.*``, ``door_to_door.*``."""
    if not summary:
        return {}
    metrics = {k: summary.get(k) for k in ("sim_time_s", "real_time_factor") if k in summary}
    for block in ("air", "ground", "door_to_door"):
        for key, value in (summary.get(block) or {}).items():
            if value is None or isinstance(value, bool | int | float | str):
                metrics[f"{block}.{key}"] = value
    return metrics


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(round(value, 6))
    return str(value).replace("\n", " ")


def results_csv_text(sweep: Sweep, rows: dict[str, dict]) -> str:
    """One row per run of the sweep, in sweep order; runs not yet done are ``pending``."""
    metric_columns: list[str] = []
    for row in rows.values():
        metric_columns += [k for k in row.get("metrics", {}) if k not in metric_columns]
    # a summary value under a swept key's name (the air block's "agents") is that key's value
    metric_columns = [k for k in metric_columns if k not in sweep.swept_keys]
    head = [k for k in ("sim_time_s", "real_time_factor") if k in metric_columns]
    metric_columns = head + sorted(k for k in metric_columns if k not in head)
    columns = list(FIXED_COLUMNS) + sweep.swept_keys + metric_columns
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(columns)
    for spec in sweep.runs:
        row = rows.get(spec.run_id, {"status": "pending"})
        values = {"run_id": spec.run_id, "status": row["status"], "error": row.get("error"),
                  "wall_time_s": row.get("wall_time_s"), **row.get("metrics", {}),
                  **row.get("code", {}),
                  **spec.settings}  # a swept column holds the setting, never a summary value
        writer.writerow([_cell(values.get(c)) for c in columns])
    return buffer.getvalue()


def write_results(directory: Path, sweep: Sweep, rows: dict[str, dict]) -> None:
    from atnp_sumo.files import atomic_write_text

    atomic_write_text(directory / RESULTS, results_csv_text(sweep, rows))


