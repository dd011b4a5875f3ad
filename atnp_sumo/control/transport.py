"""The k best *distinct* agent -> vertiport assignments (Murty's partition over flows).

The proposed assignment's costs depend only on where an agent is and which vertiport a passenger
waits at, so the waiting passengers of a vertiport are interchangeable, and so are agents with
identical cost rows (idle agents standing at one vertiport). Murty's algorithm on the agent x
passenger matrix then lists the same matching many times over with passengers or agents
relabelled (all at one cost). The authors' code draws Murty solutions until the cost changes by
more than 1e-5, so its k candidates have k distinct costs; this module computes that set
directly, without listing the relabellings.

The problem, as a transportation problem
----------------------------------------
Row class ``r`` (agents with one cost row) has ``supply[r]`` agents, column class ``c`` (a
vertiport) has ``capacity[c]`` waiting passengers, ``cost[r, c]`` is the cost of one of r's
agents serving one of c's passengers. A solution is an integer flow ``F[r, c]`` that serves
``min(agents, passengers)`` passengers: when there are more agents than passengers a zero-cost
dummy column of capacity ``agents - passengers`` takes the agents left free, so every row ships
exactly its supply and no column exceeds its capacity. Different flows are different candidates;
flows of equal cost (to 1e-5, the authors' tolerance) are one candidate, the first found.

The optimum
-----------
The root, the set of all flows, is solved as a min-cost flow on the row-class -> column graph
(OR-Tools), R x C arcs, whatever the number of waiting passengers; the Hungarian algorithm on
the agent x slot expansion stays as the reference and, under ``root="auto"``, for small problems
with agents to spare (see :func:`k_best_flows`).

The partition
-------------
A node is the set of flows with ``L <= F <= U`` entry-wise. For its optimum ``S``, let
``e_1..e_q`` be the entries with ``S[e] > L[e]`` (row-major order). Child ``i`` is
``F[e_j] >= S[e_j]`` for ``j < i`` and ``F[e_i] <= S[e_i] - 1``. Every other flow ``T`` of the
node has some row whose shipment differs, hence some entry with ``T[e] < S[e]`` (rows ship fixed
totals); the first such ``e_i`` puts ``T`` in child ``i`` and in no other. So the children
partition the node minus ``S``, and popping optima from a heap lists flows in cost order.

Solving a child
---------------
A child tightens one upper bound by one unit, so its optimum is ``S`` plus the cheapest cycle in
``S``'s residual graph that pushes one unit back over ``e_i = (r, c)``: ``-cost[r, c]`` plus the
shortest path from row ``r`` to column ``c`` (forward over entries below their upper bound,
backward over entries above their lower bound, and through the columns' spare capacity). The
residual graph of an optimum has no negative cycle, so the path is found by Bellman-Ford over the
columns, with an agent's move from one column to another as an edge. Children are put on the heap
with a lower bound first (the same path with the inherited lower bounds ignored, for every child
of a node at once from one all-pairs table) and solved exactly only when they reach the top.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

COST_TOLERANCE = 1e-5  # [cost units] flows closer than this in cost count as one (the authors')


class Flows(list):
    """:func:`k_best_flows`'s ``[(cost, F)]``; ``truncated`` says it stopped at ``max_pops``."""

    truncated: bool = False


@dataclass
class _Node:
    cost: float
    flow: np.ndarray  # (R, C) int64
    lower: np.ndarray  # (R, C) int64
    upper: np.ndarray  # (R, C) int64 (cost is the node's optimum; children wait as _Children)


ROOTS = ("auto", "flow", "expansion")
#: [agent units] with agents to spare, the largest expansion still solved by the Hungarian
#: algorithm under ``root="auto"`` (below it that solve is as fast as the flow's)
EXPANSION_MAX_UNITS = 1000


