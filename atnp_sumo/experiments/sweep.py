"""Parameter sweeps: many runs of one scenario, on this machine's cores or on a Dask cluster.

    python -m atnp_sumo.sweep experiments/NAME.toml [--workers N] [--scheduler ADDRESS]
        [--dask-local N] [--output-dir DIR] [--seeds N] [--run-timeout S] [--list]

A sweep file names a base scenario and the axes to cross (see ``experiments/paper-nyc.toml``)::

    scenario = "../scenarios/nyc"      # relative to the sweep file
    seeds = [1, 2, 3]                  # a seed axis on every block
    [set]                              # every run
    mode = "air"
    [[block]]                          # the sweep is the union of its blocks
    "control.trajectory" = "mcts"      # a scalar: fixed in this block
    "control.assignment" = ["greedy", "proposed"]          # a list: an axis, crossed
    fleet = [{ "air.agents" = 10, "map.vertiports" = 5 },  # a list of tables: one axis whose
             { "air.agents" = 40, "map.vertiports" = 12 }] # entries set several keys together
    [report]                           # read by python -m atnp_sumo.report

Every key is a ``scenario.toml`` key, dotted; every run is checked against the scenario schema and
the controller registry before the first one starts. Each run is its own
``python -m atnp_sumo.run`` process (libsumo holds one simulation per process) writing
``DIR/<run-id>/``; its output goes to ``DIR/logs/<run-id>.log``. Locally ``--workers`` runs go at
once; ``--scheduler ADDRESS`` sends the same runs to a Dask distributed cluster (workers need
atnp_sumo installed and the same file system), ``--dask-local N`` starts a local one.

Nothing is lost: ``DIR/results.csv`` (one row per run: status, error, wall time, every swept key,
every summary.json metric) is rewritten atomically after every run; a rerun skips runs whose
summary is complete; a run that fails or is killed is recorded with its error and the others go
on. Ctrl-C or SIGTERM stops the runs in flight (their files stay valid, marked interrupted),
writes the table and exits with 130; run the same command again to resume.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import hashlib
import io
import itertools
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from atnp_sumo.config import SCHEMA, Scenario, load_scenario
from atnp_sumo.errors import CommandLineParser, InputError, os_error_line, read_toml
from atnp_sumo.lifetime import PARENT_ENV, STOP_SIGNALS
from atnp_sumo.provenance import provenance
from atnp_sumo.runs.airrun import SUMMARY

RESULTS = "results.csv"
SWEEP_COPY = "sweep.toml"
LOGS = "logs"
#: ``commit`` and ``dirty``: the code that made the run (its summary's provenance)
FIXED_COLUMNS = ("run_id", "status", "error", "wall_time_s", "commit", "dirty")
#: the most runs one sweep may describe (its grid's product, over all blocks)
MAX_RUNS = 100_000
SWEEP_KEYS = ("scenario", "seeds", "set", "block", "report")


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id and the scenario keys it sets."""

    run_id: str
    settings: dict[str, Any]


@dataclass
class Sweep:
    source: Path
    scenario: Scenario
    runs: list[RunSpec]
    swept_keys: list[str]  # every key any run sets, in the order the file names them
    report: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------
# Reading a sweep file


def _is_scenario_key(dotted: str) -> bool:
    section, _, key = dotted.rpartition(".")
    return section in SCHEMA and key in SCHEMA[section]


def _check_key(dotted: str, value: Any, source: Path, where: str) -> None:
    if not _is_scenario_key(dotted):
        raise InputError(f"unknown scenario key in {where} (see docs/scenario.md)", file=source,
                         key=dotted, value=value)


def _block_axes(block: dict, source: Path, where: str) -> list[list[dict[str, Any]]]:
    """A block as a list of axes; each axis a list of ``{key: value}`` choices."""
    axes = []
    for name, value in block.items():
        if isinstance(value, list):
            if not value:
                raise InputError(f"empty axis in {where}", file=source, key=name, value=value)
            if all(isinstance(v, dict) for v in value):  # entries that set several keys
                for entry in value:
                    for key, v in entry.items():
                        _check_key(key, v, source, f"{where} {name}")
                axes.append([dict(entry) for entry in value])
            elif any(isinstance(v, dict | list) for v in value):
                raise InputError(f"an axis is a list of values or a list of tables ({where})",
                                 file=source, key=name, value=value)
            else:
                _check_key(name, value[0], source, where)
                axes.append([{name: v} for v in value])
        elif isinstance(value, dict):
            raise InputError(f"a table is not a value; use a list of tables for an axis "
                             f"({where})", file=source, key=name, value=value)
        else:
            _check_key(name, value, source, where)
            axes.append([{name: value}])
    return axes


