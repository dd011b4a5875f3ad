"""Ground taxis (SUMO's taxi device) serving the air run's passengers in the same SUMO run."""

from __future__ import annotations

import csv
import json
import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from sumo_release import AGGREGATED_WARNINGS, TELEPORT_WARNING

from atnp_sumo.output.tripmetrics import tripinfo_metrics

SMALL = ("--agents", 4, "--vertiports", 4, "--passengers", 12, "--quiet", "--seed", 3)


@pytest.fixture(scope="module")
def both_run(tmp_path_factory, cli):
    out = tmp_path_factory.mktemp("both")
    done = cli("run", "scenarios/nyc", "--output-dir", out, "--mode", "both", *SMALL,
               "--set", "output.ground_fcd=true")
    assert done.returncode == 0, done.stderr
    return out


def test_ground_fcd_is_sumos_own_every_air_step(both_run, xsd_errors):
    path = both_run / "ground-fcd.xml"
    assert xsd_errors(path, "fcd_file.xsd") == []
    root = ET.parse(path).getroot()
    times = [float(t.get("time")) for t in root.findall("timestep")]
    assert times[:3] == [0.0, 10.0, 20.0]
    ids = {v.get("id") for t in root.findall("timestep") for v in t.findall("vehicle")}
    assert {f"gtaxi{i}" for i in range(4)} <= ids
    persons = both_run / "ground-persons-fcd.xml"
    assert xsd_errors(persons, "fcd_file.xsd") == []
    seen = {p.get("id") for t in ET.parse(persons).getroot().findall("timestep")
            for p in t.findall("person")}
    assert seen and seen <= {f"p{i}" for i in range(12)}


def test_same_passengers_on_both_sides(both_run):
    with (both_run / "passengers.csv").open() as f:
        passengers = {r["id"]: r for r in csv.DictReader(f)}
    with (both_run / "vertiports.csv").open() as f:
        vertiports = {r["id"]: r for r in csv.DictReader(f)}
    routes = ET.parse(both_run / "ground.rou.xml").getroot()
    persons = routes.findall("person")
    summary = json.loads((both_run / "summary.json").read_text())
    unroutable = summary["ground"]["unroutable_passengers"]
    assert len(persons) + unroutable == len(passengers) == 12
    assert len({p.get("id") for p in persons}) == len(persons)
    for p in persons:
        src = passengers[p.get("id")]
        assert float(p.get("depart")) == pytest.approx(float(src["arrival_s"]), abs=0.01)
        ride = p.find("ride")
        assert ride.get("lines") == "taxi"
        assert ride.get("from") == vertiports[src["origin"]]["road_edge"]
        assert ride.get("to") == vertiports[src["destination"]]["road_edge"]
    taxis = routes.findall("vehicle")
    assert len(taxis) == 4 and {t.get("type") for t in taxis} == {"groundtaxi"}


def test_air_personinfo_means_what_sumos_own_personinfo_means(both_run):
    """The same person ride written by SUMO (ground) and by us (air): every personinfo
    attribute stands in the same relation to its ride, attribute by attribute."""

    def relations(path):
        out = []
        for p in ET.parse(path).getroot().findall("personinfo"):
            ride = p.find("ride")
            if float(ride.get("arrival")) < 0:
                continue
            depart, arrival = float(p.get("depart")), float(ride.get("arrival"))
            out.append({
                "duration is arrival - depart": float(p.get("duration")) - (arrival - depart),
                "waitingTime is the ride's": float(p.get("waitingTime"))
                - float(ride.get("waitingTime")),
                "traveltime is duration - waitingTime": float(p.get("traveltime"))
                - (float(p.get("duration")) - float(p.get("waitingTime"))),
                "ride duration is arrival - boarding": float(ride.get("duration"))
                - (arrival - float(ride.get("depart"))),
                "timeLoss is the ride's": float(p.get("timeLoss")) - float(ride.get("timeLoss")),
            })
        return out

    sumo, ours = relations(both_run / "ground-tripinfo.xml"), relations(
        both_run / "air-tripinfo.xml")
    assert sumo and ours
    for name in sumo[0]:
        assert max(abs(r[name]) for r in sumo) < 0.011, f"SUMO itself: {name}"
        assert max(abs(r[name]) for r in ours) < 0.011, name


