"""Networks built by netconvert live in the region frame: location, nodes, edge types, OSM."""

from __future__ import annotations

import bz2
import gzip
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import sumolib

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import load_region
from atnp_sumo.sumo import netbuild
from atnp_sumo.sumo.binaries import SumoError, binary, run_tool, sumo_home, tools_dir, xsd_dir
from atnp_sumo.sumo.netbuild import build_network, import_osm, read_location

# netconvert writes coordinates and netOffset with 2 decimals: 5 mm each.
ROUNDING_M = 0.0051


def frame_error_m(region, net, x, y):
    """Distance [m] between where sumolib and the region put the lon/lat of each (x, y)."""
    lonlat = np.array([net.convertXY2LonLat(xi, yi) for xi, yi in zip(x, y, strict=True)])
    back_x, back_y = region.to_xy(lonlat[:, 0], lonlat[:, 1])
    return np.hypot(back_x - x, back_y - y)


def test_sumo_is_found():
    assert (sumo_home() / "bin").is_dir()
    assert binary("netconvert").is_file() and binary("sumo").is_file()
    assert (xsd_dir() / "additional_file.xsd").is_file()
    assert (tools_dir() / "randomTrips.py").is_file()
    with pytest.raises(SumoError, match="not found"):
        binary("no-such-program")


def test_run_tool_failure_is_one_line_naming_the_tool():
    with pytest.raises(SumoError) as info:
        run_tool(["netconvert", "--no-such-option"], what="testing")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith("netconvert failed (testing): ")
    assert "no-such-option" in message


def test_lattice_location_is_the_region_frame(lattice):
    region = lattice.region
    loc = read_location(lattice.net_path)
    assert loc["projParameter"] == region.proj_parameter
    assert np.allclose(loc["netOffset"], region.net_offset, atol=ROUNDING_M, rtol=0)
    x, y = lattice.nodes["x"], lattice.nodes["y"]
    assert np.allclose(loc["convBoundary"], (x.min(), y.min(), x.max(), y.max()), atol=0.01)
    lon, lat = region.to_lonlat(x, y)
    assert np.allclose(loc["origBoundary"], (lon.min(), lat.min(), lon.max(), lat.max()),
                       atol=2e-6, rtol=0)


def test_lattice_lonlat_agrees_with_pyproj_everywhere(lattice):
    region = lattice.region
    net = sumolib.net.readNet(str(lattice.net_path))
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(0, region.side_m, 300), [0, region.side_m, 0, region.side_m]])
    y = np.concatenate([rng.uniform(0, region.side_m, 300), [0, 0, region.side_m, region.side_m]])
    assert frame_error_m(region, net, x, y).max() < 2 * ROUNDING_M
    # ... and the other way round.
    lon, lat = region.to_lonlat(x, y)
    xy = np.array([net.convertLonLat2XY(a, b) for a, b in zip(lon, lat, strict=True)])
    assert np.hypot(xy[:, 0] - x, xy[:, 1] - y).max() < 2 * ROUNDING_M


def test_lattice_nodes_keep_ids_and_coordinates(lattice):
    net = sumolib.net.readNet(str(lattice.net_path))
    ids = lattice.nodes["id"]
    assert sorted(n.getID() for n in net.getNodes()) == sorted(ids)
    got = np.array([net.getNode(i).getCoord() for i in ids])
    assert np.abs(got[:, 0] - lattice.nodes["x"]).max() < ROUNDING_M
    assert np.abs(got[:, 1] - lattice.nodes["y"]).max() < ROUNDING_M
    assert {n.getType() for n in net.getNodes()} == {"priority"}


def test_lattice_edges_keep_ids_ends_and_type_settings(lattice):
    net = sumolib.net.readNet(str(lattice.net_path))
    edges = lattice.edges
    assert len(net.getEdges()) == len(edges["id"])
    for eid, a, b, kind in zip(edges["id"], edges["from"], edges["to"], edges["type"],
                               strict=True):
        edge = net.getEdge(eid)
        speed, lanes, priority = lattice.edge_types[kind]
        assert (edge.getFromNode().getID(), edge.getToNode().getID()) == (a, b)
        assert edge.getType() == kind
        assert edge.getSpeed() == pytest.approx(speed, abs=0.005)
        assert edge.getLaneNumber() == lanes
        assert edge.getPriority() == priority
    # Turnarounds are built: a taxi can turn back at any junction.
    edge = net.getEdge("e4_4-5_4")
    assert net.getEdge("e5_4-4_4") in edge.getOutgoing()


def test_edge_shape_passes_through_its_points(nyc, tmp_path, edge_types):
    nodes = {"id": ["a", "b"], "x": [100.0, 1100.0], "y": [200.0, 200.0]}
    bend = np.array([[600.0, 500.0]])
    edges = {"id": ["ab", "ba"], "from": ["a", "b"], "to": ["b", "a"],
             "type": ["local", "local"], "shape": [bend, None]}
    path = tmp_path / "bent.net.xml"
    build_network(nyc, nodes, edges, path, edge_types=edge_types)
    net = sumolib.net.readNet(str(path))
    shape = np.array(net.getEdge("ab").getRawShape())
    assert np.allclose(shape, [[100, 200], [600, 500], [1100, 200]], atol=0.01)
    assert len(net.getEdge("ba").getRawShape()) == 2
    # The lane length follows the bend (2 x 583 m), less the junction cut at each end.
    assert 1140 < net.getEdge("ab").getLength() < 1166.2


