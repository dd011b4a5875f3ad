"""The grouped k-best flows' residual graph (:mod:`atnp_sumo.control.transport_grouped`),
compiled with numba.

The same numbers as the numpy methods of ``_GroupedSolver`` from the same operations in the same
order (first minima, ``(a - b) + c``, Floyd-Warshall reading the previous round's row and
column, numpy's pairwise sums for a node's cost); the tests compare the two with ``==``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from atnp_sumo.control.transport_kernel import all_pairs, bellman_ford, pairwise_sum

FEASIBLE, INFEASIBLE, PREDECESSOR_CYCLE = 0, 1, 2


@njit(cache=True)
def members(D, lower_d, upper_d, order, starts):
    """Per group: the member that would free one more agent (largest offset with ``D <
    upper``), the one that would put a free agent to work (smallest offset with ``D > lower``)
    and the runner-up of the first kind; -1 where none."""
    n_groups, R = starts.size, order.size
    frees = np.full(n_groups, -1, np.int64)
    serves = np.full(n_groups, -1, np.int64)
    second = np.full(n_groups, -1, np.int64)
    for g in range(n_groups):
        s = starts[g]
        e = starts[g + 1] if g + 1 < n_groups else R
        for t in range(e - 1, s - 1, -1):
            r = order[t]
            if D[r] < upper_d[r]:
                if frees[g] < 0:
                    frees[g] = r
                else:
                    second[g] = r
                    break
        for t in range(s, e):
            r = order[t]
            if D[r] > lower_d[r]:
                serves[g] = r
                break
    return frees, serves, second


@njit(cache=True)
def moves(F, LF, UF, D, LD, UD, base, offset, order, starts):
    """``(Gm, via, enter, frees, serves, second)`` as ``_GroupedSolver._moves``."""
    G, C = base.shape
    frees, serves, second = members(D, LD, UD, order, starts)
    enter = np.empty((G, C + 1))
    for g in range(G):
        for c in range(C):
            enter[g, c] = base[g, c] if F[g, c] < UF[g, c] else np.inf
        enter[g, C] = -offset[frees[g]] if frees[g] >= 0 else np.inf
    Gm = np.full((C + 1, C + 1), np.inf)
    via = np.full((C + 1, C + 1), -1, np.int64)
    seen = np.zeros(C, np.bool_)
    # from a real column a: the groups with a unit there that may leave, lowest group first
    for g in range(G):
        for a in range(C):
            if F[g, a] > LF[g, a]:
                for b in range(C + 1):
                    gain = enter[g, b] - base[g, a]
                    if not seen[a] or gain < Gm[a, b]:
                        Gm[a, b] = gain
                        via[a, b] = g
                seen[a] = True
    # from the free node: the groups with a member whose free agent may serve
    any_able = False
    for g in range(G):
        if serves[g] >= 0:
            for b in range(C + 1):
                gain = enter[g, b] + offset[serves[g]]
                if not any_able or gain < Gm[C, b]:
                    Gm[C, b] = gain
                    via[C, b] = g
            any_able = True
    for c in range(C + 1):
        Gm[c, c] = np.inf
    return Gm, via, enter, frees, serves, second


@njit(cache=True)
def children_bounds(x, lower, upper, cost, base, offset, group, order, starts):
    """``(bounds, ids)`` as ``_GroupedSolver.children``: every child's lower bound and the
    variable it tightens, the columns' entries (row-major) first, then the free agents'."""
    G, C = base.shape
    nf = G * C
    F = x[:nf].reshape(G, C)
    LF = lower[:nf].reshape(G, C)
    UF = upper[:nf].reshape(G, C)
    D, LD, UD = x[nf:], lower[nf:], upper[nf:]
    Gm, via, enter, frees, serves, second = moves(F, LF, UF, D, LD, UD, base, offset, order,
                                                  starts)
    n = C + 1
    apsp = all_pairs(Gm)
    count_f = 0
    for g in range(G):
        for c in range(C):
            if F[g, c] > LF[g, c]:
                count_f += 1
    count_d = 0
    for r in range(D.size):
        if D[r] > LD[r]:
            count_d += 1
    bounds = np.empty(count_f + count_d)
    ids = np.empty(count_f + count_d, np.int64)
    q = 0
    for g in range(G):
        for c in range(C):
            if F[g, c] > LF[g, c]:
                best = np.inf
                for y in range(n):
                    first = np.inf if y == c else enter[g, y]
                    v = first + apsp[y, c]
                    if v < best:
                        best = v
                bounds[q] = cost - base[g, c] + best
                ids[q] = g * C + c
                q += 1
    for r in range(D.size):
        if D[r] > LD[r]:
            g = group[r]
            if frees[g] == r:
                direct = -offset[second[g]] if second[g] >= 0 else np.inf
            else:
                direct = enter[g, C]
            through = np.inf
            for y in range(C):
                v = enter[g, y] + apsp[y, C]
                if v < through:
                    through = v
            bounds[q] = cost + offset[r] + min(direct, through)
            ids[q] = nf + r
            q += 1
    return bounds, ids


@njit(cache=True)
def total(x, base, offset, supply):
    """``_GroupedSolver.total``: ``np.sum(F * base) + np.sum(offset * (supply - D))``, the
    same float."""
    G, C = base.shape
    nf = G * C
    served = np.empty(nf)
    for q in range(nf):
        served[q] = x[q] * base[q // C, q % C]
    left = np.empty(offset.size)
    for r in range(offset.size):
        left[r] = offset[r] * (supply[r] - x[nf + r])
    return (0.0 + pairwise_sum(served)) + (0.0 + pairwise_sum(left))


@njit(cache=True)
def expand(F, serving, order, starts, group, cheapest_first):
    """``_GroupedSolver.expand``: within each group, rows in ``order`` (smallest offset first)
    take the group's units column by column, cheapest first."""
    G, C = F.shape
    R = order.size
    out = np.zeros((R, C), np.int64)
    left = np.empty(C, np.int64)
    for g in range(G):
        s = starts[g]
        e = starts[g + 1] if g + 1 < G else R
        for c in range(C):
            left[c] = F[g, cheapest_first[g, c]]
        c = 0
        for t in range(s, e):
            r = order[t]
            need = serving[r]
            while need > 0:
                while c < C and left[c] == 0:
                    c += 1
                if c == C:  # never for a consistent flow; no write past the row
                    raise ValueError("expand: the rows serve more units than the group's flow")
                take = min(need, left[c])
                out[r, cheapest_first[g, c]] += take
                left[c] -= take
                need -= take
    return out


