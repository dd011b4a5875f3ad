"""Candidate generation of the proposed assignment: twins vs plain Murty (issue #4).

    python bench/bench_assignment.py

300 agents and 300 waiting passengers over 20 (and 100) vertiports in a 120 km square, k = 10:
median and max ms of :func:`k_best_candidates` (the structure-aware path) and of Murty's
algorithm on the same matrix, and how often the twin path applied. Figures, not asserts.
"""

from __future__ import annotations

import time

import numpy as np

from atnp_sumo.control.murty import k_best_assignments
from atnp_sumo.control.proposed import k_best_candidates


def main() -> None:
    rng = np.random.default_rng(0)
    for m in (20, 100):
        fast, plain, twin = [], [], 0
        for _ in range(15):
            agents = rng.uniform(0, 120_000, (300, 2))
            vps = rng.uniform(0, 120_000, (m, 2))
            origin = np.sort(rng.integers(0, m, 300))
            cost = np.hypot(*(agents[:, None, :] - vps[None, origin, :]).transpose(2, 0, 1))
            t = time.perf_counter()
            got = k_best_candidates(cost, origin, 10)
            fast.append(time.perf_counter() - t)
            t = time.perf_counter()
            want = k_best_assignments(cost, 10)
            plain.append(time.perf_counter() - t)
            assert np.allclose([g.cost for g in got], [w.cost for w in want])
            twin += len({round(g.cost, 6) for g in got}) == 1
        print(f"300 x 300, {m} vertiports, k = 10: twins {1000 * np.median(fast):.1f} ms median "
              f"({1000 * max(fast):.1f} max), Murty {1000 * np.median(plain):.1f} ms median "
              f"({1000 * max(plain):.1f} max); twin path in {twin}/15")


if __name__ == "__main__":
    main()
