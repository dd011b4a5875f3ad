"""How far the paper's demand sends an aircraft on our maps, against what its rate assumes.

    python experiments/trip_lengths.py [--seeds N]

The paper's nominal arrival rate takes a trip to be two thirds of the map side. What a fleet
really flies per passenger is the demand-weighted distance between vertiports: an origin drawn
by its arrival rate, a destination uniform over the other vertiports. This prints that distance
for the NYC and Bay Area maps at the paper's fleet sizes (our GeoNames population, over seeds),
and for vertiports generated the same way from a population spread evenly over the same land:
how much of the difference from the paper's assumption is the population map.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

PROJECT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(PROJECT))

from atnp_sumo.config import load_scenario  # noqa: E402
from atnp_sumo.maps.land import LandGrid  # noqa: E402
from atnp_sumo.maps.population import PopulationGrid  # noqa: E402
from atnp_sumo.maps.regions import load_region  # noqa: E402
from atnp_sumo.maps.vertiport_map import LAND_FILE, build_map  # noqa: E402
from atnp_sumo.maps.vertiports import arrival_rates, generate_vertiports  # noqa: E402

CASES = (("nyc", 40, 12), ("nyc", 100, 16), ("bayarea", 40, 12), ("bayarea", 100, 20))


def mean_trip_m(x, y, rates) -> float:
    """The demand-weighted mean distance between a passenger's two vertiports."""
    d = np.hypot(x[:, None] - x[None], y[:, None] - y[None])
    m = len(x)
    per_origin = d.sum(axis=1) / (m - 1)  # destinations uniform over the others
    return float((rates / rates.sum()) @ per_origin)


def even_population(grid: PopulationGrid, region) -> PopulationGrid:
    """The same total spread evenly over the land cells of the grid."""
    land_path = region.directory / LAND_FILE
    people = np.ones_like(grid.people)
    if land_path.is_file():
        land = LandGrid.load(land_path)
        cx, cy = grid.cell_centres()
        people = land.is_land(cx, cy).astype(float)
    people *= grid.total / people.sum()
    return PopulationGrid(people, grid.cell_m, grid.x0, grid.y0, grid.crs, "even over land")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args(argv)
    print("| map | agents / vertiports | side | rate assumes | ours (GeoNames) | even over land |")
    print("| --- | --- | --- | --- | --- | --- |")
    for name, agents, ports in CASES:
        base = load_scenario(PROJECT / "scenarios" / name).with_overrides(
            {"air.agents": agents, "map.vertiports": ports})
        region = load_region(base.region, base.networks_dir)
        ours, even = [], []
        for seed in range(1, args.seeds + 1):
            table = build_map(base, np.random.default_rng(seed))
            ours.append(mean_trip_m(table.x, table.y, table.arrival_rate_per_h))
            flat = even_population(table.population, region)
            land_path = region.directory / LAND_FILE
            is_land = LandGrid.load(land_path).is_land if land_path.is_file() else None
            vmap = generate_vertiports(flat, ports, np.random.default_rng(seed),
                                       min_separation_m=base["map.min_separation_m"],
                                       is_land=is_land)
            rates = arrival_rates(flat, vmap.x, vmap.y, 1.0,
                                  smoothing_m=base["map.rate_smoothing_m"])
            even.append(mean_trip_m(np.asarray(vmap.x), np.asarray(vmap.y), np.asarray(rates)))
        assumed = 2.0 / 3.0 * region.side_m
        print(f"| {name} | {agents} / {ports} | {region.side_m / 1000:.0f} km | "
              f"{assumed / 1000:.1f} km | {np.mean(ours) / 1000:.1f} ± {np.std(ours) / 1000:.1f}"
              f" km ({np.mean(ours) / assumed:.2f}) | {np.mean(even) / 1000:.1f} ± "
              f"{np.std(even) / 1000:.1f} km ({np.mean(even) / assumed:.2f}) |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
