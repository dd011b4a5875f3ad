"""Vertiport road positions, the vertiport additional file and the .sumocfg, checked with SUMO."""

from __future__ import annotations

import gzip
import json
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import sumolib
import xmlschema

from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_open
from atnp_sumo.output.xmlutil import bad_ids, fmt, header
from atnp_sumo.sumo.additional import nearest_road_positions, write_vertiports_additional
from atnp_sumo.sumo.binaries import SumoError, binary, run_tool, tool_environment, xsd_dir
from atnp_sumo.sumo.config import option_sections, write_sumocfg
from atnp_sumo.sumo.netbuild import build_network


def brute_force_nearest(net_path, x, y, vclasses=("passenger", "taxi")):
    """Nearest usable lane by projecting every point onto every segment of every lane."""
    net = sumolib.net.readNet(str(net_path))
    seg_a, seg_b, seg_edge, seg_start, lane_len, lane_geo = [], [], [], [], [], []
    edges = []
    for edge in net.getEdges():
        lanes = [la for la in edge.getLanes() if all(la.allows(v) for v in vclasses)]
        if not lanes:
            continue
        lane = lanes[0]
        shape = np.array(lane.getShape())
        steps = np.hypot(*np.diff(shape, axis=0).T)
        start = np.concatenate([[0.0], np.cumsum(steps)[:-1]])
        k = len(edges)
        edges.append(edge.getID())
        seg_a += list(shape[:-1])
        seg_b += list(shape[1:])
        seg_edge += [k] * len(steps)
        seg_start += list(start)
        lane_len.append(lane.getLength())
        lane_geo.append(steps.sum())
    a, b = np.array(seg_a), np.array(seg_b)
    seg_edge, seg_start = np.array(seg_edge), np.array(seg_start)
    p = np.stack([x, y], axis=1)[:, None, :]
    d = b - a
    t = np.clip(((p - a) * d).sum(-1) / (d * d).sum(-1), 0, 1)
    foot = a + t[..., None] * d
    dist = np.hypot(*(p - foot).transpose(2, 0, 1))
    best = dist.argmin(axis=1)
    rows = np.arange(len(x))
    k = seg_edge[best]
    along = seg_start[best] + t[rows, best] * np.hypot(*d[best].T)
    pos = along * np.array(lane_len)[k] / np.array(lane_geo)[k]
    return np.array(edges)[k], pos, dist[rows, best], np.array(lane_len)[k], dist


def test_nearest_road_positions_match_brute_force(lattice):
    rng = np.random.default_rng(11)
    x = rng.uniform(2500, 12500, 400)
    y = rng.uniform(4500, 14500, 400)
    edge, pos, dist = nearest_road_positions(lattice.net_path, x, y)
    want_edge, want_pos, want_dist, length, all_dist = brute_force_nearest(lattice.net_path, x, y)
    assert np.allclose(dist, want_dist, atol=1e-6)
    # Where the nearest lane is unique, the same lane and the same position (within the margin).
    second = np.sort(all_dist, axis=1)[:, 1]
    unique = second - want_dist > 1e-3
    assert unique.mean() > 0.9
    assert (edge[unique] == want_edge[unique]).all()
    clamped = np.clip(want_pos, 1.0, length - 1.0)
    assert np.allclose(pos[unique], clamped[unique], atol=1e-6)


def test_positions_keep_a_margin_from_the_edge_ends(lattice):
    net = sumolib.net.readNet(str(lattice.net_path))
    # Outside the lattice's corners and exactly on junctions: projections onto lane ends.
    x = np.array([2900.25, 12100.25, 3000.25, 7000.25])
    y = np.array([4899.5, 14100.5, 5000 - 0.5, 9000 - 0.5])
    edge, pos, _ = nearest_road_positions(lattice.net_path, x, y, margin_m=2.5)
    for e, p in zip(edge, pos, strict=True):
        length = net.getEdge(e).getLength()
        assert p == pytest.approx(2.5) or p == pytest.approx(length - 2.5)


def test_points_beyond_the_radius_get_no_road(lattice):
    x = np.array([5500.25, 30000.0])  # the first on the middle line of a two-way street
    y = np.array([6999.5, 30000.0])
    edge, pos, dist = nearest_road_positions(lattice.net_path, x, y, max_radius_m=500.0)
    assert edge[0] in ("e2_2-3_2", "e3_2-2_2") and pos[0] == pytest.approx(500, abs=10)
    assert dist[0] == pytest.approx(1.6, abs=0.01)  # half a lane width
    assert edge[1] == "" and np.isnan(pos[1]) and np.isinf(dist[1])
    edge, pos, dist = nearest_road_positions(lattice.net_path, x[:0], y[:0])
    assert edge.shape == pos.shape == dist.shape == (0,)