@njit(cache=True)
def solve_child(x, lower, upper, ids, i, base, offset, group, order, starts, supply):
    """``(status, cost, x, lower, upper)`` as ``_GroupedSolver.solve``."""
    G, C = base.shape
    nf = G * C
    lower = lower.copy()
    upper = upper.copy()
    for t in range(i):
        lower[ids[t]] = x[ids[t]]
    e = ids[i]
    upper[e] = x[e] - 1
    F = x[:nf].reshape(G, C)
    D = x[nf:]
    Gm, via, enter, frees, serves, second = moves(
        F, lower[:nf].reshape(G, C), upper[:nf].reshape(G, C), D, lower[nf:], upper[nf:],
        base, offset, order, starts)
    if e < nf:
        g, target = e // C, e % C
        r = -1
    else:
        r = e - nf
        g, target = group[r], C
    dist, pred = bellman_ford(enter[g].copy(), Gm)
    if not np.isfinite(dist[target]):
        return INFEASIBLE, 0.0, x, lower, upper
    new = x.copy()
    NF = new[:nf].reshape(G, C)
    ND = new[nf:]
    if r < 0:
        NF[g, target] -= 1
    else:
        ND[r] -= 1
    # the path from the target back to its first node, then applied in any order (each move
    # is one unit's change of two variables)
    node, seen = target, 0
    while node != -1:
        if seen > C + 1:
            return PREDECESSOR_CYCLE, 0.0, x, lower, upper
        a, b = pred[node], node
        mover = g if a == -1 else via[a, b]
        if a >= 0:
            if a < C:
                NF[mover, a] -= 1
            else:
                ND[serves[mover]] -= 1
        if b < C:
            NF[mover, b] += 1
        else:
            ND[frees[mover]] += 1
        node = a
        seen += 1
    return FEASIBLE, total(new, base, offset, supply), new, lower, upper


_warm = False


def warm_up() -> None:
    """Load (or compile) the kernels once per process, on a tiny problem."""
    global _warm
    if not _warm:
        # one group of two rows, one agent each, one column: one serves, one is free
        x = np.array([1, 1, 0], np.int64)
        one = np.ones(3, np.int64)
        base = np.zeros((1, 1))
        offset = np.zeros(2)
        group = np.zeros(2, np.int64)
        order = np.arange(2, dtype=np.int64)
        starts = np.zeros(1, np.int64)
        children_bounds(x, x * 0, one, 0.0, base, offset, group, order, starts)
        solve_child(x, x * 0, one, np.zeros(1, np.int64), 0, base, offset, group, order,
                    starts, one[:2])
        # one unit of the group's flow, served by the first of its two rows
        expand(np.ones((1, 1), np.int64), np.array([1, 0], np.int64), order, starts, group,
               np.zeros((1, 1), np.int64))
        _warm = True