def _slug(key: str, value: Any) -> str:
    short = key.rpartition(".")[2]
    text = ("true" if value else "false") if isinstance(value, bool) else f"{value}"
    if isinstance(value, int | float) and not isinstance(value, bool):
        text = f"{short.removesuffix('_s').removesuffix('_m')}{value:g}"
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-")


#: names the sweep itself uses in its folder: no run may be called so
RESERVED_NAMES = frozenset({RESULTS, SWEEP_COPY, LOGS, "plots", "report.md", ".sweep.lock"})
MAX_RUN_ID = 120


def safe_run_id(text: str, settings: dict[str, Any]) -> str:
    """``text`` as a single safe folder name: only ``A-Za-z0-9 . + _ -``, not starting with a
    dot or a dash (so never ``.``, ``..`` or hidden), not a name the sweep uses, at most
    MAX_RUN_ID characters (longer ids keep their start and gain a hash of the settings)."""
    name = re.sub(r"[^A-Za-z0-9.+_-]+", "-", text).lstrip(".-") or "run"
    digest = hashlib.sha1(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()
    if len(name) > MAX_RUN_ID:
        name = f"{name[:MAX_RUN_ID - 9]}_{digest[:8]}"
    if name.lower() in {n.lower() for n in RESERVED_NAMES}:
        name = f"run_{name}"
    return name


def _run_ids(settings_list: list[dict[str, Any]], fixed: dict[str, Any],
             axes: list[str]) -> list[str]:
    """Readable ids from the keys the file makes axes (always, even with one value: cutting
    ``--seeds`` or an axis must not rename the runs already done) and the keys that vary
    between blocks; a short hash where two runs differ only in keys some leave out."""
    varying = []
    for settings in settings_list:
        for key, value in settings.items():
            if key not in varying and (key not in fixed or fixed[key] != value):
                varying.append(key)
    varying = [k for k in varying if k in axes
               or len({json.dumps(s.get(k), sort_keys=True) for s in settings_list}) > 1]
    ids = [safe_run_id("_".join(_slug(k, s[k]) for k in varying if k in s), s)
           for s in settings_list]
    # compared without case: "A" and "a" are one folder on macOS's and Windows' file systems
    seen: dict[str, int] = {}
    for run_id in ids:
        seen[run_id.lower()] = seen.get(run_id.lower(), 0) + 1
    for i, settings in enumerate(settings_list):
        if seen[ids[i].lower()] > 1:
            digest = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:6]
            ids[i] = f"{ids[i]}_{digest}"
    return ids


