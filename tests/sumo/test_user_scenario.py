"""``python -m atnp_sumo.scenario new``: a user's own SUMO scenario becomes an air-taxi study.

The user's cities are real: geo-referenced netgenerate grids of 10 km and more in real UTM zones
(Munich, UTM 32N, a 12 x 8 km rectangle with randomTrips traffic and a .sumocfg; Sao Paulo, UTM
23S), and the OpenStreetMap extracts of ../shared/data (West Oakland, bzip2 XML; southern Finland,
PBF), skipped when ../shared is absent.
"""

from __future__ import annotations

import gzip
import hashlib
import os
import shutil
import stat
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from atnp_sumo.errors import read_toml

PROJECT = Path(__file__).resolve().parents[2]

MUNICH_UTM = "+proj=utm +zone=32 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
SAO_PAULO_UTM = "+proj=utm +zone=23 +south +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
FINLAND_PBF = Path(__file__).resolve().parents[3] / "shared" / "data" / "osm" / \
    "south-finland-sample.osm.pbf"


def run_cli(module: str, *args, timeout: float = 600.0):
    """``python -m atnp_sumo.<module> args...`` as a user runs it."""
    import subprocess

    return subprocess.run([sys.executable, "-m", f"atnp_sumo.{module}", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=PROJECT)


def checksums(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` (names and SHA-256): what a user's folder holds."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def random_traffic(net: Path, routes: Path, *, end_s: float, period_s: float, seed: int,
                   extra: tuple[str, ...] = ()) -> None:
    from atnp_sumo.sumo.binaries import run_tool

    run_tool(["randomTrips.py", "-n", net, "-r", routes, "-o", routes.with_suffix(".trips.xml"),
              "-e", repr(end_s), "-p", repr(period_s), "--seed", str(seed), *extra],
             what="random traffic")
    routes.with_suffix(".trips.xml").unlink()
    for extra in routes.parent.glob(routes.name.replace(".rou.xml", ".rou.alt.xml")):
        extra.unlink()


@pytest.fixture(scope="module")
def munich(tmp_path_factory) -> Path:
    """A user's folder: a 12 x 8 km grid of Munich (UTM 32N), 300 random cars and 45 walkers
    over 15 min, and the .sumocfg that plays them (with their own tripinfo output)."""
    from atnp_sumo.sumo.usernet import write_georeferenced_grid

    folder = tmp_path_factory.mktemp("user") / "munich"
    folder.mkdir()
    net = folder / "munich.net.xml"
    write_georeferenced_grid(net, proj=MUNICH_UTM, origin=(686000.0, 5328000.0),
                             size_m=(12000.0, 8000.0), spacing_m=500.0)
    random_traffic(net, folder / "munich.rou.xml", end_s=900.0, period_s=3.0, seed=7)
    (folder / "landmarks.add.xml").write_text(
        "<additional>\n    <poi id=\"frauenkirche\" type=\"landmark\" x=\"5200\" y=\"4700\"/>\n"
        "</additional>\n", encoding="utf-8")
    random_traffic(net, folder / "walkers.rou.xml", end_s=900.0, period_s=20.0, seed=8,
                   extra=("--pedestrians", "--prefix", "walker", "--max-distance", "1500"))
    (folder / "munich.sumocfg").write_text(
        "<configuration>\n  <input>\n    <net-file value=\"munich.net.xml\"/>\n"
        "    <route-files value=\"munich.rou.xml,walkers.rou.xml\"/>\n"
        "    <additional-files value=\"landmarks.add.xml\"/>\n  </input>\n"
        "  <time><begin value=\"0\"/><end value=\"3600\"/></time>\n"
        "  <output><tripinfo-output value=\"tripinfo.xml\"/></output>\n</configuration>\n",
        encoding="utf-8")
    return folder


@pytest.fixture(scope="module")
def munich_scenario(munich, tmp_path_factory) -> Path:
    """``scenario new`` on the Munich configuration, from a read-only user folder."""
    before = checksums(munich)
    target = tmp_path_factory.mktemp("scenarios") / "munich-air"
    mode = munich.stat().st_mode
    munich.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        done = run_cli("scenario", "new", target, "--sumocfg", munich / "munich.sumocfg",
                       "--vertiports", 5, "--agents", 4, "--seed", 3)
    finally:
        munich.chmod(mode)
    assert done.returncode == 0, done.stderr
    assert checksums(munich) == before  # nothing changed, nothing added
    return target


def test_new_derives_the_region_from_the_network_location(munich, munich_scenario):
    import sumolib

    from atnp_sumo.config import load_scenario
    from atnp_sumo.maps.regions import load_region

    scenario = load_scenario(munich_scenario)
    assert (munich_scenario / scenario["sumo.sumocfg"]).resolve() == munich / "munich.sumocfg"
    assert not Path(scenario["sumo.sumocfg"]).is_absolute()
    assert (scenario["map.vertiports"], scenario["air.agents"], scenario["seed"]) == (5, 4, 3)
    region = load_region(scenario.region, scenario.networks_dir)
    # a rectangle, 12 x 8 km: the network's boundary in whole 500 m cells
    assert (region.width_m, region.height_m, region.cell_m) == (12000.0, 8000.0, 500.0)
    assert region.grid_shape == (16, 24)
    assert region.origin == (686000.0, 5328000.0)
    assert region.net_file == munich / "munich.net.xml"
    # the region frame is SUMO's network frame: sumolib's lon/lat of network points agree
    net = sumolib.net.readNet(str(munich / "munich.net.xml"))
    x = np.array([0.0, 12000.0, 3500.0, 11000.0])
    y = np.array([0.0, 8000.0, 6200.0, 1500.0])
    lon, lat = region.to_lonlat(x, y)
    for k in range(len(x)):
        want = net.convertXY2LonLat(x[k], y[k])
        assert abs(lon[k] - want[0]) < 1e-7 and abs(lat[k] - want[1]) < 1e-7
    # GeoNames people of Munich, in the rectangle's grid, none on water cells
    people = np.load(munich_scenario / "networks" / "munich" / "population.npz")["people"]
    assert people.shape == (16, 24)
    assert 3e5 < people.sum() < 3e6  # Munich proper holds 1.5 M, the grid covers part of it
    text = (munich_scenario / "networks" / "munich" / "region.toml").read_text()
    assert read_toml(munich_scenario / "networks" / "munich" / "region.toml")[
        "net_file"] == os.path.relpath(munich / "munich.net.xml",
                                       munich_scenario / "networks" / "munich")
    assert "width_km = 12.0" in text and "height_km = 8.0" in text


def test_the_user_files_are_referenced_by_relative_paths_so_the_layout_moves(
        munich, munich_scenario, tmp_path):
    moved = tmp_path / "moved"
    shutil.copytree(munich.parent, moved / munich.parent.name)
    shutil.copytree(munich_scenario.parent, moved / munich_scenario.parent.name)
    from atnp_sumo.config import load_scenario
    from atnp_sumo.maps.regions import load_region

    scenario = load_scenario(moved / munich_scenario.parent.name / munich_scenario.name)
    region = load_region(scenario.region, scenario.networks_dir)
    assert region.net_file == (moved / munich.parent.name / "munich" / "munich.net.xml")
    cfg = ET.parse(moved / munich_scenario.parent.name / munich_scenario.name
                   / "munich.sumocfg").getroot()
    net = cfg.find("input/net-file").get("value")
    assert not Path(net).is_absolute()


def _tripinfos(path: Path) -> dict[str, dict]:
    return {e.get("id"): dict(e.attrib) for e in ET.parse(path).getroot().iter("tripinfo")}


def _personinfos(path: Path) -> dict[str, list]:
    """Each person's attributes and those of its stages, in order."""
    return {e.get("id"): [dict(e.attrib), *(dict(s.attrib) for s in e)]
            for e in ET.parse(path).getroot().iter("personinfo")}


@pytest.fixture(scope="module")
def plain_output(munich, tmp_path_factory) -> Path:
    """The user's own run: ``sumo -c munich.sumocfg`` (its tripinfo sent elsewhere)."""
    from atnp_sumo.sumo.binaries import binary

    out = tmp_path_factory.mktemp("plain") / "tripinfo.xml"
    import subprocess

    subprocess.run([str(binary("sumo")), "-c", str(munich / "munich.sumocfg"),
                    "--tripinfo-output", str(out), "--no-step-log"], check=True,
                   capture_output=True)
    return out


@pytest.fixture(scope="module")
def plain_sumo(plain_output) -> dict[str, dict]:
    return _tripinfos(plain_output)


def test_air_mode_runs_the_user_traffic_exactly_as_plain_sumo(munich, munich_scenario,
                                                              plain_sumo, plain_output,
                                                              tmp_path):
    before = checksums(munich)
    out = tmp_path / "run"
    done = run_cli("run", munich_scenario, "--mode", "air", "--output-dir", out, "--quiet")
    assert done.returncode == 0, done.stderr
    assert checksums(munich) == before
    # the user's tripinfo output, moved into the run folder; their folder got nothing
    ours = _tripinfos(out / "user-tripinfo.xml")
    assert len(ours) >= 50  # the vehicles that arrived before the air fleet was done
    assert set(ours) <= set(plain_sumo)
    assert all(ours[v] == plain_sumo[v] for v in ours)  # every attribute, to the byte
    walkers, theirs = _personinfos(out / "user-tripinfo.xml"), _personinfos(plain_output)
    assert len(walkers) >= 10 and all(walkers[p] == theirs[p] for p in walkers)


def test_both_modes_add_taxis_and_persons_on_top_of_the_user_traffic(
        munich, munich_scenario, plain_sumo, tmp_path):
    out = tmp_path / "run"
    done = run_cli("run", munich_scenario, "--mode", "both", "--output-dir", out, "--quiet",
                   "--passengers", 8)
    assert done.returncode == 0, done.stderr
    cfg = ET.parse(out / "munich-air.sumocfg").getroot() if (
        out / "munich-air.sumocfg").is_file() else ET.parse(out / "munich.sumocfg").getroot()
    routes = cfg.find("input/route-files").get("value").split(",")
    assert routes == [str(munich / "munich.rou.xml"), str(munich / "walkers.rou.xml"),
                      "ground.rou.xml"]
    additional = cfg.find("input/additional-files").get("value").split(",")
    assert additional == [str(munich / "landmarks.add.xml"), "vertiports.add.xml"]
    infos = _tripinfos(out / "ground-tripinfo.xml")
    taxis = {v for v in infos if v.startswith("gtaxi")}
    assert len(taxis) == 4
    users = {v: infos[v] for v in infos if v not in taxis}
    assert set(users) == set(plain_sumo)  # every car of the user's, finished or not
    finished = [v for v in users if float(users[v]["arrival"]) >= 0]
    assert len(finished) >= 150
    # close as a whole, not car by car: the taxis share the roads, and SUMO draws speed
    # factors and dawdling from random number streams the taxis and passengers draw from too
    durations = np.array([float(plain_sumo[v]["duration"]) for v in finished])
    diff = np.array([float(users[v]["duration"]) for v in finished]) - durations
    assert abs(diff.mean()) < 0.05 * durations.mean()
    assert np.all([users[v]["routeLength"] != "" for v in finished])
    # each car asks to leave when it asks in plain SUMO (what it waits to enter the road may differ)
    def wanted(info: dict) -> float:
        return round(float(info["depart"]) - float(info["departDelay"]), 2)

    assert all(wanted(users[v]) == wanted(plain_sumo[v]) for v in finished)
    summary = read_json(out / "summary.json")
    assert summary["status"] == "complete"
    # the user's cars and walkers are simulated, but they are not the ground taxis' passengers
    walkers = [e for e in ET.parse(out / "ground-tripinfo.xml").getroot().iter("personinfo")
               if e.get("id").startswith("walker")]
    assert len(walkers) > 10
    assert summary["ground"]["passengers_total"] == 8
    assert summary["ground"]["taxis"] == 4
    # the run's taxis and riders are a taxi group of their own (a user's taxis never mix in)
    rides = {e.get("lines") for e in ET.parse(out / "ground.rou.xml").getroot().iter("ride")}
    fleet = {e.get("line") for e in ET.parse(out / "ground.rou.xml").getroot().iter("vehicle")}
    assert rides == fleet == {"taxi:airtaxi-study"}
    assert summary["ground"]["passengers_delivered"] > 0


def read_json(path: Path) -> dict:
    import json

    return json.loads(path.read_text(encoding="utf-8"))


def test_vertiport_roads_are_drivable_edges_of_the_user_network(munich_scenario, munich):
    import csv

    from atnp_sumo.config import load_scenario
    from atnp_sumo.maps.regions import load_region
    from atnp_sumo.sumo.usernet import keep_off_motorways

    before = checksums(munich)
    scenario = load_scenario(munich_scenario)
    load_region(scenario.region, scenario.networks_dir)  # its caches: in the region folder
    text = (munich_scenario / "vertiports.csv").read_text(encoding="utf-8")
    rows = list(csv.DictReader(text.splitlines()))
    assert len(rows) == 5
    keep = keep_off_motorways(munich / "munich.net.xml")
    edges = np.array([r["road_edge"] for r in rows])
    assert keep(edges).all() and not any(e.startswith(":") for e in edges)
    assert checksums(munich) == before


@pytest.mark.slow
def test_door_to_door_trips_on_the_user_network(munich_scenario, tmp_path):
    out = tmp_path / "door"
    done = run_cli("run", munich_scenario, "--trips", "door-to-door", "--output-dir", out,
                   "--quiet", "--passengers", 10)
    assert done.returncode == 0, done.stderr
    summary = read_json(out / "summary.json")
    assert summary["status"] == "complete"
    assert summary["door_to_door"]["passengers_total"] == 10
    assert len((out / "door-trips.csv").read_text().splitlines()) == 11


def test_a_network_in_the_southern_hemisphere_by_net_file(tmp_path):
    """Sao Paulo, UTM 23S: a 10 km square grid given as a network alone."""
    from atnp_sumo.sumo.usernet import write_georeferenced_grid

    user = tmp_path / "user"
    user.mkdir()
    net = user / "sp.net.xml.gz"
    raw = user / "sp.net.xml"
    write_georeferenced_grid(raw, proj=SAO_PAULO_UTM, origin=(328000.0, 7390000.0),
                             size_m=(10000.0, 10000.0), spacing_m=1000.0)
    net.write_bytes(gzip.compress(raw.read_bytes(), mtime=0))
    raw.unlink()
    before = checksums(user)
    done = run_cli("scenario", "new", tmp_path / "sp", "--net-file", net, "--vertiports", 4)
    assert done.returncode == 0, done.stderr
    assert checksums(user) == before
    region = read_toml(tmp_path / "sp" / "networks" / "sp" / "region.toml")
    assert (region["width_km"], region["height_km"]) == (10.0, 10.0)
    assert region["crs"] == SAO_PAULO_UTM
    scenario = read_toml(tmp_path / "sp" / "scenario.toml")
    assert "sumo" not in scenario  # a network alone: no user traffic
    people = np.load(tmp_path / "sp" / "networks" / "sp" / "population.npz")["people"]
    assert 3e5 < people.sum() < 1e7  # part of Sao Paulo's 12 M, spread over 25 km
    # the user rebuilds the network 2 km further east: a run refuses it, in one line
    write_georeferenced_grid(raw, proj=SAO_PAULO_UTM, origin=(330000.0, 7390000.0),
                             size_m=(10000.0, 10000.0), spacing_m=1000.0)
    net.write_bytes(gzip.compress(raw.read_bytes(), mtime=0))
    raw.unlink()
    moved = run_cli("run", tmp_path / "sp", "--mode", "air", "--output-dir", tmp_path / "out")
    assert moved.returncode == 2
    lines = moved.stderr.strip().splitlines()
    assert len(lines) == 1 and "the network changed" in lines[0] and "sp.net.xml.gz" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("case", ["not-xml", "no-georeference", "missing-route-file",
                                  "no-roads", "open-sea", "step-length", "our-ids"])
def test_bad_input_gets_one_line_exit_2_and_nothing_written(case, tmp_path, munich, capsys):
    from atnp_sumo import scenario as cli
    from atnp_sumo.sumo.binaries import run_tool
    from atnp_sumo.sumo.usernet import write_georeferenced_grid

    user = tmp_path / "user"
    user.mkdir()
    if case == "not-xml":
        (user / "city.net.xml").write_text("this is not XML\n")
        args, expect = ["--net-file", user / "city.net.xml"], "not a SUMO network"
    elif case == "no-georeference":
        run_tool(["netgenerate", "--grid", "--grid.number", "3", "-o", user / "city.net.xml"],
                 what="test")
        args, expect = ["--net-file", user / "city.net.xml"], "no geo-reference"
    elif case == "missing-route-file":
        (user / "city.sumocfg").write_text(
            f"<configuration><input><net-file value=\"{munich / 'munich.net.xml'}\"/>"
            "<route-files value=\"gone.rou.xml\"/></input></configuration>")
        args, expect = ["--sumocfg", user / "city.sumocfg"], "gone.rou.xml"
    elif case == "no-roads":
        (user / "paths.osm").write_text(
            "<osm version=\"0.6\"><node id=\"1\" lat=\"37.80\" lon=\"-122.30\"/>"
            "<node id=\"2\" lat=\"37.801\" lon=\"-122.30\"/><way id=\"3\"><nd ref=\"1\"/>"
            "<nd ref=\"2\"/><tag k=\"highway\" v=\"footway\"/></way></osm>\n")
        args, expect = ["--osm-file", user / "paths.osm"], "no roads a car may use"
    elif case == "step-length":  # 3 s steps cannot make the air model's 10 s
        (user / "city.sumocfg").write_text(
            f"<configuration><input><net-file value=\"{munich / 'munich.net.xml'}\"/>"
            "</input><time><step-length value=\"3\"/></time></configuration>")
        args, expect = ["--sumocfg", user / "city.sumocfg"], "step-length = '3': must divide"
    elif case == "our-ids":  # a person named like the run's passengers: SUMO would refuse
        (user / "walk.rou.xml").write_text(
            '<routes><person id="p0" depart="0"><walk edges="x y"/></person></routes>\n')
        (user / "city.sumocfg").write_text(
            f"<configuration><input><net-file value=\"{munich / 'munich.net.xml'}\"/>"
            "<route-files value=\"walk.rou.xml\"/></input></configuration>")
        args, expect = ["--sumocfg", user / "city.sumocfg"], "walk.rou.xml: id = 'p0'"
    else:  # the Atlantic between the Azores and Bermuda, UTM 25N
        write_georeferenced_grid(user / "city.net.xml", proj="+proj=utm +zone=25 +ellps=WGS84 "
                                 "+datum=WGS84 +units=m +no_defs", origin=(500000.0, 3900000.0),
                                 size_m=(10000.0, 10000.0), spacing_m=2000.0)
        args, expect = ["--net-file", user / "city.net.xml"], "open sea"
    before = checksums(user)
    listing = sorted(os.listdir(tmp_path))
    code = cli.main(["new", str(tmp_path / "out"), *map(str, args)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and expect in err, err
    assert "Traceback" not in err
    assert sorted(os.listdir(tmp_path)) == listing  # no DIR, no staging folder left
    assert checksums(user) == before


def test_exactly_one_way_in_and_no_writing_over_a_folder(tmp_path, munich, capsys):
    from atnp_sumo import scenario as cli

    def refused(*args) -> str:
        with pytest.raises(SystemExit) as stop:
            code = cli.main(["new", *map(str, args)])
            raise SystemExit(code)
        err = capsys.readouterr().err
        assert stop.value.code == 2 and err.count("\n") == 1, err
        return err

    refused(tmp_path / "x", "--net-file", munich / "munich.net.xml", "--sumocfg",
            munich / "munich.sumocfg")
    assert "one of the arguments" in refused(tmp_path / "x")
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "mine.txt").write_text("keep")
    assert "not an empty folder" in refused(tmp_path / "taken", "--net-file",
                                            munich / "munich.net.xml")
    assert os.listdir(tmp_path / "taken") == ["mine.txt"]
    assert not (tmp_path / "x").exists()


def test_osm_import_reads_plain_gzip_bzip2_alike(west_oakland, tmp_path):
    """netconvert on the same OSM data, handed over as .osm.bz2, .osm.gz and .osm: one network,
    in UTM 10N, starting at (0, 0)."""
    import bz2

    from atnp_sumo.sumo.usernet import import_osm_utm, network_location

    data = bz2.decompress(west_oakland.read_bytes())
    (tmp_path / "wo.osm").write_bytes(data)
    (tmp_path / "wo.osm.gz").write_bytes(gzip.compress(data, mtime=0))
    nets = []
    for source in (west_oakland, tmp_path / "wo.osm", tmp_path / "wo.osm.gz"):
        scratch = tmp_path / f"scratch-{len(nets)}"
        scratch.mkdir()
        net = tmp_path / f"net{len(nets)}.net.xml"
        import_osm_utm(source, net, scratch)
        nets.append(net)
    location = network_location(nets[0])
    assert "+zone=10" in location.proj_parameter
    assert location.conv_boundary[:2] == (0.0, 0.0)
    edges = [sorted(e.get("id") for e in ET.parse(n).getroot().iter("edge")
                    if e.get("function") is None) for n in nets]
    assert edges[0] == edges[1] == edges[2] and len(edges[0]) > 20


def test_west_oakland_osm_becomes_a_scenario_that_runs(west_oakland, tmp_path):
    before = hashlib.sha256(west_oakland.read_bytes()).hexdigest()
    done = run_cli("scenario", "new", tmp_path / "wo", "--osm-file", west_oakland,
                   "--vertiports", 3, "--agents", 3)
    assert done.returncode == 0, done.stderr
    assert hashlib.sha256(west_oakland.read_bytes()).hexdigest() == before
    region = read_toml(tmp_path / "wo" / "networks" / "West-Oakland" / "region.toml")
    assert "+zone=10" in region["crs"] and region["net_file"] == "roads.net.xml.gz"
    # a small region scales the vertiport separation and landing radius with it
    scenario = read_toml(tmp_path / "wo" / "scenario.toml")
    assert scenario["map"]["min_separation_m"] < 1700.0
    run = run_cli("run", tmp_path / "wo", "--mode", "ground", "--output-dir", tmp_path / "r",
                  "--quiet")
    assert run.returncode == 0, run.stderr
    assert read_json(tmp_path / "r" / "summary.json")["status"] == "complete"


def test_vertiports_keep_off_motorways_and_ramps_of_a_real_network(tmp_path):
    """Southern Finland (PBF, UTM 35N) has a motorway and its ramps: points right on them get
    the nearest other road; without the filter they would get the motorway."""
    if not FINLAND_PBF.is_file():
        pytest.skip(f"{FINLAND_PBF} is absent (../shared next to the project root)")
    from atnp_sumo.sumo.additional import nearest_road_positions
    from atnp_sumo.sumo.roadgraph import RoadGraph
    from atnp_sumo.sumo.usernet import MOTORWAY_TYPES, import_osm_utm, keep_off_motorways

    net = tmp_path / "fi.net.xml"
    (tmp_path / "s").mkdir()
    import_osm_utm(FINLAND_PBF, net, tmp_path / "s")
    graph = RoadGraph.from_net(net)
    fast = np.isin(graph.edge_type.astype(str), MOTORWAY_TYPES)
    assert fast.sum() >= 4  # the motorway and its ramps are there
    points = np.array([shape[len(shape) // 2] for shape, f in
                       zip(graph.edge_shapes, fast, strict=True) if f])
    plain, _, _ = nearest_road_positions(net, points[:, 0], points[:, 1], max_radius_m=5000.0)
    kept, _, dist = nearest_road_positions(net, points[:, 0], points[:, 1], max_radius_m=5000.0,
                                           keep_edge=keep_off_motorways(net))
    types = dict(zip(graph.edge_id.astype(str), graph.edge_type.astype(str), strict=True))
    assert sum(types.get(e) in MOTORWAY_TYPES for e in plain) >= len(points) // 2
    assert not any(types[e] in MOTORWAY_TYPES for e in kept)
    assert np.isfinite(dist).all()


def test_untyped_fast_edges_count_as_motorways(tmp_path):
    from atnp_sumo.sumo.usernet import keep_off_motorways, write_georeferenced_grid

    for speed, expected in ((13.89, True), (33.0, False)):
        net = tmp_path / f"g{speed}.net.xml"
        write_georeferenced_grid(net, proj=MUNICH_UTM, origin=(686000.0, 5328000.0),
                                 size_m=(2000.0, 2000.0), spacing_m=1000.0, speed_m_s=speed)
        edges = np.array([e.get("id") for e in ET.parse(net).getroot().iter("edge")
                          if e.get("function") is None])
        assert (keep_off_motorways(net)(edges) == expected).all()


if sys.platform == "win32":  # chmod cannot make a folder read-only there
    pytestmark = pytest.mark.skip("POSIX permissions")


def test_a_users_detectors_write_into_the_run_folder_never_beside_their_file(munich, tmp_path):
    """An additional file whose detectors, meandata and calibrator name outputs: a run loads
    a copy in its folder that writes them there (SUMO resolves them beside the file it
    loads), with its inputs named by absolute path; the user's folder stays as it was, even
    read-only."""
    import subprocess

    from atnp_sumo.sumo.binaries import binary
    from atnp_sumo.sumo.usernet import additional_outputs, redirected_additional

    net = munich / "munich.net.xml"
    lane = next(e.get("id") for e in ET.parse(net).getroot().iter("lane")
                if not e.get("id").startswith(":"))
    user = tmp_path / "user"
    (user / "sub").mkdir(parents=True)
    (user / "sub" / "pois.add.xml").write_text('<additional><poi id="x" x="1" y="1"/>'
                                               '</additional>\n')
    det = user / "detectors.add.xml"
    det.write_text(
        '<additional>\n'
        f'  <inductionLoop id="d0" lane="{lane}" pos="5" period="60" file="out/loop.xml"/>\n'
        '  <edgeData id="e" period="60" file="edges.xml"/>\n'
        '  <include href="sub/pois.add.xml"/>\n'
        '</additional>\n')
    assert [o for _, _, o in additional_outputs([det])] == ["out/loop.xml", "edges.xml"]
    before = checksums(user)
    out = tmp_path / "run"
    out.mkdir()
    mode = user.stat().st_mode
    user.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        copy, outputs = redirected_additional(det, out)
        assert copy == out / "user-detectors.add.xml"
        assert outputs == ["user-loop.xml", "user-edges.xml"]
        root = ET.parse(copy).getroot()
        assert root.find("include").get("href") == str(user / "sub" / "pois.add.xml")
        done = subprocess.run([str(binary("sumo")), "-n", str(net), "-a", str(copy),
                               "--end", "120", "--no-step-log", "true"], capture_output=True,
                              text=True, timeout=300)
        assert done.returncode == 0, done.stderr
    finally:
        user.chmod(mode)
    assert (out / "user-loop.xml").is_file() and (out / "user-edges.xml").is_file()
    assert checksums(user) == before  # nothing written beside the user's file
    # a file that writes nothing is loaded as it is
    assert redirected_additional(munich / "landmarks.add.xml", out) is None
