"""The region of a user's own SUMO network: its frame, its grid, and its land and population.

The frame is the network's own: SUMO's network coordinates are projected coordinates plus the
``netOffset`` of its ``<location>``, so the region's south-west corner is ``-netOffset`` in the
network's projection, and the region spans ``[0, width] x [0, height]`` with ``width`` and
``height`` the network boundary's (``convBoundary``) east and north ends, rounded up to whole
population cells. A rectangle, unless the network is square.

Population and land are built the way the built-in regions' are (:mod:`atnp_sumo.maps.geonames`,
:mod:`atnp_sumo.maps.land`), on the rectangle: GeoNames places worldwide, nested and spread over
GSHHG land, or a population raster cropped to the region.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyproj

from atnp_sumo.errors import InputError

#: [m] population cell sides, the coarsest first; a region takes the coarsest that gives its
#: shorter side at least MIN_CELLS_PER_SIDE cells (the built-in regions: 500 m)
CELL_SIDES_M = (500.0, 250.0, 100.0, 50.0)
MIN_CELLS_PER_SIDE = 8
#: [m] the fine land mask's cell, per population cell (it must divide the population cell)
MASK_CELL_M = {500.0: 100.0, 250.0: 50.0, 100.0: 50.0, 50.0: 50.0}
#: [m] how far below 0 a network's boundary may start (netconvert's rounding) and still be
#: inside the region frame
BOUNDARY_SLACK_M = 1.0


@dataclass(frozen=True)
class RegionPlan:
    """What ``region.toml`` of a user's network says."""

    name: str
    title: str
    crs: str  # the network's projParameter, verbatim
    cell_m: float
    width_m: float
    height_m: float
    net_offset: tuple[float, float]
    centre_lon: float
    centre_lat: float
    net_file: str  # relative to the region folder where possible

    @property
    def mask_cell_m(self) -> float:
        return MASK_CELL_M[self.cell_m]

    def toml(self, source: str) -> str:
        """The text of ``region.toml`` (``source``: what it was derived from, for the header)."""
        def text(value: str) -> str:
            return json.dumps(value, ensure_ascii=False)  # a TOML basic string

        return "\n".join([
            f"# Derived by python -m atnp_sumo.scenario new from {source}:",
            "# the network's own frame (its <location>), never edited by hand.",
            f"name = {text(self.name)}",
            f"title = {text(self.title)}",
            f"centre_lon = {self.centre_lon!r}   # degrees east (WGS84), of the rectangle",
            f"centre_lat = {self.centre_lat!r}",
            f"width_km = {self.width_m / 1000.0!r}",
            f"height_km = {self.height_m / 1000.0!r}",
            f"crs = {text(self.crs)}   # the network's projParameter",
            f"cell_m = {self.cell_m!r}   # population grid cell side",
            f"net_offset = [{self.net_offset[0]!r}, {self.net_offset[1]!r}]   # its netOffset",
            f"net_file = {text(self.net_file)}   # relative to this folder",
            "",
        ])


def cell_side_for(short_side_m: float) -> float:
    for cell in CELL_SIDES_M:
        if short_side_m >= MIN_CELLS_PER_SIDE * cell:
            return cell
    return CELL_SIDES_M[-1]


def plan_region(*, name: str, title: str, net_file: str, net_offset: tuple[float, float],
                conv_boundary: tuple[float, float, float, float], proj: str,
                source: str | Path) -> RegionPlan:
    """The region of a network with this ``<location>`` (see the module docstring). Refuses a
    network whose coordinates start below 0 (the region frame starts at its origin) and one
    without extent."""
    xmin, ymin, xmax, ymax = conv_boundary
    if xmin < -BOUNDARY_SLACK_M or ymin < -BOUNDARY_SLACK_M:
        raise InputError("the network's coordinates start below 0 (convBoundary), and the "
                         "region frame starts at its origin: let netconvert move it (netconvert "
                         "-s NET -o NEW.net.xml, without --offset.disable-normalization)",
                         file=source, key="convBoundary", value=",".join(map(str, conv_boundary)))
    if not (xmax > 0 and ymax > 0):
        raise InputError("the network has no extent (convBoundary)", file=source,
                         key="convBoundary", value=",".join(map(str, conv_boundary)))
    cell = cell_side_for(min(xmax, ymax))
    width = max(1, math.ceil(xmax / cell - 1e-9)) * cell
    height = max(1, math.ceil(ymax / cell - 1e-9)) * cell
    origin = (-float(net_offset[0]), -float(net_offset[1]))
    to_lonlat = pyproj.Transformer.from_crs(pyproj.CRS(proj), "EPSG:4326", always_xy=True)
    lon, lat = to_lonlat.transform(origin[0] + width / 2.0, origin[1] + height / 2.0)
    if not (np.isfinite(lon) and np.isfinite(lat) and -84.0 <= lat <= 84.0):
        raise InputError("the network's centre is not a place on Earth in its projection "
                         "(or beyond 84 degrees of latitude)", file=source, key="netOffset",
                         value=",".join(map(str, net_offset)))
    return RegionPlan(name=name, title=title, crs=proj, cell_m=cell, width_m=width,
                      height_m=height, net_offset=(float(net_offset[0]), float(net_offset[1])),
                      centre_lon=round(float(lon), 7), centre_lat=round(float(lat), 7),
                      net_file=net_file)


def build_land(region, mask_cell_m: float):
    """The region's :class:`~atnp_sumo.maps.land.LandGrid` from GSHHG (no carved waterways:
    a user's region has no ``waterways.toml``)."""
    from atnp_sumo.maps.land import LandGrid, LandModel

    return LandGrid.build(LandModel(region, waterways=[]), region.cell_m, mask_cell_m)


def build_geonames_population(region, land):
    """GeoNames places near the region, nested and spread over its land (the built-in rules).
    Returns (grid, places, parent, residual)."""
    from atnp_sumo.maps.geonames import population_from_places, read_geonames_places

    places = read_geonames_places(region)
    if len(places) == 0:
        from atnp_sumo.maps.population import PopulationGrid

        return PopulationGrid.empty(region, "GeoNames: no place near"), places, None, None
    grid, parent, residual = population_from_places(region, places, land)
    return grid, places, parent, residual