@pytest.fixture(scope="module")
def capped_run(tmp_path_factory, cli):
    """A run cut by its time cap with passengers delivered, on board and never picked up, by
    air and on the ground (checked by the test)."""
    out = tmp_path_factory.mktemp("capped")
    # seed 3: an air taxi is carrying a passenger at the cap (with 2026-12-24's grouped
    # candidates seed 2's were all on the ground then; seeds 3 to 6 have every kind)
    done = cli("run", "scenarios/nyc", "--output-dir", out, "--mode", "both", "--agents", 4,
               "--vertiports", 4, "--passengers", 40, "--seed", 3, "--quiet",
               "--set", "demand.time_cap_s=2400", "--set", "demand.arrival_rate_scale=2")
    assert done.returncode == 0, done.stderr
    return out


def _ride_kind(person) -> str:
    ride = person.find("ride")
    if float(ride.get("arrival")) >= 0:
        return "delivered"
    return "never picked up" if ride.get("depart") == "-1" else "on board at the end"


def _shape(element) -> list[tuple[str, str]]:
    """The attributes in order, each as SUMO's "did not happen" (-1), empty, or a value."""
    return [(k, "-1" if v in ("-1", "-1.00") else "" if v == "" else "value")
            for k, v in element.attrib.items()]


def test_air_tripinfo_has_sumos_attributes_and_unknowns_for_every_kind_of_trip(capped_run):
    """Against SUMO's own file of the same run, kind by kind (a delivered ride, one on board
    when the run ended, one never picked up, a taxi): the same attributes in the same order,
    -1 and "" in the same places, and the unfinished times by SUMO's rules."""
    kinds = {}
    for side in ("ground", "air"):
        root = ET.parse(capped_run / f"{side}-tripinfo.xml").getroot()
        taxis = root.findall("tripinfo")
        seen = {"taxi": (_shape(taxis[0]), _shape(taxis[0].find("taxi")))}
        for person in root.findall("personinfo"):
            seen.setdefault(_ride_kind(person), (_shape(person), _shape(person.find("ride"))))
            ride = person.find("ride")
            if _ride_kind(person) == "on board at the end":  # the time since boarding
                end = float(taxis[0].get("duration"))  # every taxi is in service from 0
                assert float(ride.get("duration")) == pytest.approx(
                    end - float(ride.get("depart")), abs=0.011), (side, person.get("id"))
            if _ride_kind(person) == "never picked up":
                assert ride.get("vehicle") == "NULL", side
        assert {t.get("vaporized") for t in taxis} == {"end"}, side  # taxis never arrive
        kinds[side] = seen
    assert set(kinds["ground"]) == set(kinds["air"]) == {
        "taxi", "delivered", "on board at the end", "never picked up"}
    for kind, shape in kinds["ground"].items():
        assert kinds["air"][kind] == shape, kind


def test_air_taxis_stop_and_wait_time_is_their_time_on_the_ground(capped_run):
    """stopTime + waitingTime of each air taxi is the air steps it spent on the ground from
    start to end, counted again from air-states.csv (the state after every step)."""
    dt = 10.0
    changes = {}
    with (capped_run / "air-states.csv").open() as f:
        for row in csv.DictReader(f):
            changes.setdefault(row["agent"], []).append((float(row["time_s"]), row["state"]))
    root = ET.parse(capped_run / "air-tripinfo.xml").getroot()
    for taxi in root.findall("tripinfo"):
        timeline = changes[taxi.get("id")]
        steps = round(float(taxi.get("duration")) / dt)

        def state(t, timeline=timeline):
            return [s for time, s in timeline if time <= t + 1e-6][-1]

        on_ground = sum(1 for k in range(steps)
                        if {state(k * dt), state((k + 1) * dt)} <= {"grounded", "held"})
        assert float(taxi.get("stopTime")) >= 0
        assert float(taxi.get("stopTime")) + float(taxi.get("waitingTime")) == pytest.approx(
            on_ground * dt), taxi.get("id")


def test_ground_outputs_come_from_sumo_and_agree_with_the_summary(both_run, xsd_errors):
    path = both_run / "ground-tripinfo.xml"
    assert xsd_errors(path, "tripinfo_file.xsd") == []
    assert "Eclipse SUMO" in path.read_text()[:300]
    summary = json.loads((both_run / "summary.json").read_text())
    ground, air = summary["ground"], summary["air"]
    root = ET.parse(path).getroot()
    arrived = [p for p in root.findall("personinfo")
               if float(p.find("ride").get("arrival")) >= 0]
    assert ground["passengers_delivered"] == len(arrived)
    assert ground["passengers_total"] == air["passengers_total"] == 12
    assert ground["taxis"] == 4 and ground["dispatch_algorithm"] == "greedy"
    for key in ("wait_mean_s", "wait_max_s", "door_to_door_mean_s", "trip_ratio_mean",
                "passengers_per_vehicle_hour", "occupied_distance_m", "mean_speed_m_s"):
        assert key in ground
    assert ground["trip_ratio_mean"] > 1.0  # roads are longer than straight lines


