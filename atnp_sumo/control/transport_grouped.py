"""The k best distinct flows over groups of agents that differ by a constant (issue #25).

:func:`~atnp_sumo.control.transport.k_best_flows` merges agents with identical cost rows. Agents
carrying passengers to one destination have rows that differ by a constant, each one's own
remaining flight (``owed`` in :func:`~atnp_sumo.control.proposed.matching_costs_by_vertiport`):
swapping two of them between two vertiports costs exactly the same, so the search lists
equal-cost flows combinatorially often and stops at its bound on heap pops with fewer than k
distinct costs (``air.candidate_sets_truncated``). Here such rows are one *group*:

    cost[r, c] = offset[r] + base[group[r], c]

and a flow is described by what its cost depends on: ``F[g, c]``, how many of group ``g``'s
agents serve column ``c``, and, when there are more agents than passengers, ``D[r]``, how many
of row ``r``'s agents stay free (row ``r`` then costs ``offset[r]`` for each of its other
agents). Which member of a group serves which column does not change the cost, so it is not a
choice; every flow of the rows maps to one ``(F, D)`` of the same cost and back. The k best
distinct costs are therefore the rows' own (the tests compare them with brute-force
enumeration), found without the relabellings. Only the representative flow of a cost can differ
from :func:`k_best_flows`'s, which is the first of many ties it happens to pop.

The search is the same Murty partition (:func:`~atnp_sumo.control.transport.best_distinct`) over
the variables ``x = (F, D)`` with box bounds: a group ships a fixed total (``F[g].sum()`` plus
its members' ``D``), so any other flow lowers some variable of the optimum, and the children
(tighten one variable by one unit, keep the earlier ones) partition a node. A child's optimum is
the parent's plus the cheapest cycle through that variable in the residual graph, collapsed
onto the columns plus one node for "free" (no sink: with agents to spare every column is full):

- column ``a`` to column ``b``: a group with a unit at ``a`` moves it to ``b``,
  ``base[g, b] - base[g, a]``;
- column ``a`` to free: group ``g`` gives up a unit at ``a`` and its member with the largest
  offset that may free one more agent does, ``-base[g, a] - offset``;
- free to column ``b``: the member of ``g`` with the smallest offset that has a free agent
  serves, ``base[g, b] + offset``.

A shortest path visits the free node at most once, so one member's choice per group and
direction is exact. Lower bounds for a node's children come from one all-pairs table, as in
:mod:`~atnp_sumo.control.transport`. This module is numpy (plus that module's compiled
Bellman-Ford): the groups keep the searches short.
"""

from __future__ import annotations

import numpy as np

from atnp_sumo.control import transport
from atnp_sumo.control.transport import COST_TOLERANCE, Flows, _Entries, _Node


def k_best_grouped_flows(base, group, offset, supply, capacity, k: int, *,
                         tol: float = COST_TOLERANCE, max_pops: int | None = None,
                         engine: str = "compiled") -> Flows:
    """The ``k`` cheapest flows of pairwise distinct cost when row ``r`` costs
    ``offset[r] + base[group[r]]`` (see the module docstring): ``[(cost, F)]`` as
    :func:`~atnp_sumo.control.transport.k_best_flows` returns them, ``F`` of shape
    ``(len(group), C)`` over the rows.

    ``base`` is ``(G, C)`` finite, ``group`` ``(R,)`` indices into it, ``offset`` ``(R,)``
    finite, ``supply`` ``(R,)`` and ``capacity`` ``(C,)`` non-negative integers. Within a group
    the agents serving are paired with the columns cheapest first, members of smallest offset
    (the soonest free) first; the cost does not depend on it. Where no two rows share a group,
    this is :func:`~atnp_sumo.control.transport.k_best_flows` itself. ``engine``:
    ``"compiled"`` (:mod:`~atnp_sumo.control.transport_grouped_kernel`) or ``"reference"``
    (numpy), the same flows bit for bit.
    """
    base = np.ascontiguousarray(base, dtype=np.float64)
    group = np.asarray(group, dtype=np.int64)
    # contiguous, as the kernels were compiled for (groups_of's offsets are a column)
    offset = np.ascontiguousarray(offset, dtype=np.float64)
    supply = np.ascontiguousarray(supply, dtype=np.int64)
    capacity = np.ascontiguousarray(capacity, dtype=np.int64)
    if base.ndim != 2 or group.ndim != 1 or capacity.shape != (base.shape[1],):
        raise ValueError(f"base must be (groups, len(capacity)), got {base.shape}")
    if offset.shape != group.shape or supply.shape != group.shape:
        raise ValueError("group, offset and supply must have one entry per row")
    if group.size and (group.min() < 0 or group.max() >= base.shape[0]):
        raise ValueError("group must index base's rows")
    if not (np.isfinite(base).all() and np.isfinite(offset).all()):
        raise ValueError("base and offset must be finite")
    if (supply < 0).any() or (capacity < 0).any():
        raise ValueError("supply and capacity must be >= 0")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if engine not in ("compiled", "reference"):
        raise ValueError(f"engine must be 'compiled' or 'reference', got {engine!r}")
    used, group = np.unique(group, return_inverse=True)  # groups without rows dropped
    base = base[used]
    cost = offset[:, None] + base[group]
    if np.bincount(group).max(initial=0) <= 1:  # nothing to merge
        return transport.k_best_flows(cost, supply, capacity, k, tol=tol, max_pops=max_pops,
                                      engine=engine)
    solver = _GroupedSolver(base, group, offset, supply, capacity, engine=engine)
    spare = int(supply.sum()) - int(capacity.sum())
    if spare <= 0:
        # Every agent serves: a row's offset adds the same to every flow, so the groups' own
        # search (rows ship their whole supply) has the same flows, each shifted by a constant.
        flows = transport.k_best_flows(base, solver.group_supply, capacity, k, tol=tol,
                                       max_pops=max_pops, engine=engine)
        out = Flows()
        out.truncated = flows.truncated
        for _, F in flows:
            rows = solver.expand(F, supply)
            out.append((float(np.sum(rows * cost)), rows))
        return out

    def flow_of(node: _Node) -> np.ndarray:
        F, D = solver.split(node.flow)
        return solver.expand(F, supply - D)

    return transport.best_distinct(solver, solver.root(cost, spare), k, tol=tol,
                                   max_pops=max_pops, flow_of=flow_of)


