"""One run of a sweep, on this machine or on a Dask worker: its ``python -m atnp_sumo.run``
command, whether its folder already holds a complete summary from the same code (resume),
and the run itself in a process of its own, stopped on request or timeout.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from atnp_sumo.config import SCHEMA
from atnp_sumo.lifetime import PARENT_ENV
from atnp_sumo.runs.airrun import SUMMARY


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, float):
        return {float("inf"): "inf", float("-inf"): "-inf"}.get(value, repr(value))
    return str(value)


def run_command(scenario_dir: Path, out_dir: Path, settings: dict[str, Any]) -> list[str]:
    # quiet, but SUMO's warnings still printed: into the run's log (DIR/logs/<run-id>.log)
    command = [sys.executable, "-m", "atnp_sumo.run", str(scenario_dir),
               "--output-dir", str(out_dir), "--quiet", "--sumo-warnings", "print",
               "--overwrite"]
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


#: what a run made before a key existed did, where that is not the key's default:
#: runs before control.hold (0.3) held by the threshold rule (its default again, after being
#: 'metered' for a while: reproduce.py's DEFAULT_HISTORY);
#: control.hold_risk defaults to 4.0, but the meter before it counted the cells alone
BEFORE_THE_KEY = {"control.hold": "threshold", "control.hold_risk": float("inf")}


def summary_status(out_dir: Path, expected: dict[str, Any] | None = None,
                   code: dict | None = None) -> tuple[str, dict | None]:
    """("ok", summary) for a run whose summary is complete, else ("missing" | "failed" |
    "interrupted" | "changed", whatever summary there is). ``expected``: the run's resolved
    settings (:meth:`Scenario.flat`); a summary made with other settings (the sweep file or the base
    scenario changed since) is "changed". A key the summary lacks did not exist yet when the run
    was made: it counts as what the code then did (:data:`BEFORE_THE_KEY`), else its default.
    ``code``: the provenance of the code the sweep runs; a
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
            if key in BEFORE_THE_KEY:
                default = to_json_value(BEFORE_THE_KEY[key])
            if stored.get(key, default) != value:
                return "changed", summary
    if code is not None and not same_code(summary, code):
        return "changed", summary
    return "ok", summary


def execute_run(scenario_dir: str, out_dir: str, log_path: str, settings: dict[str, Any],
                timeout_s: float | None = None, stop_event: str | None = None,
                should_stop=None, launcher: str = "process") -> dict:
    """Run one ``python -m atnp_sumo.run`` process to the end; returns the results row.

    Runs on this machine or on a Dask worker (then with the worker's interpreter). ``launcher``
    "process" starts the command; "fork" forks it from the sweep's preloaded server
    (:mod:`atnp_sumo.experiments.sweep_launch`: the same run, without an interpreter's start). Every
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
    command = run_command(Path(scenario_dir), out, settings)
    # A session of its own: a Ctrl-C at the terminal reaches the sweep, which stops the run
    # (once). PARENT_ENV makes the run die with this process, so no orphan keeps writing.
    env[PARENT_ENV] = str(os.getpid())
    code, error, stopped = None, None, False
    if launcher == "fork":
        from atnp_sumo.experiments.sweep_launch import start_forked

        open(log, "w").close()  # a log that cannot be written: the same error as below
        proc = _Forked(start_forked(command[3:], str(log), env))
    else:
        with open(log, "w", encoding="utf-8") as log_file:
            proc = subprocess.Popen(command, stdout=log_file, stderr=subprocess.STDOUT, env=env,
                                    start_new_session=True)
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


class _Forked:
    """A forked run (a :class:`multiprocessing.Process`) seen as the :class:`subprocess.Popen`
    the loop above waits on and :func:`_stop` stops: ``wait`` returns its exit code (minus the
    signal that killed it) or raises :class:`subprocess.TimeoutExpired`."""

    def __init__(self, process):
        self.process = process

    def wait(self, timeout: float | None = None) -> int:
        self.process.join(timeout)
        code = self.process.exitcode
        if code is None:
            raise subprocess.TimeoutExpired("atnp_sumo.run", timeout)
        self.process.close()  # its pipe to the server, now: a sweep starts hundreds
        self.process = _Ended(code)
        return code

    def terminate(self) -> None:
        self.process.terminate()

    def kill(self) -> None:
        self.process.kill()


class _Ended:
    """A forked run that ended (its Process closed): its exit code, and nothing to signal."""

    def __init__(self, exitcode: int):
        self.exitcode = exitcode

    def join(self, timeout=None) -> None:
        return None

    def terminate(self) -> None:
        return None

    kill = terminate
    close = terminate


def _stop(proc) -> int:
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