def test_the_one_metrics_function_reads_the_air_file_too(both_run):
    summary = json.loads((both_run / "summary.json").read_text())
    air = summary["air"]
    with (both_run / "passengers.csv").open() as f:
        passengers = list(csv.DictReader(f))
    with (both_run / "vertiports.csv").open() as f:
        xy = {r["id"]: (float(r["x"]), float(r["y"])) for r in csv.DictReader(f)}
    straight = {p["id"]: math.dist(xy[p["origin"]], xy[p["destination"]]) for p in passengers}
    m = tripinfo_metrics(both_run / "air-tripinfo.xml", sim_time_s=air["sim_time_s"],
                         od_distance_m=straight)
    # the same definition as the ground block's, computed from the file and by the air model
    assert m["trip_ratio_mean"] == pytest.approx(air["route_ratio_mean"], rel=1e-3)
    assert summary["ground"]["route_ratio_mean"] == summary["ground"]["trip_ratio_mean"]
    assert air["in_vehicle_mean_s"] == air["ride_mean_s"]
    assert m["passengers_delivered"] == air["passengers_delivered"] == 12
    assert m["wait_mean_s"] == pytest.approx(air["wait_mean_s"], abs=0.01)
    assert m["wait_max_s"] == pytest.approx(air["wait_max_s"], abs=0.01)
    assert m["in_vehicle_mean_s"] == pytest.approx(air["ride_mean_s"], abs=0.01)
    assert m["taxis"] == 4


def test_ground_only_mode_writes_no_air_files(tmp_path, cli):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path, "--mode", "ground", *SMALL)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "air" not in summary and summary["mode"] == "ground"
    assert summary["ground"]["passengers_total"] == 12
    assert not (tmp_path / "air-tripinfo.xml").exists()
    assert (tmp_path / "ground-tripinfo.xml").exists()


def test_unknown_dispatch_algorithm(tmp_path, cli):
    done = cli("run", "scenarios/nyc", "--output-dir", tmp_path / "o", "--mode", "both",
               "--dispatch", "telepathy")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: --dispatch = 'telepathy': must be one of greedy, greedyClosest, greedyShared, "
        "routeExtension"]


@pytest.mark.slow  # a full ground run with background cars (faults tests keep its errors)
def test_background_traffic_is_population_weighted_and_routed(tmp_path, cli):
    folder = tmp_path / "scen"
    folder.mkdir()
    project = Path(__file__).resolve().parents[2]
    (folder / "scenario.toml").write_text(
        f'region = "nyc"\nname = "nyc"\nnetworks_dir = "{project / "networks"}"\n'
        "[ground]\nbackground_vehicles_per_hour = 600.0\ndispatch = \"greedyClosest\"\n")
    out = tmp_path / "out"
    done = cli("run", folder, "--output-dir", out, "--mode", "both", *SMALL)
    assert done.returncode == 0, done.stderr
    routes = ET.parse(out / "background.rou.xml").getroot().findall("vehicle")
    cap = json.loads((out / "summary.json").read_text())["air"]["time_cap_s"]
    assert abs(len(routes) - 600.0 * cap / 3600.0) < 0.1 * 600.0 * cap / 3600.0 + 5
    assert all(v.find("route") is not None for v in routes)  # duarouter routed them
    summary = json.loads((out / "summary.json").read_text())
    assert summary["ground"]["dispatch_algorithm"] == "greedyClosest"
    # cars are no taxis: the taxi count stays the ground fleet's
    assert summary["ground"]["taxis"] == 4
    cfg = (out / "nyc.sumocfg").read_text()
    assert "ground.rou.xml,background.rou.xml" in cfg


@pytest.fixture(scope="module")
def islands(nyc, lattice_arrays, edge_types, tmp_path_factory):
    """Two islands of road, 14 km apart: vertiports 0 and 1 on the west one, 2 on the east."""
    import numpy as np

    from atnp_sumo.sumo.netbuild import build_network
    from atnp_sumo.sumo.roadgraph import RoadGraph

    west_nodes, west_edges = lattice_arrays(n=4, x0=2000.0, y0=2000.0)
    east_nodes, east_edges = lattice_arrays(n=4, x0=20000.0, y0=2000.0)
    east_nodes = {**east_nodes, "id": np.char.add("east_", east_nodes["id"].astype(str))}
    east_edges = {**east_edges, **{k: np.char.add("east_", east_edges[k].astype(str))
                                   for k in ("id", "from", "to")}}
    nodes = {k: np.concatenate([west_nodes[k], east_nodes[k]]) for k in west_nodes}
    edges = {k: np.concatenate([west_edges[k], east_edges[k]]) for k in west_edges}
    net = tmp_path_factory.mktemp("islands") / "islands.net.xml.gz"
    build_network(nyc, nodes, edges, net, edge_types=edge_types)
    graph = RoadGraph.from_net(net)
    west = [e for e in graph.edge_id.tolist() if not e.startswith("east_")][:2]
    east = [e for e in graph.edge_id.tolist() if e.startswith("east_")][:1]
    return net, graph, west + east