def groups_of(cost_base: np.ndarray, offset: np.ndarray):
    """Rows ``offset[a] + cost_base[a]`` (one per agent) as :func:`k_best_grouped_flows` takes
    them: ``(base, group, row_offset, supply, row_of_agent)``, a row being the agents with one
    base row and one offset (identical costs), a group the rows with one base row."""
    base, agent_group, _ = unique_rows(cost_base)
    keys = np.column_stack([agent_group.astype(np.float64), offset])
    rows, row_of_agent, supply = unique_rows(keys)
    return (base, rows[:, 0].astype(np.int64), np.ascontiguousarray(rows[:, 1]), supply,
            row_of_agent)


def unique_rows(a: np.ndarray):
    """``numpy.unique(a, axis=0, return_inverse=True, return_counts=True)`` for a float matrix,
    the inverse flat: the same rows in the same (lexicographic) order. Rows are told apart by
    their bytes (a hash-free sort of fixed-width records, several times faster than numpy's
    field-by-field comparison at a thousand rows), then the distinct rows alone are put in
    numpy's order. Bytes and values part only at -0.0 and NaN, which go to numpy itself."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    if (a.ndim != 2 or a.shape[0] == 0 or a.shape[1] == 0 or np.isnan(a).any()
            or ((a == 0.0) & np.signbit(a)).any()):
        rows, inverse, counts = np.unique(a, axis=0, return_inverse=True, return_counts=True)
        return rows, inverse.reshape(-1), counts
    records = a.view(np.dtype((np.void, a.dtype.itemsize * a.shape[1]))).reshape(-1)
    _, first, inverse, counts = np.unique(records, return_index=True, return_inverse=True,
                                          return_counts=True)
    rows = a[first]
    order = np.lexsort(rows.T[::-1])
    rank = np.empty(order.size, np.intp)
    rank[order] = np.arange(order.size)
    return rows[order], rank[inverse.reshape(-1)], counts[order]


class _GroupedSolver:
    """The partition's nodes over ``x = (F.ravel(), D)``, with bounds of the same shape."""

    def __init__(self, base, group, offset, supply, capacity, *, engine: str = "compiled"):
        self.engine = engine
        if engine == "compiled":
            from atnp_sumo.control import transport_grouped_kernel

            self._kernel = transport_grouped_kernel
        self.base, self.group, self.offset = base, group, offset
        self.supply, self.capacity = supply, capacity
        self.G, self.C = base.shape
        self.R = group.size
        self.nf = self.G * self.C
        self.group_supply = np.bincount(group, weights=supply, minlength=self.G).astype(np.int64)
        # members by group, smallest offset first: a group's run in this order
        self.order = np.lexsort((np.arange(self.R), offset, group))
        runs = group[self.order]
        self.starts = np.flatnonzero(np.r_[True, runs[1:] != runs[:-1]])
        self.cheapest_first = np.argsort(base, axis=1, kind="stable")  # each group's columns

    def split(self, x):
        return x[: self.nf].reshape(self.G, self.C), x[self.nf:]

    def total(self, x) -> float:
        F, D = self.split(x)
        return float(np.sum(F * self.base)) + float(np.sum(self.offset * (self.supply - D)))

    def root(self, cost, spare) -> _Node:
        """The rows' optimum, summed per group: OR-Tools' min-cost flow on the rows that may
        serve, checked in floats (:meth:`transport._Solver.root`). Not the Hungarian
        expansion, even for small problems: with thousands of agents to spare it is agents x
        (passengers + free slots) large (36 ms a call at 3,000 aircraft, against about 1 ms)."""
        rows = transport._Solver(np.hstack([cost, np.zeros((self.R, 1))]), self.supply,
                                 np.append(self.capacity, spare), dummy=True).root()
        F = np.zeros((self.G, self.C), np.int64)
        np.add.at(F, self.group, rows.flow[:, : self.C])
        x = np.concatenate([F.ravel(), rows.flow[:, self.C]])
        upper = np.concatenate([np.minimum(self.group_supply[:, None],
                                           self.capacity[None, :]).ravel(), self.supply])
        return _Node(self.total(x), x, np.zeros_like(x), upper)

    def expand(self, F, serving) -> np.ndarray:
        """Group flow ``F`` as a flow of the rows, ``serving[r]`` of row r's agents serving:
        within a group, rows of smallest offset take the group's cheapest columns first (the
        group's units laid end to end, members' and columns' intervals overlapped)."""
        if self.engine == "compiled":
            return self._kernel.expand(np.ascontiguousarray(F), np.asarray(serving, np.int64),
                                       self.order, self.starts, self.group,
                                       self.cheapest_first)
        o = self.order
        units = np.asarray(serving, np.int64)[o]
        ends = np.cumsum(units)
        run_start = np.repeat(ends[self.starts] - units[self.starts],
                              np.diff(np.r_[self.starts, self.R]))
        member_hi = ends - run_start  # each member's interval within its group's units
        member_lo = member_hi - units
        cols = self.cheapest_first
        column_hi = np.cumsum(np.take_along_axis(F, cols, axis=1), axis=1)
        column_lo = column_hi - np.take_along_axis(F, cols, axis=1)
        g = self.group[o]
        overlap = (np.minimum(member_hi[:, None], column_hi[g])
                   - np.maximum(member_lo[:, None], column_lo[g]))
        out = np.zeros((self.R, self.C), np.int64)
        np.put_along_axis(out, cols[g], np.maximum(overlap, 0), axis=1)
        result = np.empty_like(out)
        result[o] = out
        return result

    # -- the residual graph over the columns and the free node (index C) ----------------------

    def _members(self, free, lower, upper):
        """Per group, the member that would free one more agent (largest offset with
        ``D < upper``; -1 if none), the one that would put a free agent to work (smallest
        offset with ``D > lower``), and the second of the first kind (for the bounds)."""
        o, R = self.order, self.R
        index = np.arange(R)
        may_free = (free < upper)[o]
        may_serve = (free > lower)[o]
        last = np.maximum.reduceat(np.where(may_free, index, -1), self.starts)
        first = np.minimum.reduceat(np.where(may_serve, index, R), self.starts)
        frees = np.where(last >= 0, o[np.maximum(last, 0)], -1)
        serves = np.where(first < R, o[np.minimum(first, R - 1)], -1)
        # the runner-up: the last eligible before the last one
        before = np.where(may_free & (index < np.repeat(last, np.diff(np.r_[self.starts, R]))),
                          index, -1)
        second = np.maximum.reduceat(before, self.starts)
        second = np.where(second >= 0, o[np.maximum(second, 0)], -1)
        return frees, serves, second

    def _moves(self, x, lower, upper):
        """``(G, via, enter, frees, serves, second)``: ``G[a, b]`` the cheapest move of one
        unit from node a to node b (C: the free node), ``via[a, b]`` the moving group,
        ``enter[g, b]`` what a unit of group g costs at b (inf where it may not enter)."""
        C = self.C
        F, D = self.split(x)
        LF, LD = self.split(lower)
        UF, UD = self.split(upper)
        frees, serves, second = self._members(D, LD, UD)
        enter = np.empty((self.G, C + 1))
        enter[:, :C] = np.where(F < UF, self.base, np.inf)
        enter[:, C] = np.where(frees >= 0, -self.offset[np.maximum(frees, 0)], np.inf)
        Gm = np.full((C + 1, C + 1), np.inf)
        via = np.full((C + 1, C + 1), -1, np.int64)
        rows, cols = np.nonzero(F > LF)
        if rows.size:
            gain = enter[rows] - self.base[rows, cols][:, None]
            order = np.argsort(cols, kind="stable")
            rows, cols, gain = rows[order], cols[order], gain[order]
            starts = np.flatnonzero(np.r_[True, cols[1:] != cols[:-1]])
            present = cols[starts]
            Gm[present] = np.minimum.reduceat(gain, starts, axis=0)
            for p, s, e in zip(present, starts, np.r_[starts[1:], rows.size], strict=True):
                via[p] = rows[s + np.argmin(gain[s:e], axis=0)]
        able = np.flatnonzero(serves >= 0)
        if able.size:
            gain = enter[able] + self.offset[serves[able]][:, None]
            Gm[C] = gain.min(axis=0)
            via[C] = able[np.argmin(gain, axis=0)]
        np.fill_diagonal(Gm, np.inf)
        return Gm, via, enter, frees, serves, second

    def children(self, node: _Node):
        """Lower bounds of every child (the same path with the child's own earlier-entry
        bounds ignored, from one all-pairs table), and the entries with finite ones."""
        if self.engine == "compiled":
            bounds, ids = self._kernel.children_bounds(
                node.flow, node.lower, node.upper, node.cost, self.base, self.offset,
                self.group, self.order, self.starts)
            return bounds.tolist(), _Entries(np.flatnonzero(np.isfinite(bounds)).tolist(), ids,
                                             None)
        C = self.C
        F, D = self.split(node.flow)
        LF, LD = self.split(node.lower)
        Gm, _, enter, frees, _, second = self._moves(node.flow, node.lower, node.upper)
        apsp = Gm.copy()
        np.fill_diagonal(apsp, 0.0)
        for m in range(C + 1):
            apsp = np.minimum(apsp, apsp[:, m:m + 1] + apsp[m:m + 1, :])
        rows, cols = np.nonzero(F > LF)
        first = enter[rows].copy()
        first[np.arange(rows.size), cols] = np.inf  # the child's own bound: not back to c
        bound_f = node.cost - self.base[rows, cols] + (first + apsp[:, cols].T).min(axis=1)
        members = np.flatnonzero(D > LD)
        g = self.group[members]
        runner_up = np.where(second[g] >= 0, -self.offset[np.maximum(second[g], 0)], np.inf)
        direct = np.where(frees[g] == members, runner_up, enter[g, C])  # another member frees
        through = (enter[g, :C] + apsp[:C, C][None, :]).min(axis=1, initial=np.inf)
        bound_d = node.cost + self.offset[members] + np.minimum(direct, through)
        bounds = np.concatenate([bound_f, bound_d])
        ids = np.concatenate([rows * C + cols, self.nf + members])
        return bounds.tolist(), _Entries(np.flatnonzero(np.isfinite(bounds)).tolist(), ids,
                                         None)

    def solve(self, child: tuple) -> _Node | None:
        """The child ``(parent, i, ids, _)``'s optimum: variables ``ids[:i]`` kept at the
        parent's values, ``ids[i]`` one unit less (None if infeasible)."""
        from atnp_sumo.control.transport_kernel import bellman_ford

        parent, i, ids, _ = child
        if self.engine == "compiled":
            status, cost, x, lower, upper = self._kernel.solve_child(
                parent.flow, parent.lower, parent.upper, ids, i, self.base, self.offset,
                self.group, self.order, self.starts, self.supply)
            if status == self._kernel.INFEASIBLE:
                return None
            if status == self._kernel.PREDECESSOR_CYCLE:
                raise RuntimeError("k_best_grouped_flows: the path's predecessors form a cycle")
            return _Node(cost, x, lower, upper)
        lower = parent.lower.copy()
        lower[ids[:i]] = parent.flow[ids[:i]]
        upper = parent.upper.copy()
        e = int(ids[i])
        upper[e] = parent.flow[e] - 1
        Gm, via, enter, frees, serves, _ = self._moves(parent.flow, lower, upper)
        C = self.C
        if e < self.nf:  # a unit of group g leaves column target
            g, target = divmod(e, C)
        else:  # a free agent of row r serves
            r = e - self.nf
            g, target = int(self.group[r]), C
        dist, pred = bellman_ford(enter[g].copy(), Gm)
        if not np.isfinite(dist[target]):
            return None
        path, node, seen = [], target, 0
        while node != -1:
            if seen > C + 1:
                raise RuntimeError("k_best_grouped_flows: the path's predecessors form a cycle")
            path.append((int(pred[node]), int(node)))
            node = int(pred[node])
            seen += 1
        x = parent.flow.copy()
        F, D = self.split(x)
        if e < self.nf:
            F[g, target] -= 1
        else:
            D[r] -= 1
        for a, b in reversed(path):
            mover = g if a == -1 else int(via[a, b])
            if a >= 0:  # the mover leaves a
                if a < C:
                    F[mover, a] -= 1
                else:
                    D[serves[mover]] -= 1
            if b < C:
                F[mover, b] += 1
            else:
                D[frees[mover]] += 1
        return _Node(self.total(x), x, lower, upper)
