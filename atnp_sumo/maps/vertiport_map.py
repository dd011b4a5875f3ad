"""A scenario's vertiport map: population -> vertiports -> arrival rates, in real coordinates.

This is the pure half (no SUMO): :func:`build_map` returns arrays; the SUMO half (road positions,
the additional file, the .sumocfg) lives in :mod:`atnp_sumo.sumo`.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.errors import InputError
from atnp_sumo.maps.land import LandGrid
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.regions import Region, load_region
from atnp_sumo.maps.vertiports import arrival_rates, generate_vertiports, nominal_network_rate_per_h

POPULATION_FILE = "population.npz"
LAND_FILE = "land.npz"


@dataclass(frozen=True)
class VertiportTable:
    """The generated map: one row per vertiport, positions in the region frame [m]."""

    region: Region
    population: PopulationGrid
    ids: list[str]
    x: np.ndarray  # [m]
    y: np.ndarray  # [m]
    lon: np.ndarray  # [deg]
    lat: np.ndarray  # [deg]
    arrival_rate_per_h: np.ndarray  # passengers / hour
    road_edge: list[str] | None = None  # nearest drivable edge (set by the SUMO side)
    road_pos: np.ndarray | None = None  # [m] position along it

    def __len__(self) -> int:
        return len(self.ids)


def load_population(scenario: Scenario, region: Region) -> PopulationGrid:
    source = scenario["map.population"]
    if source == "embedded":
        return PopulationGrid.load(region.directory / POPULATION_FILE)
    from atnp_sumo.maps.rasters import load_population_raster

    path = (scenario.directory / source).resolve()
    if not path.is_file():
        raise InputError("population raster not found", file=scenario.source,
                         key="map.population", value=source)
    return load_population_raster(path, region)


def build_map(scenario: Scenario, rng: np.random.Generator) -> VertiportTable:
    """Generate the scenario's vertiports and their arrival rates from its population grid."""
    region = load_region(scenario.region, scenario.networks_dir)
    grid = load_population(scenario, region)
    m = scenario["map.vertiports"]
    populated = int(np.count_nonzero(grid.people > 0))
    if m > populated:
        raise InputError(f"more vertiports than populated cells ({populated})",
                         file=scenario.source, key="map.vertiports", value=m)
    cap = scenario["map.max_radius_m"] or None
    land_path = region.directory / LAND_FILE
    is_land = LandGrid.load(land_path).is_land if land_path.is_file() else None
    try:
        vmap = generate_vertiports(grid, m, rng, min_separation_m=scenario["map.min_separation_m"],
                                   max_radius_m=cap, is_land=is_land)
    except ValueError as exc:
        raise InputError(str(exc), file=scenario.source, key="map.vertiports", value=m) from None
    rate = nominal_network_rate_per_h(region.effective_side_m, scenario["air.speed_m_s"],
                                      scenario["air.agents"], scenario["demand.arrival_rate_scale"])
    rates = arrival_rates(grid, vmap.x, vmap.y, rate, smoothing_m=scenario["map.rate_smoothing_m"])
    lon, lat = region.to_lonlat(vmap.x, vmap.y)
    return VertiportTable(region, grid, [f"vp{k}" for k in range(m)], np.array(vmap.x),
                          np.array(vmap.y), np.asarray(lon), np.asarray(lat), np.asarray(rates))


CSV_COLUMNS = ("id", "lon", "lat", "x", "y", "arrival_rate_per_h", "road_edge", "road_pos")


def vertiports_csv_text(table: VertiportTable) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for k in range(len(table)):
        writer.writerow([
            table.ids[k], f"{table.lon[k]:.7f}", f"{table.lat[k]:.7f}", f"{table.x[k]:.2f}",
            f"{table.y[k]:.2f}", f"{table.arrival_rate_per_h[k]:.4f}",
            table.road_edge[k] if table.road_edge is not None else "",
            f"{table.road_pos[k]:.2f}" if table.road_pos is not None else "",
        ])
    return out.getvalue()
