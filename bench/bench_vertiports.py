"""Time Algorithm GenerateVertiports on the committed region grids (a script, not a test).

    PYTHONPATH=. python bench/bench_vertiports.py [--seeds 200]   (or after pip install -e .)

Bay Area: 20 vertiports on ``networks/bayarea/population.npz`` (120 x 120 cells of 1 km);
NYC: 12 vertiports on ``networks/nyc/population.npz`` (80 x 80 cells of 500 m). Where a file is
missing, a synthetic grid of the same shape (a few Gaussian towns over a thin rural floor) is
used instead, and the output says so. Prints median and maximum milliseconds per map, plus the
arrival-rate step for comparison.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.vertiports import arrival_rates, generate_vertiports, nominal_network_rate_per_h

NETWORKS = Path(__file__).resolve().parents[1] / "networks"
CASES = [  # region, vertiports, synthetic cells per side, synthetic cell [m]
    ("bayarea", 20, 120, 1000.0),
    ("nyc", 12, 80, 500.0),
]


def synthetic_grid(cells: int, cell_m: float, seed: int = 0) -> PopulationGrid:
    """A few Gaussian towns on a thin rural floor, about 5 million people."""
    rng = np.random.default_rng(seed)
    centre = (np.arange(cells) + 0.5) * cell_m
    gx, gy = np.meshgrid(centre, centre)
    side = cells * cell_m
    people = np.full((cells, cells), 5.0)
    for _ in range(8):
        tx, ty = rng.uniform(0.1, 0.9, 2) * side
        sigma = rng.uniform(0.02, 0.08) * side
        people += rng.uniform(1e3, 2e4) * np.exp(-((gx - tx) ** 2 + (gy - ty) ** 2)
                                                 / (2 * sigma**2))
    people *= 5e6 / people.sum()
    return PopulationGrid(people, cell_m, source="synthetic")


def load_or_synthesise(region: str, cells: int, cell_m: float) -> tuple[PopulationGrid, str]:
    path = NETWORKS / region / "population.npz"
    if path.is_file():
        return PopulationGrid.load(path), str(path.relative_to(NETWORKS.parent))
    return synthetic_grid(cells, cell_m), f"synthetic {cells}x{cells} grid of {cell_m:g} m cells"


def get_options(args=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=200, help="maps generated per case")
    return parser.parse_args(args)


def main(options: argparse.Namespace) -> None:
    for region, m, cells, cell_m in CASES:
        grid, used = load_or_synthesise(region, cells, cell_m)
        rows, cols = grid.shape
        print(f"{region}: {m} vertiports on {used} ({rows}x{cols} cells of {grid.cell_m:g} m, "
              f"{np.count_nonzero(grid.people)} populated, {grid.total:,.0f} people)")
        generate_vertiports(grid, m, np.random.default_rng(0))  # warm-up
        gen_ms, rate_ms, radii, fallbacks = [], [], [], 0
        network_rate = nominal_network_rate_per_h(rows * grid.cell_m, 90.0, 100)
        for seed in range(options.seeds):
            t0 = time.perf_counter()
            vps = generate_vertiports(grid, m, np.random.default_rng(seed))
            t1 = time.perf_counter()
            arrival_rates(grid, vps.x, vps.y, network_rate)
            t2 = time.perf_counter()
            gen_ms.append((t1 - t0) * 1e3)
            rate_ms.append((t2 - t1) * 1e3)
            radii.append(vps.served_radius_m)
            fallbacks += int(np.count_nonzero(vps.served_population == 0))
        radii = np.concatenate(radii) / 1000.0
        print(f"  generate_vertiports: median {np.median(gen_ms):.2f} ms, "
              f"max {np.max(gen_ms):.2f} ms over {options.seeds} seeds")
        print(f"  arrival_rates:       median {np.median(rate_ms):.2f} ms, "
              f"max {np.max(rate_ms):.2f} ms")
        print(f"  served radius: median {np.median(radii):.1f} km, "
              f"range {radii.min():.1f}-{radii.max():.1f} km; "
              f"fallback vertiports (nobody left to serve): {fallbacks}")


if __name__ == "__main__":
    main(get_options())