def test_a_disconnected_network_makes_passengers_unroutable(tmp_path, islands):
    """Trips across are found unreachable up front, left out, counted."""
    import numpy as np

    from atnp_sumo.sumo.ground import write_ground_routes

    _, graph, road_edge = islands
    reach = graph.edge_reachability(road_edge)
    assert reach[0, 1] and reach[1, 0] and not reach[0, 2] and not reach[2, 1]
    counts = write_ground_routes(
        tmp_path / "g.rou.xml", road_edge=road_edge, road_pos=np.array([5.0, 5.0, 5.0]),
        taxi_vertiports=np.array([0]), passenger_ids=["p0", "p1", "p2"],
        time_s=np.array([1.0, 2.0, 3.0]), origin=np.array([0, 0, 2]),
        destination=np.array([1, 2, 0]), reachable=reach)
    assert counts["unroutable"] == ["p1", "p2"] and counts["persons"] == 1
    persons = ET.parse(tmp_path / "g.rou.xml").getroot().findall("person")
    assert [p.get("id") for p in persons] == ["p0"]


# libsumo holds one simulation per process: the SUMO side runs in a child process.
STRANDED_RUN = """
import json, sys
import libsumo
from pathlib import Path
from atnp_sumo.sumo.binaries import binary
from atnp_sumo.sumo.ground import GroundWatch, ground_sumo_options
net, folder = Path(sys.argv[1]), Path(sys.argv[2])
options = ground_sumo_options(tripinfo=folder / "tripinfo.xml", dispatch="greedy", seed=1,
                              message_log=folder / "sumo-messages.log")
command = [str(binary("sumo")), "-n", str(net), "-r", "g.rou.xml", "--no-step-log", "true"]
for key, value in options.items():
    command += ["--" + key, value]
libsumo.start(command)
watch = GroundWatch(json.loads(sys.argv[3]))
while not watch(libsumo) and libsumo.simulation.getTime() < 50000:
    libsumo.simulationStep(libsumo.simulation.getTime() + 10)
end = libsumo.simulation.getTime()
libsumo.close()
print(json.dumps({"end": end, "stranded": sorted(watch.stranded),
                  "delivered": watch.delivered}))
"""