def test_only_the_strongly_connected_network_counts(nyc, tmp_path, lattice_arrays, edge_types):
    nodes, edges = lattice_arrays(n=3)
    # A one-way spur into a dead end: a taxi sent there could never leave.
    nodes = {"id": [*nodes["id"], "sink"], "x": [*nodes["x"], 3000.25],
             "y": [*nodes["y"], 4000.0]}
    edges = {k: [*v, new] for (k, v), new in zip(
        edges.items(), ("spur", "n0_0", "sink", "local"), strict=True)}
    path = tmp_path / "spur.net.xml"
    build_network(nyc, nodes, edges, path, edge_types=edge_types)
    x, y = np.array([3000.25 + 3.0]), np.array([4500.0])
    edge, _, _ = nearest_road_positions(path, x, y, strongly_connected=False)
    assert edge[0] == "spur"
    edge, _, dist = nearest_road_positions(path, x, y)
    assert edge[0] != "spur" and dist[0] > 400


def test_nearest_road_positions_check_inputs(lattice, tmp_path):
    with pytest.raises(ValueError, match="vehicle classes"):
        nearest_road_positions(lattice.net_path, [0.0], [0.0], vclass="hovercraft")
    with pytest.raises(ValueError, match="hovercraft"):  # beside a class checked without sumolib
        nearest_road_positions(lattice.net_path, [0.0], [0.0], vclass=("taxi", "hovercraft"))
    with pytest.raises(ValueError, match="one length"):
        nearest_road_positions(lattice.net_path, [0.0, 1.0], [0.0])
    with pytest.raises(ValueError, match="finite"):
        nearest_road_positions(lattice.net_path, [np.nan], [0.0])
    with pytest.raises(InputError, match="no such network"):
        nearest_road_positions(tmp_path / "none.net.xml", [0.0], [0.0])


def test_a_lane_without_a_shape_is_named_in_one_line(lattice, tmp_path):
    # netconvert never writes one, but a hand-edited network may: the lane is named, no
    # traceback, nothing cached
    raw = lattice.net_path.read_bytes()
    text = (gzip.decompress(raw) if lattice.net_path.name.endswith(".gz") else raw).decode()
    lane = ET.fromstring(text).find(".//edge[@id][lane]/lane").get("id")
    start = text.index(f'id="{lane}"')
    shape_at = text.index('shape="', start)
    end = text.index('"', shape_at + len('shape="'))
    broken = tmp_path / "broken.net.xml"
    broken.write_text(text[:shape_at] + 'shape="1.0,2.0' + text[end:])
    with pytest.raises(InputError, match=f"lane '{lane}'.*at least two points"):
        nearest_road_positions(broken, [0.0], [0.0])
    assert not list(tmp_path.glob("*lanes*"))


def test_the_default_classes_are_sumos():
    """nearest_road_positions takes its default classes unchecked (no sumolib import in a run):
    they must be SUMO's."""
    from sumolib.net.lane import SUMO_VEHICLE_CLASSES

    from atnp_sumo.sumo.additional import CAR_CLASSES

    assert set(CAR_CLASSES) <= SUMO_VEHICLE_CLASSES


@pytest.fixture(scope="module")
def vertiports(lattice, tmp_path_factory):
    """Twelve vertiports scattered over the lattice, written as an additional file."""
    rng = np.random.default_rng(5)
    x = rng.uniform(3200, 11800, 12)
    y = rng.uniform(5200, 13800, 12)
    lon, lat = lattice.region.to_lonlat(x, y)
    rate = rng.uniform(10, 300, 12)
    ids = [f"vp{k}" for k in range(12)]
    edge, pos, _ = nearest_road_positions(lattice.net_path, x, y)
    path = tmp_path_factory.mktemp("vertiports") / "vertiports.add.xml"
    write_vertiports_additional(path, ids, x, y, lon, lat, rate, edge, pos)
    return dict(path=path, ids=ids, x=x, y=y, lon=lon, lat=lat, rate=rate, edge=edge, pos=pos)


