"""Door-to-door trips end to end with real SUMO: the legs, the hand-over, the outputs, faults."""

from __future__ import annotations

import csv
import json
import os
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from processes import XVFB, xvfb_prefix

PROJECT = Path(__file__).resolve().parents[2]
SMALL = ("--trips", "door-to-door", "--agents", 6, "--vertiports", 5, "--passengers", 24,
         "--quiet", "--seed", 4, "--set", "demand.arrival_rate_scale=0.2",
         "--set", "door.walk_limit_m=1500", "--set", "door.ride=\"taxi\"",
         "--set", "door.taxis=12", "--ground-taxis", 8,
         "--set", "ground.background_vehicles_per_hour=200")
CONTRACT = ("id", "origin_lon", "origin_lat", "dest_lon", "dest_lat", "origin_vertiport",
            "dest_vertiport", "access_mode", "access_s", "vertiport_wait_s", "flight_s",
            "egress_mode", "egress_s", "total_s", "car_total_s", "taxi_total_s", "taxi_wait_s",
            "straight_m")
SUMMARY_KEYS = ("passengers_total", "passengers_delivered", "air_total_mean_s",
                "air_total_p90_s", "car_total_mean_s", "taxi_total_mean_s",
                "time_saved_vs_car_mean_s", "share_faster_than_car", "break_even_straight_m",
                "access_mean_s", "vertiport_wait_mean_s", "flight_mean_s", "egress_mean_s")


@pytest.fixture(scope="module")
def door_run(tmp_path_factory, cli):
    out = tmp_path_factory.mktemp("door")
    done = cli("run", "scenarios/nyc", "--output-dir", out, *SMALL)
    assert done.returncode == 0, done.stderr
    return out


def rows(out: Path) -> list[dict]:
    with (out / "door-trips.csv").open() as f:
        return list(csv.DictReader(f))


def personinfos(path: Path) -> dict[str, ET.Element]:
    return {p.get("id"): p for p in ET.parse(path).getroot().findall("personinfo")}


def test_door_trips_csv_has_the_contract_columns_and_everyone(door_run):
    table = rows(door_run)
    assert tuple(table[0])[: len(CONTRACT)] == CONTRACT
    assert [r["id"] for r in table] == [f"p{k}" for k in range(24)]
    delivered = [r for r in table if r["status"] == "delivered"]
    assert len(delivered) >= 20
    for r in delivered:
        legs = sum(float(r[k]) for k in ("access_s", "vertiport_wait_s", "flight_s",
                                          "egress_s"))
        assert legs == pytest.approx(float(r["total_s"]), abs=0.011)
        assert min(float(r[k]) for k in ("access_s", "vertiport_wait_s", "flight_s",
                                          "egress_s")) >= 0
        assert r["origin_vertiport"] != r["dest_vertiport"]
        assert r["access_mode"] in ("walk", "taxi") and r["egress_mode"] in ("walk", "taxi")
        assert float(r["car_total_s"]) > 0 and float(r["taxi_total_s"]) >= float(
            r["taxi_wait_s"])
    summary = json.loads((door_run / "summary.json").read_text())["door_to_door"]
    for key in SUMMARY_KEYS:
        assert key in summary
    assert summary["passengers_total"] == 24
    assert summary["passengers_delivered"] == len(delivered)
    totals = [float(r["total_s"]) for r in delivered]
    assert summary["air_total_mean_s"] == pytest.approx(np.mean(totals), abs=1e-3)
    assert summary["air_total_p90_s"] == pytest.approx(np.percentile(totals, 90), abs=1e-3)


def test_every_leg_is_sumos_own_person_and_valid(door_run, xsd_errors):
    path = door_run / "ground-tripinfo.xml"
    assert xsd_errors(path, "tripinfo_file.xsd") == []
    persons = personinfos(path)
    for r in rows(door_run):
        pid = r["id"]
        if r["status"] != "delivered":
            continue
        access, egress = persons[pid + ".access"], persons[pid + ".egress"]
        for leg, mode in ((access, r["access_mode"]), (egress, r["egress_mode"])):
            stage = leg[0]
            assert stage.tag == ("walk" if mode == "walk" else "ride")
            if stage.tag == "ride":
                assert stage.get("vehicle").startswith("dtaxi")  # the door fleet's line
        assert float(access.get("depart")) == pytest.approx(float(r["depart_s"]))
        assert float(access[-1].get("arrival")) == pytest.approx(
            float(r["depart_s"]) + float(r["access_s"]))
        # the ground alternatives of the same traveller, leaving at the same time
        car, taxi = persons[pid + ".car"], persons[pid + ".taxi"]
        assert car[0].get("vehicle") == f"car.{pid}"
        assert taxi[0].get("vehicle").startswith("gtaxi")  # the alternative's own fleet
        for alt in (car, taxi):
            assert float(alt.get("depart")) == pytest.approx(float(r["depart_s"]))
    plans = door_run / "door-plans.rou.xml"
    assert xsd_errors(plans, "routes_file.xsd") == []
    rides = ET.parse(plans).getroot().findall("person/ride")
    assert "airtaxi" in {ride.get("lines") for ride in rides}


