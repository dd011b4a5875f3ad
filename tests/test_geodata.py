"""The committed geographic data: real crossings and the waterways GSHHG misses.

``networks/<region>/waterways.toml`` lists water that the GSHHG shoreline (roaring-landmask)
fills in, as centre lines with widths; ``crossings.toml`` lists the real bridges and tunnels.
These tests check the data against GSHHG itself, carving the waterways here (self-contained, not
through the project's land module): every crossing lands on land at both ends and spans water in
between, and the carving separates the land masses it must (Manhattan and Alameda are islands,
the Carquinez Strait divides the North Bay from Contra Costa, ...).
"""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

import numpy as np
import pytest

roaring_landmask = pytest.importorskip("roaring_landmask")

import shapely  # noqa: E402
from scipy import ndimage  # noqa: E402
from shapely.geometry import LineString  # noqa: E402

from atnp_sumo.maps.regions import load_region  # noqa: E402

NETWORKS = Path(__file__).resolve().parents[1] / "networks"
REGIONS = ("nyc", "bayarea")
#: [m] the most a waterway centre line may go between two points
MAX_WATERWAY_STEP_M = 520.0
#: [m] spacing of the samples along a crossing
CROSSING_SAMPLE_M = 10.0


@cache
def _landmask():
    return roaring_landmask.RoaringLandmask.new()


def _toml(region: str, name: str) -> dict:
    return tomllib.loads((NETWORKS / region / name).read_text(encoding="utf-8"))


@cache
def _waterways(region: str) -> tuple[dict, ...]:
    return tuple(_toml(region, "waterways.toml").get("waterway", []))


@cache
def _crossings(region: str) -> tuple[dict, ...]:
    return tuple(_toml(region, "crossings.toml").get("crossing", []))


@cache
def _water(region: str):
    """The carved waterways as one prepared geometry in the region frame (metres)."""
    reg = load_region(region)
    parts = []
    for w in _waterways(region):
        p = np.asarray(w["path"], float)
        x, y = reg.to_xy(p[:, 0], p[:, 1])
        parts.append(LineString(np.column_stack([x, y])).buffer(float(w["width_m"]) / 2.0))
    geometry = shapely.union_all(parts)
    shapely.prepare(geometry)
    return geometry


def _is_land(region: str, lon, lat) -> np.ndarray:
    """GSHHG land minus the carved waterways."""
    lon = np.ascontiguousarray(np.ravel(lon), dtype=float)
    lat = np.ascontiguousarray(np.ravel(lat), dtype=float)
    land = np.asarray(_landmask().contains_many(lon, lat), dtype=bool)
    x, y = load_region(region).to_xy(lon, lat)
    land &= ~shapely.contains_xy(_water(region), x, y)
    return land


def _components(region: str, lon0: float, lat0: float, lon1: float, lat1: float, step_m: float):
    """Land raster of a lon/lat box at about step_m, labelled with 8-connectivity.

    Returns (labels, at) where at(lon, lat) gives the label of the cell holding that point.
    """
    lat_c = 0.5 * (lat0 + lat1)
    dlat = step_m / 111_320.0
    dlon = step_m / (111_320.0 * np.cos(np.radians(lat_c)))
    lons = np.arange(lon0, lon1, dlon)
    lats = np.arange(lat0, lat1, dlat)
    glon, glat = np.meshgrid(lons, lats)
    land = _is_land(region, glon, glat).reshape(glon.shape)
    labels, _ = ndimage.label(land, structure=np.ones((3, 3), dtype=int))

    def at(lon: float, lat: float) -> int:
        i = int(round((lat - lat0) / dlat))
        j = int(round((lon - lon0) / dlon))
        return int(labels[i, j])

    return labels, at, dlon, dlat


def _border_labels(labels: np.ndarray) -> set[int]:
    edge = np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]])
    return set(edge[edge > 0].tolist())


# ---- the files ---------------------------------------------------------------------------------


