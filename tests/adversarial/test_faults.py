"""Faults in what a run reads or runs: a broken network file, a raster whose header claims
absurd sizes, a SUMO that fails to start, a failing SUMO tool. Each is one line and exit code 2,
and a run that fails never leaves a summary that claims success."""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import pytest
from hostile import (
    NETWORKS,
    PROJECT,
    SMALL,
    assert_one_line_error,
    run_in_process,
    scenario_text,
)

from atnp_sumo.experiments.sweep import summary_status
from atnp_sumo.sumo.binaries import SumoError, _first_error_line

NYC = PROJECT / "scenarios" / "nyc"


@pytest.fixture
def broken_network(tmp_path):
    """``broken_network(kind) -> networks folder`` whose NYC road network is damaged."""

    def make(kind: str) -> Path:
        networks = tmp_path / f"networks-{kind}"
        shutil.copytree(NETWORKS / "nyc", networks / "nyc")
        net = networks / "nyc" / "roads.net.xml.gz"
        data = net.read_bytes()
        if kind == "truncated":
            net.write_bytes(data[: len(data) // 3])
        elif kind == "not gzip":
            net.write_bytes(gzip.decompress(data)[:5000])
        elif kind == "empty":
            net.write_bytes(b"")
        elif kind == "not xml":
            net.write_bytes(gzip.compress(b"this is not a network"))
        return networks

    return make


@pytest.mark.parametrize("kind", ["truncated", "not gzip", "empty", "not xml"])
def test_a_damaged_network_file_is_one_line(make_scenario, tmp_path, broken_network, kind):
    networks = broken_network(kind)
    folder = make_scenario(scenario_text().replace(str(NETWORKS), str(networks)))
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [folder, "--output-dir", out, *SMALL])
    assert_one_line_error(code, err, "roads.net.xml.gz")
    assert not (out / "summary.json").exists() or json.loads(
        (out / "summary.json").read_text())["status"] == "failed"


def asc(path: Path, nrows: int, ncols: int, cellsize: float) -> Path:
    path.write_text(f"ncols {ncols}\nnrows {nrows}\nxllcorner -74.3\nyllcorner 40.5\n"
                    f"cellsize {cellsize}\nNODATA_value -9999\n1 2 3\n")
    return path


@pytest.mark.parametrize("nrows,ncols,cellsize", [(10**9, 10**9, 1e-9), (10**5, 10**9, 1e-4),
                                                  (2, 10**12, 1.0)])
def test_a_raster_header_claiming_absurd_sizes_is_refused_before_allocating(
        make_scenario, tmp_path, nrows, ncols, cellsize):
    folder = make_scenario(map={"population": "big.asc"})
    asc(folder / "big.asc", nrows, ncols, cellsize)
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out", *SMALL])
    assert_one_line_error(code, err, "big.asc")
    assert not (tmp_path / "out").exists()  # refused before the folder was claimed


#: a small run that starts SUMO: its ground taxis (an air-only run does not start SUMO)
THROUGH_SUMO = (*SMALL, "--mode", "both")


def test_a_sumo_that_fails_to_start_leaves_no_summary(monkeypatch, tmp_path):
    from atnp_sumo.sumo import session

    def refuse(self):
        raise SumoError("sumo failed to load nyc.sumocfg: a fault injected by the test")

    monkeypatch.setattr(session.SumoSession, "start", refuse)
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *THROUGH_SUMO])
    assert_one_line_error(code, err, "fault injected")
    assert not out.exists()  # nothing ran: what it had written is gone, and its folder
    assert summary_status(out)[0] == "missing"  # a sweep's resume runs it again


def test_a_sumo_that_fails_mid_run_writes_a_failed_summary(monkeypatch, tmp_path):
    from atnp_sumo.sumo import session

    real_step = session.SumoSession.step_to

    def fail_later(self, t):
        if t > 300:
            raise SumoError("sumo failed at t = 300 s: a fault injected by the test")
        real_step(self, t)

    monkeypatch.setattr(session.SumoSession, "step_to", fail_later)
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *THROUGH_SUMO])
    assert_one_line_error(code, err, "fault injected")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "fault injected" in summary["error"]
    assert "air" not in summary  # no metrics claimed
    assert summary_status(out)[0] == "failed"  # a sweep's resume runs it again


def test_a_crash_inside_the_run_is_reported_and_marked_failed(monkeypatch, tmp_path):
    from atnp_sumo.runs import airrun

    real_advance = airrun.AirRun.advance

    def crash(self):
        if self.t >= 100:
            raise RuntimeError("an injected crash")
        return real_advance(self)

    monkeypatch.setattr(airrun.AirRun, "advance", crash)
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="injected"):
        run_in_process("run", [NYC, "--output-dir", out, *SMALL])
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and summary["error"] == "RuntimeError: an injected crash"
    # the files it had opened were closed into valid XML
    import xml.etree.ElementTree as ET

    ET.parse(out / "air-tripinfo.xml")


def test_a_python_tool_failure_reports_its_exception_not_the_traceback_header():
    stderr = ("Traceback (most recent call last):\n  File \"randomTrips.py\", line 10, in <module>"
              "\n    main()\nValueError: no edges with positive weight\n")
    assert _first_error_line(stderr) == "ValueError: no edges with positive weight"
    assert _first_error_line("Warning: x\nError: the net is empty\n") == "the net is empty"


def test_background_traffic_that_cannot_be_generated_is_one_line(make_scenario, tmp_path,
                                                                 monkeypatch):
    from atnp_sumo.sumo import background

    monkeypatch.setattr(background, "edge_weights", lambda graph, population: (
        ["nosuchedge"], __import__("numpy").array([1.0])))
    folder = make_scenario(mode="both", ground={"background_vehicles_per_hour": 60.0})
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out",
                                          "--agents", 3, "--passengers", 6, "--quiet",
                                          "--vertiports", 4])
    assert_one_line_error(code, err, "background traffic")
