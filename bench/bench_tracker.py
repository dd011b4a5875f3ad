"""Benchmark: the compiled encounter tracker against the tree-based reference, in one run.

The case the city-scale runs are dominated by: ``--agents`` aircraft over ``--vertiports``
vertiports of a 120 km square, every vertiport's aircraft leaving together and flying in
formation (the greedy baseline at 10,000 / 100 tracks about 600,000 pairs a step). Each step
does what the simulator does: ``EncounterTracker.update`` (continuous time, LOS and NMAC) and
the authors' ``CooldownCounter.update`` on the pairs within LOS at the step's end. The same
samples are tracked with the compiled sweep and with ``swept_pairs_reference`` (numpy and one
cKDTree per level); the counts are checked equal and the ms per step and their ratio printed.

    python -m bench.bench_tracker [--agents 1000 10000] [--vertiports 20 100] [--steps 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.air import conflicts
from atnp_sumo.air.conflicts import LOS_M, CooldownCounter, EncounterTracker


def formation_samples(n, ports, steps, rng, side=120_000.0, spread=600.0):
    px, py = rng.uniform(0, side, ports), rng.uniform(0, side, ports)
    home = rng.integers(0, ports, n)
    x, y = px[home] + rng.normal(0, spread, n), py[home] + rng.normal(0, spread, n)
    heading = rng.uniform(-np.pi, np.pi, ports)[home] + rng.normal(0, 0.05, n)
    level, airborne = np.zeros(n, np.int64), np.ones(n, bool)
    samples = []
    for k in range(steps):
        samples.append((k * 10.0, x.copy(), y.copy(), level, airborne))
        x, y = x + 900.0 * np.cos(heading), y + 900.0 * np.sin(heading)
    return samples


def track(samples, n):
    tracker, counter = EncounterTracker(), CooldownCounter()
    counter.start(0.0, n)
    sweep = cool = 0.0
    pairs = 0
    for t, x, y, level, airborne in samples:
        t0 = time.perf_counter()
        tracker.update(t, x, y, level, airborne)
        t1 = time.perf_counter()
        found = tracker.last_pairs
        close = found.d_end < LOS_M
        counter.update(t, found.i[close], found.j[close], found.d_end[close], airborne)
        t2 = time.perf_counter()
        sweep += t1 - t0
        cool += t2 - t1
        pairs += len(found.i)
    steps = len(samples)
    return (tracker.counts, counter.counts), sweep / steps * 1e3, cool / steps * 1e3, \
        pairs // steps


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[1000, 10_000])
    parser.add_argument("--vertiports", type=int, nargs="+", default=[20, 100])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    warm = formation_samples(200, 4, 3, np.random.default_rng(0))
    track(warm, 200)  # compile once, outside the timings
    print("| agents / vertiports | pairs a step | tracker, compiled | tracker, reference | "
          "ratio | cooldown rule |")
    print("| --- | --- | --- | --- | --- | --- |")
    reference = conflicts.swept_pairs_reference
    compiled = conflicts.swept_pairs
    for n, ports in zip(args.agents, args.vertiports, strict=True):
        samples = formation_samples(n, ports, args.steps, np.random.default_rng(args.seed))
        conflicts.swept_pairs = compiled
        got, fast, cool, pairs = track(samples, n)
        conflicts.swept_pairs = reference
        want, slow, _, _ = track(samples, n)
        conflicts.swept_pairs = compiled
        assert got == want, (got, want)
        print(f"| {n:,} / {ports} | {pairs:,} | {fast:.1f} ms | {slow:.1f} ms | "
              f"{slow / fast:.1f}x | {cool:.1f} ms |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
