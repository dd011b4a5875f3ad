"""`python -m atnp_sumo.run` end to end on small real scenarios: files, schemas, counts, seeds."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[2]
SMALL = ("--agents", 4, "--vertiports", 4, "--passengers", 16, "--quiet", "--mode", "air")


@pytest.fixture(scope="module")
def nyc_run(tmp_path_factory, cli):
    out = tmp_path_factory.mktemp("nyc")
    done = cli("run", "scenarios/nyc", "--output-dir", out, "--seed", 2, *SMALL)
    assert done.returncode == 0, done.stderr
    return out


def summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def test_files_are_schema_valid(nyc_run, xsd_errors):
    for name, schema in (("air-tripinfo.xml", "tripinfo_file.xsd"),
                         ("air-fcd.xml", "fcd_file.xsd"), ("air-fcd-geo.xml", "fcd_file.xsd"),
                         ("vertiports.add.xml", "additional_file.xsd"),
                         ("nyc.sumocfg", "sumoConfiguration.xsd")):
        assert xsd_errors(nyc_run / name, schema) == [], name


def test_summary_agrees_with_the_files(nyc_run):
    s = summary(nyc_run)
    air = s["air"]
    for key in ("passengers_total", "passengers_delivered", "sim_time_s", "los_events",
                "nmac_events", "los_per_agent_hour", "nmac_per_agent_hour",
                "passengers_per_agent_hour", "wait_mean_s", "wait_max_s", "trip_ratio_mean"):
        assert key in air, key
    assert s["interrupted"] is False and s["seed"] == 2 and s["config"]["air.agents"] == 4
    assert s["wall_time_s"] > 0
    root = ET.parse(nyc_run / "air-tripinfo.xml").getroot()
    persons = root.findall("personinfo")
    taxis = root.findall("tripinfo")
    assert len(persons) == air["passengers_delivered"] == 16 == air["passengers_total"]
    assert len(taxis) == 4 and all(t.get("vType") == "airtaxi" for t in taxis)
    assert sum(int(t.find("taxi").get("customers")) for t in taxis) == 16
    rides = [p.find("ride") for p in persons]
    waits = [float(r.get("waitingTime")) for r in rides]
    assert max(waits) == pytest.approx(air["wait_max_s"], abs=0.01)
    assert sum(waits) / len(waits) == pytest.approx(air["wait_mean_s"], abs=0.01)
    with (nyc_run / "conflicts.csv").open() as f:
        kinds = [row["kind"] for row in csv.DictReader(f)]
    assert kinds.count("los") == air["los_events"] and kinds.count("nmac") == air["nmac_events"]
    with (nyc_run / "passengers.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["id"] for r in rows] == [f"p{j}" for j in range(16)]
    assert all(r["state"] == "delivered" and r["origin"] != r["destination"] for r in rows)


def test_fcd_has_every_airborne_taxi_every_step(nyc_run):
    root = ET.parse(nyc_run / "air-fcd.xml").getroot()
    steps = root.findall("timestep")
    times = [float(t.get("time")) for t in steps]
    assert times == [10.0 * (k + 1) for k in range(len(times))]
    vehicles = [v for t in steps for v in t.findall("vehicle")]
    assert vehicles and {v.get("type") for v in vehicles} == {"airtaxi"}
    assert {float(v.get("speed")) for v in vehicles} == {90.0}
    assert {float(v.get("z")) for v in vehicles} == {300.0}  # level 0 altitude
    geo = ET.parse(nyc_run / "air-fcd-geo.xml").getroot().findall("timestep/vehicle")
    assert len(geo) == len(vehicles)
    lon = [float(v.get("x")) for v in geo]
    assert min(lon) > -74.3 and max(lon) < -73.6


def test_same_seed_same_bytes_other_seed_differs(tmp_path, cli, nyc_run):
    again = tmp_path / "again"
    done = cli("run", "scenarios/nyc", "--output-dir", again, "--seed", 2, *SMALL)
    assert done.returncode == 0, done.stderr
    other = tmp_path / "other"
    done = cli("run", "scenarios/nyc", "--output-dir", other, "--seed", 3, *SMALL)
    assert done.returncode == 0, done.stderr
    for name in ("air-tripinfo.xml", "air-fcd.xml", "conflicts.csv", "passengers.csv"):
        assert (again / name).read_bytes() == (nyc_run / name).read_bytes(), name
    assert (other / "air-tripinfo.xml").read_bytes() != (nyc_run / "air-tripinfo.xml").read_bytes()


@pytest.mark.parametrize("assignment", ["greedy", "first-dispatch"])
def test_bay_area_runs_with_each_baseline(tmp_path, cli, assignment, xsd_errors):
    done = cli("run", "scenarios/bayarea", "--output-dir", tmp_path, "--assignment", assignment,
               "--levels", 2, "--flight-level", "random", *SMALL)
    assert done.returncode == 0, done.stderr
    s = summary(tmp_path)
    assert s["config"]["control.assignment"] == assignment
    assert s["air"]["passengers_delivered"] == 16
    assert xsd_errors(tmp_path / "air-tripinfo.xml", "tripinfo_file.xsd") == []
    zs = {v.get("z") for v in ET.parse(tmp_path / "air-fcd.xml").getroot().iter("vehicle")}
    assert zs <= {"300.00", "450.00"}


def test_results_table_is_printed(tmp_path, cli):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path, "--agents", 2,
               "--vertiports", 3, "--passengers", 3)  # the default mode: air and ground
    assert done.returncode == 0, done.stderr
    row = next(line for line in done.stdout.splitlines() if "passengers delivered" in line)
    assert row.split() == ["passengers", "delivered", "3", "/", "3", "3", "/", "3"]
    assert summary(tmp_path)["mode"] == "both"
    assert (tmp_path / "comparison.png").stat().st_size > 10_000
    assert "delivered" in done.stderr  # the progress bar


BAD = {
    "unknown assignment": (("--assignment", "psychic"),
                           "--assignment = 'psychic': unknown assignment controller"),
    "unknown trajectory": (("--trajectory", "teleport"),
                           "--trajectory = 'teleport': unknown trajectory controller"),
    "no agents": (("--agents", 0), "--agents = 0: must be >= 1"),
    "no levels": (("--levels", 0), "--levels = 0: must be >= 1"),
    "one vertiport": (("--vertiports", 1), "--vertiports = 1: must be >= 2"),
    "negative passengers": (("--passengers", -5), "--passengers = -5: must be >= 0"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_command_line(tmp_path, cli, case):
    args, message = BAD[case]
    out = tmp_path / "out"
    done = cli("run", "scenarios/nyc", "--output-dir", out, *args)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [f"error: {message}" + done.stderr.strip()
                                                .split(message, 1)[1]]
    assert "Traceback" not in done.stderr
    assert not out.exists()


def test_unknown_controller_in_the_scenario_file(tmp_path, cli):
    folder = tmp_path / "scen"
    folder.mkdir()
    (folder / "scenario.toml").write_text(
        f'region = "nyc"\nnetworks_dir = "{PROJECT / "networks"}"\n[control]\n'
        'flight_level = "stratosphere"\n')
    done = cli("run", folder, "--output-dir", tmp_path / "out")
    assert done.returncode == 2
    assert "scenario.toml: control.flight_level = 'stratosphere': unknown flight level" in \
        done.stderr


def test_unwritable_output_dir(tmp_path, cli):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    done = cli("run", "scenarios/nyc", "--output-dir", blocker / "out")
    assert done.returncode == 2
    assert "--output-dir" in done.stderr and "cannot create" in done.stderr


def test_sigterm_leaves_valid_files_and_an_interrupted_summary(tmp_path, xsd_errors):
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "atnp_sumo.run", "scenarios/nyc", "--output-dir", out,
         "--agents", "60", "--passengers", "100000", "--quiet", "--mode", "air"],
        cwd=PROJECT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    fcd = out / "air-fcd.xml"
    deadline = time.time() + 120
    while time.time() < deadline and (not fcd.exists() or fcd.stat().st_size < 200_000):
        time.sleep(0.2)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    s = summary(out)
    assert s["interrupted"] is True and s["air"]["end_reason"] == "interrupted"
    assert s["air"]["sim_time_s"] > 0
    for name, schema in (("air-tripinfo.xml", "tripinfo_file.xsd"),
                         ("air-fcd.xml", "fcd_file.xsd")):
        assert xsd_errors(out / name, schema) == [], name
    persons = ET.parse(out / "air-tripinfo.xml").getroot().findall("personinfo")
    arrived = [p for p in persons if float(p.find("ride").get("arrival")) >= 0]
    assert len(arrived) == s["air"]["passengers_delivered"]
    # the passengers still waiting or riding are written too, as SUMO writes unfinished ones
    assert len(persons) - len(arrived) == (s["air"]["passengers_waiting"]
                                           + s["air"]["passengers_riding"])


def readme_sample_output() -> str:
    """The README's block of what ``python -m atnp_sumo.run scenarios/nyc`` prints."""
    text = (PROJECT / "README.md").read_text()
    after = text.split("This is what it prints", 1)[1]
    return after.split("```\n", 2)[1]


