import numpy as np
import pyproj
import pytest

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import load_region, region_from_mapping

# Real places each square must hold (lon, lat of their centres).
NYC_PLACES = {
    "Manhattan": (-73.9712, 40.7831), "Brooklyn": (-73.9442, 40.6782),
    "Queens": (-73.7949, 40.7282), "The Bronx": (-73.8648, 40.8448),
    "Jersey City": (-74.0776, 40.7282), "Newark": (-74.1724, 40.7357),
}
BAY_PLACES = {
    "San Francisco": (-122.4194, 37.7749), "Oakland": (-122.2711, 37.8044),
    "Berkeley": (-122.2727, 37.8716), "San Jose": (-121.8863, 37.3382),
    "Palo Alto": (-122.1430, 37.4419), "Fremont": (-121.9886, 37.5485),
    "San Rafael": (-122.5311, 37.9735), "Walnut Creek": (-122.0652, 37.9101),
}


@pytest.mark.parametrize(("name", "side_km", "places"),
                         [("nyc", 40.0, NYC_PLACES), ("bayarea", 120.0, BAY_PLACES)])
def test_square_holds_the_named_places(name, side_km, places):
    region = load_region(name)
    assert region.side_m == side_km * 1000.0
    for place, (lon, lat) in places.items():
        x, y = region.to_xy(lon, lat)
        # 1 km inside the edge at least: the place itself, not only its centre point, is in.
        assert 1000.0 < x < region.side_m - 1000.0, place
        assert 1000.0 < y < region.side_m - 1000.0, place


@pytest.mark.parametrize("name", ["nyc", "bayarea"])
def test_round_trip_is_exact_to_a_metre(name):
    region = load_region(name)
    rng = np.random.default_rng(3)
    x = rng.uniform(0, region.side_m, 5000)
    y = rng.uniform(0, region.side_m, 5000)
    lon, lat = region.to_lonlat(x, y)
    x2, y2 = region.to_xy(lon, lat)
    assert np.max(np.hypot(x2 - x, y2 - y)) < 1e-3  # mm, far below the 1 m requirement


@pytest.mark.parametrize("name", ["nyc", "bayarea"])
def test_frame_is_the_utm_projection_shifted(name):
    region = load_region(name)
    utm = pyproj.Transformer.from_crs("EPSG:4326", region.crs, always_xy=True)
    lon, lat = -73.99 if name == "nyc" else -122.3, 40.75 if name == "nyc" else 37.8
    e, n = utm.transform(lon, lat)
    x, y = region.to_xy(lon, lat)
    assert x == pytest.approx(e + region.net_offset[0], abs=1e-6)
    assert y == pytest.approx(n + region.net_offset[1], abs=1e-6)
    # the frame's centre is the declared centre
    cx, cy = region.to_xy(region.centre_lon, region.centre_lat)
    assert (cx, cy) == pytest.approx((region.side_m / 2, region.side_m / 2), abs=1e-6)
    assert "+proj=utm" in region.proj_parameter and "+type=crs" not in region.proj_parameter


def test_unknown_region_names_the_value(tmp_path):
    with pytest.raises(InputError, match="atlantis.*no such region"):
        load_region("atlantis")


GOOD = dict(name="t", title="T", centre_lon=0.0, centre_lat=45.0, side_km=10.0,
            crs="EPSG:32631", cell_m=500.0)


@pytest.mark.parametrize(("change", "match"), [
    ({"colour": "red"}, "colour.*unknown key"),
    ({"side_km": "ten"}, "side_km.*must be a float"),
    ({"side_km": -1.0}, "side_km.*> 0"),
    ({"cell_m": 2000.0}, "cell_m.*at most 1 km"),
    ({"cell_m": 300.0}, "cell_m.*divide"),
    ({"crs": "EPSG:4326"}, "crs.*projected"),
    ({"crs": "EPSG:999999"}, "crs.*not a CRS"),
    ({"centre_lat": 95.0}, "centre_lat"),
])
def test_bad_region_definitions(change, match):
    data = {**GOOD, **change}
    with pytest.raises(InputError, match=match):
        region_from_mapping(data, source="region.toml")


def test_missing_region_key():
    data = dict(GOOD)
    del data["crs"]
    with pytest.raises(InputError, match="crs.*missing"):
        region_from_mapping(data, source="region.toml")