def k_best_flows(cost, supply, capacity, k: int, *, tol: float = COST_TOLERANCE,
                 max_pops: int | None = None, root: str = "auto",
                 engine: str = "compiled") -> Flows:
    """The ``k`` cheapest flows of pairwise distinct cost (see the module docstring).

    ``max_pops`` (default ``50 k``) bounds the nodes taken from the heap. Flows of exactly equal
    cost that are not relabellings of each other (agents carrying passengers to one destination
    have cost rows that differ by a constant, so swapping them ties) are each a node, and their
    number can grow combinatorially; when the bound is reached the distinct costs found so far
    are returned (always at least the optimum), and the result's ``truncated`` says so.

    ``cost`` is ``(R, C)`` finite, ``supply`` ``(R,)`` and ``capacity`` ``(C,)`` non-negative
    integers. ``root``: how the optimum is found, ``"flow"`` (a min-cost flow) or
    ``"expansion"`` (the Hungarian algorithm on the agent x slot expansion: the reference, and
    the only way before issue #25); among optima of equal cost the two may pick different ones,
    and then the later flows differ too. ``"auto"`` (the default): the flow in the backlog
    regime (at least as many passengers as agents, where the expansion is agents x waiting
    passengers) and whenever more than :data:`EXPANSION_MAX_UNITS` agent units would take part
    in the expansion; otherwise the expansion, so small problems with agents to spare get
    exactly the optimum they got before. ``engine``: ``"compiled"`` solves the children and
    their lower bounds with :mod:`atnp_sumo.control.transport_kernel`, ``"reference"`` with
    numpy (the same floats, bit for bit). Returns ``[(cost, F)]`` in increasing cost, ``F`` of
    shape ``(R, C)``; rows ship their supply in full when ``sum(supply) <= sum(capacity)``,
    otherwise every column is filled and the rest of the supply is left unshipped. Fewer than
    ``k`` when fewer flows exist.
    """
    # C order: the kernels sum a flow's cost row by row (as numpy sums a C-ordered product),
    # and one layout keeps numba from compiling another version mid-run
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    supply = np.asarray(supply, dtype=np.int64)
    capacity = np.asarray(capacity, dtype=np.int64)
    if cost.ndim != 2 or cost.shape != (supply.size, capacity.size):
        raise ValueError(f"cost must be (len(supply), len(capacity)), got {cost.shape}")
    if not np.isfinite(cost).all():
        raise ValueError("cost must be finite")
    if (supply < 0).any() or (capacity < 0).any():
        raise ValueError("supply and capacity must be >= 0")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if root not in ROOTS:
        raise ValueError(f"root must be one of {ROOTS}, got {root!r}")
    if engine not in ("compiled", "reference"):
        raise ValueError(f"engine must be 'compiled' or 'reference', got {engine!r}")
    R, C = cost.shape
    spare = int(supply.sum()) - int(capacity.sum())
    if spare > 0:  # more agents than passengers: a free dummy column takes the rest
        cost = np.hstack([cost, np.zeros((R, 1))])
        capacity = np.append(capacity, spare)
    solver = _Solver(cost, supply, capacity, dummy=spare > 0, engine=engine)
    if root == "auto":
        small = int(solver.supply[solver._rows_that_may_serve()].sum()) <= EXPANSION_MAX_UNITS
        root = "expansion" if spare > 0 and small else "flow"
    root = solver.root() if root == "flow" else solver.root_by_expansion()
    return best_distinct(solver, root, k, tol=tol, max_pops=max_pops,
                         flow_of=lambda node: node.flow[:, : C].copy())


def best_distinct(solver, root: _Node, k: int, *, tol: float, max_pops: int | None,
                  flow_of) -> Flows:
    """Murty's partition from ``root``, popping optima in cost order until ``k`` of pairwise
    distinct cost (to ``tol``): ``solver`` gives a node's children (``children``) and solves
    one (``solve``), ``flow_of(node)`` the flow to return. :func:`k_best_flows` and
    :func:`~atnp_sumo.control.transport_grouped.k_best_grouped_flows` share it."""
    out = Flows()
    # Heap entries are (key, tick, item); ticks are unique, so items are never compared. An
    # item is an exact node, or a node's children in bound order (_Children): only their
    # cheapest untried one is on the heap, under the tick it would have had if all had been
    # pushed at once, so the order of pops is exactly that of pushing every child.
    heap: list = [(root.cost, 0, root)]
    tick = 1
    last = -np.inf
    pops = 0
    limit = 50 * k if max_pops is None else int(max_pops)
    while heap and len(out) < k:
        pops += 1
        if pops > limit and out:
            out.truncated = True
            break
        _, _, item = heapq.heappop(heap)
        if isinstance(item, _Children):  # the cheapest child by its lower bound: solve it now
            child = item.take()
            if item.left:
                heapq.heappush(heap, item.entry())
            solved = solver.solve(child)
            if solved is not None:
                heapq.heappush(heap, (solved.cost, tick, solved))
                tick += 1
            continue
        node = item
        if node.cost > last + tol:
            out.append((node.cost, flow_of(node)))
            last = node.cost
            if len(out) == k:
                break
        bounds, entries = solver.children(node)
        if entries:
            children = _Children(node, bounds, entries, tick)
            tick += len(entries)
            heapq.heappush(heap, children.entry())
    return out


