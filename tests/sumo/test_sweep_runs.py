"""Sweeps end to end: a Dask LocalCluster, resuming, a run killed, a worker killed, Ctrl-C."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from processes import descendants, runs_below

from atnp_sumo.experiments.sweep import load_sweep

PROJECT = Path(__file__).resolve().parents[2]
TINY = """
[set]
mode = "air"
"output.fcd" = false
"air.agents" = 3
"map.vertiports" = 4
"""


def sweep_file(tmp_path: Path, body: str, top: str = "") -> Path:
    path = tmp_path / "tiny.toml"
    path.write_text(f'scenario = "{PROJECT / "scenarios" / "nyc"}"\n' + top + TINY + body)
    return path


def environment() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [str(PROJECT), os.environ.get("PYTHONPATH")]))}


_STARTED: list[subprocess.Popen] = []


def start_sweep(*args) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "atnp_sumo.sweep", *map(str, args)],
                            cwd=PROJECT, env=environment(), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    _STARTED.append(proc)
    return proc


@pytest.fixture(autouse=True)
def _no_sweep_outlives_its_test():
    """A sweep still running when its test ends (a wait that timed out, an assertion before
    the sweep finished) is killed with everything below it: its runs sit in sessions of their
    own, so killing the sweep alone would leave them on the cores of the tests after it."""
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is not None:
            continue
        below = descendants(proc.pid)  # listed first: a killed parent's children move away
        proc.kill()
        for process in below:
            with contextlib.suppress(psutil.Error):
                process.kill()
        proc.communicate(timeout=60)


def sweep(*args, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "atnp_sumo.sweep", *map(str, args)],
                          cwd=PROJECT, env=environment(), capture_output=True, text=True,
                          timeout=timeout)


def results(directory: Path) -> dict[str, dict]:
    with (directory / "results.csv").open() as f:
        return {row["run_id"]: row for row in csv.DictReader(f)}


def run_pids(sweep: subprocess.Popen, marker: str) -> list[int]:
    """The ``python -m atnp_sumo.run`` processes this sweep started (its descendants: through
    the local pool or Dask's nanny and worker) whose command line holds ``marker``; never a
    process of another test or another job on the host."""
    return [p.pid for p in runs_below(sweep.pid, marker)]


def wait_for(condition, timeout: float = 120.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if condition():
            return
        time.sleep(0.1)
    raise AssertionError("timed out waiting")


def test_a_two_by_two_sweep_on_a_dask_local_cluster(tmp_path):
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = 12\n'
                                '"control.assignment" = ["greedy", "proposed"]\n',
                      top="seeds = [1, 2]\n")
    out = tmp_path / "out"
    done = sweep(path, "--dask-local", 2, "--output-dir", out)
    assert done.returncode == 0, done.stderr
    rows = results(out)
    assert sorted(rows) == ["greedy_seed1", "greedy_seed2", "proposed_seed1", "proposed_seed2"]
    for run_id, row in rows.items():
        assert row["status"] == "ok" and row["error"] == ""
        assert row["air.passengers_delivered"] == "12"
        assert (out / run_id / "summary.json").is_file()
    assert rows["proposed_seed2"]["control.assignment"] == "proposed"
    assert rows["proposed_seed2"]["seed"] == "2"
    # distributed imports numpy before the package: the workers are started pinned
    for run_id in rows:
        summary = json.loads((out / run_id / "summary.json").read_text())
        assert summary["provenance"]["numpy_dispatch"] == [], run_id
    assert rows["greedy_seed1"]["air.wait_mean_s"] != rows["greedy_seed2"]["air.wait_mean_s"]
    # the folder's copy names the same runs of the same scenario, from where it lies
    copy = load_sweep(out / "sweep.toml")
    assert copy.scenario.directory.resolve() == load_sweep(path).scenario.directory.resolve()
    assert copy.runs == load_sweep(path).runs
    # the same runs on the local pool give the same results: a run is its seed, not its worker
    local = tmp_path / "local"
    assert sweep(path, "--workers", 2, "--output-dir", local).returncode == 0
    timing = {"wall_time_s", "real_time_factor", "air.wall_time_s"}
    for run_id, row in results(local).items():
        assert {k: v for k, v in row.items() if k not in timing} == \
            {k: v for k, v in rows[run_id].items() if k not in timing}, run_id


def test_a_run_that_fails_is_recorded_with_its_own_error(tmp_path):
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = 12\n'
                                '"map.population" = ["embedded", "nowhere.tif"]\n')
    out = tmp_path / "out"
    done = sweep(path, "--workers", 2, "--output-dir", out)
    assert done.returncode == 1
    rows = results(out)
    assert rows["embedded"]["status"] == "ok"
    assert rows["nowhere.tif"]["status"] == "failed"
    assert rows["nowhere.tif"]["error"].startswith("error: ")
    assert "nowhere.tif" in rows["nowhere.tif"]["error"]
    assert "failed nowhere.tif" in done.stdout


def test_a_killed_run_is_recorded_the_others_go_on_and_a_rerun_resumes(tmp_path):
    # the second run has far more passengers than it can serve quickly: it is the one killed
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = [12, 100000, 15]\n')
    out = tmp_path / "out"
    proc = start_sweep(path, "--workers", 2, "--output-dir", out)
    wait_for(lambda: run_pids(proc, "passengers100000"))
    time.sleep(1.0)
    killed = run_pids(proc, "passengers100000")
    assert len(killed) == 1
    os.kill(killed[0], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 1, stderr  # a run failed; the sweep itself finished
    rows = results(out)
    assert rows["passengers12"]["status"] == rows["passengers15"]["status"] == "ok"
    assert rows["passengers100000"]["status"] == "failed"
    assert rows["passengers100000"]["error"] == "killed by SIGKILL"
    finished = {k: (out / k / "summary.json").stat().st_mtime_ns
                for k in ("passengers12", "passengers15")}

    # resume: the finished runs are skipped, the failed one runs again (and now times out)
    done = sweep(path, "--workers", 2, "--output-dir", out, "--run-timeout", 4)
    assert "3 runs, 2 already done, 1 to run" in done.stdout
    rows = results(out)
    assert rows["passengers100000"]["status"] == "failed"
    assert rows["passengers100000"]["error"] == "timed out after 4 s"
    assert {k: (out / k / "summary.json").stat().st_mtime_ns for k in finished} == finished
    assert rows["passengers12"]["air.passengers_delivered"] == "12"


def test_ctrl_c_stops_the_runs_in_flight_keeps_the_table_and_a_rerun_finishes(tmp_path):
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = [12, 100000]\n')
    out = tmp_path / "out"
    proc = start_sweep(path, "--workers", 2, "--output-dir", out)
    trips = out / "passengers100000" / "air-tripinfo.xml"
    wait_for(lambda: bool(run_pids(proc, "passengers100000"))
             and (out / "passengers12" / "summary.json").exists()
             and trips.exists() and "<personinfo" in trips.read_text())  # it is stepping
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    rows = results(out)
    assert rows["passengers12"]["status"] == "ok"
    assert rows["passengers100000"]["status"] == "interrupted"
    # the stopped run's own files are whole: it wrote an interrupted summary
    assert '"interrupted": true' in (out / "passengers100000" / "summary.json").read_text()

    done = sweep(path, "--output-dir", out, "--run-timeout", 3)
    assert "2 runs, 1 already done, 1 to run" in done.stdout


def test_a_dask_worker_killed_mid_run_loses_nothing(tmp_path):
    """Dask gives the task of a dead worker to another one; the run's child process dies with
    its worker instead of writing on as an orphan."""
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = [12, 40]\n')
    out = tmp_path / "out"
    proc = start_sweep(path, "--dask-local", 2, "--output-dir", out)
    wait_for(lambda: run_pids(proc, "passengers40"))
    run_pid = run_pids(proc, "passengers40")[0]
    worker = psutil.Process(run_pid).ppid()  # the Dask worker running it
    assert worker != proc.pid
    os.kill(worker, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    rows = results(out)
    assert rows["passengers40"]["status"] == "ok"
    assert rows["passengers40"]["air.passengers_delivered"] == "40"
    wait_for(lambda: not psutil.pid_exists(run_pid), timeout=30)


def test_ctrl_c_on_dask_stops_the_running_runs_too(tmp_path):
    """Dask cannot cancel a running task; the sweep sets an event the task watches instead."""
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = [100000, 12]\n')
    out = tmp_path / "out"
    proc = start_sweep(path, "--dask-local", 2, "--output-dir", out)
    wait_for(lambda: bool(run_pids(proc, "passengers100000")))
    run_pid = run_pids(proc, "passengers100000")[0]
    # Stop it once it is stepping (a passenger delivered), not while it is still starting up:
    # stopped before its first step, a run writes no summary.
    trips = out / "passengers100000" / "air-tripinfo.xml"
    wait_for(lambda: trips.exists() and "<personinfo" in trips.read_text(), timeout=120)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    rows = results(out)
    assert rows["passengers100000"]["status"] == "interrupted"
    assert rows["passengers100000"]["error"] == "stopped with the sweep"
    assert '"interrupted": true' in (out / "passengers100000" / "summary.json").read_text()
    wait_for(lambda: not psutil.pid_exists(run_pid), timeout=30)


def test_a_sweep_on_a_running_scheduler_with_its_seeds_from_the_command_line(tmp_path):
    """``--scheduler`` sends the runs to a cluster already running (here one in this test's
    process), ``--seeds 2`` replaces the file's seeds, and ``--quiet`` prints nothing."""
    from distributed import Client, LocalCluster, get_task_stream

    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = 12\n', top="seeds = [7]\n")
    out = tmp_path / "out"
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp",
                      host="127.0.0.1", scheduler_port=0, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        with get_task_stream(client) as stream:  # its record is read when the block ends
            done = sweep(path, "--scheduler", cluster.scheduler_address, "--seeds", 2,
                         "--quiet", "--output-dir", out)
        assert done.returncode == 0, done.stderr
        ran = sorted(str(task["key"]) for task in stream.data
                     if str(task["key"]).startswith("atnp-"))
    assert done.stdout == "" and done.stderr == ""
    assert [key.rsplit("-", 1)[1] for key in ran] == ["seed1", "seed2"]  # on that cluster
    rows = results(out)
    assert sorted(rows) == ["seed1", "seed2"]
    assert {row["seed"] for row in rows.values()} == {"1", "2"}
    assert all(row["status"] == "ok" and row["air.passengers_delivered"] == "12"
               for row in rows.values())
    # the same again without --quiet says what it found, and runs nothing
    again = sweep(path, "--seeds", 2, "--output-dir", out)
    assert again.returncode == 0 and "2 runs, 2 already done, 0 to run" in again.stdout