def test_build_is_atomic_and_gzip_by_name(nyc, tmp_path, lattice_arrays, edge_types,
                                          monkeypatch):
    nodes, edges = lattice_arrays(n=3)
    path = tmp_path / "small.net.xml.gz"
    build_network(nyc, nodes, edges, path, edge_types=edge_types)
    assert [p.name for p in tmp_path.iterdir()] == ["small.net.xml.gz"]
    with gzip.open(path, "rt") as text:
        assert "<net " in text.read(4000)
    # A failing build leaves the old file as it was, and no scratch files.
    before = path.read_bytes()
    monkeypatch.setattr(netbuild, "SYNTHETIC_OPTIONS",
                        (*netbuild.SYNTHETIC_OPTIONS, "--no-such-option"))
    with pytest.raises(SumoError, match=r"^netconvert failed \(building .*no-such-option"):
        build_network(nyc, nodes, edges, path, edge_types=edge_types)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["small.net.xml.gz"]


@pytest.mark.parametrize(("change", "message"), [
    (lambda n, e: n.update(id=np.array(["a"] * len(n["id"]))), "duplicate node ids"),
    (lambda n, e: n.update(x=np.full(len(n["x"]), np.nan)), "finite"),
    (lambda n, e: n.update(y=n["y"][:-1]), "one length"),
    (lambda n, e: n.pop("y"), "lack the column"),
    (lambda n, e: e["id"].__setitem__(0, "has space"), "cannot take"),
    (lambda n, e: e["to"].__setitem__(0, "nowhere"), "unknown node"),
    (lambda n, e: e["to"].__setitem__(0, e["from"][0]), "loop"),
    (lambda n, e: e.update(type=np.full(len(e["type"]), "alley")), "not in edge_types"),
    (lambda n, e: e.update(shape=[None]), "entries"),
])
def test_bad_arrays_are_refused(nyc, tmp_path, lattice_arrays, edge_types, change, message):
    nodes, edges = lattice_arrays(n=3)
    edges = {k: v.astype(object) for k, v in edges.items()}
    change(nodes, edges)
    with pytest.raises(ValueError, match=message):
        build_network(nyc, nodes, edges, tmp_path / "x.net.xml", edge_types=edge_types)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("spec", "message"), [
    ((0.0, 1, 1), "speed"), ((10.0, 0, 1), "lanes"), ((10.0, 1.5, 1), "lanes"),
    ((10.0, 1, 0.5), "priority"), ((10.0, 1), "need"),
])
def test_bad_edge_types_are_refused(nyc, tmp_path, lattice_arrays, spec, message):
    nodes, edges = lattice_arrays(n=3)
    with pytest.raises(ValueError, match=message):
        build_network(nyc, nodes, edges, tmp_path / "x.net.xml",
                      edge_types={"arterial": spec, "local": (10.0, 1, 1)})


def test_missing_folder_is_an_input_error(nyc, tmp_path, lattice_arrays, edge_types):
    nodes, edges = lattice_arrays(n=3)
    with pytest.raises(InputError, match="folder does not exist"):
        build_network(nyc, nodes, edges, tmp_path / "no" / "x.net.xml", edge_types=edge_types)


def test_read_location_refuses_other_xml(tmp_path):
    path = tmp_path / "other.xml"
    path.write_text("<routes><vType id='a'/></routes>")
    with pytest.raises(InputError, match="no <location>"):
        read_location(path)


@pytest.fixture(scope="module")
def oakland_net(west_oakland, tmp_path_factory):
    region = load_region("bayarea")
    path = tmp_path_factory.mktemp("osm") / "west-oakland.net.xml.gz"
    import_osm(region, west_oakland, path)
    return region, path


def test_osm_import_location_is_the_region_frame(oakland_net):
    region, path = oakland_net
    loc = read_location(path)
    assert loc["projParameter"] == region.proj_parameter
    assert np.allclose(loc["netOffset"], region.net_offset, atol=ROUNDING_M, rtol=0)
    net = sumolib.net.readNet(str(path))
    xmin, ymin, xmax, ymax = loc["convBoundary"]
    assert region.contains([xmin, xmax], [ymin, ymax]).all()
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(xmin, xmax, 100), rng.uniform(0, region.side_m, 100)])
    y = np.concatenate([rng.uniform(ymin, ymax, 100), rng.uniform(0, region.side_m, 100)])
    assert frame_error_m(region, net, x, y).max() < 2 * ROUNDING_M


def test_osm_nodes_land_where_their_lonlat_says(oakland_net, west_oakland):
    region, path = oakland_net
    with bz2.open(west_oakland) as stream:
        osm = {n.get("id"): (float(n.get("lon")), float(n.get("lat")))
               for n in ET.parse(stream).getroot().iter("node")}
    net = sumolib.net.readNet(str(path))
    kept = [n for n in net.getNodes() if n.getID() in osm]  # joined junctions get new ids
    assert len(kept) >= 10
    got = np.array([n.getCoord() for n in kept])
    lonlat = np.array([osm[n.getID()] for n in kept])
    want_x, want_y = region.to_xy(lonlat[:, 0], lonlat[:, 1])
    assert np.hypot(got[:, 0] - want_x, got[:, 1] - want_y).max() < 2 * ROUNDING_M


def test_osm_import_keeps_only_car_roads(oakland_net):
    _, path = oakland_net
    net = sumolib.net.readNet(str(path))
    types = {e.getType() for e in net.getEdges()}
    assert types and all(t.startswith("highway.") for t in types)
    assert not types & {"highway.footway", "highway.cycleway", "highway.service"}
    assert all(e.allows("passenger") for e in net.getEdges())


def test_osm_import_refuses_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such OpenStreetMap file"):
        import_osm(load_region("bayarea"), tmp_path / "none.osm", tmp_path / "x.net.xml")
