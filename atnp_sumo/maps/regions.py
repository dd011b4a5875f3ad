"""Regions: a square of a real city in a projected CRS, and every lon/lat <-> metre conversion.

The region frame is the projected CRS (a UTM zone) shifted so that the square's south-west corner
is the origin: ``x = easting - easting0``, ``y = northing - northing0``, both in metres, with the
square spanning ``[0, side_m] x [0, side_m]``. This is exactly SUMO's convention for a network with
``netOffset = (-easting0, -northing0)`` and the same ``projParameter``, so the SUMO network
coordinates and the region frame are one and the same.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
import pyproj

from atnp_sumo.errors import InputError, read_toml

#: Where the committed region folders live when running from a checkout (or an editable install).
DEFAULT_NETWORKS_DIR = Path(__file__).resolve().parents[2] / "networks"

_REGION_KEYS = {
    "name": str,
    "title": str,
    "centre_lon": float,
    "centre_lat": float,
    "side_km": float,
    "crs": str,
    "cell_m": float,
}


@dataclass(frozen=True)
class Region:
    """A square region of ``side_m`` metres centred on (``centre_lon``, ``centre_lat``)."""

    name: str
    title: str
    centre_lon: float  # [deg]
    centre_lat: float  # [deg]
    side_m: float  # [m]
    crs: str  # projected CRS, e.g. "EPSG:32618"
    cell_m: float  # [m] population grid cell side
    directory: Path | None = field(default=None, compare=False)

    @cached_property
    def _to_projected(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    @cached_property
    def _to_geographic(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    @cached_property
    def origin(self) -> tuple[float, float]:
        """Projected (easting, northing) of the square's south-west corner [m]."""
        e, n = self._to_projected.transform(self.centre_lon, self.centre_lat)
        return (float(e) - self.side_m / 2.0, float(n) - self.side_m / 2.0)

    @property
    def net_offset(self) -> tuple[float, float]:
        """SUMO's ``netOffset``: added to projected coordinates to get network coordinates."""
        return (-self.origin[0], -self.origin[1])

    @cached_property
    def proj_parameter(self) -> str:
        """The CRS as a PROJ string, the form SUMO's ``<location projParameter=...>`` takes."""
        with warnings.catch_warnings():
            # A UTM zone loses nothing as a PROJ string; pyproj warns for every CRS regardless.
            warnings.simplefilter("ignore", UserWarning)
            text = pyproj.CRS(self.crs).to_proj4()
        return " ".join(part for part in text.split() if part != "+type=crs")

    def to_xy(self, lon, lat):
        """Longitude/latitude [deg] -> region-frame x/y [m]. Scalars or arrays."""
        e, n = self._to_projected.transform(np.asarray(lon, float), np.asarray(lat, float))
        return e - self.origin[0], n - self.origin[1]

    def to_lonlat(self, x, y):
        """Region-frame x/y [m] -> longitude/latitude [deg]. Scalars or arrays."""
        x = np.asarray(x, float) + self.origin[0]
        y = np.asarray(y, float) + self.origin[1]
        return self._to_geographic.transform(x, y)

    def contains(self, x, y):
        """True where the frame point lies inside the square."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return (x >= 0.0) & (x <= self.side_m) & (y >= 0.0) & (y <= self.side_m)

    @cached_property
    def lonlat_bounds(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) [deg] of a box that holds the whole square."""
        t = np.linspace(0.0, self.side_m, 41)
        edge_x = np.concatenate([t, np.full_like(t, self.side_m), t[::-1], np.zeros_like(t)])
        edge_y = np.concatenate([np.zeros_like(t), t, np.full_like(t, self.side_m), t[::-1]])
        lon, lat = self.to_lonlat(edge_x, edge_y)
        return (float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max()))

    @property
    def cells_per_side(self) -> int:
        return int(round(self.side_m / self.cell_m))


def region_from_mapping(data: dict, *, source: str | Path, directory: Path | None = None) -> Region:
    """Build a Region from a parsed ``region.toml``, checking every key and its type."""
    for key in data:
        if key not in _REGION_KEYS:
            raise InputError(f"unknown key (expected one of {sorted(_REGION_KEYS)})",
                             file=source, key=key, value=data[key])
    values = {}
    for key, kind in _REGION_KEYS.items():
        if key not in data:
            raise InputError("missing key", file=source, key=key, value=None)
        value = data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise InputError(f"must be a {kind.__name__}", file=source, key=key, value=value)
        values[key] = value
    if not -180.0 <= values["centre_lon"] <= 180.0:
        raise InputError("must be in [-180, 180]", file=source, key="centre_lon",
                         value=values["centre_lon"])
    if not -84.0 <= values["centre_lat"] <= 84.0:
        raise InputError("must be in [-84, 84]", file=source, key="centre_lat",
                         value=values["centre_lat"])
    if not (math.isfinite(values["side_km"]) and values["side_km"] > 0):
        raise InputError("must be > 0", file=source, key="side_km", value=values["side_km"])
    if not (math.isfinite(values["cell_m"]) and 0 < values["cell_m"] <= 1000.0):
        raise InputError("must be in (0, 1000] (cells of at most 1 km)", file=source,
                         key="cell_m", value=values["cell_m"])
    side_m = values["side_km"] * 1000.0
    if abs(side_m / values["cell_m"] - round(side_m / values["cell_m"])) > 1e-9:
        raise InputError("must divide the side evenly", file=source, key="cell_m",
                         value=values["cell_m"])
    try:
        crs = pyproj.CRS(values["crs"])
    except pyproj.exceptions.CRSError:
        raise InputError("not a CRS pyproj knows", file=source, key="crs",
                         value=values["crs"]) from None
    if not crs.is_projected:
        raise InputError("must be a projected CRS in metres (e.g. a UTM zone)", file=source,
                         key="crs", value=values["crs"])
    return Region(
        name=values["name"],
        title=values["title"],
        centre_lon=values["centre_lon"],
        centre_lat=values["centre_lat"],
        side_m=side_m,
        crs=values["crs"],
        cell_m=values["cell_m"],
        directory=directory,
    )


def load_region(name: str, networks_dir: Path | None = None) -> Region:
    """Load ``<networks_dir>/<name>/region.toml`` (default: the checkout's ``networks/``)."""
    networks_dir = DEFAULT_NETWORKS_DIR if networks_dir is None else Path(networks_dir)
    directory = networks_dir / name
    path = directory / "region.toml"
    if not path.is_file():
        known = sorted(p.name for p in networks_dir.glob("*") if (p / "region.toml").is_file())
        raise InputError(f"no such region (known: {', '.join(known) or 'none'})",
                         file=path, key="region", value=name)
    data = read_toml(path)
    region = region_from_mapping(data, source=path, directory=directory)
    if region.name != name:
        raise InputError(f"does not match its folder name {name!r}", file=path, key="name",
                         value=region.name)
    return region
