"""Rerun rows of a sweep and check that they come back the same.

    python -m atnp_sumo.reproduce RESULTS_DIR [--runs N|all] [--seed S] [--workers W]

``RESULTS_DIR`` is a sweep's results folder (``results.csv`` and its copy of the sweep file,
``sweep.toml``, are all it needs: a committed results folder holds just those). ``--runs N``
draws N of its rows that finished (status ok) at random with the generator seeded by ``--seed``
(default 2 rows, seed 0); ``all`` takes every one. Each is run again, with the settings the sweep
file gives its run id, by the same ``python -m atnp_sumo.run`` process a sweep starts, in a
temporary folder that is removed afterwards.

Every metric of the row in ``results.csv``, and of the run's ``summary.json`` where the folder
still has it, is compared with the fresh run's, as text written the same way (the sweep's
rounding); wall-clock figures (``wall_time_s``, ``real_time_factor`` and any metric with
``wall`` in its name) are left out. Each row prints ``identical`` or ``different`` with the
metrics that differ. The exit code is 0 when every row is identical, 1 when any differs or its
fresh run fails, 2 on bad input, 130 when interrupted.

A row whose ``commit`` is not the code's own commit, or that was made from a dirty tree, is
flagged: a difference there may come from the code, not from the run. A row made before a
default it relies on changed (:data:`DEFAULT_HISTORY`; its sweep file does not set the key) is
rerun with the default of its own commit, and says so: the old behaviour stays selectable, so
such folders reproduce from later code too. Whether the row's commit came before the change is
git's answer (``git merge-base --is-ancestor``); where git cannot tell, nothing is pinned.
"""

from __future__ import annotations

import argparse
import shutil
import signal
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.errors import CommandLineParser, InputError
from atnp_sumo.experiments.report import Run, read_results
from atnp_sumo.experiments.sweep import (
    RESULTS,
    SWEEP_COPY,
    RunSpec,
    execute_run,
    load_sweep,
    summary_metrics,
)
from atnp_sumo.experiments.sweep_results import _cell
from atnp_sumo.provenance import git_state
from atnp_sumo.runs.airrun import SUMMARY

DEFAULT_RUNS = 2
MAX_SHOWN = 6  # differing metrics named per row; the rest are counted


def is_timing(metric: str) -> bool:
    """Wall-clock figures: they differ between any two runs and are never compared."""
    name = metric.rpartition(".")[2]
    return name == "real_time_factor" or "wall" in name


@dataclass
class Verdict:
    run_id: str
    differences: list[str]  # "metric: recorded -> fresh"; empty when identical
    note: str = ""  # why the code may differ (another commit, a dirty tree)
    failed: str = ""  # the fresh run's error

    @property
    def identical(self) -> bool:
        return not self.differences and not self.failed


def _runs_of(directory: Path, rows: list[Run]) -> dict[str, RunSpec]:
    """The sweep file's runs by id, covering every row (a sweep run with ``--seeds N`` may hold
    seeds beyond the file's own list: then the file is read again with seeds 1..N)."""
    copy = directory / SWEEP_COPY
    if not copy.is_file():
        raise InputError(f"missing (a sweep results folder holds {RESULTS} and {SWEEP_COPY})",
                         file=copy)
    specs = {spec.run_id: spec for spec in load_sweep(copy).runs}
    missing = [row for row in rows if row.run_id not in specs]
    seeds = [row.settings.get("seed") for row in missing]
    if missing and all(isinstance(seed, int) and seed >= 1 for seed in seeds):
        specs = {spec.run_id: spec for spec in load_sweep(copy, seeds=max(seeds)).runs}
        missing = [row for row in rows if row.run_id not in specs]
    if missing:
        raise InputError(f"line {missing[0].line}: run {missing[0].run_id!r} is not a run of "
                         f"{SWEEP_COPY}", file=directory / RESULTS)
    return specs


def choose_rows(rows: list[Run], count: int | None, seed: int) -> list[Run]:
    """``count`` of the ok rows drawn without replacement (None: all), in the table's order."""
    ok = [row for row in rows if row.status == "ok"]
    if count is None or count >= len(ok):
        return ok
    picked = np.random.default_rng(seed).choice(len(ok), size=count, replace=False)
    return [ok[i] for i in sorted(picked.tolist())]


