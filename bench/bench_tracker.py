"""Benchmark: the compiled encounter tracker against the tree-based reference, in one run.

The case the city-scale runs are dominated by: ``--agents`` aircraft over ``--vertiports``
vertiports of a 120 km square, every vertiport's aircraft leaving together and flying in
formation (the greedy baseline at 10,000 / 100 tracks about 600,000 pairs a step). Each step
does what the simulator does: ``EncounterTracker.update`` (continuous time, LOS and NMAC) with
the authors' ``CooldownCounter`` checked on the same pairs. The same samples are tracked with
the compiled engine (one fused pass, :func:`atnp_sumo.air.conflicts_kernel.track_step`) and the
reference engine (numpy over ``swept_pairs_reference``, one cKDTree per level); the counts are
checked equal and the ms per step and their ratio printed. The times are the process's CPU
time (``time.process_time``): on a shared machine the wall clock also counts the time the
process waits for a core. The last columns are wall times of the compiled engine on one thread
and with its rows spread over ``--threads`` threads (``EncounterTracker(threads=...)``, from
``PARALLEL_MIN_AIRBORNE`` aircraft airborne), their counts checked equal too.

    python -m bench.bench_tracker [--agents 1000 10000] [--vertiports 20 100] [--steps 20]
        [--threads 2]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.air.conflicts import CooldownCounter, EncounterTracker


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


def track(samples, n, engine, threads=1, clock=time.process_time):
    tracker = EncounterTracker(engine=engine, threads=threads)
    counter = CooldownCounter()
    counter.start(0.0, n)
    start = clock()
    for t, x, y, level, airborne in samples:
        tracker.update(t, x, y, level, airborne, cooldown=counter)
    per_step = (clock() - start) / len(samples) * 1e3
    pairs = len(tracker.last_pairs.i)  # the last step's, outside the timing
    return (tracker.counts, tracker.sampled_counts, counter.counts), per_step, pairs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[1000, 10_000])
    parser.add_argument("--vertiports", type=int, nargs="+", default=[20, 100])
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args(argv)
    warm = formation_samples(200, 4, 3, np.random.default_rng(0))
    for engine in EncounterTracker.ENGINES:  # compile once, outside the timings
        track(warm, 200, engine)
    track(formation_samples(5000, 4, 2, np.random.default_rng(0)), 5000, "compiled",
          args.threads)
    print("| agents / vertiports | pairs a step | compiled (fused), CPU | reference, CPU | ratio "
          f"| compiled, wall, 1 thread | {args.threads} threads | ratio |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for n, ports in zip(args.agents, args.vertiports, strict=True):
        samples = formation_samples(n, ports, args.steps, np.random.default_rng(args.seed))
        got, fast, pairs = track(samples, n, "compiled")
        want, slow, _ = track(samples, n, "reference")
        assert got == want, (got, want)
        _, one, _ = track(samples, n, "compiled", 1, time.perf_counter)
        spread_counts, spread, _ = track(samples, n, "compiled", args.threads, time.perf_counter)
        assert spread_counts == want, (spread_counts, want)
        print(f"| {n:,} / {ports} | {pairs:,} | {fast:.1f} ms | {slow:.1f} ms | "
              f"{slow / fast:.1f}x | {one:.1f} ms | {spread:.1f} ms | {one / spread:.2f}x |",
              flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