def load_sweep(path: str | Path, *, seeds: int | None = None) -> Sweep:
    """Read and check a sweep file: every run it describes is a valid scenario."""
    from atnp_sumo.control.registry import PHASES

    source = Path(path)
    if not source.is_file():
        raise InputError("sweep file not found", file=source)
    data = read_toml(source)
    for name, value in data.items():
        if name not in SWEEP_KEYS:
            raise InputError(f"unknown key (expected one of {', '.join(SWEEP_KEYS)})",
                             file=source, key=name, value=value)
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise InputError("missing or not a path", file=source, key="scenario",
                         value=data.get("scenario"))
    scenario_dir = (source.parent / data["scenario"]).resolve()
    try:
        base = load_scenario(scenario_dir)
    except InputError as err:
        raise InputError(f"cannot load the base scenario ({err})", file=source, key="scenario",
                         value=data["scenario"]) from None
    seed_list = data.get("seeds")
    if seeds is not None:
        if not 1 <= seeds <= MAX_RUNS:  # before the list is made
            raise InputError(f"must be 1 to {MAX_RUNS:,} (the most runs a sweep may have)",
                             key="--seeds", value=seeds)
        seed_list = list(range(1, seeds + 1))
    if seed_list is not None and (not isinstance(seed_list, list) or not seed_list or not all(
            isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seed_list)):
        raise InputError("must be a list of seeds (whole numbers >= 0)", file=source,
                         key="seeds", value=seed_list)
    fixed = data.get("set", {})
    if not isinstance(fixed, dict):
        raise InputError("must be a table", file=source, key="set", value=fixed)
    for key, value in fixed.items():
        _check_key(key, value, source, "[set]")
    blocks = data.get("block", [{}])
    if not isinstance(blocks, list) or not all(isinstance(b, dict) for b in blocks):
        raise InputError("must be [[block]] tables", file=source, key="block", value=None)
    report = data.get("report", {})
    if not isinstance(report, dict):
        raise InputError("must be a table", file=source, key="report", value=report)

    settings_list: list[dict[str, Any]] = []
    seen: set[str] = set()
    axis_keys: list[str] = []
    block_axes = []
    for number, block in enumerate(blocks, start=1):
        axes = _block_axes(block, source, f"block {number}")
        if seed_list is not None:
            axes.append([{"seed": s} for s in seed_list])
        block_axes.append(axes)
    # the grid's size, before a single combination is made (--list included)
    total = sum(math.prod(len(axis) for axis in axes) for axes in block_axes)
    if total > MAX_RUNS:
        raise InputError(f"its grid has {total:,} runs, more than {MAX_RUNS:,}: split it into "
                         "several sweeps", file=source, key="block", value=len(blocks))
    for block, axes in zip(blocks, block_axes, strict=True):
        for name, value in list(block.items()) + [("seed", seed_list)]:
            if isinstance(value, list):
                keys = {k for entry in value if isinstance(entry, dict) for k in entry} or {name}
                axis_keys += sorted(k for k in keys if k not in axis_keys)
        for combination in itertools.product(*axes):
            settings = dict(fixed)
            for choice in combination:
                settings.update(choice)
            key = json.dumps(settings, sort_keys=True, default=str)
            if key not in seen:  # the same run named by two blocks runs once
                seen.add(key)
                settings_list.append(settings)
    for settings in settings_list:
        try:
            scenario = base.with_overrides(settings, origin=str(source))
        except InputError as err:
            raise InputError(err.message, file=source, key=err.key, value=err.value) from None
        for phase, table in PHASES.items():
            name = scenario[f"control.{phase}"]
            if name not in table:
                raise InputError(f"unknown {phase.replace('_', ' ')} controller (expected one "
                                 f"of {', '.join(table)})", file=source,
                                 key=f"control.{phase}", value=name)
    swept: list[str] = []
    for settings in settings_list:
        swept += [k for k in settings if k not in swept]
    ids = _run_ids(settings_list, fixed, axis_keys)
    runs = [RunSpec(i, s) for i, s in zip(ids, settings_list, strict=True)]
    return Sweep(source, base, runs, swept, report)


# ---------------------------------------------------------------------------------------------
# One run (on this machine or on a Dask worker)


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, float):
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(value, repr(value))
    return str(value)


def run_command(scenario_dir: Path, out_dir: Path, settings: dict[str, Any]) -> list[str]:
    command = [sys.executable, "-m", "atnp_sumo.run", str(scenario_dir),
               "--output-dir", str(out_dir), "--quiet", "--overwrite"]
    for key, value in settings.items():
        command += ["--set", f"{key}={_toml_value(value)}"]
    return command


def same_code(summary: dict, code: dict) -> bool:
    """Whether ``summary`` was made by the code ``code`` describes (a :func:`provenance` block):
    the same commit and code digest, or, outside a checkout, the same version. A summary
    without provenance was made by code nobody can name."""
    made = summary.get("provenance")
    if not isinstance(made, dict):
        return False
    if code.get("commit") is None:
        return made.get("commit") is None and made.get("version") == code.get("version")
    return (made.get("commit"), made.get("code_digest")) == (code["commit"],
                                                              code.get("code_digest"))


