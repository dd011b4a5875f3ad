"""Time the k-best flows' optimum: min-cost flow against the Hungarian algorithm on the expansion.

    PYTHONPATH=. python bench/bench_flow_root.py [--reps 5] [--k 10]

Worlds as in ``bench_candidates.py`` (n agents, 60 % in flight, m vertiports in a 40 km square,
p waiting passengers), in the backlog regime (more waiting passengers than agents, as when the
hold rule keeps much of a fleet on the ground) and with agents to spare. For each case it prints
the median milliseconds of the root alone and of the whole ``k_best_flows`` call (k = 10), with
``root="flow"`` (OR-Tools' min-cost flow, the default's choice in a backlog) and
``root="expansion"`` (the Hungarian algorithm on agents x passenger slots, the way before issue
#25), measured in one run, and
whether the two found the same optimal cost and the same k costs. Times are the process's CPU
time (``time.process_time``): on a shared machine the wall time mostly measures the others.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from atnp_sumo.control import transport
from atnp_sumo.control.proposed import matching_costs_by_vertiport

CASES = [  # agents, vertiports, waiting passengers
    (300, 20, 150), (1000, 20, 400),  # agents to spare
    (300, 20, 600), (1000, 20, 3000), (3000, 50, 5000), (10_000, 100, 12_000),  # backlogs
]


def problem(n: int, m: int, p: int, seed: int):
    """The transportation problem ``distinct_candidates`` builds for such a world."""
    from bench.bench_candidates import make_world

    world = make_world(n, m, p, seed)
    origins = world.passengers.origin[world.passengers.waiting()]
    vertiports, capacity = np.unique(origins, return_counts=True)
    per_vertiport = matching_costs_by_vertiport(world)[:, vertiports]
    classes, supply = np.unique(per_vertiport, axis=0, return_counts=True)
    return classes, supply, capacity


def timed(fn, *args, **kwargs):
    t0 = time.process_time()
    out = fn(*args, **kwargs)
    return out, (time.process_time() - t0) * 1e3


def main(options: argparse.Namespace) -> None:
    print("| agents / vertiports / waiting | root: flow | root: expansion | ratio "
          "| k-best: flow | k-best: expansion | ratio | same optimum / same k costs |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for n, m, p in [case for case in CASES if case[0] <= options.max_agents]:
        times = {key: [] for key in ("rf", "re", "kf", "ke")}
        same_root = same_costs = 0
        reps = options.reps if n < 10_000 else max(1, options.reps // 3)
        for seed in range(reps):
            cost, supply, capacity = problem(n, m, p, seed)
            spare = int(supply.sum()) - int(capacity.sum())
            c, cap = cost, capacity
            if spare > 0:
                c, cap = np.hstack([cost, np.zeros((cost.shape[0], 1))]), np.append(capacity, spare)
            solver = transport._Solver(c, supply, cap, dummy=spare > 0)
            flow_root, t = timed(solver.root)
            times["rf"].append(t)
            expansion_root, t = timed(solver.root_by_expansion)
            times["re"].append(t)
            same_root += abs(flow_root.cost - expansion_root.cost) <= 1e-9 * expansion_root.cost
            by_flow, t = timed(transport.k_best_flows, cost, supply, capacity, options.k,
                               root="flow")
            times["kf"].append(t)
            by_expansion, t = timed(transport.k_best_flows, cost, supply, capacity, options.k,
                                    root="expansion")
            times["ke"].append(t)
            same_costs += np.allclose([x for x, _ in by_flow], [x for x, _ in by_expansion],
                                      rtol=1e-12) if len(by_flow) == len(by_expansion) else 0
        med = {key: float(np.median(v)) for key, v in times.items()}
        print(f"| {n:,} / {m} / {p:,} | {med['rf']:.1f} ms | {med['re']:.1f} ms | "
              f"{med['re'] / med['rf']:.0f}x | {med['kf']:.1f} ms | {med['ke']:.1f} ms | "
              f"{med['ke'] / med['kf']:.1f}x | {same_root} / {same_costs} of {reps} |",
              flush=True)


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--k", type=int, default=10)
    parser.add_argument("--max-agents", type=int, default=10_000,
                        help="skip the cases with more agents")
    main(parser.parse_args())
