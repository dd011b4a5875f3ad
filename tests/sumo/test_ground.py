"""Ground taxis (SUMO's taxi device) serving the air run's passengers in the same SUMO run."""

from __future__ import annotations

import csv
import json
import xml.etree.ElementTree as ET

import pytest

from atnp_sumo.tripmetrics import tripinfo_metrics

SMALL = ("--agents", 4, "--vertiports", 4, "--passengers", 12, "--quiet", "--seed", 3)


@pytest.fixture(scope="module")
def both_run(tmp_path_factory, cli):
    out = tmp_path_factory.mktemp("both")
    done = cli("run", "scenarios/nyc", "--output-dir", out, "--mode", "both", *SMALL)
    assert done.returncode == 0, done.stderr
    return out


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
    m = tripinfo_metrics(both_run / "air-tripinfo.xml", sim_time_s=air["sim_time_s"])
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


def test_background_traffic_is_population_weighted_and_routed(tmp_path, cli):
    folder = tmp_path / "scen"
    folder.mkdir()
    from pathlib import Path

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


def test_a_disconnected_network_makes_passengers_unroutable(tmp_path, nyc, lattice_arrays,
                                                            edge_types):
    """Two islands of road: trips across are found unreachable up front, left out, counted."""
    import numpy as np

    from atnp_sumo.sumo.ground import write_ground_routes
    from atnp_sumo.sumo.netbuild import build_network
    from atnp_sumo.sumo.roadgraph import RoadGraph

    west_nodes, west_edges = lattice_arrays(n=4, x0=2000.0, y0=2000.0)
    east_nodes, east_edges = lattice_arrays(n=4, x0=20000.0, y0=2000.0)
    east_nodes = {**east_nodes, "id": np.char.add("east_", east_nodes["id"].astype(str))}
    east_edges = {**east_edges, **{k: np.char.add("east_", east_edges[k].astype(str))
                                   for k in ("id", "from", "to")}}
    nodes = {k: np.concatenate([west_nodes[k], east_nodes[k]]) for k in west_nodes}
    edges = {k: np.concatenate([west_edges[k], east_edges[k]]) for k in west_edges}
    net = tmp_path / "islands.net.xml.gz"
    build_network(nyc, nodes, edges, net, edge_types=edge_types)
    graph = RoadGraph.from_net(net)
    west = [e for e in graph.edge_id.tolist() if not e.startswith("east_")][:2]
    east = [e for e in graph.edge_id.tolist() if e.startswith("east_")][:1]
    road_edge = west + east  # vertiports 0 and 1 on the west island, 2 on the east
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


def test_sumo_warnings_are_counted(tmp_path):
    from atnp_sumo.sumo.ground import count_warnings

    log = tmp_path / "sumo-messages.log"
    log.write_text("Loading net-file ... done.\nWarning: a\nWarning: b\nError: c\n")
    assert count_warnings(log) == 2
    assert count_warnings(tmp_path / "missing.log") == 0
