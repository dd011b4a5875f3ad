"""Time Murty's k best assignments on agent x passenger distance matrices (a script, not a test).

    PYTHONPATH=. python bench/bench_murty.py [--reps 10] [--k 10] [--plain-reps 2]

Costs are Euclidean distances [m] between uniform random agents and passenger origins in a 40 km
square, as Algorithm GetCosts produces them. There is one matrix per repetition (seeds
0..reps-1), for 300 x 300, 300 agents x 50 passengers, and 50 x 300. For each case the script
prints the median and maximum milliseconds of ``k_best_assignments`` (the default "dual"
method). For comparison it also prints one ``scipy.optimize.linear_sum_assignment`` solve (the
best assignment alone), and the plain Murty method (``method="scipy"``) on the first
``--plain-reps`` matrices, after checking that both methods return the same costs. The project's
target is a median of 50 ms or less for 300 x 300 with k = 10.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import linear_sum_assignment

from atnp_sumo.control.murty import k_best_assignments

SIDE_M = 40_000.0
CASES = [(300, 300), (300, 50), (50, 300)]  # agents, passengers


def distance_matrix(agents: int, passengers: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    a = rng.uniform(0.0, SIDE_M, (agents, 2))
    o = rng.uniform(0.0, SIDE_M, (passengers, 2))
    return np.hypot(a[:, None, 0] - o[None, :, 0], a[:, None, 1] - o[None, :, 1])


def timed_ms(f, *args, **kwargs) -> tuple[float, object]:
    t0 = time.perf_counter()
    result = f(*args, **kwargs)
    return (time.perf_counter() - t0) * 1e3, result


def get_options(args=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=10, help="matrices (seeds) per case")
    parser.add_argument("--k", type=int, default=10, help="assignments ranked per matrix")
    parser.add_argument("--plain-reps", type=int, default=2,
                        help="matrices per case also run with the plain method (0: skip)")
    return parser.parse_args(args)


def main(options: argparse.Namespace) -> None:
    k = options.k
    k_best_assignments(distance_matrix(30, 30, 99), k)  # warm-up
    for agents, passengers in CASES:
        matrices = [distance_matrix(agents, passengers, s) for s in range(options.reps)]
        dual_ms, lsa_ms, spread, best = [], [], [], []
        for C in matrices:
            ms, result = timed_ms(k_best_assignments, C, k)
            dual_ms.append(ms)
            spread.append(result[-1].cost - result[0].cost)
            best.append(result[0].cost)
            lsa_ms.append(timed_ms(linear_sum_assignment, C)[0])
        print(f"{agents} agents x {passengers} passengers, k = {k}, {options.reps} matrices:")
        print(f"  k_best_assignments (dual):  median {np.median(dual_ms):7.2f} ms, "
              f"max {np.max(dual_ms):7.2f} ms")
        print(f"  one linear_sum_assignment:  median {np.median(lsa_ms):7.2f} ms, "
              f"max {np.max(lsa_ms):7.2f} ms")
        print(f"  k-th best minus best: median {np.median(spread):.2f} m "
              f"(median best total {np.median(best) / 1000:.0f} km)")
        plain_ms = []
        for C in matrices[: options.plain_reps]:
            ms, plain = timed_ms(k_best_assignments, C, k, method="scipy")
            plain_ms.append(ms)
            fast = k_best_assignments(C, k)
            if not np.allclose([a.cost for a in plain], [a.cost for a in fast], rtol=1e-12):
                raise SystemExit("the dual and plain methods disagree")
        if plain_ms:
            print(f"  plain Murty (scipy):        median {np.median(plain_ms):7.2f} ms, "
                  f"max {np.max(plain_ms):7.2f} ms over {len(plain_ms)} matrices "
                  f"(same costs as dual)")


if __name__ == "__main__":
    main(get_options())