#: scenario keys whose default changed: key -> [(the default, the commit that made it so)],
#: oldest first (None: since before the key's history starts)
DEFAULT_HISTORY = {
    # issue #25: the k best distinct flows searched over groups of agents that differ by a
    # constant; before, over agents of identical costs (cut short by ties at scale)
    "control.candidates": [("distinct", None),
                           ("grouped", "4d10e095dfbfc7aac9d31c3b5baf58a9dd981ef2")],
    # issue #25: the meter was the default between these two commits
    "control.hold": [("threshold", None),
                     ("metered", "3c4f84e5c2922aa3c1cb43d3f128d0dc787a3820"),
                     ("threshold", "8a28c8b8e2e538b013bbec625a9ebcd327650934")],
}
#: keys whose presence chose a hold rule of their own (config.py: a threshold alone selects
#: ``threshold``), so a row that gives one did not rely on control.hold's default
IMPLIES = {"control.hold": ("control.hold_threshold", "control.level_hold_threshold")}


def made_before(commit: str, change: str, repository: Path | None = None) -> bool | None:
    """True if ``commit`` does not contain ``change`` (made before it, or off its line), False
    if it does, None where git cannot tell (no git, no history, an unknown commit)."""
    repository = repository or Path(__file__).resolve().parents[2]
    try:
        done = subprocess.run(["git", "merge-base", "--is-ancestor", change, commit],
                              cwd=repository, capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return {0: False, 1: True}.get(done.returncode)


def default_at(key: str, commit: str) -> object | None:
    """``key``'s default at ``commit`` (:data:`DEFAULT_HISTORY`): the value of the newest change
    the commit contains; None where git cannot tell for one of them."""
    value = None
    for default, change in DEFAULT_HISTORY[key]:
        if change is None:
            value = default
            continue
        before = made_before(commit, change)
        if before is None:
            return None
        if not before:
            value = default
    return value


def settings_of_its_time(settings: dict, commit: str | None,
                         scenario_gives: frozenset = frozenset()) -> tuple[dict, list[str]]:
    """``settings`` with every default the row relied on and that has changed since pinned to
    its value at ``commit`` (:data:`DEFAULT_HISTORY`), and a note for each. A key the sweep's
    settings or its scenario file give (``scenario_gives``, dotted), or implies
    (:data:`IMPLIES`), was no default: it stays as it is."""
    settings, notes = dict(settings), []
    for key, history in DEFAULT_HISTORY.items():
        given = (key, *IMPLIES.get(key, ()))
        if not commit or any(k in settings or k in scenario_gives for k in given):
            continue
        then, now = default_at(key, commit), history[-1][0]
        if then is not None and then != now:
            settings[key] = then
            notes.append(f"{key} = {then!r}, the default of its commit")
    return settings, notes


def compare(recorded: dict[str, str], fresh: dict[str, str]) -> list[str]:
    """The metrics whose text differs (a metric on one side only counts, as an empty cell)."""
    out = []
    for metric in sorted(set(recorded) | set(fresh)):
        if is_timing(metric):
            continue
        old, new = recorded.get(metric, ""), fresh.get(metric, "")
        if old != new:
            out.append(f"{metric}: {old or '(none)'} -> {new or '(none)'}")
    return out


def _as_cells(summary: dict | None) -> dict[str, str]:
    return {metric: _cell(value) for metric, value in summary_metrics(summary).items()}


def check_row(directory: Path, row: Run, spec: RunSpec, swept: tuple[str, ...],
              scenario_dir: Path, work: Path, code: tuple[str | None, bool | None],
              should_stop, scenario_gives: frozenset = frozenset()) -> Verdict:
    """Run ``row`` again and compare it with the table (and the stored summary, if any)."""
    notes = []
    commit, dirty = code
    if row.commit is None:
        notes.append("the row names no commit")
    elif commit is not None and row.commit != commit:
        notes.append(f"made by commit {row.commit[:12]}, rerun at {commit[:12]}")
    if row.dirty:
        notes.append("made from a dirty tree")
    if dirty:
        notes.append("rerun from a dirty tree")
    settings, pinned = settings_of_its_time(spec.settings, row.commit, scenario_gives)
    notes += pinned
    verdict = Verdict(row.run_id, [], "; ".join(notes))
    result = execute_run(str(scenario_dir), str(work / row.run_id),
                         str(work / "logs" / f"{row.run_id}.log"), settings,
                         should_stop=should_stop)
    if result["status"] != "ok":
        verdict.failed = f"{result['status']}: {result['error']}"
        return verdict
    fresh = _as_cells(result["summary"])
    # the table holds a summary value under a swept key's name (air.agents) as that key
    in_table = {metric: text for metric, text in fresh.items() if metric not in swept}
    recorded = {metric: text for metric, text in row.metrics.items()
                if metric in in_table or text}
    verdict.differences = [f"results.csv {d}" for d in compare(recorded, in_table)]
    stored = _stored_summary(directory / row.run_id / SUMMARY)
    if stored is not None:
        verdict.differences += [f"summary.json {d}" for d in compare(_as_cells(stored), fresh)]
    return verdict


def _stored_summary(path: Path) -> dict | None:
    import json

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("status") == "complete" else None


def reproduce(directory: str | Path, *, runs: int | None = DEFAULT_RUNS, seed: int = 0,
              workers: int = 1, say=print) -> list[Verdict]:
    """Rerun ``runs`` rows of the sweep in ``directory`` (None: all ok rows) and compare; each
    verdict is printed through ``say`` as it comes. Raises InputError for bad input."""
    directory = Path(directory)
    if not directory.is_dir():
        raise InputError("no such directory (expected a sweep results directory)",
                         file=directory)
    results = read_results(directory / RESULTS)
    rows = list(results.runs)
    specs = _runs_of(directory, rows)
    chosen = choose_rows(rows, runs, seed)
    if not chosen:
        raise InputError("has no row with status ok to rerun", file=directory / RESULTS)
    scenario = load_sweep(directory / SWEEP_COPY).scenario
    scenario_dir = scenario.directory
    scenario_gives = frozenset(f"control.{key}" for key in scenario.given_control)
    code = git_state()
    stop = {"requested": False}

    def on_signal(signum, frame):
        stop["requested"] = True

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    work = Path(tempfile.mkdtemp(prefix="atnp-reproduce-"))
    verdicts: list[Verdict] = []
    try:
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            futures = [pool.submit(check_row, directory, row, specs[row.run_id],
                                   results.swept_keys, scenario_dir, work, code,
                                   lambda: stop["requested"], scenario_gives)
                       for row in chosen]
            for future in futures:
                verdict = future.result()
                verdicts.append(verdict)
                say(describe(verdict))
    finally:
        shutil.rmtree(work, ignore_errors=True)  # ours alone: made by mkdtemp above
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop["requested"]:
        raise KeyboardInterrupt
    return verdicts


def describe(verdict: Verdict) -> str:
    note = f" ({verdict.note})" if verdict.note else ""
    if verdict.failed:
        return f"different {verdict.run_id}{note}: the fresh run {verdict.failed}"
    if verdict.identical:
        return f"identical {verdict.run_id}{note}"
    shown = verdict.differences[:MAX_SHOWN]
    more = len(verdict.differences) - len(shown)
    return (f"different {verdict.run_id}{note}: " + "; ".join(shown)
            + (f"; and {more} more" if more > 0 else ""))


def _runs_value(text: str) -> int | None:
    if text == "all":
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number or 'all', got {text!r}"
                                         ) from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 or 'all', got {value}")
    return value


def get_parser() -> argparse.ArgumentParser:
    parser = CommandLineParser(
        prog="python -m atnp_sumo.reproduce",
        description="Rerun rows of a sweep's results folder and check every metric comes back "
                    "the same (exit 0: all identical, 1: something differs, 2: bad input).")
    parser.add_argument("directory", type=Path, help="the sweep's results folder")
    parser.add_argument("--runs", type=_runs_value, default=DEFAULT_RUNS, metavar="N|all",
                        help=f"how many rows to rerun, drawn at random (default {DEFAULT_RUNS})")
    parser.add_argument("--seed", type=int, default=0,
                        help="the seed of the draw of rows (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="runs at once (default 1)")
    return parser


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    try:
        if args.workers < 1:
            raise InputError("must be >= 1", key="--workers", value=args.workers)
        if args.seed < 0:
            raise InputError("must be >= 0", key="--seed", value=args.seed)
        verdicts = reproduce(args.directory, runs=args.runs, seed=args.seed,
                             workers=args.workers, say=lambda text: print(text, flush=True))
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    same = sum(verdict.identical for verdict in verdicts)
    print(f"{same} of {len(verdicts)} rows identical")
    return 0 if same == len(verdicts) else 1
