"""Time the proposed assignment's candidate sets: distinct costs against all matchings.

    PYTHONPATH=. python bench/bench_candidates.py [--reps 10] [--k 10]

Worlds of n agents (60 % in flight at random points, the rest standing at random vertiports),
m vertiports in a 40 km square and p waiting passengers at random vertiports. For each case it
prints the median milliseconds of ``distinct_candidates`` (k agent -> vertiport assignments of
distinct cost, searched over groups: the default) and of ``k_best_candidates`` on the full
agent x passenger matrix (``control.candidates = "all"``: the twin path, or Murty), their
ratio measured in the same run, and how many distinct costs each set holds.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.world import WAITING, AirParams, AirWorld, Passengers
from atnp_sumo.control.proposed import distinct_candidates, k_best_candidates, matching_costs

CASES = [(40, 12, 20), (100, 16, 60), (300, 20, 150), (1000, 20, 400)]  # agents, vertiports, pax


def make_world(n: int, m: int, p: int, seed: int) -> AirWorld:
    rng = np.random.default_rng(seed)
    vx, vy = rng.uniform(0, 40_000, m), rng.uniform(0, 40_000, m)
    fleet = FleetState.grounded(rng.integers(0, m, n), vx, vy)
    flying = rng.random(n) < 0.6
    fleet.grounded_at[flying] = -1
    fleet.x[flying] = rng.uniform(0, 40_000, flying.sum())
    fleet.y[flying] = rng.uniform(0, 40_000, flying.sum())
    pax = Passengers.from_demand(Demand(np.zeros(p), rng.integers(0, m, p),
                                        rng.integers(0, m, p)))
    pax.released = p
    pax.state[:] = WAITING
    return AirWorld(AirParams(), vx, vy, np.ones(m), fleet, pax)


def main(options: argparse.Namespace) -> None:
    for n, m, p in CASES:
        distinct_ms, all_ms, levels = [], [], []
        for seed in range(options.reps):
            w = make_world(n, m, p, seed)
            waiting = w.passengers.waiting()
            t0 = time.perf_counter()
            got = distinct_candidates(w, waiting, options.k)
            t1 = time.perf_counter()
            every = k_best_candidates(matching_costs(w, waiting), w.passengers.origin[waiting],
                                      options.k)
            t2 = time.perf_counter()
            distinct_ms.append((t1 - t0) * 1e3)
            all_ms.append((t2 - t1) * 1e3)
            levels.append((len({round(c.cost, 5) for c in got}),
                           len({round(c.cost, 5) for c in every})))
        d, a = np.median(distinct_ms), np.median(all_ms)
        got_levels = np.median([g for g, _ in levels])
        all_levels = np.median([e for _, e in levels])
        print(f"{n:5d} agents {m:3d} vertiports {p:4d} waiting: distinct {d:7.2f} ms, "
              f"all {a:6.2f} ms, ratio {d / a:5.1f}; distinct costs {got_levels:.0f} vs "
              f"{all_levels:.0f} of k = {options.k}")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=10)
    parser.add_argument("--k", type=int, default=10)
    main(parser.parse_args())
