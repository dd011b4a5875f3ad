"""Signals at several moments of a run, and SIGKILL: a stopped run leaves valid files (checked
against SUMO's XSDs) and a summary only when it stepped; a killed one leaves no summary that
claims anything, and a new run into its folder needs --overwrite."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile import PROJECT, SMALL, run_subprocess
from processes import absent_display

from atnp_sumo.files import MANIFEST

NYC = PROJECT / "scenarios" / "nyc"
#: a run long enough to be caught in the middle: many passengers, air and ground
LONG = ("--agents", "20", "--passengers", "5000", "--vertiports", "6", "--quiet",
        "--set", "control.trajectory=greedy", "--set", "control.flight_level=single",
        "--set", "control.assignment=greedy")
SCHEMAS = {"air-tripinfo.xml": "tripinfo_file.xsd", "air-fcd.xml": "fcd_file.xsd",
           "air-fcd-geo.xml": "fcd_file.xsd", "ground-tripinfo.xml": "tripinfo_file.xsd",
           "ground-fcd.xml": "fcd_file.xsd", "ground-persons-fcd.xml": "fcd_file.xsd",
           "vertiports.add.xml": "additional_file.xsd", "ground.rou.xml": "routes_file.xsd",
           "background.trips.xml": "routes_file.xsd", "background.rou.xml": "routes_file.xsd",
           "air-battery.xml": "battery_file.xsd"}


def start(out: Path, *args) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "atnp_sumo.run", str(NYC), "--output-dir",
                             str(out), *map(str, args)], cwd=PROJECT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def wait_for(predicate, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "the run never got there"
        time.sleep(0.05)


def stepping(out: Path):
    """True once the run has written a few steps of FCD."""
    fcd = out / "air-fcd.xml"
    return lambda: fcd.exists() and fcd.stat().st_size > 20_000


def assert_valid_files(out: Path, xsd_errors, expected=("air-tripinfo.xml",
                                                         "ground-tripinfo.xml")) -> None:
    """Every XML the run left validates; ``expected`` must be there; no temporary file left."""
    for name in expected:
        assert (out / name).exists(), name
    for name, schema in SCHEMAS.items():
        if (out / name).exists():
            assert xsd_errors(out / name, schema) == [], name
    # no temporary file left; the manifest is the record of what the run wrote
    assert not [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != MANIFEST]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_loading_stops_before_the_first_step_without_a_summary(tmp_path, sig):
    out = tmp_path / "out"
    proc = start(out, *LONG)
    wait_for(lambda: (out / "air-tripinfo.xml").exists())  # files opened, SUMO starting
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "before the first step" in err and "Traceback" not in err
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_run_leaves_valid_files_and_an_interrupted_summary(tmp_path, sig,
                                                                        xsd_errors):
    out = tmp_path / "out"
    proc = start(out, *LONG)
    wait_for(stepping(out))
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)  # a hang guard, not a speed target
    assert proc.returncode == 130 and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted"] is True
    assert summary["air"]["end_reason"] == "interrupted"
    # it had stepped, and stopped after the step it was on, long before the 5000 passengers
    # were served
    assert summary["sim_time_s"] > 0 and summary["air"]["passengers_delivered"] < 5000
    assert set(summary["files"]) <= {p.name for p in out.iterdir()}
    assert_valid_files(out, xsd_errors)


def test_a_signal_mid_door_to_door_run_keeps_every_traveller(tmp_path, xsd_errors):
    """Door to door: stopped mid-run, door-trips.csv still lists every traveller (where each
    was), and the itineraries and SUMO's persons are valid."""
    import csv

    out = tmp_path / "out"
    proc = start(out, "--trips", "door-to-door", "--agents", "6", "--vertiports", "5",
                 "--passengers", "300", "--quiet", "--set", "door.ride=\"car\"",
                 "--set", "ground.taxis=4", "--set", "control.trajectory=greedy")
    wait_for(lambda: (out / "air-tripinfo.xml").exists()
             and (out / "air-tripinfo.xml").stat().st_size > 3_000)  # some flights done
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "Traceback" not in err, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    with (out / "door-trips.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == summary["door_to_door"]["passengers_total"] == 300
    assert {r["status"] for r in rows} - {"delivered", "on access", "waiting", "flying",
                                          "on egress", "unreachable", "not departed"} == set()
    assert "not departed" in {r["status"] for r in rows}  # stopped early: some never left
    assert xsd_errors(out / "door-plans.rou.xml", "routes_file.xsd") == []
    assert_valid_files(out, xsd_errors)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL])
