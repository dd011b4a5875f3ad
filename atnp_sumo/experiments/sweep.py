"""Parameter sweeps: many runs of one scenario, on this machine's cores or on a Dask cluster.

    python -m atnp_sumo.sweep experiments/NAME.toml [--workers N] [--scheduler ADDRESS]
        [--dask-local N] [--output-dir DIR] [--seeds N] [--run-timeout S]
        [--launcher fork|process] [--list]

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
atnp_sumo installed and the same file system), ``--dask-local N`` starts a local one. A local run
is started afresh (``--launcher process``, the default) or, opt-in, forked from a server that has
loaded what a run loads (``--launcher fork``: no interpreter start and imports per run, the same
result bytes; its limits are in docs/experiments.md).

Nothing is lost: ``DIR/results.csv`` (one row per run: status, error, wall time, every swept key,
every summary.json metric) is rewritten atomically after every run; a rerun skips runs whose
summary is complete; a run that fails or is killed is recorded with its error and the others go
on. Ctrl-C or SIGTERM stops the runs in flight (their files stay valid, marked interrupted),
writes the table and exits with 130; run the same command again to resume.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from atnp_sumo.errors import CommandLineParser, InputError, os_error_line
from atnp_sumo.experiments.sweep_file import (
    LOGS,
    MAX_RUN_ID,
    MAX_RUNS,
    RESERVED_NAMES,
    RESULTS,
    SWEEP_COPY,
    SWEEP_KEYS,
    RunSpec,
    Sweep,
    load_sweep,
    safe_run_id,
)
from atnp_sumo.experiments.sweep_launch import LAUNCHERS, default_launcher
from atnp_sumo.experiments.sweep_results import (
    FIXED_COLUMNS,
    results_csv_text,
    summary_metrics,
    write_results,
)
from atnp_sumo.experiments.sweep_run import execute_run, run_command, same_code, summary_status
from atnp_sumo.experiments.sweep_schedule import Stop, run_sweep, summary_code, sweep_copy_text

__all__ = [
    "FIXED_COLUMNS", "LOGS", "MAX_RUNS", "MAX_RUN_ID", "RESERVED_NAMES", "RESULTS", "RunSpec",
    "SWEEP_COPY", "SWEEP_KEYS", "Stop", "Sweep", "execute_run", "load_sweep",
    "results_csv_text", "run_command", "run_sweep", "safe_run_id", "same_code", "summary_code",
    "summary_metrics", "summary_status", "sweep_copy_text", "write_results",
]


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
    p.add_argument("--launcher", choices=LAUNCHERS, default=default_launcher(),
                   help="how a local run starts: 'fork' (from a server that has loaded what a "
                        "run loads: no interpreter start per run) or 'process' (a fresh python "
                        "-m atnp_sumo.run); default %(default)s. Results are the same bytes")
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
                         quiet=args.quiet, launcher=args.launcher)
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