def test_the_air_leg_starts_when_sumo_reports_the_traveller_at_the_vertiport(door_run,
                                                                              xsd_errors):
    air = door_run / "air-tripinfo.xml"
    assert xsd_errors(air, "tripinfo_file.xsd") == []
    flights = personinfos(air)
    ground = personinfos(door_run / "ground-tripinfo.xml")
    checked = 0
    for r in rows(door_run):
        if r["status"] != "delivered":
            continue
        pid = r["id"]
        flight = flights[pid]
        reached = float(ground[pid + ".access"][-1].get("arrival"))
        appeared = float(flight.get("depart"))
        # SUMO reports an arrival after the step it happened in (1 s steps)
        assert reached <= appeared <= reached + 1.0
        ride = flight.find("ride")
        assert ride.get("vehicle") == r["air_taxi"] and ride.get("vehicle").startswith("air")
        assert float(ride.get("depart")) - reached == pytest.approx(float(r["vertiport_wait_s"]))
        # the egress leg leaves the moment the air taxi lands
        landed = float(ride.get("arrival"))
        assert float(ground[pid + ".egress"].get("depart")) == pytest.approx(landed, abs=1.0)
        checked += 1
    assert checked >= 20


def test_door_to_door_plots(door_run, cli):
    done = cli("plot", door_run)
    assert done.returncode == 0, done.stderr
    for name in ("door-time-saved.png", "door-legs.png", "door-map.png"):
        assert (door_run / "plots" / name).stat().st_size > 10_000


def test_same_seed_same_door_trips(door_run, cli, tmp_path):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path, *SMALL)
    assert done.returncode == 0, done.stderr
    for name in ("door-trips.csv", "air-tripinfo.xml", "ground-tripinfo.xml",
                 "door-plans.rou.xml"):
        assert (tmp_path / name).read_bytes() == (door_run / name).read_bytes(), name


@pytest.mark.parametrize("args, key", [
    (("--trips", "door-to-door", "--mode", "air"), "mode"),
    (("--trips", "door-to-door", "--set", "sumo.enabled=false"), "sumo.enabled"),
    (("--ground-taxis", "auto"), "ground.taxis"),
    (("--trips", "door-to-door", "--set", "door.ride=\"bike\""), "door.ride"),
    (("--trips", "door-to-door", "--set", "door.walk_limit_m=-1"), "door.walk_limit_m"),
])
def test_impossible_door_settings_are_refused_with_one_line(cli, tmp_path, args, key):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path / "out", "--quiet", *args)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in done.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_ground_taxi_words_other_than_auto_are_refused(cli, tmp_path):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path, "--ground-taxis", "many")
    assert done.returncode == 2 and "auto" in done.stderr


# --- faults with real SUMO ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def islands_networks(tmp_path_factory, lattice_arrays, edge_types, nyc):
    """A copy of networks/nyc whose road network is two islands: a large western one, where
    the vertiports are, and a small eastern one that a one-way bridge leaves and no road
    enters."""
    from atnp_sumo.sumo.netbuild import build_network

    root = tmp_path_factory.mktemp("networks")
    region = root / "nyc"
    region.mkdir()
    for item in (PROJECT / "networks" / "nyc").iterdir():
        if item.is_file() and not item.name.startswith("roads.net"):
            shutil.copy(item, region / item.name)
    west_nodes, west_edges = lattice_arrays(n=20, spacing=1500.0, x0=3000.0, y0=5000.0)
    east_nodes, east_edges = lattice_arrays(n=4, spacing=1500.0, x0=37000.0, y0=8000.0)
    east_nodes = {**east_nodes, "id": np.char.add("east_", east_nodes["id"].astype(str))}
    east_edges = {**east_edges, **{k: np.char.add("east_", east_edges[k].astype(str))
                                   for k in ("id", "from", "to")}}
    bridge = {"id": np.array(["bridge"]), "from": np.array(["east_n0_0"]),
              "to": np.array(["n19_3"]), "type": np.array(["arterial"])}
    nodes = {k: np.concatenate([west_nodes[k], east_nodes[k]]) for k in west_nodes}
    edges = {k: np.concatenate([west_edges[k], east_edges[k], bridge[k]]) for k in west_edges}
    build_network(nyc, nodes, edges, region / "roads.net.xml.gz", edge_types=edge_types)
    return root