@pytest.mark.parametrize("region", REGIONS)
def test_waterways_parse(region):
    reg = load_region(region)
    west, south, east, north = reg.lonlat_bounds
    names = set()
    for w in _waterways(region):
        assert set(w) == {"name", "width_m", "path"}, w.get("name")
        name = w["name"]
        assert isinstance(name, str) and name and name not in names, name
        names.add(name)
        assert isinstance(w["width_m"], int | float) and 20 <= w["width_m"] <= 5000, name
        p = np.asarray(w["path"], float)
        assert p.ndim == 2 and p.shape[1] == 2 and len(p) >= 2, name
        # near the square (a waterway may run on past its edge)
        assert np.all((p[:, 0] > west - 0.2) & (p[:, 0] < east + 0.2)), name
        assert np.all((p[:, 1] > south - 0.2) & (p[:, 1] < north + 0.2)), name
        x, y = reg.to_xy(p[:, 0], p[:, 1])
        step = np.hypot(np.diff(x), np.diff(y))
        assert step.max() <= MAX_WATERWAY_STEP_M, (name, float(step.max()))
    assert names, "no waterways"


@pytest.mark.parametrize("region", REGIONS)
def test_crossings_parse_and_lie_in_the_square(region):
    reg = load_region(region)
    names = set()
    for c in _crossings(region):
        assert set(c) == {"name", "kind", "road", "path"}, c.get("name")
        name = c["name"]
        assert isinstance(name, str) and name and name not in names, name
        names.add(name)
        assert c["kind"] in ("bridge", "tunnel"), name
        assert c["road"] in ("freeway", "arterial"), name
        p = np.asarray(c["path"], float)
        assert p.ndim == 2 and p.shape[1] == 2 and len(p) >= 2, name
        x, y = reg.to_xy(p[:, 0], p[:, 1])
        assert np.all((x > 0) & (x < reg.side_m) & (y > 0) & (y < reg.side_m)), name
        length = np.hypot(np.diff(x), np.diff(y)).sum()
        assert 100.0 < length < 20_000.0, (name, float(length))
    assert len(names) >= 15


@pytest.mark.parametrize(("region", "expected"), [
    ("nyc", {"George Washington Bridge", "Lincoln Tunnel", "Holland Tunnel", "Brooklyn Bridge",
             "Manhattan Bridge", "Williamsburg Bridge", "Ed Koch Queensboro Bridge",
             "Queens-Midtown Tunnel", "Hugh L. Carey Tunnel (Brooklyn-Battery)",
             "Verrazzano-Narrows Bridge", "Bayonne Bridge", "Bronx-Whitestone Bridge",
             "Throgs Neck Bridge", "Pulaski Skyway", "Kosciuszko Bridge", "Pulaski Bridge"}),
    ("bayarea", {"Golden Gate Bridge", "San Francisco-Oakland Bay Bridge",
                 "San Mateo-Hayward Bridge", "Dumbarton Bridge", "Richmond-San Rafael Bridge",
                 "Carquinez Bridge", "Benicia-Martinez Bridge", "Antioch Bridge", "Posey Tube",
                 "Webster Tube", "Park Street Bridge", "High Street Bridge"}),
])
def test_the_major_crossings_are_listed(region, expected):
    assert expected <= {c["name"] for c in _crossings(region)}


# ---- crossings against the land mask ---------------------------------------------------------


@pytest.mark.parametrize("region", REGIONS)
def test_every_crossing_lands_on_land_and_spans_water(region):
    reg = load_region(region)
    bad = []
    for c in _crossings(region):
        p = np.asarray(c["path"], float)
        x, y = reg.to_xy(p[:, 0], p[:, 1])
        line = LineString(np.column_stack([x, y]))
        d = np.linspace(0.0, line.length, max(3, int(line.length / CROSSING_SAMPLE_M)))
        pts = shapely.get_coordinates(shapely.line_interpolate_point(line, d))
        lon, lat = reg.to_lonlat(pts[:, 0], pts[:, 1])
        land = _is_land(region, lon, lat)
        if not (land[0] and land[-1]):
            bad.append(f"{c['name']}: an end is in water")
        if land[1:-1].all():
            bad.append(f"{c['name']}: no water under it")
    assert not bad, bad


# ---- land masses that the carving must separate -----------------------------------------------


