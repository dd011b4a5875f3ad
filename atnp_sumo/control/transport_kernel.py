"""The residual graph of the k-best flows (:mod:`atnp_sumo.control.transport`), compiled with numba.

:meth:`~atnp_sumo.control.transport._Solver._moves` collapses a flow's residual graph onto the
columns: ``G[c1, c2]`` is the cheapest move of one unit from column ``c1`` to ``c2`` and
``via[c1, c2]`` the row whose unit moves (the first row, in index order, reaching the minimum).
The numpy version builds an (entries x columns) table of gains and reduces it per column; this
one walks the entries in row-major order and keeps the first strict minimum, the same numbers
and the same rows (the tests compare the two), without the table. :func:`bellman_ford` is the
shortest-path loop of :meth:`~atnp_sumo.control.transport._Solver._path`, the same Jacobi
rounds with the same tolerance and the same first-minimum predecessors.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def column_moves(flow, lower, upper, cost):
    """``(G, via)`` over the ``C`` real columns (the sink's row and column left at ``inf``)."""
    R, C = cost.shape
    G = np.full((C + 1, C + 1), np.inf)
    via = np.zeros((C, C), np.int64)
    seen = np.zeros(C, np.bool_)
    for r in range(R):
        for c in range(C):
            if flow[r, c] <= lower[r, c]:
                continue
            base = cost[r, c]
            first = not seen[c]
            seen[c] = True
            for c2 in range(C):
                g = cost[r, c2] - base if flow[r, c2] < upper[r, c2] else np.inf
                if first or g < G[c, c2]:
                    G[c, c2] = g
                    via[c, c2] = r
    return G, via


@njit(cache=True)
def bellman_ford(dist, G):
    """Rounds of ``dist[b] <- min_a dist[a] + G[a, b]`` (all ``b`` from the previous round), a
    node improving only by more than ``1e-9 (1 + |dist|)``, until none does or ``len(dist)``
    rounds; returns ``(dist, pred)``, ``pred[b]`` the first minimising ``a`` (-1: not moved)."""
    n = dist.size
    dist = dist.copy()
    pred = np.full(n, -1, np.int64)
    value = np.empty(n)
    best = np.empty(n, np.int64)
    for _ in range(n):
        for b in range(n):
            bi = 0
            bv = dist[0] + G[0, b]
            for a in range(1, n):
                v = dist[a] + G[a, b]
                if v < bv:
                    bv = v
                    bi = a
            value[b] = bv
            best[b] = bi
        improved = False
        for b in range(n):
            d = dist[b]
            limit = d - 1e-9 * (1.0 + abs(d)) if np.isfinite(d) else np.inf
            if value[b] < limit:
                improved = True
        if not improved:
            break
        for b in range(n):
            d = dist[b]
            limit = d - 1e-9 * (1.0 + abs(d)) if np.isfinite(d) else np.inf
            if value[b] < limit:
                dist[b] = value[b]
                pred[b] = best[b]
    return dist, pred


_warm = False


def warm_up() -> None:
    """Load (or compile) the kernel once per process, on a tiny problem."""
    global _warm
    if not _warm:
        one = np.ones((1, 1), np.int64)
        column_moves(one, one * 0, one, np.zeros((1, 1)))
        bellman_ford(np.zeros(2), np.zeros((2, 2)))
        _warm = True