def test_travellers_no_road_serves_are_counted_and_stranded_ones_noticed(islands_networks,
                                                                         tmp_path, cli):
    scenario = tmp_path / "islands"
    scenario.mkdir()
    (scenario / "scenario.toml").write_text(
        'region = "nyc"\n'
        f'networks_dir = "{islands_networks.as_posix()}"\n'
        'seed = 2\nmode = "both"\n'
        '[map]\nvertiports = 4\n'
        '[air]\nagents = 4\n'
        '[demand]\ntrips = "door-to-door"\npassengers = 80\narrival_rate_scale = 0.3\n'
        '[door]\nride = "car"\n'
        '[control]\nassignment = "greedy"\nflight_level = "single"\ntrajectory = "greedy"\n'
        '[ground]\ntaxis = 30\n')
    out = tmp_path / "out"
    done = cli("run", scenario, "--output-dir", out)  # not --quiet: its warnings are read
    assert done.returncode == 0, done.stderr
    table = rows(out)
    summary = json.loads((out / "summary.json").read_text())
    door = summary["door_to_door"]
    assert len(table) == door["passengers_total"] == 80  # nobody dropped
    unreachable = [r for r in table if r["status"] == "unreachable"]
    # no road from the west to the eastern island, and doors with no road within reach: no
    # air trip for them, counted
    assert unreachable and door["unreachable_passengers"] == len(unreachable)
    assert all(r["origin_vertiport"] == "" and r["total_s"] == "" for r in unreachable)
    assert "no vertiport pair by road" in done.stderr or "warning" not in done.stderr
    # travellers from the eastern island drive out over the bridge, and fly; but the taxi
    # alternative's fleet, parked at the western vertiports, cannot reach them: SUMO aborts
    # those reservations and the run notices them instead of waiting until the time cap
    east = [r for r in table if float(r["origin_lon"]) > -73.76 and r["car_total_s"]]
    assert east, "some travellers start on the eastern island"
    assert all(r["taxi_total_s"] == "" for r in east)
    assert door["stranded_alternatives"] >= len(east)
    # said apart from the legs, which none of these are
    assert (f"SUMO stranded {door['stranded_alternatives']} car or taxi alternative(s)"
            in done.stderr)
    assert door["stranded_legs"] or "door-to-door leg(s)" not in done.stderr
    assert any(r["status"] == "delivered" for r in east)  # by air, over the one-way bridge
    # SUMO gives up after device.taxi.dispatch-keep-unreachable (3600 s); the watch needs two
    # checks 300 s apart: far earlier than the time cap (2 x the last departure + 2 h + ...)
    last = max(float(r["depart_s"]) for r in table)
    assert door["end_time_s"] <= last + 3600 + 4 * 300
    delivered = [r for r in table if r["status"] == "delivered"]
    assert delivered and door["passengers_delivered"] == len(delivered)


AUTO = ("--trips", "door-to-door", "--agents", 6, "--vertiports", 5, "--passengers", 24,
        "--seed", 4, "--quiet", "--set", "demand.arrival_rate_scale=0.2",
        "--set", "door.ride=\"car\"", "--set", "air.speed_m_s=30", "--ground-taxis", "auto")


