"""SUMO's own options and outputs for the ground side: ``[sumo] options`` and
``--sumo-option KEY=VALUE`` reach SUMO (and the run's .sumocfg), the statistic output is written
by default, and the options that would break the co-simulation are refused with one line."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import pytest
from sumo_release import without_undeclared

SMALL = ("--agents", 4, "--vertiports", 4, "--passengers", 12, "--quiet", "--seed", 3,
         "--mode", "both")


@pytest.fixture(scope="module")
def optioned_run(tmp_path_factory, cli, project_dir):
    """A run with one SUMO option from its scenario file's ``[sumo] options`` and one from
    ``--sumo-option``."""
    folder = tmp_path_factory.mktemp("options")
    scenario = folder / "nyc"  # the run's configuration is named after the folder: nyc.sumocfg
    scenario.mkdir()
    text = (project_dir / "scenarios" / "nyc" / "scenario.toml").read_text()
    networks = json.dumps(str(project_dir / "networks"))
    options = '[sumo]\noptions = ["summary-output=sumo-summary.xml"]\n'
    (scenario / "scenario.toml").write_text(f"networks_dir = {networks}\n{text}\n{options}")
    out = folder / "run"
    done = cli("run", scenario, "--output-dir", out, *SMALL,
               "--sumo-option=--person-summary-output=sumo-persons.xml")
    assert done.returncode == 0, done.stderr
    return out


def test_the_statistic_output_is_written_by_default_and_agrees(optioned_run, xsd_errors,
                                                              tmp_path):
    path = optioned_run / "ground-statistics.xml"
    # SUMO writes an attribute its own statistic_file.xsd does not declare (SUMO's mismatch,
    # not ours; tests/sumo_release.py): without it the file validates
    tree = ET.parse(path)
    root = tree.getroot()
    without_undeclared(root, "statistic_file.xsd")
    copy = tmp_path / "statistics.xml"
    tree.write(copy, encoding="UTF-8", xml_declaration=True)
    assert xsd_errors(copy, "statistic_file.xsd") == []
    summary = json.loads((optioned_run / "summary.json").read_text())
    rides = root.find("rideStatistics")
    # SUMO counts an aborted ride among its rides; the rest are our delivered passengers
    delivered = int(rides.get("number")) - int(rides.get("aborted"))
    assert delivered == summary["ground"]["passengers_delivered"] > 0
    assert int(root.find("vehicles").get("loaded")) == 4  # the taxis
    assert "ground-statistics.xml" in summary["files"]


def test_options_from_the_scenario_and_the_command_line_reach_sumo(optioned_run):
    # (SUMO's own summary_file.xsd does not load, so the summary is read, not validated:
    # tests/sumo_release.py)
    steps = ET.parse(optioned_run / "sumo-summary.xml").getroot().findall("step")
    summary = json.loads((optioned_run / "summary.json").read_text())
    # SUMO's summary of the run it did: one step per SUMO step from 0 to where the run
    # stopped it, its 4 taxis loaded and in service (taxis stay on the road to the end)
    times = [float(s.get("time")) for s in steps]
    assert times[0] == 0.0 and times == sorted(times) and len(set(times)) == len(times)
    assert times[-1] == pytest.approx(summary["sim_time_s"], abs=10.0)
    assert {int(s.get("loaded")) for s in steps[-5:]} == {4}
    assert int(steps[-1].get("running")) == 4
    persons = ET.parse(optioned_run / "sumo-persons.xml").getroot().findall("step")
    arrived = max(int(s.get("arrived")) for s in persons)  # SUMO's count of persons done
    assert arrived == summary["ground"]["passengers_delivered"]
    assert {"sumo-summary.xml", "sumo-persons.xml"} <= set(summary["files"])
    # the run's configuration carries them, so a rerun of it writes them too
    config = (optioned_run / "nyc.sumocfg").read_text()
    assert 'summary-output value="sumo-summary.xml"' in config
    assert 'person-summary-output value="sumo-persons.xml"' in config


@pytest.mark.parametrize("option, needle", [
    ("end=100", "set by the co-simulation"),
    ("--step-length=0.5", "set by the co-simulation"),
    ("-e=100", "set by the co-simulation"),
    ("tripinfo-output=mine.xml", "set by the co-simulation"),
    ("device.taxi.dispatch-algorithm=routeExtension", "set by the co-simulation"),
    ("summary-output=ground-tripinfo.xml", "would overwrite the run's own ground-tripinfo.xml"),
    ("summary-output=../elsewhere/summary.json", "would overwrite the run's own summary.json"),
    ("no-such-option=1", "not an option of sumo"),
    ("summary-output", "expected KEY=VALUE"),
    # our readers take SUMO's times as seconds, and the run and its .sumocfg set the prefix
    ("human-readable-time=true", "set by the co-simulation"),
    ("output-prefix=mine-", "set by the co-simulation"),
])
def test_options_that_would_break_the_co_simulation_are_refused(cli, tmp_path, option, needle):
    out = tmp_path / "out"
    done = cli("run", "scenarios/nyc", "--output-dir", out, *SMALL, f"--sumo-option={option}")
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in done.stderr, lines
    assert not (out / "summary.json").exists()


def test_a_malformed_options_list_in_the_scenario_is_refused(cli, tmp_path):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path / "out", *SMALL,
               "--set", "sumo.options=[1, 2]")
    assert done.returncode == 2 and "sumo.options" in done.stderr
    assert "must be a list of strings" in done.stderr


def test_the_run_folder_replays_its_ground_side_after_a_move(optioned_run, tmp_path):
    """``sumo -c RUN/nyc.sumocfg`` on a moved copy of the run: it loads, runs to the run's end,
    writes replay-<name> files beside the run's own, leaves those untouched, and SUMO's
    tripinfo of the replay equals the run's, element for element."""
    import shutil
    import subprocess

    from atnp_sumo.sumo.binaries import binary

    moved = tmp_path / "elsewhere" / "copy"
    shutil.copytree(optioned_run, moved)
    before = {p.name: p.read_bytes() for p in moved.iterdir()}
    summary = json.loads((moved / "summary.json").read_text())
    config = ET.parse(moved / "nyc.sumocfg").getroot()
    assert float(config.find("time/end").get("value")) == summary["timing_s"]["end_time_s"]
    done = subprocess.run([str(binary("sumo")), "-c", "nyc.sumocfg", "--no-step-log"],
                          cwd=moved, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for name, data in before.items():
        assert (moved / name).read_bytes() == data, name  # the run's files are untouched
    assert (moved / "replay-sumo-summary.xml").is_file()

    def elements(path):
        return [(e.tag, sorted(e.attrib.items())) for e in ET.parse(path).getroot().iter()]

    assert elements(moved / "replay-ground-tripinfo.xml") == \
        elements(moved / "ground-tripinfo.xml")


def test_libsumo_and_traci_give_the_same_run(cli, tmp_path):
    """The same run through libsumo (the default, also with sumo-rl's LIBSUMO_AS_TRACI set)
    and TraCI (``--sumo-interface traci``): the same files, but for the generator's name in
    SUMO's header comment. With LIBSUMO_AS_TRACI set, TraCI is refused in one line (the traci
    package then loads libsumo)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    def run(name, args, env):
        out = tmp_path / name
        return out, subprocess.run(
            [sys.executable, "-m", "atnp_sumo.run", "scenarios/nyc", "--output-dir", str(out),
             *map(str, SMALL), *args], capture_output=True, text=True, timeout=600,
            cwd=Path(__file__).resolve().parents[2], env={**plain, **env})

    plain = {k: v for k, v in os.environ.items() if k != "LIBSUMO_AS_TRACI"}
    runs = {}
    for name, args, env in (("libsumo", (), {}), ("traci", ("--sumo-interface", "traci"), {}),
                            ("env", (), {"LIBSUMO_AS_TRACI": "1"})):
        out, done = run(name, args, env)
        assert done.returncode == 0, done.stderr
        runs[name] = out
    for name in ("air-tripinfo.xml", "air-fcd.xml", "conflicts.csv", "passengers.csv"):
        assert len({(r / name).read_bytes() for r in runs.values()}) == 1, name

    def body(path):
        return [line for line in path.read_text().splitlines() if "generated by" not in line]

    libsumo, traci = (body(runs[k] / "ground-tripinfo.xml") for k in ("libsumo", "traci"))
    assert libsumo == traci == body(runs["env"] / "ground-tripinfo.xml")
    assert "Eclipse SUMO sumo " in (runs["traci"] / "ground-tripinfo.xml").read_text()
    assert "Eclipse SUMO libsumo " in (runs["env"] / "ground-tripinfo.xml").read_text()
    out, refused = run("refused", ("--sumo-interface", "traci"), {"LIBSUMO_AS_TRACI": "1"})
    assert refused.returncode == 2
    assert len(refused.stderr.strip().splitlines()) == 1 and "LIBSUMO_AS_TRACI" in refused.stderr
    assert not out.exists()  # refused before anything was written