def test_additional_file_is_valid_against_sumos_schema(vertiports):
    schema = xmlschema.XMLSchema(str(xsd_dir() / "additional_file.xsd"))
    schema.validate(str(vertiports["path"]))
    text = vertiports["path"].read_text()
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n\n<!-- generated by atnp_sumo')
    assert 'xsi:noNamespaceSchemaLocation="http://sumo.dlr.de/xsd/additional_file.xsd"' in text


def test_additional_file_holds_every_vertiport(vertiports):
    root = ET.parse(vertiports["path"]).getroot()
    pois = {p.get("id"): p for p in root.iter("poi")}
    assert len(pois) == 2 * len(vertiports["ids"])
    for k, vid in enumerate(vertiports["ids"]):
        poi = pois[vid]
        params = {p.get("key"): p.get("value") for p in poi.iter("param")}
        assert poi.get("type") == "vertiport"
        assert float(poi.get("x")) == pytest.approx(vertiports["x"][k], abs=0.005)
        assert float(poi.get("y")) == pytest.approx(vertiports["y"][k], abs=0.005)
        assert float(params["lon"]) == pytest.approx(vertiports["lon"][k], abs=1e-7)
        assert float(params["lat"]) == pytest.approx(vertiports["lat"][k], abs=1e-7)
        assert float(params["arrival_rate_per_h"]) == pytest.approx(vertiports["rate"][k],
                                                                    rel=1e-6)
        assert params["road_edge"] == vertiports["edge"][k]
        assert float(params["road_pos"]) == pytest.approx(vertiports["pos"][k], abs=0.005)
        road = pois[vid + ".road"]
        assert road.get("type") == "vertiport_road"
        assert road.get("lane") == vertiports["edge"][k] + "_0"
        assert float(road.get("pos")) == float(params["road_pos"])


def test_sumo_loads_the_additional_file_and_places_road_pois(lattice, vertiports):
    proc = run_tool(["sumo", "-n", lattice.net_path, "-a", vertiports["path"], "--end", "10",
                     "--no-step-log", "true"], what="loading vertiports")
    assert "Warning" not in proc.stderr
    # Where SUMO puts the POIs (libsumo in a child process: one SUMO per process).
    script = (
        "import json, sys, libsumo as s\n"
        "s.start(['sumo', '-n', sys.argv[1], '-a', sys.argv[2], '--no-step-log', 'true'])\n"
        "print(json.dumps({p: s.poi.getPosition(p) for p in s.poi.getIDList()}))\n"
        "s.close()\n"
    )
    out = subprocess.run([sys.executable, "-c", script, str(lattice.net_path),
                          str(vertiports["path"])], capture_output=True, text=True, check=True,
                         env=tool_environment())
    placed = json.loads(out.stdout.strip().splitlines()[-1])
    net = sumolib.net.readNet(str(lattice.net_path))
    for k, vid in enumerate(vertiports["ids"]):
        assert placed[vid] == pytest.approx([vertiports["x"][k], vertiports["y"][k]], abs=0.005)
        lane = net.getLane(vertiports["edge"][k] + "_0")
        geo = sumolib.geomhelper.polyLength(lane.getShape())
        want = sumolib.geomhelper.positionAtShapeOffset(
            lane.getShape(), float(fmt(vertiports["pos"][k])) * geo / lane.getLength())
        assert placed[vid + ".road"] == pytest.approx(want, abs=0.01)
        # The road access is where nearest_road_positions projected the vertiport to.
        assert np.hypot(*(np.array(want) - [vertiports["x"][k], vertiports["y"][k]])) < 510


def test_sumo_refuses_a_road_edge_the_network_lacks(lattice, vertiports, tmp_path):
    path = tmp_path / "bad.add.xml"
    edges = np.array(vertiports["edge"], dtype=object)
    edges[0] = "no_such_edge"
    write_vertiports_additional(path, vertiports["ids"], vertiports["x"], vertiports["y"],
                                vertiports["lon"], vertiports["lat"], vertiports["rate"], edges,
                                vertiports["pos"])
    with pytest.raises(SumoError, match="no_such_edge"):
        run_tool(["sumo", "-n", lattice.net_path, "-a", path, "--end", "1"], what="loading")


