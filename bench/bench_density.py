"""Benchmark: density-based flight level selection, milliseconds per decision step.

Vertiports (16 by default) and agents are spread uniformly over a square (40 km, the paper's New
York map); each agent flies toward a random other vertiport on a random level, except a share
(10-30 %, drawn per sample) that stands at a vertiport about to take off. Each sample is a fresh
random world; the table gives the median and maximum time of ``DensityLevel.choose`` and the
share of departing agents it held. Run from the repository root:
``python -m bench.bench_density [--agents 100 300] [--levels 2 4]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.world import AirParams, AirWorld, Passengers
from atnp_sumo.control.density import DensityLevel


def get_options(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[100, 300])
    parser.add_argument("--levels", type=int, nargs="+", default=[2, 4])
    parser.add_argument("--vertiports", type=int, default=16)
    parser.add_argument("--side-km", type=float, default=40.0)
    parser.add_argument("--samples", type=int, default=30, help="decision steps timed per row")
    parser.add_argument("--seed", type=int, default=1)
    return parser.parse_args(args)


def random_world(n, levels, m, side, rng) -> tuple[AirWorld, np.ndarray]:
    vx, vy = rng.uniform(0, side, m), rng.uniform(0, side, m)
    at = rng.integers(0, m, n)
    fleet = FleetState.grounded(at, vx, vy)
    fleet.target[:] = (at + rng.integers(1, m, n)) % m
    departing = rng.random(n) < rng.uniform(0.1, 0.3)
    fly = ~departing
    fleet.grounded_at[fly] = -1
    fleet.x[fly] = rng.uniform(0, side, fly.sum())
    fleet.y[fly] = rng.uniform(0, side, fly.sum())
    fleet.heading[fly] = rng.uniform(-np.pi, np.pi, fly.sum())
    fleet.level[:] = rng.integers(0, levels, n)
    demand = Demand(np.zeros(0), np.zeros(0, np.int64), np.zeros(0, np.int64))
    world = AirWorld(AirParams(flight_levels=levels), vx, vy, np.ones(m), fleet,
                     Passengers.from_demand(demand))
    return world, np.flatnonzero(departing)


def bench_row(n, levels, options, rng) -> str:
    policy = DensityLevel()
    side = options.side_km * 1000.0
    times, held, departing_count = [], 0, 0
    for _ in range(options.samples):
        world, departing = random_world(n, levels, options.vertiports, side, rng)
        start = time.perf_counter()
        chosen = policy.choose(world, departing)
        times.append((time.perf_counter() - start) * 1e3)
        held += int((chosen < 0).sum())
        departing_count += departing.size
    times = np.array(times)
    return (f"{n:7d} {levels:6d} {departing_count / options.samples:10.1f} "
            f"{np.median(times):10.2f} {times.max():8.2f} {held / max(departing_count, 1):7.1%}")


def main(options) -> None:
    rng = np.random.default_rng(options.seed)
    print(f"{options.side_km:g} km square, {options.vertiports} vertiports, "
          f"{options.samples} samples per row, lookahead 200 s")
    print(f"{'agents':>7} {'levels':>6} {'departing':>10} {'median ms':>10} {'max ms':>8} "
          f"{'held':>7}")
    for n in options.agents:
        for levels in options.levels:
            print(bench_row(n, levels, options, rng), flush=True)


if __name__ == "__main__":
    main(get_options())
