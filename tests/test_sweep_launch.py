"""The sweep's fork launcher (``--launcher fork``): the same bytes as fresh processes, a run
killed by a signal reported as such, and no process left behind when the sweep is stopped."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from atnp_sumo.experiments.sweep import load_sweep, run_sweep
from atnp_sumo.experiments.sweep_launch import fork_available, stop_fork_server
from atnp_sumo.experiments.sweep_run import execute_run

PROJECT = Path(__file__).resolve().parents[1]
NYC = PROJECT / "scenarios" / "nyc"
pytestmark = pytest.mark.skipif(not fork_available(), reason="no fork server on this platform")

#: what legitimately differs between two runs of the same settings: how long they took, and
#: (in summary.json) the code's provenance block, the same here but not part of the result
TIMING = {"timing_s", "wall_time_s", "real_time_factor"}


def sweep_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{NYC}"\n' + body)
    return path


def run_files(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes() for p in sorted(directory.rglob("*"))
            if p.is_file() and p.parts[len(directory.parts)] not in ("logs", ".sweep.lock")
            and p.name not in ("summary.json", "results.csv")}


def test_forked_and_fresh_runs_write_the_same_bytes(tmp_path):
    path = sweep_file(tmp_path, """seeds = [1]
[set]
mode = "air"
"air.agents" = 4
"map.vertiports" = 4
"demand.passengers" = 12
"control.trajectory" = "mcts"
[[block]]
controller = [{ "control.assignment" = "greedy", "control.flight_level" = "single" },
              { "control.assignment" = "proposed", "control.flight_level" = "density" }]
""")
    sweep = load_sweep(path)
    out = {launcher: tmp_path / launcher for launcher in ("fork", "process")}
    for launcher, directory in out.items():
        rows = run_sweep(sweep, directory, workers=2, launcher=launcher, quiet=True)
        assert [row["status"] for row in rows.values()] == ["ok", "ok"], rows
    fork, fresh = run_files(out["fork"]), run_files(out["process"])
    assert len(fork) > 10 and fork.keys() == fresh.keys()
    assert [name for name in fork if fork[name] != fresh[name]] == []
    for spec in sweep.runs:
        one, two = (json.loads((d / spec.run_id / "summary.json").read_text())
                    for d in out.values())
        assert one["status"] == "complete"
        assert {k: v for k, v in one.items() if k not in TIMING} \
            == {k: v for k, v in two.items() if k not in TIMING}
        # the same log: the run's stdout and stderr reach it as from a fresh process
        assert (out["fork"] / "logs" / f"{spec.run_id}.log").read_bytes() \
            == (out["process"] / "logs" / f"{spec.run_id}.log").read_bytes()
    tables = [[{k: v for k, v in row.items() if k not in TIMING}
               for row in csv.DictReader((d / "results.csv").open())] for d in out.values()]
    assert tables[0] == tables[1] and len(tables[0]) == 2


LONG = {"mode": "air", "air.agents": 40, "map.vertiports": 12, "demand.passengers": 4000,
        "control.trajectory": "greedy", "output.fcd": True}


def children_of(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        for child in children_of(todo.pop()):
            if child not in found:
                found.add(child)
                todo.append(child)
    return found


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_forked_run_killed_by_sigkill_is_reported_so(tmp_path):
    from multiprocessing import forkserver

    result = {}
    out = tmp_path / "run"
    worker = threading.Thread(target=lambda: result.update(execute_run(
        str(NYC), str(out), str(tmp_path / "run.log"), LONG, launcher="fork")))
    worker.start()
    try:
        deadline = time.monotonic() + 120
        while not (out / "air-fcd.xml").exists():
            assert time.monotonic() < deadline and worker.is_alive()
            time.sleep(0.1)
        runs = children_of(forkserver._forkserver._forkserver_pid)
        assert len(runs) == 1
        os.kill(runs[0], signal.SIGKILL)
        worker.join(60)
        assert not worker.is_alive()
        assert result["status"] == "failed" and result["error"] == "killed by SIGKILL"
    finally:
        worker.join(120)
        stop_fork_server()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_sweep_stopped_with_sigterm_leaves_no_process_behind(tmp_path):
    body = "seeds = [1, 2]\n[set]\n" + "".join(
        f'"{key}" = {json.dumps(value)}\n' for key, value in LONG.items())
    path = sweep_file(tmp_path, body.replace('"mode"', "mode"))
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "atnp_sumo.sweep", str(path), "--output-dir",
                             str(out), "--workers", "2", "--launcher", "fork"], cwd=PROJECT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while len(list(out.glob("seed*/air-fcd.xml"))) < 2:
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        started = descendants(proc.pid)  # the server, its tracker and the two runs
        assert len(started) >= 4
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=120)
        assert proc.returncode == 130, stderr
        deadline = time.monotonic() + 10
        while any(alive(pid) for pid in started) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert [pid for pid in started if alive(pid)] == []
        for run in ("seed1", "seed2"):
            summary = json.loads((out / run / "summary.json").read_text())
            assert summary["status"] == "interrupted"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_python_without_the_fork_servers_internals_runs_processes(monkeypatch):
    # The child and the clean-up use CPython 3.11's forkserver internals; where they are not
    # there, the sweep's default falls back to fresh processes instead of failing mid-sweep.
    from multiprocessing import forkserver

    from atnp_sumo.experiments.sweep_launch import default_launcher

    assert default_launcher() == "process"  # fork is opt-in (its limits: docs/experiments.md)
    monkeypatch.delattr(forkserver._forkserver, "_forkserver_alive_fd")
    assert not fork_available()


def test_only_the_thread_that_started_a_forked_run_polls_it(tmp_path):
    # A forkserver child's exit code is read once from a pipe: were the run left in
    # multiprocessing's child list, the next start() in another worker thread would read it
    # there and leave this thread's wait an EOF (exit code 255, a finished run "failed").
    from multiprocessing import process as registry

    from atnp_sumo.experiments.sweep_launch import start_forked

    try:
        run = start_forked(["--help"], str(tmp_path / "help.log"), dict(os.environ))
        assert run not in registry._children
        run.join(120)
        assert run.exitcode == 0
        assert "usage" in (tmp_path / "help.log").read_text()
    finally:
        stop_fork_server()