def test_additional_writer_checks_inputs(vertiports, tmp_path):
    v = vertiports
    args = [v["ids"], v["x"], v["y"], v["lon"], v["lat"], v["rate"], v["edge"], v["pos"]]
    path = tmp_path / "x.add.xml"
    for k, bad, message in ((1, v["x"][:-1], "one value per vertiport"),
                            (5, -v["rate"], ">= 0"),
                            (3, np.full(12, np.inf), "finite"),
                            (0, ["a"] * 12, "unique"),
                            (0, ["a b"] + v["ids"][1:], "cannot take"),
                            (6, [""] + list(v["edge"][1:]), "no road edge")):
        changed = list(args)
        changed[k] = bad
        with pytest.raises(ValueError, match=message):
            write_vertiports_additional(path, *changed)
    assert list(tmp_path.iterdir()) == []


def test_additional_file_bytes_depend_on_content_only(vertiports, tmp_path):
    v = vertiports
    path = tmp_path / "again.add.xml"
    write_vertiports_additional(path, v["ids"], v["x"], v["y"], v["lon"], v["lat"], v["rate"],
                                v["edge"], v["pos"])
    assert path.read_bytes() == v["path"].read_bytes()


def test_sumocfg_is_valid_and_runs(lattice, vertiports, tmp_path):
    folder = tmp_path / "scenario"
    folder.mkdir()
    cfg = folder / "run.sumocfg"
    write_sumocfg(cfg, net_file=lattice.net_path, additional_files=[vertiports["path"]],
                  begin=0, end=20, step_length=0.5,
                  extra={"seed": 42, "no-step-log": True, "ignore-route-errors": True})
    xmlschema.XMLSchema(str(xsd_dir() / "sumoConfiguration.xsd")).validate(str(cfg))
    root = ET.parse(cfg).getroot()
    values = {e.tag: e.get("value") for section in root for e in section}
    assert not values["net-file"].startswith("/")
    assert (folder / values["net-file"]).resolve() == lattice.net_path.resolve()
    assert (folder / values["additional-files"]).resolve() == vertiports["path"].resolve()
    assert values["end"] == "20.0" and values["step-length"] == "0.5"
    assert root.find("random_number/seed").get("value") == "42"
    assert root.find("report/no-step-log").get("value") == "true"
    # SUMO resolves the paths from the configuration's folder, whatever the working directory.
    proc = subprocess.run([str(binary("sumo")), "-c", cfg.name], cwd=folder,
                          capture_output=True, text=True, env=tool_environment(), check=False)
    assert proc.returncode == 0, proc.stderr
    proc = run_tool(["sumo", "-c", cfg], what="running the configuration")
    assert "Error" not in proc.stderr


def test_sumocfg_refuses_unknown_options(lattice, tmp_path):
    with pytest.raises(InputError, match="not an option of sumo"):
        write_sumocfg(tmp_path / "x.sumocfg", net_file=lattice.net_path, extra={"sed": 1})
    with pytest.raises(InputError, match="its own argument"):
        write_sumocfg(tmp_path / "x.sumocfg", net_file=lattice.net_path, extra={"end": 5})
    with pytest.raises(InputError, match="must be > 0"):
        write_sumocfg(tmp_path / "x.sumocfg", net_file=lattice.net_path, step_length=0)
    assert list(tmp_path.iterdir()) == []
    sections = option_sections()
    assert sections["net-file"] == "input" and sections["step-length"] == "time"
    assert sections["device.taxi.dispatch-algorithm"] == "taxi_device"


def test_xml_helpers():
    assert fmt(12.5) == "12.5" and fmt(3.0) == "3" and fmt(-0.001) == "0"
    assert fmt(1.23456789, 7) == "1.2345679"
    with pytest.raises(ValueError):
        fmt(float("nan"))
    assert bad_ids(["a", "e#1_0", "a b", ":j", "x,y", ""]) == ["a b", ":j", "x,y", ""]
    assert header("routes").endswith('xsi:noNamespaceSchemaLocation='
                                      '"http://sumo.dlr.de/xsd/routes_file.xsd">\n')


def test_atomic_open_leaves_nothing_on_failure(tmp_path):
    path = tmp_path / "out.xml.gz"
    with atomic_open(path) as out:
        out.write("<a/>\n")
    first = path.read_bytes()
    with pytest.raises(RuntimeError), atomic_open(path) as out:
        out.write("<b/>\n")
        raise RuntimeError("stop")
    assert path.read_bytes() == first
    assert [p.name for p in tmp_path.iterdir()] == ["out.xml.gz"]
    with atomic_open(tmp_path / "again.xml.gz") as out:
        out.write("<a/>\n")
    assert (tmp_path / "again.xml.gz").read_bytes() == first  # no time stamp in the gzip header