def test_passengers_sumo_cannot_deliver_are_counted_and_the_warnings_aggregated(tmp_path,
                                                                                islands):
    """Without the up-front check, SUMO itself finds the trips across the water impossible: it
    aborts those reservations with a warning each (a flood, aggregated), the watch counts the
    stranded persons and the ground side ends long before SUMO's end of time."""
    import subprocess
    import sys

    import numpy as np

    from atnp_sumo.sumo.ground import AGGREGATE_WARNINGS, count_warnings, write_ground_routes

    net, _, road_edge = islands
    n = 60  # every second one crosses to the east island
    counts = write_ground_routes(
        tmp_path / "g.rou.xml", road_edge=road_edge, road_pos=np.full(3, 5.0),
        taxi_vertiports=np.array([0, 1]), passenger_ids=[f"p{i}" for i in range(n)],
        time_s=np.arange(n) * 5.0, origin=np.zeros(n, dtype=int),
        destination=np.tile([1, 2], n // 2), reachable=None)
    project = Path(__file__).resolve().parents[2]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [str(project), os.environ.get("PYTHONPATH")]))}
    departs = json.dumps(counts["depart_s"])
    done = subprocess.run([sys.executable, "-c", STRANDED_RUN, net, tmp_path, departs],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    crossing = sorted(f"p{i}" for i in range(1, n, 2))
    assert result["stranded"] == crossing
    assert result["delivered"] == n // 2  # the watch's running count, for the progress line
    # SUMO aborts after device.taxi.dispatch-keep-unreachable (3600 s); the watch needs two
    # checks 300 s apart to call a person stranded (SUMO alone would run to 50,000 s)
    assert result["end"] <= 5.0 * n + 3600 + 4 * 300
    log = tmp_path / "sumo-messages.log"
    assert count_warnings(log) >= n // 2
    printed = [line for line in log.read_text().splitlines() if line.startswith("Warning:")]
    assert len(printed) <= AGGREGATE_WARNINGS + 3  # the flood is cut short
    assert done.stderr.count("Warning:") <= AGGREGATE_WARNINGS + 3
    m = tripinfo_metrics(tmp_path / "tripinfo.xml", sim_time_s=result["end"])
    assert m["passengers_total"] == n and m["passengers_delivered"] == n // 2


def test_pick_up_and_drop_off_durations_are_the_scenarios(tmp_path, cli):
    """SUMO's drop-off stop ends the ride: 60 s of it make the same first ride 60 s longer."""
    project = Path(__file__).resolve().parents[2]
    durations = {}
    for dropoff in (0.0, 60.0):
        folder = tmp_path / f"scen{dropoff:g}"
        folder.mkdir()
        (folder / "scenario.toml").write_text(
            f'region = "nyc"\nname = "nyc"\nnetworks_dir = "{project / "networks"}"\n'
            f"[ground]\ndropoff_duration_s = {dropoff}\n")
        out = tmp_path / f"out{dropoff:g}"
        done = cli("run", folder, "--output-dir", out, "--mode", "ground", *SMALL)
        assert done.returncode == 0, done.stderr
        vtype = ET.parse(out / "ground.rou.xml").getroot().find("vType")
        params = {p.get("key"): p.get("value") for p in vtype.findall("param")}
        assert float(params["device.taxi.dropOffDuration"]) == dropoff
        assert float(params["device.taxi.pickUpDuration"]) == 0.0
        first = next(p for p in ET.parse(out / "ground-tripinfo.xml").getroot()
                     .findall("personinfo") if p.get("id") == "p0").find("ride")
        durations[dropoff] = float(first.get("duration"))
    assert durations[60.0] - durations[0.0] == pytest.approx(60.0, abs=1.0)


def test_sumo_warnings_are_counted(tmp_path):
    from atnp_sumo.sumo.ground import count_warnings

    log = tmp_path / "sumo-messages.log"
    log.write_text("Loading net-file ... done.\nWarning: a\nWarning: b\nError: c\n")
    assert count_warnings(log) == 2
    assert count_warnings(tmp_path / "missing.log") == 0
    # past --aggregate-warnings, SUMO prints one total line for the rest of a kind
    log.write_text(TELEPORT_WARNING.format(vehicle="a", lane="x", time=3) + "\n"
                   + TELEPORT_WARNING.format(vehicle="b", lane="y", time=9) + "\n"
                   "Warning: Another kind.\n" + AGGREGATED_WARNINGS.format(count=7) + "\n")
    assert count_warnings(log) == 7 + 1


class _FakePersons:
    def __init__(self, frames):
        self.frames, self.k = frames, 0

    def getIDList(self):  # noqa: N802 (SUMO's names)
        return self.frames[self.k]

    def getIDCount(self):  # noqa: N802 (SUMO's names)
        return len(self.frames[self.k])

    def getTaxiReservations(self, flag):  # noqa: N802 (SUMO's names)
        return []

    def getVehicle(self, person):  # noqa: N802 (SUMO's names)
        return "taxi0"


class _FakeConn:
    def __init__(self, frames):
        self.person = _FakePersons(frames)
        self.simulation = self

    def getTime(self):  # noqa: N802 (SUMO's names)
        return 10.0 * self.person.k


def test_the_ground_count_only_rises_whatever_sumo_loads_early_or_late():
    """What the progress line shows: persons SUMO held and no longer holds. Persons loaded
    before their scheduled departure, and one inserted late, never make the count fall."""
    from atnp_sumo.sumo.ground import GroundWatch

    frames = [["p0", "p1", "p2"],  # loaded ahead of their departures (SUMO's route loading)
              ["p1", "p2"], ["p1", "p2", "p3"],  # p3 inserted after its scheduled time
              ["p2", "p3"], ["p3"], []]
    conn = _FakeConn(frames)
    watch = GroundWatch([0.0, 10.0, 20.0, 30.0], ours=None)
    seen = []
    for k in range(len(frames)):
        conn.person.k = k
        watch(conn)
        seen.append(watch.delivered)
    assert seen == [0, 1, 1, 2, 3, 4]
    # with a user's own persons in SUMO, only ours count
    conn = _FakeConn([["u0", "p0"], ["u0"], []])
    watch = GroundWatch([0.0], ours=frozenset({"p0"}))
    counts = []
    for k in range(3):
        conn.person.k = k
        watch(conn)
        counts.append(watch.delivered)
    assert counts == [0, 1, 1]
