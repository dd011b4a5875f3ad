"""Ground networks: build time from scratch and road detours (issue #2 figures).

    python bench/bench_network.py [--build]

With ``--build``, rebuilds land, population and roads of both regions from the registry
packages (needs the ``build`` extra) and times each step. Always measures the detour ratio
(shortest road distance / straight line) for 200 random land origin-destination pairs per region
(pairs more than 3 km apart, points within 1 km of a road) and the population totals.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from atnp_sumo.maps.land import LandGrid
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.maps.regions import load_region
from atnp_sumo.maps.roads import network_path
from atnp_sumo.sumo.roadgraph import RoadGraph

PROJECT = Path(__file__).resolve().parents[1]


def detours(region, pairs: int = 200, seed: int = 11) -> np.ndarray:
    graph = RoadGraph.from_net(network_path(region))
    land = LandGrid.load(region.directory / "land.npz")
    rng = np.random.default_rng(seed)
    rows, cols = np.nonzero(land.mask)
    k = land.mask.shape[0]
    tree = cKDTree(graph.node_xy)
    points = []
    while len(points) < 4 * pairs:
        pick = rng.integers(0, len(rows), 4000)
        x = (cols[pick] + 0.5) * region.side_m / k
        y = (rows[pick] + 0.5) * region.side_m / k
        d, _ = tree.query(np.column_stack([x, y]))
        points += [(a, b) for a, b, ok in zip(x, y, d < 1000.0, strict=True) if ok]
    pts = np.array(points)
    o, dst = pts[0::2], pts[1::2]
    far = np.hypot(*(dst - o).T) > 3000.0
    o, dst = o[far][:pairs], dst[far][:pairs]
    road = graph.road_distances(o[:, 0], o[:, 1], dst[:, 0], dst[:, 1])
    return road / np.hypot(*(dst - o).T)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--build", action="store_true", help="rebuild from scratch and time it")
    args = parser.parse_args()
    for name in ("nyc", "bayarea"):
        region = load_region(name)
        if args.build:
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "atnp_sumo.build", name, "--force"],
                           check=True, cwd=PROJECT)
            print(f"{name}: built from scratch in {time.perf_counter() - start:.1f} s")
        people = PopulationGrid.load(region.directory / "population.npz").total
        ratio = detours(region)
        graph = RoadGraph.from_net(network_path(region))
        print(f"{name}: population {people / 1e6:.2f} M; network {len(graph.node_xy)} junctions,"
              f" {len(graph.edge_id)} edges; detour ratio over {len(ratio)} land pairs: median "
              f"{np.median(ratio):.3f}, p10 {np.percentile(ratio, 10):.3f}, p90 "
              f"{np.percentile(ratio, 90):.3f}")


if __name__ == "__main__":
    main()