def test_a_stopped_operations_run_leaves_a_valid_battery_file_and_whole_event_lines(
        tmp_path, sig, xsd_errors):
    """Vertiport operations and batteries (air-battery.xml, vertiport-events.csv): stopped
    mid-run by Ctrl-C or SIGKILL, both files are whole: the XML validates, every CSV line has
    its six fields. A SIGKILL may land inside a write's own system call and cut it between
    two memory pages (docs/reliability.md, the one window left): then everything before that
    write is whole, and only that write's part is torn (one time step, part of one batch of
    lines); a Ctrl-C never tears one."""
    from tests.test_output import whole_or_torn_last_flush

    out = tmp_path / "out"
    proc = start(out, *LONG, "--set", "vertiports.pads=1", "--set", "vertiports.landing_s=60",
                 "--set", "air.battery_kwh=144", "--set", "output.battery=true")
    battery = out / "air-battery.xml"
    wait_for(lambda: battery.exists() and battery.stat().st_size > 200_000)
    proc.send_signal(sig)
    proc.communicate(timeout=60)
    whole_or_torn_last_flush(battery, "battery-export", "timestep", sig)
    assert xsd_errors(battery, "battery_file.xsd") == []
    text = (out / "vertiport-events.csv").read_text()
    if sig == signal.SIGKILL and not text.endswith("\n"):
        text = text[:text.rindex("\n") + 1]  # a torn last write: the lines before it
    assert text.endswith("\n")
    lines = text.splitlines()
    assert lines[0] == "time_s,vertiport,aircraft,event,pad,stand" and len(lines) > 1
    assert all(len(line.split(",")) == 6 for line in lines)
    if sig == signal.SIGINT:
        assert_valid_files(out, xsd_errors)


def test_repeated_ctrl_c_during_shutdown_still_leaves_valid_files(tmp_path, xsd_errors):
    out = tmp_path / "out"
    proc = start(out, *LONG)
    wait_for(stepping(out))
    for _ in range(8):  # a user hammering Ctrl-C while the run closes its files
        proc.send_signal(signal.SIGINT)
        time.sleep(0.15)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err, err
    # (signals that arrive while SUMO steps are delivered once, after the step; SUMO may add
    # its own warnings about the taxis it was stopped with)
    assert not [line for line in err.splitlines() if line and not line.startswith("Warning:")
                and "already stopping" not in line], err
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert_valid_files(out, xsd_errors)


def test_sigkill_leaves_no_summary_and_the_folder_needs_overwrite(tmp_path):
    out = tmp_path / "out"
    first = run_subprocess("run", NYC, "--output-dir", out, *SMALL)
    assert first.returncode == 0, first.stderr
    proc = start(out, "--overwrite", *LONG)
    wait_for(lambda: not (out / "summary.json").exists())  # claimed: the earlier run removed
    wait_for(stepping(out))
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    # the earlier run's summary was removed before anything was written: not complete
    assert not (out / "summary.json").exists()
    again = run_subprocess("run", NYC, "--output-dir", out, *SMALL)
    assert again.returncode == 2 and "--overwrite" in again.stderr
    assert not (out / "summary.json").exists()
    redone = run_subprocess("run", NYC, "--output-dir", out, "--overwrite", *SMALL)
    assert redone.returncode == 0, redone.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "complete"
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def test_gui_without_a_display_fails_with_one_line_and_no_summary(tmp_path):
    out = tmp_path / "out"
    # no display, and one that no X server answers (not :99, where xvfb-run -a starts)
    for display in (None, absent_display()):
        env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
        if display:
            env["DISPLAY"] = display
        done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", str(NYC), "--output-dir",
                               str(out), "--gui", "--overwrite", *SMALL], cwd=PROJECT,
                              capture_output=True, text=True, timeout=300, env=env)
        assert done.returncode == 2, done.stderr
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ") and "display" in lines[0]
        assert not out.exists()  # no summary, and no files a next run would have to replace


def test_same_seed_same_bytes_for_every_file_but_the_documented_ones(tmp_path, xsd_errors):
    """Two same-seed runs in different folders, air and ground with background traffic: every
    file is byte-identical except summary.json's wall-clock figures and SUMO's message log
    (docs/reliability.md)."""
    args = ("--agents", "4", "--passengers", "12", "--vertiports", "4", "--quiet", "--set",
            "ground.background_vehicles_per_hour=120", "--set", "output.ground_fcd=true",
            "--set", "air.battery_kwh=144", "--set", "output.battery=true",
            "--set", "vertiports.pads=1", "--set", "vertiports.landing_s=60")
    a, b = tmp_path / "a" / "out", tmp_path / "b" / "deeper" / "still" / "out"
    for folder in (a, b):  # at different depths, each run from its own working folder
        folder.parent.mkdir(parents=True)
        done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", str(NYC), "--output-dir",
                               "out", *args], cwd=folder.parent, capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    from atnp_sumo.runs.folder import RUN_FILES

    # every file a run with every output on writes is one --overwrite knows to replace
    assert set(names) <= set(RUN_FILES) | {"nyc.sumocfg", MANIFEST}, set(names) - set(RUN_FILES)
    differ = [n for n in names if (a / n).read_bytes() != (b / n).read_bytes()]
    # and SUMO's statistic output: its <performance> element holds wall-clock times
    assert set(differ) <= {"summary.json", "sumo-messages.log", "ground-statistics.xml"}, differ
    assert_valid_files(a, xsd_errors, expected=list(SCHEMAS))  # after a normal end
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for s in (sa, sb):
        for key in ("wall_time_s", "real_time_factor", "timing_s"):
            s.pop(key)
    assert sa == sb


def test_the_stop_request_ignores_further_signals_and_says_so(capfd):
    from atnp_sumo.lifetime import StopRequest

    stop = StopRequest()
    stop(signal.SIGINT, None)
    assert stop.requested and capfd.readouterr().err == ""
    stop(signal.SIGINT, None)  # no KeyboardInterrupt: the files are being closed
    stop(signal.SIGTERM, None)
    assert stop.requested and stop.signals == 3
    assert capfd.readouterr().err.count("already stopping") == 2