def summary_status(out_dir: Path, expected: dict[str, Any] | None = None,
                   code: dict | None = None) -> tuple[str, dict | None]:
    """("ok", summary) for a run whose summary is complete, else ("missing" | "failed" |
    "interrupted" | "changed", whatever summary there is). ``expected``: the run's resolved
    settings (:meth:`Scenario.flat`); a summary made with other settings (the sweep file or the base
    scenario changed since) is "changed". A key the summary lacks counts as its default: it did
    not exist yet when the run was made. ``code``: the provenance of the code the sweep runs; a
    summary made by other code (another commit, another dirty tree, or no provenance) is
    "changed" too, so a table never mixes rows of two versions of the code."""
    try:
        summary = json.loads((out_dir / SUMMARY).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return "missing", None
    if not isinstance(summary, dict):
        return "missing", None
    if summary.get("status") == "failed":
        return "failed", summary
    if summary.get("interrupted") is not False or summary.get("status") == "interrupted":
        return "interrupted", summary
    # a summary of this version says "complete"; an older one is trusted only if SUMO stepped
    # (a run whose SUMO failed to start once wrote a complete-looking summary without timing)
    legacy_complete = "status" not in summary and "timing_s" in summary
    if summary.get("status") != "complete" and not legacy_complete:
        return "missing", summary
    mode = summary.get("mode", "air")
    door = "door_to_door" in summary  # door to door: that block is the ground side
    if ("air" not in summary and mode != "ground") or (
            "ground" not in summary and not door and mode != "air"):
        return "missing", summary
    if mode == "both" and not door and not (out_dir / "comparison.png").is_file():
        return "missing", summary  # written after the summary: the run stopped in between
    if expected is not None:
        from atnp_sumo.output.summary import to_json_value

        stored = summary.get("config", {})
        for key, value in to_json_value(expected).items():
            section, _, name = key.rpartition(".")
            default = to_json_value(SCHEMA[section][name].default) if section in SCHEMA \
                and name in SCHEMA[section] else None
            if stored.get(key, default) != value:
                return "changed", summary
    if code is not None and not same_code(summary, code):
        return "changed", summary
    return "ok", summary


def execute_run(scenario_dir: str, out_dir: str, log_path: str, settings: dict[str, Any],
                timeout_s: float | None = None, stop_event: str | None = None,
                should_stop=None) -> dict:
    """Run one ``python -m atnp_sumo.run`` process to the end; returns the results row.

    Runs on this machine or on a Dask worker (then with the worker's interpreter). Every
    second it asks ``should_stop()`` (locally) or the Dask event named ``stop_event`` whether
    the sweep was stopped, and then stops the run (SIGTERM: it ends on a whole step and writes
    an interrupted summary). A finished run's files stay in ``out_dir``; a failure is returned
    as ``status = "failed"`` with the run's own one-line error (or the signal that killed it)."""
    import atnp_sumo

    if stop_event is not None:
        from distributed import Event

        event = Event(stop_event)
        should_stop = event.is_set
    should_stop = should_stop or (lambda: False)
    out, log = Path(out_dir), Path(log_path)
    if should_stop():
        return {"status": "pending", "error": "", "wall_time_s": None, "summary": None}
    # an earlier, unfinished attempt's files: the run replaces them (--overwrite), and only them
    log.parent.mkdir(parents=True, exist_ok=True)
    project = str(Path(atnp_sumo.__file__).resolve().parents[1])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [project, os.environ.get("PYTHONPATH")]))}
    started = time.perf_counter()
    with open(log, "w", encoding="utf-8") as log_file:
        # A session of its own: a Ctrl-C at the terminal reaches the sweep, which stops the run
        # (once). PARENT_ENV makes the run die with this process, so no orphan keeps writing.
        env[PARENT_ENV] = str(os.getpid())
        proc = subprocess.Popen(run_command(Path(scenario_dir), out, settings), stdout=log_file,
                                stderr=subprocess.STDOUT, env=env, start_new_session=True)
        code, error, stopped = None, None, False
        while code is None:
            try:
                code = proc.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                timed_out = timeout_s is not None and time.perf_counter() - started > timeout_s
                stopped = stopped or should_stop()
                if timed_out or stopped:
                    code = _stop(proc)
                    if timed_out and not stopped:
                        error = f"timed out after {timeout_s:g} s"
    status, summary = summary_status(out)
    # the run's own wall time when it wrote one (as for runs found done on a resume)
    wall = (summary or {}).get("wall_time_s") or time.perf_counter() - started
    # complete is complete, even if the sweep's stop reached the run as it was exiting
    if status == "ok" and (code == 0 or (stopped and error is None)):
        return {"status": "ok", "error": "", "wall_time_s": wall, "summary": summary}
    if error is not None:
        status = "failed"  # timed out: stopped by us, its files whole but unfinished
    elif stopped or code == 130 or status == "interrupted":
        status = "interrupted"
        error = "stopped with the sweep" if stopped else "stopped by a signal before the end"
    else:
        status = "failed"
        if code is not None and code < 0:
            error = f"killed by {signal.Signals(-code).name}"
        else:
            error = ((summary or {}).get("error") if status == "failed" else None) \
                or _last_error_line(log) or f"exit code {code}"
    return {"status": status, "error": error, "wall_time_s": wall, "summary": summary}


