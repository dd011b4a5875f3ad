"""The residual graph of the k-best flows (:mod:`atnp_sumo.control.transport`), compiled with numba.

:meth:`~atnp_sumo.control.transport._Solver._moves` collapses a flow's residual graph onto the
columns: ``G[c1, c2]`` is the cheapest move of one unit from column ``c1`` to ``c2`` and
``via[c1, c2]`` the row whose unit moves (the first row, in index order, reaching the minimum).
The numpy version builds an (entries x columns) table of gains and reduces it per column; this
one walks the entries in row-major order and keeps the first strict minimum, the same numbers
and the same rows (the tests compare the two), without the table. :func:`bellman_ford` is the
shortest-path loop of :meth:`~atnp_sumo.control.transport._Solver._path`, the same Jacobi
rounds with the same tolerance and the same first-minimum predecessors.

:func:`solve_child` and :func:`children_bounds` are the whole of ``_Solver.solve`` and
``_Solver.children`` (issue #25 item 5: per call they were mostly numpy's overhead around the
two kernels above). A pure speed-up, so bit-identical: the same floats from the same operations
in the same order (the children's ``(a - b) + c``, Floyd-Warshall reading the previous round's
row and column, first minima, numpy's pairwise sum for a flow's cost in :func:`flow_cost`); the
tests compare them with the numpy code with ``==``.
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


@njit(cache=True)
def all_pairs(G):
    """Floyd-Warshall over ``G`` with a zero diagonal: each round reads row and column ``m`` as
    they were before it (numpy's ``np.minimum(apsp, apsp[:, m:m+1] + apsp[m:m+1, :])``)."""
    n = G.shape[0]
    apsp = G.copy()
    for a in range(n):
        apsp[a, a] = 0.0
    through_row = np.empty(n)
    through_col = np.empty(n)
    for m in range(n):
        for a in range(n):
            through_col[a] = apsp[a, m]
            through_row[a] = apsp[m, a]
        for a in range(n):
            for b in range(n):
                v = through_col[a] + through_row[b]
                if v < apsp[a, b]:
                    apsp[a, b] = v
    return apsp


@njit(cache=True)
def residual_moves(flow, lower, upper, cost, capacity):
    """:meth:`~atnp_sumo.control.transport._Solver._moves` whole: :func:`column_moves` plus no
    move within a column and the sink's moves (into spare capacity, out of a loaded column)."""
    R, C = cost.shape
    G, via = column_moves(flow, lower, upper, cost)
    for c in range(C):
        G[c, c] = np.inf
        load = 0
        for r in range(R):
            load += flow[r, c]
        G[c, C] = 0.0 if load < capacity[c] else np.inf
        G[C, c] = 0.0 if load > 0 else np.inf
    return G, via


@njit(cache=True)
def _pairwise_block(values, start, n):
    """numpy's pairwise sum of at most 128 values: in order below eight, else eight running
    sums combined as a tree, then the remainder in order."""
    if n < 8:
        total = 0.0
        for i in range(start, start + n):
            total += values[i]
        return total
    s0, s1, s2, s3 = values[start], values[start + 1], values[start + 2], values[start + 3]
    s4, s5, s6, s7 = values[start + 4], values[start + 5], values[start + 6], values[start + 7]
    i = start + 8
    end = start + n - n % 8
    while i < end:
        s0 += values[i]
        s1 += values[i + 1]
        s2 += values[i + 2]
        s3 += values[i + 3]
        s4 += values[i + 4]
        s5 += values[i + 5]
        s6 += values[i + 6]
        s7 += values[i + 7]
        i += 8
    total = ((s0 + s1) + (s2 + s3)) + ((s4 + s5) + (s6 + s7))
    while i < start + n:
        total += values[i]
        i += 1
    return total


@njit(cache=True)
def pairwise_sum(values):
    """``values`` (1-d, float64) summed exactly as numpy's ``np.sum`` sums a contiguous float64
    array: pairwise, blocks of at most 128 (:func:`_pairwise_block`), a longer run split in two
    at a multiple of eight below its half. numpy recurses; this walks the same tree with a
    stack (numba's cache does not keep recursive functions safely)."""
    starts = np.empty(64, np.int64)  # the segments being split (depth < 64 for any size)
    sizes = np.empty(64, np.int64)
    stage = np.empty(64, np.int64)  # 0: split it, 1: its left half summed, 2: both
    sums = np.empty(64)
    depth, held = 0, 0
    starts[0], sizes[0], stage[0] = 0, values.size, 0
    while depth >= 0:
        start, n = starts[depth], sizes[depth]
        if n <= 128:
            sums[held] = _pairwise_block(values, start, n)
            held += 1
            depth -= 1
            continue
        half = n // 2
        half -= half % 8
        if stage[depth] == 0:
            stage[depth] = 1
            depth += 1
            starts[depth], sizes[depth], stage[depth] = start, half, 0
        elif stage[depth] == 1:
            stage[depth] = 2
            depth += 1
            starts[depth], sizes[depth], stage[depth] = start + half, n - half, 0
        else:
            held -= 1
            sums[held - 1] = sums[held - 1] + sums[held]
            depth -= 1
    return sums[0]


@njit(cache=True)
def flow_cost(flow, cost):
    """``float(np.sum(flow * cost))``, the same float (numpy's reduction starts from 0.0), for
    C-ordered ``flow`` and ``cost`` (numpy sums such a product as one flat run, row by row; the
    caller makes both C-ordered)."""
    R, C = cost.shape
    product = np.empty(R * C)
    for r in range(R):
        for c in range(C):
            product[r * C + c] = flow[r, c] * cost[r, c]
    return 0.0 + pairwise_sum(product)


#: :func:`solve_child`'s status codes
SOLVED, INFEASIBLE, PREDECESSOR_CYCLE = 0, 1, 2


@njit(cache=True)
def solve_child(flow, parent_lower, parent_upper, rows, cols, i, cost, capacity):
    """:meth:`~atnp_sumo.control.transport._Solver.solve` whole: the child's bounds (entries
    ``rows[:i], cols[:i]`` kept at the parent's flow, entry ``i`` one unit less), the shortest
    path from row ``rows[i]`` to column ``cols[i]`` by :func:`bellman_ford`, and the flow moved
    along it. Returns ``(status, cost, bounds)``: :data:`SOLVED`, :data:`INFEASIBLE` (no path)
    or :data:`PREDECESSOR_CYCLE` (the predecessors close a cycle: only rounding could); the
    child's cost (:func:`flow_cost`) and ``bounds``, its flow, lower and upper bounds stacked
    (one array to hand back to Python, not three)."""
    R, C = cost.shape
    bounds = np.empty((3, R, C), np.int64)
    new, lower, upper = bounds[0], bounds[1], bounds[2]
    new[:] = flow
    lower[:] = parent_lower
    for j in range(i):
        lower[rows[j], cols[j]] = flow[rows[j], cols[j]]
    upper[:] = parent_upper
    r, c = rows[i], cols[i]
    upper[r, c] = flow[r, c] - 1
    G, via = residual_moves(flow, lower, upper, cost, capacity)
    dist = np.full(C + 1, np.inf)
    for b in range(C):
        if flow[r, b] < upper[r, b]:
            dist[b] = cost[r, b]
    dist, pred = bellman_ford(dist, G)
    if not np.isfinite(dist[c]):
        return INFEASIBLE, 0.0, bounds
    # Walk the predecessors back from column c, moving one unit along each edge (integer
    # updates: their order does not matter).
    new[r, c] -= 1
    node, seen = c, 0
    while node != -1:
        if seen > C + 1:
            return PREDECESSOR_CYCLE, 0.0, bounds
        a = pred[node]
        if a == -1:  # the row's own unit enters its first column
            if node < C:
                new[r, node] += 1
        elif a < C and node < C:
            row = via[a, node]
            new[row, a] -= 1
            new[row, node] += 1
        # edges into or out of the sink only move spare capacity
        node = a
        seen += 1
    return SOLVED, flow_cost(new, cost), bounds


@njit(cache=True)
def children_bounds(flow, lower, upper, cost, capacity, node_cost):
    """:meth:`~atnp_sumo.control.transport._Solver.children` whole: the node's entries with
    ``flow > lower`` in row-major order ``(rows, cols)``, each child's lower bound from one
    Floyd-Warshall table of the residual graph, and, of the children with finite bounds, their
    positions among those children in stable bound order with their bounds in that order.
    Returns ``(entries, picks, sorted_bounds)``: ``entries`` the (2, E) rows and columns,
    ``picks`` the (2, F) entry index of each finite child and its stable bound order."""
    R, C = cost.shape
    E = 0
    for r in range(R):
        for c in range(C):
            if flow[r, c] > lower[r, c]:
                E += 1
    entries = np.empty((2, E), np.int64)
    rows, cols = entries[0], entries[1]
    e = 0
    for r in range(R):
        for c in range(C):
            if flow[r, c] > lower[r, c]:
                rows[e] = r
                cols[e] = c
                e += 1
    bounds = np.empty(E)
    if E == 0:
        return entries, np.empty((2, 0), np.int64), bounds
    G, _ = residual_moves(flow, lower, upper, cost, capacity)
    apsp = all_pairs(G)
    finite = 0
    for e in range(E):
        r, c = rows[e], cols[e]
        best = np.inf
        for c2 in range(C):
            start = cost[r, c2] if (flow[r, c2] < upper[r, c2] and c2 != c) else np.inf
            v = start + apsp[c2, c]
            if v < best:
                best = v
        bounds[e] = (node_cost - cost[r, c]) + best
        if np.isfinite(bounds[e]):
            finite += 1
    picks = np.empty((2, finite), np.int64)
    kept = picks[0]
    q = 0
    for e in range(E):
        if np.isfinite(bounds[e]):
            kept[q] = e
            q += 1
    kept_bounds = bounds[kept]
    picks[1] = np.argsort(kept_bounds, kind="mergesort")  # stable: ties by entry
    return entries, picks, kept_bounds[picks[1]]


_warm = False


def warm_up() -> None:
    """Load (or compile) the kernel once per process, on a tiny problem."""
    global _warm
    if not _warm:
        one = np.ones((1, 1), np.int64)
        column_moves(one, one * 0, one, np.zeros((1, 1)))
        bellman_ford(np.zeros(2), np.zeros((2, 2)))
        rows = np.zeros(1, np.int64)
        solve_child(one, one * 0, one, rows, rows, 0, np.zeros((1, 1)), rows + 1)
        children_bounds(one, one * 0, one, np.zeros((1, 1)), rows + 1, 0.0)
        flow_cost(one, np.zeros((1, 1)))
        _warm = True
