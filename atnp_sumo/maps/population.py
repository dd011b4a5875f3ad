"""Gridded population over a region: the type, and the embedded GeoNames-derived default.

A :class:`PopulationGrid` holds people per cell on a regular grid in the region frame (metres).
Row ``i`` covers ``y0 + i*cell_m .. y0 + (i+1)*cell_m`` (row 0 is the southern edge), column ``j``
covers ``x0 + j*cell_m ..``; the square region is the whole grid.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.maps.regions import Region


@dataclass(frozen=True)
class PopulationGrid:
    """People per cell. ``people[i, j]``: row i (south to north), column j (west to east)."""

    people: np.ndarray  # (rows, cols) float64, people per cell
    cell_m: float  # [m] cell side
    x0: float = 0.0  # [m] region-frame x of the grid's west edge
    y0: float = 0.0  # [m] region-frame y of the grid's south edge
    crs: str = ""  # projected CRS of the region frame (for the record)
    source: str = ""  # where the numbers came from, for reports and plots

    def __post_init__(self):
        people = np.asarray(self.people, dtype=np.float64)
        if people.ndim != 2 or min(people.shape) < 1:
            raise ValueError(f"people must be a non-empty 2-D array, got shape {people.shape}")
        if not np.all(np.isfinite(people)) or np.any(people < 0):
            raise ValueError("people must be finite and >= 0")
        if not self.cell_m > 0:
            raise ValueError(f"cell_m must be > 0, got {self.cell_m}")
        object.__setattr__(self, "people", people)

    @classmethod
    def empty(cls, region: Region, source: str = "") -> PopulationGrid:
        return cls(np.zeros(region.grid_shape), region.cell_m, 0.0, 0.0, region.crs, source)

    @property
    def shape(self) -> tuple[int, int]:
        return self.people.shape

    @property
    def total(self) -> float:
        return float(self.people.sum())

    @property
    def cell_area_km2(self) -> float:
        return (self.cell_m / 1000.0) ** 2

    def density_per_km2(self) -> np.ndarray:
        return self.people / self.cell_area_km2

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Frame x and y [m] of every cell centre, each shaped like ``people``."""
        rows, cols = self.shape
        xs = self.x0 + (np.arange(cols) + 0.5) * self.cell_m
        ys = self.y0 + (np.arange(rows) + 0.5) * self.cell_m
        return np.meshgrid(xs, ys)

    def cell_of(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) indices of the cells holding frame points; -1 where outside the grid."""
        rows, cols = self.shape
        col = np.floor((np.asarray(x, float) - self.x0) / self.cell_m).astype(np.int64)
        row = np.floor((np.asarray(y, float) - self.y0) / self.cell_m).astype(np.int64)
        outside = (col < 0) | (col >= cols) | (row < 0) | (row >= rows)
        return np.where(outside, -1, row), np.where(outside, -1, col)

    def with_people(self, people: np.ndarray) -> PopulationGrid:
        return PopulationGrid(people, self.cell_m, self.x0, self.y0, self.crs, self.source)

    # Storage: a small compressed .npz, the form committed under networks/<region>/.
    def save(self, path: str | Path) -> None:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez_compressed(
            tmp,
            people=self.people.astype(np.float32),
            cell_m=self.cell_m,
            x0=self.x0,
            y0=self.y0,
            crs=self.crs,
            source=self.source,
        )
        tmp.replace(path)

    @classmethod
    def load(cls, path: str | Path) -> PopulationGrid:
        path = Path(path)
        if not path.is_file():
            raise InputError("population file not found", file=path)
        try:
            with np.load(path, allow_pickle=False) as data:
                return cls(
                    data["people"].astype(np.float64),
                    float(data["cell_m"]),
                    float(data["x0"]),
                    float(data["y0"]),
                    str(data["crs"]),
                    str(data["source"]),
                )
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"not a population grid file ({exc})", file=path) from None