class _Solver:
    def __init__(self, cost, supply, capacity, *, dummy: bool = False,
                 engine: str = "compiled"):
        self.engine = engine  # "compiled": the kernels of control/transport_kernel.py
        if engine == "compiled":  # numba only when used (imported late, as elsewhere)
            from atnp_sumo.control import transport_kernel

            self._kernel = transport_kernel
        self.dummy = dummy  # the last column is the free one that takes the agents left over
        self.cost = cost
        self.supply = supply
        self.capacity = capacity
        self.R, self.C = cost.shape
        self._serving = None  # _rows_that_may_serve, once computed

    def root(self) -> _Node:
        """The optimum, as a min-cost flow on the row-class -> column graph (OR-Tools).

        Rows ship their whole supply (the dummy column, when there is one, takes what real
        columns cannot); each column takes at most its capacity. With a dummy column only the
        rows among the ``served`` cheapest units of some real column need to take part
        (:meth:`_rows_that_may_serve`); the rest go to the dummy. OR-Tools needs integer costs:
        :func:`integer_costs` scales them finely enough, and :meth:`_is_optimal` then checks the
        flow against the float costs (no negative cycle in its residual graph); should rounding
        ever have picked a flow that is not optimal in floats, the exact Hungarian solve on the
        agent x slot expansion (:meth:`root_by_expansion`, the tests' reference) decides.
        """
        rows_in = self._rows_that_may_serve()
        supply = self.supply[rows_in]
        capacity = self.capacity.copy()
        if self.dummy:  # the dummy takes what the rows taking part do not ship to real columns
            capacity[-1] = max(0, int(supply.sum()) - int(self.capacity[:-1].sum()))
        part = _min_cost_flow(self.cost[rows_in], supply, capacity)
        flow = np.zeros((self.R, self.C), np.int64)
        flow[rows_in] = part
        if self.dummy:  # the rows left out ship everything to the dummy, at no cost
            left = np.setdiff1d(np.arange(self.R), rows_in)
            flow[left, -1] = self.supply[left]
        lower = np.zeros_like(flow)
        upper = np.broadcast_to(self.supply[:, None], flow.shape).copy()
        if not self._is_optimal(flow, lower, upper):
            return self.root_by_expansion()
        return _Node(float(np.sum(flow * self.cost)), flow, lower, upper)

    def _rows_that_may_serve(self) -> np.ndarray:
        """With a dummy column (more agents than passengers), the rows among the ``served``
        cheapest units of some real column, ``served`` the real columns' total capacity: if an
        optimum sent one unit of any other row ``r`` to a real column ``c``, one of those
        cheaper rows would have a unit on the dummy (they hold at least ``served`` units, and
        fewer than ``served`` serve real columns), and swapping the two costs nothing more.
        Without a dummy, every row."""
        if not self.dummy:
            return np.arange(self.R)
        if self._serving is not None:
            return self._serving
        served = int(self.capacity[:-1].sum())
        keep = np.zeros(self.R, dtype=bool)
        for c in range(self.C - 1):
            order = np.argsort(self.cost[:, c], kind="stable")
            enough = np.searchsorted(np.cumsum(self.supply[order]), served)
            keep[order[:enough + 1]] = True
        self._serving = np.flatnonzero(keep)
        return self._serving

    def _is_optimal(self, flow, lower, upper) -> bool:
        """No cycle of the flow's residual graph lowers its float cost by more than rounding
        (Floyd-Warshall over the columns; the same graph as the children's paths)."""
        G, _, _ = self._moves(flow, lower, upper)
        apsp = G.copy()
        for m in range(self.C + 1):
            apsp = np.minimum(apsp, apsp[:, m:m + 1] + apsp[m:m + 1, :])
        scale = 1.0 + float(np.abs(self.cost).max(initial=0.0))
        return bool(np.diag(apsp).min(initial=np.inf) >= -1e-9 * scale)

    def root_by_expansion(self) -> _Node:
        """The optimum by the Hungarian algorithm on the agent x slot expansion (the reference
        of :meth:`root`: exact, but agents x waiting passengers large in a backlog)."""
        rows_in = self._rows_that_may_serve()
        supply = self.supply[rows_in]
        capacity = self.capacity.copy()
        if self.dummy:
            capacity[-1] = max(0, int(supply.sum()) - int(self.capacity[:-1].sum()))
        rows = np.repeat(rows_in, supply)
        slots = np.repeat(np.arange(self.C), np.minimum(capacity, rows.size))
        rr, cc = linear_sum_assignment(self.cost[rows][:, slots])
        flow = np.zeros((self.R, self.C), np.int64)
        np.add.at(flow, (rows[rr], slots[cc]), 1)
        total = float(np.sum(self.cost[rows[rr], slots[cc]]))
        if self.dummy:
            left = np.setdiff1d(np.arange(self.R), rows_in)
            flow[left, -1] = self.supply[left]
        lower = np.zeros_like(flow)
        upper = np.broadcast_to(self.supply[:, None], flow.shape).copy()
        return _Node(total, flow, lower, upper)

    # -- the residual graph, collapsed onto the columns (plus a sink node C) ------------------

    def _moves(self, flow, lower, upper):
        """``G[c1, c2]``: the cheapest move of one unit from column c1 to c2 (sink = node C:
        into spare capacity, out of a loaded column), and ``via[c1, c2]``, the moving row.
        ``engine = "compiled"``: the same from :mod:`atnp_sumo.control.transport_kernel`."""
        C = self.C
        if self.engine == "compiled":
            from atnp_sumo.control.transport_kernel import column_moves

            G, via = column_moves(flow, lower, upper, self.cost)
            G[np.arange(C), np.arange(C)] = np.inf
            load = flow.sum(axis=0)
            G[:C, C] = np.where(load < self.capacity, 0.0, np.inf)
            G[C, :C] = np.where(load > 0, 0.0, np.inf)
            return G, via, load
        rows, cols = np.nonzero(flow > lower)  # units that may leave their entry, by column
        enter = np.where(flow[rows] < upper[rows], self.cost[rows], np.inf)
        gain = enter - self.cost[rows, cols][:, None]  # (M, C): move that unit to column c2
        G = np.full((C + 1, C + 1), np.inf)
        via = np.zeros((C, C), dtype=np.int64)
        if rows.size:
            order = np.argsort(cols, kind="stable")
            rows, cols, gain = rows[order], cols[order], gain[order]
            starts = np.flatnonzero(np.r_[True, cols[1:] != cols[:-1]])
            present = cols[starts]
            best = np.minimum.reduceat(gain, starts, axis=0)  # (groups, C)
            G[present, :C] = best
            # the first unit of each group reaching its minimum
            group = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, rows.size]))
            hit = gain == best[group]
            first = np.where(hit, np.arange(rows.size)[:, None], rows.size)
            pick = np.minimum.reduceat(first, starts, axis=0)
            pick = np.minimum(pick, rows.size - 1)
            via[present, :] = rows[pick]
        G[np.arange(C), np.arange(C)] = np.inf
        load = flow.sum(axis=0)
        G[:C, C] = np.where(load < self.capacity, 0.0, np.inf)  # a column takes one more
        G[C, :C] = np.where(load > 0, 0.0, np.inf)  # a column gives one up
        return G, via, load

    def _path(self, flow, lower, upper, r, c):
        """Shortest path from row r to column c (its cost and edges), or None."""
        G, via, _ = self._moves(flow, lower, upper)
        C = self.C
        dist = np.full(C + 1, np.inf)
        start_ok = flow[r] < upper[r]
        dist[:C] = np.where(start_ok, self.cost[r], np.inf)
        dist[c] = np.inf if not start_ok[c] else dist[c]
        pred = np.full(C + 1, -1)  # -1: reached from the row directly
        if self.engine == "compiled":
            from atnp_sumo.control.transport_kernel import bellman_ford

            dist, pred = bellman_ford(dist, G)
        for _ in range(0 if self.engine == "compiled" else C + 1):
            cand = dist[:, None] + G
            best = np.argmin(cand, axis=0)
            value = cand[best, np.arange(C + 1)]
            finite = np.isfinite(dist)
            better = value < np.where(finite, dist - 1e-9 * (1.0 + np.abs(np.where(finite, dist,
                                                                                    0.0))), np.inf)
            if not better.any():
                break
            dist = np.where(better, value, dist)
            pred = np.where(better, best, pred)
        if not np.isfinite(dist[c]):
            return None
        edges = []
        node, seen = c, 0
        while node != -1:
            if seen > C + 1:  # only a rounding artefact could close a cycle of predecessors
                raise RuntimeError("k_best_flows: the shortest path's predecessors form a cycle")
            edges.append((int(pred[node]), int(node)))
            node = int(pred[node])
            seen += 1
        edges.reverse()
        return float(dist[c]), edges, via

    def _apply(self, flow, r, c, edges, via):
        new = flow.copy()
        new[r, c] -= 1
        C = self.C
        for a, b in edges:
            if a == -1:  # the row's own unit enters its first column
                if b < C:
                    new[r, b] += 1
            elif a < C and b < C:
                row = int(via[a, b])
                new[row, a] -= 1
                new[row, b] += 1
            # edges into or out of the sink only move spare capacity
        return new

    def solve(self, child: tuple) -> _Node | None:
        """The optimum of the child ``(parent, i, rows, cols)``: the parent's entries
        ``rows[:i], cols[:i]`` kept, entry ``i`` one unit less (None if infeasible).
        ``engine = "compiled"``: the same from :func:`~atnp_sumo.control.transport_kernel.
        solve_child`, the cost summed as numpy sums (:func:`~atnp_sumo.control.
        transport_kernel.flow_cost`: the same float)."""
        parent, i, rows, cols = child
        if self.engine == "compiled":
            status, total, bounds = self._kernel.solve_child(
                parent.flow, parent.lower, parent.upper, rows, cols, i, self.cost,
                self.capacity)
            if status == self._kernel.INFEASIBLE:
                return None
            if status == self._kernel.PREDECESSOR_CYCLE:
                raise RuntimeError("k_best_flows: the shortest path's predecessors form a cycle")
            return _Node(total, bounds[0], bounds[1], bounds[2])
        # The child's bounds, made only now: the earlier entries kept, entry i one unit less.
        lower = parent.lower.copy()
        lower[rows[:i], cols[:i]] = parent.flow[rows[:i], cols[:i]]
        upper = parent.upper.copy()
        r, c = int(rows[i]), int(cols[i])
        upper[r, c] = parent.flow[r, c] - 1
        found = self._path(parent.flow, lower, upper, r, c)
        if found is None:
            return None
        _, edges, via = found
        flow = self._apply(parent.flow, r, c, edges, via)
        total = float(np.sum(flow * self.cost))
        return _Node(total, flow, lower, upper)

    def children(self, node: _Node):
        """The node's children, each keyed by a lower bound of its optimum and solved later:
        ``(bounds, entries)``, the bounds as floats and the children with finite ones.
        ``engine = "compiled"``: the same from :func:`~atnp_sumo.control.transport_kernel.
        children_bounds`, the entries already in bound order (``_Entries.order``, and no
        list of every bound)."""
        flow, lower, upper = node.flow, node.lower, node.upper
        if self.engine == "compiled":
            entries, picks, sorted_bounds = self._kernel.children_bounds(
                flow, lower, upper, self.cost, self.capacity, node.cost)
            kept, order = picks.tolist()
            return None, _Entries(kept, entries[0], entries[1], order, sorted_bounds.tolist())
        entries = np.argwhere(flow > lower)
        if entries.size == 0:
            return [], _Entries()
        rows, cols = entries[:, 0], entries[:, 1]
        # Lower bounds: the same path with the children's own lower bounds ignored, from one
        # all-pairs table of the node's residual graph (Floyd-Warshall over the columns).
        G, _, _ = self._moves(flow, lower, upper)
        C = self.C
        apsp = G.copy()
        np.fill_diagonal(apsp, 0.0)
        for m in range(C + 1):
            apsp = np.minimum(apsp, apsp[:, m:m + 1] + apsp[m:m + 1, :])
        first_ok = flow[rows] < upper[rows]  # (E, C): where the row's unit may go first
        first_ok[np.arange(len(rows)), cols] = False
        first = np.where(first_ok, self.cost[rows], np.inf) + apsp[:C, cols].T
        bounds = node.cost - self.cost[rows, cols] + first.min(axis=1)
        return bounds.tolist(), _Entries(np.flatnonzero(np.isfinite(bounds)).tolist(), rows,
                                         cols)