@pytest.mark.slow  # the longest CI test: several SUMO runs to size a fleet
def test_ground_taxis_auto_finds_the_smallest_fleet_as_quick_to_board(cli, tmp_path,
                                                                       xsd_errors):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path, *AUTO)
    assert done.returncode == 0, done.stderr
    door = json.loads((tmp_path / "summary.json").read_text())["door_to_door"]
    with (tmp_path / "ground-taxi-sizing.csv").open() as f:
        trials = {int(r["taxis"]): r for r in csv.DictReader(f)}
    assert door["taxi_fleet_sized"] and door["taxi_sizing_runs"] == len(trials) >= 2
    target = door["taxi_fleet_target_wait_s"]
    assert target == pytest.approx(door["vertiport_wait_mean_s"])
    for r in trials.values():
        assert (r["meets_target"] == "true") == (float(r["wait_mean_s"]) <= target
                                                 and int(r["delivered"]) == 24)
    meeting = [n for n, r in trials.items() if r["meets_target"] == "true"]
    chosen = door["taxi_fleet"]
    if door["taxi_fleet_met_target"]:
        assert chosen == min(meeting)
        assert chosen == 1 or trials.get(chosen - 1, {}).get("meets_target") == "false"
    else:
        assert not meeting and chosen == max(trials) == 24  # a taxi per traveller
    # the chosen fleet's own SUMO output is the taxi alternative of door-trips.csv
    path = tmp_path / "ground-taxi-tripinfo.xml"
    assert xsd_errors(path, "tripinfo_file.xsd") == []
    persons = personinfos(path)  # the taxi alternative, among the car alternative's traffic
    assert sorted(persons) == sorted([f"p{k}.taxi" for k in range(24)]
                                     + [f"p{k}.car" for k in range(24)])
    vehicles = {t.get("id") for t in ET.parse(path).getroot().findall("tripinfo")}
    assert len({v for v in vehicles if v.startswith("gtaxi")}) == chosen
    waits = [float(r["taxi_wait_s"]) for r in rows(tmp_path) if r["taxi_wait_s"]]
    assert np.mean(waits) == pytest.approx(float(trials[chosen]["wait_mean_s"]), abs=0.01)
    assert not (tmp_path / "ground-taxi-trial.xml").exists()
    # the search and its files are the seed's: the same bytes again
    again = tmp_path / "again"
    done = cli("run", "scenarios/nyc", "--output-dir", again, *AUTO)
    assert done.returncode == 0, done.stderr
    for name in ("ground-taxi-sizing.csv", "ground-taxi-tripinfo.xml", "door-trips.csv"):
        assert (again / name).read_bytes() == (tmp_path / name).read_bytes(), name


def _elements(path: Path, tag: str) -> dict[str, bytes]:
    return {e.get("id"): ET.tostring(e) for e in ET.parse(path).getroot().iter(tag)}


def test_a_door_run_replays_its_ground_side_element_for_element(door_run, cli, tmp_path,
                                                                  xsd_errors):
    """The legs the run fed SUMO live are in door-legs.rou.xml, which the .sumocfg loads; the
    replay adds them again by the run's own calls at the run's steps, so SUMO's random draws
    follow the same order and every finished person and vehicle comes out identical."""
    legs = door_run / "door-legs.rou.xml"
    assert xsd_errors(legs, "routes_file.xsd") == []
    persons = ET.parse(legs).getroot().findall("person")
    run_persons = personinfos(door_run / "ground-tripinfo.xml")
    assert {p.get("id") for p in persons} == {k for k in run_persons
                                              if k.endswith((".access", ".egress"))}
    cfg = (door_run / "nyc.sumocfg").read_text()
    assert "door-legs.rou.xml" in cfg
    summary = json.loads((door_run / "summary.json").read_text())
    assert f'<end value="{float(summary["sim_time_s"])!r}"/>' in cfg  # no placeholder end

    end = 4000  # a prefix of the run is enough to compare, and a third of the time
    done = cli("replay", door_run, "--headless", "--end", end, "--output-dir", tmp_path)
    assert done.returncode == 0, done.stderr
    fed = [p for p in persons if float(p.get("depart")) < end]
    assert f"{len(fed)} door-to-door legs fed" in done.stdout
    replayed = tmp_path / "replay-ground-tripinfo.xml"
    for tag in ("personinfo", "tripinfo"):
        theirs, ours = _elements(replayed, tag), _elements(door_run / "ground-tripinfo.xml", tag)
        finished = [k for k, e in theirs.items() if b'arrival="-1' not in e
                    and b'duration="-1' not in e]
        assert len(finished) >= 10, tag
        assert {k: theirs[k] for k in finished} == {k: ours[k] for k in finished}, tag
    assert not (door_run / "replay-ground-tripinfo.xml").exists()


