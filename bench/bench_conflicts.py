"""Benchmark: LOS/NMAC detection and encounter bookkeeping per simulation step.

Agents fly the paper's unicycle (90 m/s, dt = 10 s, random turn rates) over a square region
(120 km by default), spread uniformly over 1 or 4 flight levels. For each fleet size it times

- ``close_pairs`` at the LOS radius (one cKDTree per level),
- ``EncounterTracker.update`` in continuous time (closest approach inside every step, the
  default) and sampled at the step ends only (``continuous=False``), with their ratio measured
  in the same run,
- an O(n^2) numpy brute force for the same pairs (only up to ``--brute-max`` agents),
- the bookkeeping alone, done with sorted int64 keys (as the tracker does) and with a Python set
  of ``(i, j)`` tuples, on the pairs actually found,

and prints one row per (agents, levels). Run from the repository root:
``python -m bench.bench_conflicts [--agents 100 1000] [--side-km 40]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.air.conflicts import LOS_M, NMAC_M, EncounterTracker, close_pairs
from atnp_sumo.air.kinematics import advance

SPEED, DT, OMEGA_MAX = 90.0, 10.0, 0.04


def get_options(args=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[100, 1000, 10_000])
    parser.add_argument("--levels", type=int, nargs="+", default=[1, 4])
    parser.add_argument("--side-km", type=float, default=120.0)
    parser.add_argument("--steps", type=int, default=40, help="samples timed per fleet size")
    parser.add_argument("--brute-max", type=int, default=1000, help="largest n for brute force")
    parser.add_argument("--seed", type=int, default=1)
    return parser.parse_args(args)


def brute_close_pairs(x, y, level, airborne, radius):
    """All pairs by a full distance matrix (numpy, O(n^2) time and memory)."""
    idx = np.flatnonzero(airborne)
    i, j = np.triu_indices(idx.size, k=1)
    i, j = idx[i], idx[j]
    dist = np.hypot(x[j] - x[i], y[j] - y[i])
    keep = (dist < radius) & (level[i] == level[j])
    return i[keep], j[keep], dist[keep]


def fleet_trajectory(n, levels, side, steps, rng):
    """``steps`` samples of a moving fleet: list of (x, y); plus levels and the airborne mask."""
    x, y = rng.uniform(0, side, n), rng.uniform(0, side, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    level = rng.integers(0, levels, n)
    airborne = rng.random(n) < 0.9
    samples = []
    for _ in range(steps):
        omega = rng.uniform(-OMEGA_MAX, OMEGA_MAX, n)
        x, y, heading = advance(x, y, heading, omega, speed=SPEED, dt=DT, omega_max=OMEGA_MAX)
        # Mirror at the walls to keep the density constant (no jumps: the tracker follows each
        # agent's segment between two samples, and a wrap-around would be a 120 km segment).
        x, y = side - np.abs(side - np.abs(x)), side - np.abs(side - np.abs(y))
        samples.append((x, y))
    return samples, level, airborne


def per_step_ms(fn, samples):
    start = time.perf_counter()
    for k, (x, y) in enumerate(samples):
        fn(k, x, y)
    return (time.perf_counter() - start) / len(samples) * 1e3


def bookkeeping_ms(pair_lists, n):
    """Time both ways of finding new pairs for two thresholds, on precomputed (i, j, dist)."""

    def with_arrays():
        active = {"los": np.empty(0, np.int64), "nmac": np.empty(0, np.int64)}
        for i, j, dist in pair_lists:
            keys = i * n + j
            for name, radius in (("los", LOS_M), ("nmac", NMAC_M)):
                now = keys[dist < radius]
                before = active[name]
                pos = np.searchsorted(before, now)
                seen = np.zeros(now.size, dtype=bool)
                hit = pos < before.size
                seen[hit] = before[pos[hit]] == now[hit]
                _ = now[~seen]
                active[name] = now

    def with_sets():
        active = {"los": set(), "nmac": set()}
        for i, j, dist in pair_lists:
            for name, radius in (("los", LOS_M), ("nmac", NMAC_M)):
                inside = dist < radius
                now = set(zip(i[inside].tolist(), j[inside].tolist(), strict=True))
                _ = sorted(now - active[name])
                active[name] = now

    out = []
    for fn in (with_arrays, with_sets):
        start = time.perf_counter()
        fn()
        out.append((time.perf_counter() - start) / len(pair_lists) * 1e3)
    return out


def bench_row(n, levels, options, rng) -> str:
    side = options.side_km * 1000.0
    steps = max(5, options.steps if n <= 1000 else options.steps // 4)
    samples, level, airborne = fleet_trajectory(n, levels, side, steps, rng)
    found = []
    kd = per_step_ms(
        lambda _k, x, y: found.append(close_pairs(x, y, level, airborne, LOS_M)), samples
    )
    tracker = EncounterTracker()
    track = per_step_ms(lambda k, x, y: tracker.update(10.0 * k, x, y, level, airborne), samples)
    at_samples = EncounterTracker(continuous=False)
    sampled = per_step_ms(lambda k, x, y: at_samples.update(10.0 * k, x, y, level, airborne),
                          samples)
    if n <= options.brute_max:
        brute = per_step_ms(
            lambda _k, x, y: brute_close_pairs(x, y, level, airborne, LOS_M), samples
        )
        for (x, y), (i, j, _) in zip(samples[:3], found[:3], strict=True):
            bi, bj, _ = brute_close_pairs(x, y, level, airborne, LOS_M)
            order = np.lexsort((bj, bi))
            assert np.array_equal(bi[order], i) and np.array_equal(bj[order], j)
        brute_cols = f"{brute:8.3f} {brute / kd:8.1f}"
    else:
        brute_cols = f"{'-':>8} {'-':>8}"
    keys_ms, set_ms = bookkeeping_ms(found, n)
    pairs = np.mean([f[0].size for f in found])
    return (
        f"{n:7d} {levels:6d} {pairs:9.1f} {kd:11.3f} {track:8.3f} {sampled:8.3f} "
        f"{track / sampled:6.2f} {brute_cols} "
        f"{keys_ms:7.3f} {set_ms:7.3f}"
    )


def main(options) -> None:
    rng = np.random.default_rng(options.seed)
    print(f"{options.side_km:g} km square, 90% of agents airborne, {options.steps} steps per row")
    print(
        f"{'agents':>7} {'levels':>6} {'LOS pairs':>9} {'close_pairs':>11} {'tracker':>8} "
        f"{'sampled':>8} {'ratio':>6} "
        f"{'brute':>8} {'brute/kd':>8} {'keys':>7} {'set':>7}"
    )
    print(
        f"{'':>7} {'':>6} {'per step':>9} {'ms/step':>11} {'ms/step':>8} {'ms/step':>8} "
        f"{'':>6} {'ms/step':>8} "
        f"{'ratio':>8} {'ms/step':>7} {'ms/step':>7}"
    )
    for n in options.agents:
        for levels in options.levels:
            print(bench_row(n, levels, options, rng), flush=True)


if __name__ == "__main__":
    main(get_options())
