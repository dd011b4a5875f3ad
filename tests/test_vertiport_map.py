"""Vertiport maps of the committed regions: on land, dense areas served densely, rates summed."""

from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from atnp_sumo.config import load_scenario
from atnp_sumo.maps.land import LandGrid
from atnp_sumo.maps.vertiport_map import build_map
from atnp_sumo.maps.vertiports import nominal_network_rate_per_h

PROJECT = Path(__file__).resolve().parents[1]
MANHATTAN = Polygon([
    (-74.0200, 40.7000), (-74.0150, 40.7060), (-74.0130, 40.7300), (-74.0100, 40.7550),
    (-73.9990, 40.7700), (-73.9600, 40.8200), (-73.9400, 40.8500), (-73.9300, 40.8700),
    (-73.9100, 40.8730), (-73.9300, 40.8350), (-73.9330, 40.8000), (-73.9290, 40.7950),
    (-73.9440, 40.7800), (-73.9710, 40.7430), (-73.9730, 40.7270), (-73.9780, 40.7110),
    (-73.9980, 40.7070), (-74.0120, 40.7010),
])  # about 59 km^2


@pytest.mark.parametrize("name", ["nyc", "bayarea"])
def test_vertiports_stand_on_land_and_rates_sum_to_the_nominal_rate(name):
    scenario = load_scenario(PROJECT / "scenarios" / name)
    for seed in range(5):
        table = build_map(scenario, np.random.default_rng(seed))
        land = LandGrid.load(table.region.directory / "land.npz")
        assert len(table) == scenario["map.vertiports"]
        assert land.is_land(table.x, table.y).all()
        rate = nominal_network_rate_per_h(table.region.side_m, 90.0, scenario["air.agents"])
        assert table.arrival_rate_per_h.sum() == pytest.approx(rate)
        d = np.hypot(table.x[:, None] - table.x, table.y[:, None] - table.y)
        assert d[np.triu_indices(len(table), 1)].min() >= 1700.0


def test_manhattan_gets_many_more_vertiports_per_km2_than_the_region():
    scenario = load_scenario(PROJECT / "scenarios" / "nyc")
    counts = []
    for seed in range(20):
        table = build_map(scenario, np.random.default_rng(seed))
        counts.append(int(shapely.contains_xy(MANHATTAN, table.lon, table.lat).sum()))
    land = LandGrid.load(table.region.directory / "land.npz")
    land_km2 = land.fraction.sum() * (land.cell_m / 1000.0) ** 2
    region_density = 12 / land_km2
    manhattan_density = np.mean(counts) / 59.0
    # Manhattan is ~5 % of the land and gets ~12 % of the vertiports (its share of the people).
    assert np.mean(counts) >= 1.0 and max(counts) >= 2
    assert manhattan_density > 2.0 * region_density


def test_same_seed_same_map():
    scenario = load_scenario(PROJECT / "scenarios" / "bayarea")
    a = build_map(scenario, np.random.default_rng(4))
    b = build_map(scenario, np.random.default_rng(4))
    c = build_map(scenario, np.random.default_rng(5))
    assert np.array_equal(a.x, b.x) and not np.array_equal(a.x, c.x)