@pytest.mark.slow
def test_plain_sumo_on_a_door_runs_sumocfg_plays_every_leg(door_run, tmp_path):
    """Without the replay command, SUMO loads door-legs.rou.xml itself: every access and
    egress person is there, by the same vehicles (its random draws then follow the loading
    order, so the times differ by seconds: docs/outputs.md)."""
    import subprocess

    from atnp_sumo.sumo.binaries import binary, tool_environment

    copy = tmp_path / "run"
    shutil.copytree(door_run, copy)
    done = subprocess.run([str(binary("sumo")), "-c", str(copy / "nyc.sumocfg"),
                           "--no-step-log"], capture_output=True, text=True,
                          env=tool_environment(), timeout=600)
    assert done.returncode == 0, done.stderr
    ours = personinfos(copy / "ground-tripinfo.xml")
    theirs = personinfos(copy / "replay-ground-tripinfo.xml")
    legs = [k for k in ours if k.endswith((".access", ".egress"))]
    assert legs and all(k in theirs for k in legs)
    assert all(theirs[k][0].get("vehicle") == ours[k][0].get("vehicle") for k in legs
               if ours[k][0].tag == "ride")


@pytest.mark.slow
@pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (Debian: apt-get install "
                                         "xvfb; .ci/run installs it)")
def test_sumo_gui_replays_the_door_legs_through_traci(door_run, tmp_path):
    """sumo-gui is driven through TraCI, not libsumo: the same legs, the same persons."""
    import os
    import subprocess
    import sys

    done = subprocess.run([*xvfb_prefix(), sys.executable, "-m", "atnp_sumo.replay",
                           str(door_run), "--end", "1500", "--output-dir", str(tmp_path)],
                          capture_output=True, text=True, timeout=600, cwd=PROJECT,
                          env={**os.environ, "PYTHONPATH": str(PROJECT)})
    assert done.returncode == 0, done.stderr[-2000:]
    assert "door-to-door legs fed" in done.stdout
    theirs = _elements(tmp_path / "replay-ground-tripinfo.xml", "personinfo")
    ours = _elements(door_run / "ground-tripinfo.xml", "personinfo")
    finished = [k for k, e in theirs.items() if b'duration="-1' not in e]
    assert any(k.endswith(".access") for k in finished)
    assert {k: theirs[k] for k in finished} == {k: ours[k] for k in finished}


# libsumo holds one simulation per process: the legs are added in a child process.
REFUSED_LEGS = """
import json, sys
import libsumo
from atnp_sumo.sumo.binaries import binary
from atnp_sumo.sumo.doorside import add_leg
libsumo.start([str(binary("sumo")), "-n", sys.argv[1], "--no-step-log", "true"])
found = {}
def known(domain, name):
    try:
        domain.getTypeID(name)
        return True
    except libsumo.TraCIException:
        return False
# the car is added, then SUMO refuses its driver (a start beyond the edge's end)
lines, reason = add_leg(libsumo, "p0.access", "e0_0-1_0", 5000.0, "e1_0-2_0", 10.0, "car", 0.0)
found["car"] = [lines, reason, known(libsumo.vehicle, "car.p0.access"),
                known(libsumo.person, "p0.access")]
lines, reason = add_leg(libsumo, "p1.access", "e0_0-1_0", 10.0, "nosuch", 10.0, "taxi", 0.0)
found["taxi"] = [lines, reason, known(libsumo.person, "p1.access")]
lines, reason = add_leg(libsumo, "p2.access", "e0_0-1_0", 10.0, "e1_0-2_0", 10.0, "car", 0.0)
found["good"] = [len(lines), reason, known(libsumo.vehicle, "car.p2.access")]
libsumo.close()
print(json.dumps(found))
"""


def test_a_leg_sumo_refuses_leaves_nothing_of_itself_in_sumo(lattice, tmp_path):
    """A refused leg is a reason, like a missing route, and takes back what it had added: a
    car whose driver SUMO refused would otherwise stand in SUMO waiting for him for good."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", REFUSED_LEGS, lattice.net_path],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(PROJECT)})
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout.strip().splitlines()[-1])
    assert found["car"] == [[], "refused by SUMO: Invalid departure position.", False, False]
    assert found["taxi"][0] == [] and found["taxi"][2] is False
    assert found["taxi"][1].startswith("refused by SUMO: Invalid edge 'nosuch'")
    assert found["good"] == [2, None, True]  # the car and its driver
