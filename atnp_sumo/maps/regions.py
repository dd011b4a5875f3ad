"""Regions: a square (or rectangle) of a real city in a projected CRS, and every lon/lat <-> metre
conversion.

The region frame is the projected CRS (a UTM zone) shifted so that the region's south-west corner
is the origin: ``x = easting - easting0``, ``y = northing - northing0``, both in metres, with the
square spanning ``[0, side_m] x [0, side_m]`` (a rectangle: ``[0, width_m] x [0, height_m]``).
This is exactly SUMO's convention for a network with ``netOffset = (-easting0, -northing0)`` and
the same ``projParameter``, so the SUMO network coordinates and the region frame are one and the
same.

The built-in regions are squares placed by their centre. A region made from a user's own SUMO
network (``python -m atnp_sumo.scenario new``, :mod:`atnp_sumo.maps.usernet`) is placed by the
network's ``netOffset`` instead (``net_offset``), may be a rectangle (``width_km``, ``height_km``)
and names its network (``net_file``, relative to the region's folder).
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
#: a user's network -> the region folder that keeps the arrays derived from it: never the user's
#: own folder, which is read and never written (see :func:`cache_folder`)
_CACHE_FOLDERS: dict[Path, Path] = {}


def cache_folder(net_path: str | Path) -> Path | None:
    """Where arrays derived from a network are cached: beside a built-in network (a region
    folder's own ``roads.net.xml.gz``), in the region folder of a user's network (registered
    when its region is loaded); None for any other network, which is read and never written
    beside (no cache)."""
    net_path = Path(net_path)
    registered = _CACHE_FOLDERS.get(net_path.resolve())
    if registered is not None:
        return registered
    if net_path.name == "roads.net.xml.gz" and (net_path.parent / "region.toml").is_file():
        return net_path.parent
    return None


#: keys of a region made from a user's network (each optional; see the module docstring)
_USER_REGION_KEYS = {
    "width_km": float,
    "height_km": float,
    "net_offset": list,
    "net_file": str,
}


@dataclass(frozen=True)
class Region:
    """A square region of ``side_m`` metres centred on (``centre_lon``, ``centre_lat``); with
    ``y_side_m`` a rectangle ``side_m`` wide and ``y_side_m`` tall, with ``frame_origin`` placed
    by its south-west corner's projected coordinates, with ``net_file`` on a user's network."""

    name: str
    title: str
    centre_lon: float  # [deg]
    centre_lat: float  # [deg]
    side_m: float  # [m]
    crs: str  # projected CRS, e.g. "EPSG:32618"
    cell_m: float  # [m] population grid cell side
    directory: Path | None = field(default=None, compare=False)
    #: [m] a rectangle's north-south extent (None: a square, ``side_m``)
    y_side_m: float | None = None
    #: [m] projected (easting, northing) of the south-west corner, when set exactly (a user's
    #: network: minus its netOffset); None: from the centre
    frame_origin: tuple[float, float] | None = None
    #: the region's road network when it is not the built-in ``roads.net.xml.gz``: a user's
    #: network, or one imported from their OpenStreetMap file (absolute)
    net_file: Path | None = field(default=None, compare=False)

    @property
    def width_m(self) -> float:
        return self.side_m

    @property
    def height_m(self) -> float:
        return self.side_m if self.y_side_m is None else self.y_side_m

    @property
    def grid_shape(self) -> tuple[int, int]:
        """(rows, columns) of the population grid: south to north, west to east."""
        return (int(round(self.height_m / self.cell_m)), int(round(self.width_m / self.cell_m)))

    @cached_property
    def _to_projected(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)

    @cached_property
    def _to_geographic(self) -> pyproj.Transformer:
        return pyproj.Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    @cached_property
    def origin(self) -> tuple[float, float]:
        """Projected (easting, northing) of the region's south-west corner [m]."""
        if self.frame_origin is not None:
            return (float(self.frame_origin[0]), float(self.frame_origin[1]))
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
        """True where the frame point lies inside the region."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        return (x >= 0.0) & (x <= self.width_m) & (y >= 0.0) & (y <= self.height_m)

    @cached_property
    def lonlat_bounds(self) -> tuple[float, float, float, float]:
        """(west, south, east, north) [deg] of a box that holds the whole region."""
        t = np.linspace(0.0, self.width_m, 41)
        u = np.linspace(0.0, self.height_m, 41)
        edge_x = np.concatenate([t, np.full_like(u, self.width_m), t[::-1], np.zeros_like(u)])
        edge_y = np.concatenate([np.zeros_like(t), u, np.full_like(t, self.height_m), u[::-1]])
        lon, lat = self.to_lonlat(edge_x, edge_y)
        return (float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max()))

    @property
    def cells_per_side(self) -> int:
        """Cells along the side of a square (a rectangle: :attr:`grid_shape`)."""
        return int(round(self.side_m / self.cell_m))

    @property
    def effective_side_m(self) -> float:
        """The side of the square of the region's area: its side, for a square. The paper's
        nominal rates are stated for a square side; a rectangle uses this."""
        return self.side_m if self.y_side_m is None else math.sqrt(self.width_m * self.height_m)


def region_from_mapping(data: dict, *, source: str | Path, directory: Path | None = None) -> Region:
    """Build a Region from a parsed ``region.toml``, checking every key and its type."""
    for key in data:
        if key not in _REGION_KEYS and key not in _USER_REGION_KEYS:
            raise InputError(f"unknown key (expected one of "
                             f"{sorted(_REGION_KEYS) + sorted(_USER_REGION_KEYS)})",
                             file=source, key=key, value=data[key])
    rectangle = "width_km" in data or "height_km" in data
    values = {}
    for key, kind in {**_REGION_KEYS, **_USER_REGION_KEYS}.items():
        if key not in data:
            optional = key in _USER_REGION_KEYS or (key == "side_km" and rectangle)
            if optional and not (rectangle and key in ("width_km", "height_km")):
                continue
            raise InputError("missing key", file=source, key=key, value=None)
        value = data[key]
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, kind) or isinstance(value, bool):
            raise InputError(f"must be a {kind.__name__}", file=source, key=key, value=value)
        values[key] = value
    if rectangle and "side_km" in values:
        raise InputError("give side_km (a square) or width_km and height_km (a rectangle), "
                         "not both", file=source, key="side_km", value=values["side_km"])
    if not -180.0 <= values["centre_lon"] <= 180.0:
        raise InputError("must be in [-180, 180]", file=source, key="centre_lon",
                         value=values["centre_lon"])
    if not -84.0 <= values["centre_lat"] <= 84.0:
        raise InputError("must be in [-84, 84]", file=source, key="centre_lat",
                         value=values["centre_lat"])
    sides = ("width_km", "height_km") if rectangle else ("side_km",)
    for key in sides:
        if not (math.isfinite(values[key]) and values[key] > 0):
            raise InputError("must be > 0", file=source, key=key, value=values[key])
    if not (math.isfinite(values["cell_m"]) and 0 < values["cell_m"] <= 1000.0):
        raise InputError("must be in (0, 1000] (cells of at most 1 km)", file=source,
                         key="cell_m", value=values["cell_m"])
    for key in sides:
        side_m = values[key] * 1000.0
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
    origin = None
    if "net_offset" in values:
        offset = values["net_offset"]
        if (len(offset) != 2 or not all(isinstance(v, int | float) and not isinstance(v, bool)
                                        and math.isfinite(v) for v in offset)):
            raise InputError("must be [x, y]: two finite numbers (SUMO's netOffset)",
                             file=source, key="net_offset", value=offset)
        origin = (-float(offset[0]), -float(offset[1]))
    net_file = None
    if "net_file" in values:
        net_file = Path(values["net_file"])
        if not net_file.is_absolute():
            net_file = (Path(directory or ".") / net_file).resolve()
        if directory is not None:
            _CACHE_FOLDERS[net_file.resolve()] = Path(directory).resolve()
    width = values["width_km" if rectangle else "side_km"] * 1000.0
    return Region(
        name=values["name"],
        title=values["title"],
        centre_lon=values["centre_lon"],
        centre_lat=values["centre_lat"],
        side_m=width,
        crs=values["crs"],
        cell_m=values["cell_m"],
        directory=directory,
        y_side_m=values["height_km"] * 1000.0 if rectangle else None,
        frame_origin=origin,
        net_file=net_file,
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
