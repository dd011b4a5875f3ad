"""Land and water: GSHHG's full-resolution coastline, minus the waterways it misses.

GSHHG (through the ``roaring-landmask`` package) draws the coast well but fills in several rivers
a road network must not cross: the Hudson north of Lower Manhattan, the Harlem River and parts of
the East River among them. Those are listed per region in ``networks/<region>/waterways.toml`` as
centre lines with widths and carved out here.

``roaring-landmask`` is only needed to *build* the derived files under ``networks/`` (an optional
``build`` extra); the committed results (``land.npz``) are read with numpy alone.
"""

from __future__ import annotations

import functools
import tomllib
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import LineString

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import Region


@dataclass(frozen=True)
class Waterway:
    name: str
    width_m: float
    lon: np.ndarray
    lat: np.ndarray


def load_waterways(path: Path) -> list[Waterway]:
    """Parse ``waterways.toml`` (``[[waterway]] name, width_m, path = [[lon, lat], ...]``)."""
    if not path.is_file():
        return []
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML ({exc})", file=path) from None
    out = []
    for k, entry in enumerate(data.get("waterway", [])):
        try:
            coords = np.asarray(entry["path"], dtype=float)
            width = float(entry["width_m"])
            name = str(entry["name"])
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"bad entry ({exc})", file=path, key=f"waterway[{k}]",
                             value=entry.get("name")) from None
        if coords.ndim != 2 or coords.shape[1] != 2 or len(coords) < 2 or not width > 0:
            raise InputError("needs a path of >= 2 [lon, lat] points and width_m > 0",
                             file=path, key=f"waterway[{k}]", value=name)
        out.append(Waterway(name, width, coords[:, 0], coords[:, 1]))
    return out


@functools.cache
def _gshhg_landmask():
    """GSHHG's land mask, loaded once a process (it takes seconds)."""
    try:
        from roaring_landmask import RoaringLandmask
    except ImportError:
        raise InputError(
            "building land data needs the roaring-landmask package "
            "(pip install 'atnp_sumo[build]')"
        ) from None
    return RoaringLandmask.new()


class LandModel:
    """Answers "is this region-frame point on land?" for building networks and population grids."""

    def __init__(self, region: Region, waterways: list[Waterway] | None = None):
        self.region = region
        if waterways is None:
            directory = region.directory
            waterways = load_waterways(directory / "waterways.toml") if directory else []
        self.waterways = waterways

    @cached_property
    def _landmask(self):
        return _gshhg_landmask()

    @cached_property
    def water_geometry(self):
        """Union of the carved waterways as one prepared shapely geometry in the region frame."""
        parts = []
        for w in self.waterways:
            x, y = self.region.to_xy(w.lon, w.lat)
            parts.append(LineString(np.column_stack([x, y])).buffer(w.width_m / 2.0))
        if not parts:
            return None
        geometry = shapely.union_all(parts)
        shapely.prepare(geometry)
        return geometry

    def is_land(self, x, y) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        shape = np.broadcast(x, y).shape
        x, y = np.broadcast_to(x, shape).ravel(), np.broadcast_to(y, shape).ravel()
        lon, lat = self.region.to_lonlat(x, y)
        land = np.asarray(self._landmask.contains_many(lon, lat), dtype=bool)
        water = self.water_geometry
        if water is not None and land.any():
            idx = np.flatnonzero(land)
            land[idx] = ~shapely.contains_xy(water, x[idx], y[idx])
        return land.reshape(shape)

    def fraction_grid(self, cell_m: float, samples_per_side: int) -> np.ndarray:
        """Share of land in each cell of the region grid, from samples_per_side^2 points a cell
        (rows south to north; a rectangle has as many rows as its height holds cells)."""
        nc = int(round(self.region.width_m / cell_m))
        nr = int(round(self.region.height_m / cell_m))
        s = samples_per_side
        offsets = (np.arange(s) + 0.5) / s * cell_m
        x_axis = (np.arange(nc)[:, None] * cell_m + offsets[None, :]).ravel()
        y_axis = (np.arange(nr)[:, None] * cell_m + offsets[None, :]).ravel()
        gx, gy = np.meshgrid(x_axis, y_axis)
        land = self.is_land(gx, gy)
        return land.reshape(nr, s, nc, s).mean(axis=(1, 3))


@dataclass(frozen=True)
class LandGrid:
    """The committed land data of a region: land share per population cell and a fine mask."""

    fraction: np.ndarray  # (n, n) share of each population cell that is land, row 0 = south
    cell_m: float  # [m] population cell side
    mask: np.ndarray  # (k, k) bool, True = land, at mask_cell_m
    mask_cell_m: float  # [m]

    def is_land(self, x, y) -> np.ndarray:
        """Land test from the fine mask (nearest sample); False outside the region."""
        rows, cols = self.mask.shape
        col = np.floor(np.asarray(x, float) / self.mask_cell_m).astype(np.int64)
        row = np.floor(np.asarray(y, float) / self.mask_cell_m).astype(np.int64)
        inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
        out = np.zeros(np.broadcast(col, row).shape, dtype=bool)
        out[inside] = self.mask[row[inside], col[inside]]
        return out

    def save(self, path: Path) -> None:
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(
            tmp,
            fraction=self.fraction.astype(np.float32),
            cell_m=self.cell_m,
            mask_bits=np.packbits(self.mask, axis=None),
            mask_side=self.mask.shape[0],
            **({} if self.mask.shape[0] == self.mask.shape[1] else
               {"mask_cols": self.mask.shape[1]}),
            mask_cell_m=self.mask_cell_m,
        )
        tmp.replace(path)

    @classmethod
    def load(cls, path: Path) -> LandGrid:
        if not path.is_file():
            raise InputError("land file not found (rebuild: python -m atnp_sumo.build)", file=path)
        with np.load(path, allow_pickle=False) as data:
            k = int(data["mask_side"])  # rows; a rectangle's columns: mask_cols
            cols = int(data["mask_cols"]) if "mask_cols" in data.files else k
            mask = np.unpackbits(data["mask_bits"], count=k * cols).astype(bool).reshape(k, cols)
            return cls(data["fraction"].astype(np.float64), float(data["cell_m"]), mask,
                       float(data["mask_cell_m"]))

    @classmethod
    def build(cls, model: LandModel, cell_m: float, mask_cell_m: float) -> LandGrid:
        samples = max(1, int(round(cell_m / 100.0)))
        fraction = model.fraction_grid(cell_m, samples)
        mask = model.fraction_grid(mask_cell_m, 1) > 0.5
        return cls(fraction, cell_m, mask, mask_cell_m)