class _Children:
    """A node's children waiting on the heap, cheapest lower bound first (ties by entry)."""

    __slots__ = ("node", "entries", "first_tick", "bounds", "order", "next")

    def __init__(self, node: _Node, bounds: list, entries: _Entries, first_tick: int):
        self.node, self.entries, self.first_tick = node, entries, first_tick
        if entries.order is None:
            self.bounds = np.asarray(bounds)[entries]
            self.order = np.argsort(self.bounds, kind="stable").tolist()
            self.bounds = self.bounds.tolist()
        else:  # from the kernel: the order and the bounds in that order
            self.order, self.bounds = entries.order, None
        self.next = 0

    @property
    def left(self) -> bool:
        return self.next < len(self.order)

    def entry(self) -> tuple:
        q = self.order[self.next]
        bound = self.entries.sorted_bounds[self.next] if self.bounds is None else self.bounds[q]
        return (bound, self.first_tick + q, self)

    def take(self) -> tuple:
        q = self.order[self.next]
        self.next += 1
        return (self.node, self.entries[q], self.entries.rows, self.entries.cols)


class _Entries(list):
    """Indices of a node's children worth solving, with the node's entries they refer to."""

    def __init__(self, indices=(), rows=None, cols=None, order=None, sorted_bounds=None):
        super().__init__(indices)
        self.rows, self.cols = rows, cols
        # from the compiled engine: the stable bound order of the indices, their bounds in it
        self.order, self.sorted_bounds = order, sorted_bounds


