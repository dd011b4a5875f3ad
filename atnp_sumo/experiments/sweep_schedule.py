"""Running a sweep: the folder claimed and locked, the runs already done skipped (resume), the
others run on this machine's workers or on a Dask cluster, results.csv rewritten after each,
and a stop (Ctrl-C, SIGTERM) passed on to the runs in flight.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

from atnp_sumo.errors import InputError
from atnp_sumo.experiments.sweep_file import LOGS, SWEEP_COPY, RunSpec, Sweep
from atnp_sumo.experiments.sweep_results import summary_metrics, write_results
from atnp_sumo.experiments.sweep_run import execute_run, summary_status
from atnp_sumo.lifetime import STOP_SIGNALS
from atnp_sumo.numpy_pin import child_environment
from atnp_sumo.provenance import provenance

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
              quiet: bool = False, launcher: str | None = None) -> dict[str, dict]:
    """Run every run of ``sweep`` not already complete in ``directory``; returns the rows.
    ``launcher``: how local runs start, "fork" or "process" (default: "fork" where Python has
    a fork server; :mod:`atnp_sumo.experiments.sweep_launch`). A Dask run is always a process."""
    from atnp_sumo.experiments.sweep_launch import LAUNCHERS, default_launcher, fork_available

    launcher = launcher or default_launcher()
    if launcher not in LAUNCHERS:
        raise InputError(f"unknown launcher (expected one of {', '.join(LAUNCHERS)})",
                         key="--launcher", value=launcher)
    if launcher == "fork" and not fork_available():
        raise InputError("this platform has no fork server: use --launcher process",
                         key="--launcher", value=launcher)
    directory.mkdir(parents=True, exist_ok=True)
    with _folder_lock(directory):
        return _run_sweep(sweep, directory, workers, scheduler, dask_local, timeout_s, quiet,
                          launcher)


def _run_sweep(sweep, directory, workers, scheduler, dask_local, timeout_s, quiet, launcher):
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
            _run_locally(todo, arguments, record, stop, max(1, workers), launcher)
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


def _run_locally(todo, arguments, record, stop, workers: int, launcher: str) -> None:
    """A pool of ``workers`` slots, each running one run process at a time."""
    from atnp_sumo.experiments.sweep_launch import stop_fork_server

    pending = list(todo)
    should_stop = lambda: stop.requested  # noqa: E731
    try:
        _run_pool(pending, arguments, record, stop, workers, launcher, should_stop)
    finally:
        if launcher == "fork":
            stop_fork_server()  # its runs have ended: it goes with the sweep


def _run_pool(pending, arguments, record, stop, workers, launcher, should_stop) -> None:
    with ThreadPoolExecutor(max_workers=workers) as pool:
        running = {}
        while (pending and not stop.requested) or running:
            while pending and len(running) < workers and not stop.requested:
                spec = pending.pop(0)
                running[pool.submit(execute_run, *arguments(spec), should_stop=should_stop,
                                    launcher=launcher)] = spec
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
            # and pins numpy as this process did: distributed imports numpy before the preload
            cluster = LocalCluster(n_workers=dask_local, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=None,
                                   preload=["atnp_sumo.experiments.dask_worker"],
                                   env=child_environment())
            client = Client(cluster)
    except (OSError, ValueError, TypeError) as exc:
        raise InputError(f"cannot reach the Dask scheduler ({exc})".splitlines()[0],
                         key="--scheduler", value=scheduler) from None
    try:
        # task and event names carry the sweep's folder: sweeps sharing a cluster never mix
        folder = hashlib.sha1(str(directory.resolve()).encode()).hexdigest()[:8]
        event_name = f"atnp-stop-{folder}-{time.time_ns()}"
        stop_event = Event(event_name, client=client)
        # execute_run goes by its module's name (atnp_sumo.experiments.sweep_run, never
        # __main__): workers import it, nothing of it is pickled
        futures = {client.submit(execute_run, *arguments(spec), stop_event=event_name,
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


