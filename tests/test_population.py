import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from atnp_sumo.errors import InputError
from atnp_sumo.maps.geonames import (
    FOOTPRINT_DENSITY,
    Places,
    footprint_radius_m,
    nest_places,
    spread_people,
)
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.regions import load_region


def places(rows):
    name, x, y, pop, group = zip(*rows, strict=True)
    return Places(np.array(name), np.array(x, float), np.array(y, float), np.array(pop, float),
                  np.array(group))


def test_footprint_radius_matches_the_density():
    r = footprint_radius_m(np.array([FOOTPRINT_DENSITY * np.pi]))  # pi km^2 -> 1 km
    assert r[0] == pytest.approx(1000.0)


def test_nested_places_are_not_counted_twice():
    # A city of 1 M (footprint ~8 km), two boroughs inside, a neighbourhood inside one borough,
    # a separate town far away, and a town of another state right next to the city.
    ps = places([
        ("City", 0, 0, 1_000_000, "US/A"),
        ("North", 0, 3000, 400_000, "US/A"),
        ("South", 0, -3000, 300_000, "US/A"),
        ("Hood", 200, 3300, 100_000, "US/A"),  # central to North, not to City
        ("Far Town", 60_000, 0, 200_000, "US/A"),
        ("Across", 4000, 0, 150_000, "US/B"),  # inside City's footprint, other state
    ])
    parent, own = nest_places(ps)
    names = list(ps.name)
    assert [names[p] if p >= 0 else None for p in parent] == [
        None, "City", "City", "North", None, None]
    # Every root counted once: 1 M + 200 k + 150 k; nobody twice.
    assert own.sum() == pytest.approx(1_350_000)
    assert own[names.index("City")] == pytest.approx(300_000)   # 1 M - 400 k - 300 k
    assert own[names.index("North")] == pytest.approx(300_000)  # 400 k - its 100 k hood
    assert own[names.index("Hood")] == pytest.approx(100_000)


def test_children_claiming_more_than_their_parent_are_scaled_to_fit():
    ps = places([
        ("City", 0, 0, 500_000, "US/A"),
        ("East", 1500, 0, 400_000, "US/A"),
        ("West", -1500, 0, 300_000, "US/A"),
    ])
    parent, own = nest_places(ps)
    assert list(parent) == [-1, 0, 0]
    assert own.sum() == pytest.approx(500_000)
    assert own[0] == 0.0
    assert own[1] / own[2] == pytest.approx(4 / 3)


def test_spread_conserves_people_on_land_and_keeps_them_off_water():
    shape, cell = (40, 40), 500.0
    land = np.ones(shape)
    land[:, 20:] = 0.0  # the east half is water
    grid = spread_people(shape, cell, np.array([9000.0]), np.array([10000.0]),
                         np.array([50_000.0]), np.array([3000.0]), land)
    assert grid.sum() == pytest.approx(50_000.0)
    assert grid[:, 20:].sum() == 0.0
    # spread, not a point: the place covers many cells, densest near its centre
    assert np.count_nonzero(grid) > 20
    assert np.unravel_index(np.argmax(grid), shape) in {(19, 17), (20, 17), (19, 18), (20, 18)}


def test_spread_keeps_only_the_share_inside_the_grid():
    shape, cell = (20, 20), 500.0
    grid = spread_people(shape, cell, np.array([0.0]), np.array([5000.0]), np.array([1000.0]),
                         np.array([2000.0]), np.ones(shape))
    assert 400.0 < grid.sum() < 600.0  # a place on the west edge keeps about half its people


# The embedded default, as committed.
NYC_FOUR_BOROUGHS = Polygon([  # rough outline of Manhattan, the Bronx, Queens and Brooklyn
    (-74.019, 40.700), (-74.012, 40.760), (-73.960, 40.830), (-73.928, 40.880),
    (-73.910, 40.915), (-73.780, 40.890), (-73.790, 40.800), (-73.700, 40.755),
    (-73.740, 40.600), (-73.940, 40.570), (-74.030, 40.580), (-74.040, 40.620),
    (-74.020, 40.680),
])


@pytest.mark.parametrize(("name", "low", "high"), [("nyc", 9e6, 14e6),
                                                     ("bayarea", 5.5e6, 8.5e6)])
def test_embedded_totals_are_plausible(name, low, high):
    region = load_region(name)
    grid = PopulationGrid.load(region.directory / "population.npz")
    assert low <= grid.total <= high
    assert grid.cell_m <= 1000.0 and grid.shape == (region.cells_per_side,) * 2
    assert "GeoNames" in grid.source


def test_densest_nyc_cells_lie_in_the_four_boroughs():
    region = load_region("nyc")
    grid = PopulationGrid.load(region.directory / "population.npz")
    cx, cy = grid.cell_centres()
    top = grid.people >= np.quantile(grid.people, 0.95)
    lon, lat = region.to_lonlat(cx[top], cy[top])
    inside = np.mean([NYC_FOUR_BOROUGHS.contains(Point(a, b)) for a, b in zip(lon, lat,
                                                                               strict=True)])
    assert inside > 0.7


def test_population_file_errors(tmp_path):
    with pytest.raises(InputError, match="population file not found"):
        PopulationGrid.load(tmp_path / "missing.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="bad.npz.*not a population grid"):
        PopulationGrid.load(bad)


def test_grid_round_trip(tmp_path):
    grid = PopulationGrid(np.arange(12.0).reshape(3, 4), 250.0, 10.0, 20.0, "EPSG:32618", "t")
    grid.save(tmp_path / "g.npz")
    back = PopulationGrid.load(tmp_path / "g.npz")
    assert np.array_equal(back.people, grid.people) and back.x0 == 10.0 and back.cell_m == 250.0
    row, col = back.cell_of(np.array([10.0, 1009.9, 0.0]), np.array([20.0, 760.0, 0.0]))
    assert list(row) == [0, 2, -1] and list(col) == [0, 3, -1]