def integer_costs(cost: np.ndarray, units: int) -> np.ndarray:
    """``cost`` as int64 for OR-Tools: each row shifted to start at 0 (every row ships a fixed
    supply, so a row's constant does not change which flow is optimal), then scaled by the
    largest power of two that keeps OR-Tools clear of overflow. Its cost scaling multiplies
    costs by the node count, and a flow's total is at most ``units`` times the largest cost:
    both stay below 2^60. At 10,000 agents and 100 km costs that is a resolution of about a
    micrometre per unit."""
    shifted = cost - cost.min(axis=1, keepdims=True)
    span = float(shifted.max(initial=0.0))
    if span == 0.0:
        return np.zeros(cost.shape, np.int64)
    nodes = cost.shape[0] + cost.shape[1] + 2
    limit = 2.0 ** 60 / max(nodes, units, 1)
    exponent = int(np.floor(np.log2(limit / span)))
    return np.rint(np.ldexp(shifted, exponent)).astype(np.int64)


def _min_cost_flow(cost: np.ndarray, supply: np.ndarray, capacity: np.ndarray) -> np.ndarray:
    """The ``(R, C)`` flow shipping every row's supply at least (integer) cost, each column at
    most its capacity (``sum(capacity) >= sum(supply)``), by OR-Tools' min-cost flow on the
    graph source rows -> columns -> one sink."""
    from ortools.graph.python import min_cost_flow

    R, C = cost.shape
    units = int(supply.sum())
    flow = np.zeros((R, C), np.int64)
    if units == 0:
        return flow
    icost = integer_costs(cost, units)
    solver = min_cost_flow.SimpleMinCostFlow()
    sink = R + C
    tails = np.concatenate([np.repeat(np.arange(R), C), R + np.arange(C)])
    heads = np.concatenate([np.tile(R + np.arange(C), R), np.full(C, sink)])
    caps = np.concatenate([np.repeat(supply, C), capacity]).astype(np.int64)
    costs = np.concatenate([icost.ravel(), np.zeros(C, np.int64)])
    solver.add_arcs_with_capacity_and_unit_cost(tails, heads, caps, costs)
    supplies = np.zeros(sink + 1, np.int64)
    supplies[:R] = supply
    supplies[sink] = -units
    solver.set_nodes_supplies(np.arange(sink + 1), supplies)
    status = solver.solve()
    if status != solver.OPTIMAL:
        raise RuntimeError(f"k_best_flows: OR-Tools' min-cost flow returned status {status}")
    flow[:] = solver.flows(np.arange(R * C)).reshape(R, C)
    return flow