def _stop(proc: subprocess.Popen) -> int:
    """SIGTERM (the run ends on a whole step and writes its files), SIGKILL after a minute."""
    proc.terminate()
    try:
        return proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def _last_error_line(log: Path) -> str:
    try:
        lines = log.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    except OSError:
        return ""
    errors = [line for line in lines if line.startswith("error:")]
    return (errors or lines or [""])[-1].strip()


# ---------------------------------------------------------------------------------------------
# The results table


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


# ---------------------------------------------------------------------------------------------
# Running a sweep


_SCENARIO_LINE = re.compile(r"""^(scenario\s*=\s*)("[^"\\\n]*"|'[^'\n]*')""", re.MULTILINE)


def sweep_copy_text(sweep: Sweep, directory: Path) -> str:
    """The sweep file as the results folder keeps it: the same text, with the base scenario's
    path made relative to ``directory`` so the copy alone names the runs (what
    ``python -m atnp_sumo.reproduce DIR`` reruns). Falls back to the verbatim text when the
    ``scenario`` line is not a plain string on a line of its own."""
    text = sweep.source.read_text(encoding="utf-8")
    target = sweep.scenario.directory.resolve()
    relative = Path(os.path.relpath(target, directory.resolve())).as_posix()
    head_end = re.search(r"^\s*\[", text, re.MULTILINE)  # the top-level keys come first
    match = _SCENARIO_LINE.search(text, 0, head_end.start() if head_end else len(text))
    if match is None:
        return text
    copy = (text[:match.start(2)] + json.dumps(relative) + text[match.end(2):])
    import tomllib

    try:
        if (directory / tomllib.loads(copy)["scenario"]).resolve() != target:
            return text
    except (tomllib.TOMLDecodeError, KeyError, TypeError, OSError):
        return text
    return copy


class Stop:
    """Ctrl-C / SIGTERM: no new runs; the ones in flight see ``requested`` within a second and
    stop after their current step."""

    def __init__(self):
        self.requested = False

    def __call__(self, signum, frame):
        self.requested = True


def _row(result: dict) -> dict:
    return {"status": result["status"], "error": result["error"],
            "wall_time_s": result["wall_time_s"], "metrics": summary_metrics(result["summary"]),
            "code": summary_code(result["summary"])}


def summary_code(summary: dict | None) -> dict[str, Any]:
    """``{"commit", "dirty"}`` of the code that made a run (empty for a summary without
    provenance: one from before provenance existed, or none at all)."""
    block = (summary or {}).get("provenance")
    if not isinstance(block, dict):
        return {}
    return {"commit": block.get("commit"), "dirty": block.get("dirty")}


def _failure(exc: BaseException) -> dict:
    return {"status": "failed", "error": f"{type(exc).__name__}: {exc}".splitlines()[0],
            "wall_time_s": None, "summary": None}


@contextlib.contextmanager
def _folder_lock(directory: Path):
    """One sweep per results folder at a time (two would rerun and overwrite each other's runs)."""
    import fcntl

    with open(directory / ".sweep.lock", "w") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            raise InputError("another sweep is running in this folder", key="--output-dir",
                             value=str(directory)) from None
        yield


def run_sweep(sweep: Sweep, directory: Path, *, workers: int = 1, scheduler: str | None = None,
              dask_local: int | None = None, timeout_s: float | None = None,
              quiet: bool = False) -> dict[str, dict]:
    """Run every run of ``sweep`` not already complete in ``directory``; returns the rows."""
    directory.mkdir(parents=True, exist_ok=True)
    with _folder_lock(directory):
        return _run_sweep(sweep, directory, workers, scheduler, dask_local, timeout_s, quiet)


