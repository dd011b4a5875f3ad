"""Sweeps under attack: the sweep itself killed with SIGKILL and resumed, a hostile axis value
run for real, and resumes that must not trust what a summary does not prove."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from hostile import PROJECT

NYC = PROJECT / "scenarios" / "nyc"
TINY = """
[set]
mode = "air"
"air.agents" = 3
"map.vertiports" = 4
"demand.passengers" = 9
"control.trajectory" = "greedy"
"control.flight_level" = "single"
"""


def sweep_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(f'scenario = "{NYC}"\n' + TINY + body)
    return path


def sweep(*args, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "atnp_sumo.sweep", *map(str, args)],
                          cwd=PROJECT, capture_output=True, text=True, timeout=timeout)


def rows(directory: Path) -> dict[str, dict]:
    with (directory / "results.csv").open() as f:
        return {row["run_id"]: row for row in csv.DictReader(f)}


def test_a_sweep_killed_with_sigkill_resumes_and_loses_nothing(tmp_path):
    out = tmp_path / "out"
    path = sweep_file(tmp_path, '[[block]]\n"demand.passengers" = [9, 300]\n')
    proc = subprocess.Popen([sys.executable, "-m", "atnp_sumo.sweep", str(path), "--output-dir",
                             str(out), "--workers", "1"], cwd=PROJECT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    short_done, long_run = out / "passengers9" / "summary.json", out / "passengers300"
    deadline = time.monotonic() + 180
    while not (short_done.exists() and (long_run / "air-fcd.xml").exists()
               and (long_run / "air-fcd.xml").stat().st_size > 20_000):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # its run goes with it (die_with_parent: SIGTERM), ending on a whole step
    stopped = long_run / "summary.json"
    deadline = time.monotonic() + 60
    while not stopped.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert json.loads(stopped.read_text())["status"] == "interrupted"
    with (out / "results.csv").open() as f:  # whole, as written last
        list(csv.DictReader(f))
    again = sweep(path, "--output-dir", out)
    assert again.returncode == 0, again.stderr
    table = rows(out)
    assert {r["status"] for r in table.values()} == {"ok"}
    assert "1 already done" in again.stdout
    for rid in table:
        summary = json.loads((out / rid / "summary.json").read_text())
        assert summary["status"] == "complete"


def test_a_hostile_axis_value_run_for_real_stays_in_its_folder(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    sentinel_parent = tmp_path / "keep-me.txt"
    sentinel_parent.write_text("outside the sweep")
    (out / "mine.txt").write_text("inside the results folder, not the sweep's")
    path = sweep_file(tmp_path, '[[block]]\n"output.conflict_log" = [true]\n'
                      '"demand.time_cap_s" = [0.0]\n')
    # a value that slugs to "." / ".." must not become the run folder
    text = path.read_text().replace('"demand.time_cap_s" = [0.0]', '"map.population" = ["."]')
    path.write_text(text)
    done = sweep(path, "--output-dir", out)
    assert sentinel_parent.read_text() == "outside the sweep"
    assert (out / "mine.txt").read_text() == "inside the results folder, not the sweep's"
    table = rows(out)
    for rid in table:
        assert rid == Path(rid).name and not rid.startswith(".")
    assert done.returncode == 1 and "map.population" in (out / "results.csv").read_text()


def test_a_resume_reruns_a_run_whose_summary_says_it_failed(tmp_path):
    out = tmp_path / "out"
    path = sweep_file(tmp_path, "")
    first = sweep(path, "--output-dir", out)
    assert first.returncode == 0, first.stderr
    (rid,) = rows(out)
    summary_path = out / rid / "summary.json"
    failed = {**json.loads(summary_path.read_text()), "status": "failed", "error": "boom"}
    summary_path.write_text(json.dumps(failed))
    again = sweep(path, "--output-dir", out)
    assert again.returncode == 0, again.stderr
    assert "0 already done" in again.stdout
    assert json.loads(summary_path.read_text())["status"] == "complete"
