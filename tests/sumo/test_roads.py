"""The committed ground road networks: connected, geo-referenced, on land, realistic detours."""

from __future__ import annotations

import numpy as np
import pytest

from atnp_sumo.maps.land import LandGrid
from atnp_sumo.maps.regions import load_region
from atnp_sumo.maps.roads import (
    load_crossings,
    load_road_settings,
    network_is_current,
    network_path,
)
from atnp_sumo.sumo.netbuild import read_location
from atnp_sumo.sumo.roadgraph import RoadGraph

REGIONS = ["nyc", "bayarea"]


@pytest.fixture(scope="module", params=REGIONS)
def network(request):
    region = load_region(request.param)
    if not network_path(region).is_file():
        pytest.fail(f"{network_path(region)} is missing: python -m atnp_sumo.build {region.name}")
    return region, RoadGraph.from_net(network_path(region)), LandGrid.load(
        region.directory / "land.npz")


def test_network_is_current_with_its_inputs(network):
    region, _, _ = network
    assert network_is_current(region), "inputs changed: python -m atnp_sumo.build " + region.name


def test_location_is_the_region_frame(network):
    region, _, _ = network
    loc = read_location(network_path(region))
    assert loc["netOffset"] == pytest.approx(region.net_offset, abs=0.01)
    assert loc["projParameter"] == region.proj_parameter


def test_one_strongly_connected_component(network):
    _, graph, _ = network
    assert graph.components() == 1


def test_two_road_classes_at_their_documented_speeds(network):
    region, graph, _ = network
    settings = load_road_settings(region.directory / "roads.toml")
    speeds = {t: set(np.round(graph.edge_speed[graph.edge_type == t], 2)) for t in
              ("arterial", "freeway")}
    assert speeds["arterial"] == {round(settings.arterial_speed_m_s, 2)}
    assert speeds["freeway"] == {round(settings.freeway_speed_m_s, 2)}


def test_roads_stay_on_land_except_at_crossings(network):
    region, graph, land = network
    off = []
    for eid, shape in zip(graph.edge_id, graph.edge_shapes, strict=True):
        if str(eid).startswith("x_"):
            continue
        t = np.linspace(0, 1, 9)[1:-1]
        px = shape[0, 0] + (shape[-1, 0] - shape[0, 0]) * t
        py = shape[0, 1] + (shape[-1, 1] - shape[0, 1]) * t
        # lanes on the square's edge lie a lane-width outside it, where the mask has no data
        px, py = np.clip(px, 1.0, region.side_m - 1.0), np.clip(py, 1.0, region.side_m - 1.0)
        off.append(1.0 - land.is_land(px, py).mean())
    # The committed mask is a raster (50-100 m): a road hugging the shore may graze a water cell.
    assert np.mean(np.array(off) > 0.3) < 0.005


MAJOR_CROSSINGS = {
    "nyc": ["George Washington Bridge", "Lincoln Tunnel", "Holland Tunnel", "Brooklyn Bridge",
            "Manhattan Bridge", "Williamsburg Bridge", "Ed Koch Queensboro Bridge",
            "Verrazzano-Narrows Bridge", "Bayonne Bridge", "Bronx-Whitestone Bridge",
            "Throgs Neck Bridge", "Pulaski Skyway", "Kosciuszko Bridge"],
    "bayarea": ["Golden Gate Bridge", "San Francisco-Oakland Bay Bridge",
                "San Mateo-Hayward Bridge", "Dumbarton Bridge", "Richmond-San Rafael Bridge",
                "Carquinez Bridge", "Benicia-Martinez Bridge"],
}


def test_the_crossings_carry_roads(network):
    region, graph, _ = network
    from atnp_sumo.maps.roads import crossing_edge_id

    ids = set(graph.edge_id.tolist())
    crossings = {c.name: c for c in load_crossings(region.directory / "crossings.toml")}
    for name in MAJOR_CROSSINGS[region.name]:
        match = [n for n in crossings if n.startswith(name)]
        assert match, f"{name} is not listed"
        assert any(crossing_edge_id(n) in ids for n in match), f"{name} carries no road"
    used = [n for n in crossings if crossing_edge_id(n) in ids]
    # A crossing is left out only when its landing has no road on its own landmass (NYC's
    # Roosevelt Island Bridge: the island is narrower than the lattice).
    assert len(used) >= len(crossings) - 2


def test_detours_are_realistic(network):
    region, graph, land = network
    rng = np.random.default_rng(11)
    k = land.mask.shape[0]
    rows, cols = np.nonzero(land.mask)
    near_road = []
    from scipy.spatial import cKDTree

    tree = cKDTree(graph.node_xy)
    while len(near_road) < 400:
        pick = rng.integers(0, len(rows), 2000)
        x = (cols[pick] + 0.5) * region.side_m / k
        y = (rows[pick] + 0.5) * region.side_m / k
        d, _ = tree.query(np.column_stack([x, y]))
        ok = d < 1000.0  # a land point served by the network
        near_road += list(zip(x[ok], y[ok], strict=True))
    pts = np.array(near_road[:400])
    o, dst = pts[:200], pts[200:400]
    straight = np.hypot(*(dst - o).T)
    keep = straight > 3000.0  # very short pairs measure the lattice's corner, not the network
    road = graph.road_distances(o[keep, 0], o[keep, 1], dst[keep, 0], dst[keep, 1])
    ratio = road / straight[keep]
    assert np.all(np.isfinite(ratio))
    assert 1.1 <= np.median(ratio) <= 1.6, np.median(ratio)


@pytest.mark.parametrize(("region_name", "a", "b", "expect"), [
    ("bayarea", (-122.4194, 37.7749), (-122.2711, 37.8044), "bay_bridge"),   # SF -> Oakland
    ("nyc", (-73.9857, 40.7484), (-73.9442, 40.6782), None),  # Midtown -> Brooklyn: any crossing
])
def test_routes_across_water_use_a_crossing(region_name, a, b, expect):
    region = load_region(region_name)
    graph = RoadGraph.from_net(network_path(region))
    route = graph.route_edges(np.array(region.to_xy(*a)), np.array(region.to_xy(*b)))
    crossings = [e for e in route if e.startswith("x_")]
    assert crossings, route[:5]
    if expect:
        assert any(expect in e for e in crossings), crossings