def _run_sweep(sweep, directory, workers, scheduler, dask_local, timeout_s, quiet):
    from atnp_sumo.files import atomic_write_text

    atomic_write_text(directory / SWEEP_COPY, sweep_copy_text(sweep, directory))
    rows: dict[str, dict] = {}
    todo: list[RunSpec] = []
    changed = 0
    code = provenance()  # the runs are this process's code (their PYTHONPATH is this project)
    for spec in sweep.runs:
        expected = sweep.scenario.with_overrides(spec.settings).flat()
        status, summary = summary_status(directory / spec.run_id, expected, code)
        if status == "ok":
            rows[spec.run_id] = {"status": "ok", "error": "",
                                 "wall_time_s": summary.get("wall_time_s"),
                                 "metrics": summary_metrics(summary),
                                 "code": summary_code(summary)}
        else:
            changed += status == "changed"
            todo.append(spec)
    write_results(directory, sweep, rows)
    say = (lambda text: None) if quiet else (lambda text: print(text, flush=True))
    say(f"{sweep.source.name}: {len(sweep.runs)} runs, {len(sweep.runs) - len(todo)} already "
        f"done, {len(todo)} to run -> {directory}"
        + (f" ({changed} made with other settings or other code: run again)"
           if changed else ""))
    if not todo:
        return rows
    lock = threading.Lock()
    done_count = [len(sweep.runs) - len(todo)]

    def record(spec: RunSpec, result: dict) -> None:
        with lock:
            rows[spec.run_id] = _row(result)
            write_results(directory, sweep, rows)
            if result["status"] == "pending":  # stopped before it started
                return
            done_count[0] += 1
            note = "" if result["status"] == "ok" else f": {result['error']}"
            wall = result["wall_time_s"]
            say(f"[{done_count[0]}/{len(sweep.runs)}] {result['status']} {spec.run_id}"
                + (f" ({wall:.1f} s)" if wall is not None else "") + note)

    def arguments(spec: RunSpec) -> tuple:
        return (str(sweep.scenario.directory), str(directory / spec.run_id),
                str(directory / LOGS / f"{spec.run_id}.log"), spec.settings, timeout_s)

    stop = Stop()
    previous = {sig: signal.signal(sig, stop) for sig in STOP_SIGNALS}
    try:
        if scheduler is not None or dask_local is not None:
            _run_on_dask(todo, arguments, record, stop, scheduler, dask_local, directory)
        else:
            _run_locally(todo, arguments, record, stop, max(1, workers))
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop.requested:
        for spec in todo:
            if spec.run_id not in rows:
                rows[spec.run_id] = {"status": "pending", "error": "", "wall_time_s": None,
                                     "metrics": {}}
        write_results(directory, sweep, rows)
    return rows


def _run_locally(todo, arguments, record, stop, workers: int) -> None:
    """A pool of ``workers`` slots, each running one run process at a time."""
    pending = list(todo)
    should_stop = lambda: stop.requested  # noqa: E731
    with ThreadPoolExecutor(max_workers=workers) as pool:
        running = {}
        while (pending and not stop.requested) or running:
            while pending and len(running) < workers and not stop.requested:
                spec = pending.pop(0)
                running[pool.submit(execute_run, *arguments(spec),
                                    should_stop=should_stop)] = spec
            finished, _ = wait(list(running), timeout=0.5, return_when=FIRST_COMPLETED)
            for future in finished:
                spec = running.pop(future)
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - recorded in the table, the sweep goes on
                    result = _failure(exc)
                record(spec, result)