def test_manhattan_is_an_island():
    # 50 m cells over Manhattan and every land mass around it.
    labels, at, dlon, dlat = _components("nyc", -74.17, 40.56, -73.86, 40.915, 50.0)
    places = {"Midtown": (-73.985, 40.758), "Inwood": (-73.921, 40.868),
              "Battery": (-74.014, 40.705), "East Harlem": (-73.940, 40.797)}
    manhattan = at(*places["Midtown"])
    assert manhattan > 0
    for place, ll in places.items():
        assert at(*ll) == manhattan, place
    others = {"the Bronx": (-73.90, 40.85), "Jersey City": (-74.07, 40.72),
              "Long Island City": (-73.94, 40.745), "Brooklyn": (-73.95, 40.65),
              "Staten Island": (-74.15, 40.58), "Randalls Island": (-73.922, 40.793),
              "Roosevelt Island": (-73.951, 40.762), "Marble Hill": (-73.909, 40.876)}
    for place, ll in others.items():
        label = at(*ll)
        assert label > 0, f"{place} is not land"
        assert label != manhattan, f"Manhattan is joined to {place}"
    assert manhattan not in _border_labels(labels)
    # Its area stays close to the real 59 km2 (the carving neither leaves nor eats much).
    cell_km2 = (dlon * 111.32 * np.cos(np.radians(40.74))) * (dlat * 111.32)
    area = (labels == manhattan).sum() * cell_km2
    assert 50.0 < area < 66.0, area


def test_staten_island_is_an_island():
    labels, at, _, _ = _components("nyc", -74.30, 40.47, -73.98, 40.68, 50.0)
    island = at(-74.15, 40.58)
    assert island > 0
    for place, ll in {"Bayonne": (-74.115, 40.665), "Elizabeth": (-74.215, 40.66),
                      "Perth Amboy": (-74.27, 40.51), "Bay Ridge": (-74.03, 40.63)}.items():
        assert at(*ll) not in (0, island), place
    assert island not in _border_labels(labels)


def test_the_hackensack_and_passaic_divide_the_meadowlands():
    _, at, _, _ = _components("nyc", -74.20, 40.70, -74.00, 40.80, 50.0)
    jersey_city, kearny, newark = at(-74.06, 40.73), at(-74.125, 40.765), at(-74.175, 40.74)
    assert 0 not in (jersey_city, kearny, newark)
    assert len({jersey_city, kearny, newark}) == 3


def test_alameda_is_an_island():
    labels, at, dlon, dlat = _components("bayarea", -122.36, 37.70, -122.17, 37.84, 25.0)
    alameda = at(-122.26, 37.765)
    assert alameda > 0
    assert at(-122.285, 37.78) == alameda  # the West End
    for place, ll in {"Oakland": (-122.27, 37.80), "Fruitvale": (-122.225, 37.775),
                      "Bay Farm Island": (-122.245, 37.735)}.items():
        assert at(*ll) not in (0, alameda), place
    assert alameda not in _border_labels(labels)
    cell_km2 = (dlon * 111.32 * np.cos(np.radians(37.77))) * (dlat * 111.32)
    area = (labels == alameda).sum() * cell_km2
    assert 12.0 < area < 30.0, area


def test_the_bay_separates_its_shores():
    # (Alameda's 130 m Tidal Canal needs finer cells than these: see the test above.)
    _, at, _, _ = _components("bayarea", -122.56, 37.70, -122.14, 37.99, 100.0)
    shores = {"San Francisco": (-122.42, 37.77), "Oakland": (-122.27, 37.80),
              "Sausalito": (-122.485, 37.855), "Yerba Buena Island": (-122.366, 37.811),
              "Tiburon": (-122.455, 37.875)}
    labels = {place: at(*ll) for place, ll in shores.items()}
    assert 0 not in labels.values(), labels
    # Sausalito and Tiburon are both Marin; every other pair is apart.
    assert labels["Sausalito"] == labels["Tiburon"]
    del labels["Tiburon"]
    assert len(set(labels.values())) == len(labels), labels


def test_the_carquinez_strait_and_suisun_bay_divide_north_from_south():
    _, at, _, _ = _components("bayarea", -122.32, 37.98, -121.86, 38.16, 100.0)
    north = {at(-122.24, 38.10), at(-122.16, 38.06)}  # Vallejo, Benicia
    south = {at(-122.22, 38.05), at(-122.13, 38.015), at(-121.95, 38.03)}  # Crockett, Martinez,
    assert 0 not in north | south                                            # Bay Point
    assert not north & south


def test_sherman_island_is_an_island():
    labels, at, _, _ = _components("bayarea", -121.92, 37.97, -121.62, 38.20, 100.0)
    sherman = at(-121.75, 38.05)
    assert sherman > 0
    for place, ll in {"Antioch": (-121.80, 38.005), "Rio Vista": (-121.70, 38.16),
                      "Collinsville": (-121.85, 38.085)}.items():
        assert at(*ll) not in (0, sherman), place
    assert sherman not in _border_labels(labels)
