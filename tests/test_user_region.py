"""Regions of a user's own network: rectangles placed by SUMO's netOffset (no SUMO needed)."""

from __future__ import annotations

import tomllib

import numpy as np
import pyproj
import pytest

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import region_from_mapping

UTM32 = "+proj=utm +zone=32 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
RECT = dict(name="m", title="M", centre_lon=11.58, centre_lat=48.11, width_km=12.0,
            height_km=8.0, crs=UTM32, cell_m=500.0, net_offset=[-686000.0, -5328000.0])


def test_a_rectangle_placed_by_its_net_offset():
    region = region_from_mapping(RECT, source="region.toml")
    assert region.origin == (686000.0, 5328000.0)  # exactly -netOffset, not via the centre
    assert (region.width_m, region.height_m, region.grid_shape) == (12000.0, 8000.0, (16, 24))
    assert region.effective_side_m == pytest.approx(np.sqrt(12000.0 * 8000.0))
    assert region.contains([11999.0, 12001.0, 100.0], [7999.0, 10.0, 8001.0]).tolist() == [
        True, False, False]
    # the frame is the projection shifted by the offset, both ways
    to_utm = pyproj.Transformer.from_crs("EPSG:4326", UTM32, always_xy=True)
    lon, lat = region.to_lonlat(3000.0, 7000.0)
    e, n = to_utm.transform(lon, lat)
    assert (e - 686000.0, n - 5328000.0) == pytest.approx((3000.0, 7000.0), abs=1e-6)
    west, south, east, north = region.lonlat_bounds
    corner_lon, corner_lat = region.to_lonlat(12000.0, 8000.0)
    assert west < corner_lon <= east and south < corner_lat <= north


def test_a_square_is_what_it_was():
    square = dict(name="t", title="T", centre_lon=0.0, centre_lat=45.0, side_km=10.0,
                  crs="EPSG:32631", cell_m=500.0)
    region = region_from_mapping(square, source="region.toml")
    assert region.y_side_m is None and region.frame_origin is None and region.net_file is None
    assert region.height_m == region.width_m == 10000.0 == region.effective_side_m
    assert region.grid_shape == (20, 20)


@pytest.mark.parametrize(("change", "match"), [
    ({"side_km": 10.0}, "side_km.*not both"),
    ({"height_km": 7.9}, "cell_m.*divide"),
    ({"net_offset": [1.0]}, "net_offset.*two finite numbers"),
    ({"net_offset": "0,0"}, "net_offset.*must be a list"),
    ({"width_km": 0.0}, "width_km.*> 0"),
])
def test_bad_rectangles(change, match):
    with pytest.raises(InputError, match=match):
        region_from_mapping({**RECT, **change}, source="region.toml")


def test_plan_region_rounds_the_boundary_up_to_whole_cells():
    from atnp_sumo.maps.usernet import plan_region

    plan = plan_region(name="m", title="M", net_file="x.net.xml", net_offset=(-686000.0,
                       -5328000.0), conv_boundary=(0.0, 0.0, 12000.4, 7800.0), proj=UTM32,
                       source="x.net.xml")
    assert (plan.width_m, plan.height_m, plan.cell_m) == (12500.0, 8000.0, 500.0)
    small = plan_region(name="s", title="S", net_file="x", net_offset=(-686000.0, -5328000.0),
                        conv_boundary=(0.0, 0.0, 1610.0, 1380.0), proj=UTM32, source="x")
    assert small.cell_m == 100.0 and (small.width_m, small.height_m) == (1700.0, 1400.0)
    region = region_from_mapping(tomllib.loads(plan.toml("x")), source="region.toml")
    assert region.origin == (686000.0, 5328000.0) and region.grid_shape == (16, 25)
    with pytest.raises(InputError, match="start below 0"):
        plan_region(name="n", title="N", net_file="x", net_offset=(0.0, 0.0),
                    conv_boundary=(-50.0, 0.0, 100.0, 100.0), proj=UTM32, source="x")


def test_rectangular_land_masks_round_trip(tmp_path):
    from atnp_sumo.maps.geonames import landmasses
    from atnp_sumo.maps.land import LandGrid

    mask = np.zeros((8, 12), dtype=bool)
    mask[:, :5] = True  # two landmasses split by a channel
    mask[:, 7:] = True
    grid = LandGrid(np.ones((4, 6)), 200.0, mask, 100.0)
    grid.save(tmp_path / "land.npz")
    back = LandGrid.load(tmp_path / "land.npz")
    assert (back.mask == mask).all()
    assert back.is_land([50.0, 650.0, 1150.0, 1250.0], [50.0, 50.0, 750.0, 50.0]).tolist() == [
        True, False, True, False]
    labels, label_at = landmasses(mask, 100.0, 200.0)
    assert labels.shape == (4, 6)
    assert len(set(labels[:, 0])) == 1 and labels[0, 0] != labels[0, 5]
    assert label_at(np.array([50.0]), np.array([50.0]))[0] == labels[0, 0]


def test_vertiport_roads_keep_off_motorways_trunks_ramps_and_fast_roads(tmp_path):
    import numpy as np

    from atnp_sumo.sumo.usernet import keep_off_motorways

    edges = {  # id: (type, lane speed [m/s])
        "street": ("highway.residential", 13.9),
        "arterial": ("highway.primary", 16.7),
        "trunk": ("highway.trunk", 22.2),
        "ramp_second": ("highway.primary|highway.motorway_link", 16.7),
        "ramp_first": ("highway.motorway_link|highway.primary", 16.7),
        "fast_primary": ("highway.primary", 30.0),  # typed, but faster than 90 km/h
        "fast_untyped": ("", 30.0),
        "slow_untyped": ("", 13.9),
    }
    body = "".join(f'<edge id="{name}" type="{kind}"><lane id="{name}_0" speed="{speed}"/>'
                   f'</edge>' for name, (kind, speed) in edges.items())
    net = tmp_path / "n.net.xml"
    net.write_text(f'<net><edge id=":j0" function="internal"><lane id=":j0_0" speed="5"/>'
                   f'</edge>{body}</net>')
    keep = keep_off_motorways(net)
    names = list(edges)
    assert dict(zip(names, keep(np.array(names)).tolist(), strict=True)) == {
        "street": True, "arterial": True, "trunk": False, "ramp_second": False,
        "ramp_first": False, "fast_primary": False, "fast_untyped": False,
        "slow_untyped": True}


def test_a_sumocfg_may_use_sumos_synonyms_and_clock_times(tmp_path):
    from atnp_sumo.sumo.usernet import read_user_config, sumo_seconds

    for name in ("city.net.xml", "cars.rou.xml", "shapes.add.xml"):
        (tmp_path / name).write_text("<x/>")
    cfg = tmp_path / "city.sumocfg"
    cfg.write_text('<configuration><input><net value="city.net.xml"/>'
                   '<routes value="cars.rou.xml"/><additional value="shapes.add.xml"/>'
                   '</input><time><begin value="08:00:00"/></time></configuration>')
    user = read_user_config(cfg)
    assert user.net_file == (tmp_path / "city.net.xml").resolve()
    assert [p.name for p in user.route_files] == ["cars.rou.xml"]
    assert [p.name for p in user.additional_files] == ["shapes.add.xml"]
    assert sumo_seconds(user.options["begin"]) == 8 * 3600.0
    assert sumo_seconds("1:00:00:30") == 86_430.0 and sumo_seconds("12.5") == 12.5
    import pytest

    with pytest.raises(ValueError):
        sumo_seconds("8:00")