def _run_on_dask(todo, arguments, record, stop, scheduler: str | None,
                 dask_local: int | None, directory: Path) -> None:
    """The same runs as tasks of a Dask distributed cluster, one run per task. A stop sets a
    Dask event the running tasks watch; they stop their runs and report them interrupted."""
    try:
        from dask.distributed import Client, Event, LocalCluster
    except ImportError:
        raise InputError("Dask is not installed (pip install 'atnp_sumo[dask]')",
                         key="--scheduler" if scheduler else "--dask-local",
                         value=scheduler or dask_local) from None
    cluster = None
    try:
        if scheduler is not None:
            client = Client(scheduler, timeout="20s")
        else:
            # each worker dies with this process (experiments/dask_worker.py)
            cluster = LocalCluster(n_workers=dask_local, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   preload=["atnp_sumo.experiments.dask_worker"])
            client = Client(cluster)
    except (OSError, ValueError, TypeError) as exc:
        raise InputError(f"cannot reach the Dask scheduler ({exc})".splitlines()[0],
                         key="--scheduler", value=scheduler) from None
    try:
        # task and event names carry the sweep's folder: sweeps sharing a cluster never mix
        folder = hashlib.sha1(str(directory.resolve()).encode()).hexdigest()[:8]
        event_name = f"atnp-stop-{folder}-{time.time_ns()}"
        stop_event = Event(event_name, client=client)
        # by its module's name, not __main__'s (python -m): workers import it, nothing pickled
        from atnp_sumo.experiments.sweep import execute_run as task

        futures = {client.submit(task, *arguments(spec), stop_event=event_name,
                                 pure=False, key=f"atnp-{folder}-{spec.run_id}"): spec
                   for spec in todo}
        pending = set(futures)
        deadline = None
        while pending:
            if stop.requested and deadline is None:
                stop_event.set()  # running tasks stop their runs within a second or so
                deadline = time.monotonic() + 90.0
            if deadline is not None and time.monotonic() > deadline:
                break
            finished = [f for f in pending if f.done()]
            if not finished:
                time.sleep(0.2)  # polled, so that a signal is seen within a moment
                continue
            for future in finished:
                pending.discard(future)
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 - a worker died or the task raised
                    result = _failure(exc)
                record(futures[future], result)
        if pending:
            client.cancel(list(pending))
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# ---------------------------------------------------------------------------------------------
# Command line


def get_parser() -> argparse.ArgumentParser:
    p = CommandLineParser(prog="python -m atnp_sumo.sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sweep", help="sweep file (experiments/NAME.toml)")
    p.add_argument("--output-dir", help="results folder (default results/<sweep file name>)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                   help="runs at once on this machine (default: the number of cores)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on this Dask distributed scheduler (e.g. tcp://host:8786)")
    p.add_argument("--dask-local", type=int, metavar="N",
                   help="start a local Dask cluster of N worker processes and run on it")
    p.add_argument("--seeds", type=int, metavar="N", help="seeds 1..N instead of the file's")
    p.add_argument("--run-timeout", type=float, metavar="S",
                   help="stop a run after S seconds of wall time and record it as failed")
    p.add_argument("--list", action="store_true", help="print the run ids and settings, run none")
    p.add_argument("--quiet", action="store_true", help="no line per finished run")
    return p


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    try:
        for flag, value in (("--workers", args.workers), ("--dask-local", args.dask_local),
                            ("--seeds", args.seeds)):
            if value is not None and value < 1:
                raise InputError("must be >= 1", key=flag, value=value)
        if args.run_timeout is not None and not args.run_timeout > 0:
            raise InputError("must be > 0", key="--run-timeout", value=args.run_timeout)
        if args.scheduler and args.dask_local:
            raise InputError("give --scheduler or --dask-local, not both", key="--dask-local",
                             value=args.dask_local)
        sweep = load_sweep(args.sweep, seeds=args.seeds)
        if args.list:
            for spec in sweep.runs:
                print(spec.run_id, json.dumps(spec.settings, sort_keys=False))
            return 0
        from atnp_sumo.files import check_folder_argument

        check_folder_argument(args.output_dir)
        directory = Path(args.output_dir or Path("results") / Path(args.sweep).stem)
        try:
            directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"cannot create ({exc.strerror})", key="--output-dir",
                             value=str(directory)) from None
        started = time.perf_counter()
        rows = run_sweep(sweep, directory, workers=args.workers, scheduler=args.scheduler,
                         dask_local=args.dask_local, timeout_s=args.run_timeout,
                         quiet=args.quiet)
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine refused a read or a write
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
    counts = {}
    for row in rows.values():
        counts[row["status"]] = counts.get(row["status"], 0) + 1
    if not args.quiet:
        print(f"{', '.join(f'{n} {s}' for s, n in sorted(counts.items()))} in "
              f"{time.perf_counter() - started:.0f} s; table: {directory / RESULTS}")
    if counts.get("pending") or counts.get("interrupted"):
        return 130
    return 1 if counts.get("failed") else 0