def comparable(printed: str) -> list[str]:
    """The lines of the end-of-run output that do not depend on the machine or the folder:
    not the wall time, not where the files went."""
    return [line.rstrip() for line in printed.strip().splitlines()
            if not line.strip().startswith(("wall time", "files in"))]


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["nyc", "bayarea"])
def test_default_scenarios_run_to_completion_with_the_proposed_controller(tmp_path, cli,
                                                                          scenario, xsd_errors):
    # (the timeout guards against a hang only: on a loaded 2-core machine the Bay Area's
    # paper-size run takes over 10 minutes)
    # New York without --quiet: what it prints is the README's sample output
    quiet = ["--quiet"] if scenario != "nyc" else []
    done = cli("run", f"scenarios/{scenario}", "--output-dir", tmp_path, *quiet, timeout=3600)
    assert done.returncode == 0, done.stderr
    if scenario == "nyc":
        assert comparable(done.stdout) == comparable(readme_sample_output())
    s = summary(tmp_path)
    assert s["mode"] == "both" and s["config"]["control.trajectory"] == "mcts"
    assert s["ground"]["passengers_total"] == s["air"]["passengers_total"]
    assert s["ground"]["passengers_delivered"] > 0
    assert xsd_errors(tmp_path / "ground-tripinfo.xml", "tripinfo_file.xsd") == []
    assert s["air"]["end_reason"] == "all delivered"
    assert s["air"]["passengers_delivered"] == 10 * s["config"]["air.agents"]
    # about the mean + 3 sd of NMAC per agent-hour over results/hold-rules' 5 seeds at the
    # paper's sizes (0.044 +- 0.036 at NYC 40 / 12; seed 1 of that sweep is this run's 0.083)
    assert s["air"]["nmac_per_agent_hour"] < 0.15
    assert xsd_errors(tmp_path / "air-tripinfo.xml", "tripinfo_file.xsd") == []


def test_without_output_dir_a_run_goes_to_output_name_and_the_next_beside_it(tmp_path):
    """The default folder: ``output/nyc`` under the working folder, then ``output/nyc-2``, and
    the first run's files are left as they were."""
    scenario = PROJECT / "scenarios" / "nyc"
    runs = []
    for _ in range(2):
        done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", str(scenario),
                               *map(str, SMALL)],
                              cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        runs.append({p.name: p.read_bytes() for p in (tmp_path / "output").rglob("*")
                     if p.is_file() and p.parent.name == "nyc"})
    assert sorted(p.name for p in (tmp_path / "output").iterdir()) == ["nyc", "nyc-2"]
    assert runs[1] == runs[0]  # the second run did not touch the first one's folder
    for name in ("nyc", "nyc-2"):
        assert summary(tmp_path / "output" / name)["status"] == "complete"
