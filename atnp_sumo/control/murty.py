"""Murty's k best assignments of a rectangular cost matrix (Murty 1968), written for this project.

The paper's Algorithm Matching takes the k cheapest agent-passenger matchings of the cost matrix of
Algorithm GetCosts (n agents x p passengers, distances [m]) as its candidates.
:func:`k_best_assignments` computes them; it is a pure function over a numpy array.

What is ranked
--------------
A feasible assignment of an ``n x p`` matrix is a matching of maximum cardinality ``min(n, p)``
that uses no ``+inf`` entry. This is the feasibility notion of
``scipy.optimize.linear_sum_assignment``: with at least as many agents as passengers every
passenger gets an agent, otherwise every agent gets a passenger. Its cost is the sum of its
entries.

Internally the matrix is transposed, if needed, so that it has at least as many rows as columns
(n >= p). Then every feasible assignment matches every column, so an assignment IS an injective
map ``sigma: column -> row``. Which rows stay unmatched follows from sigma. Distinct assignments are
distinct maps, so branching on the columns alone cannot repeat an assignment. (The textbook
alternative pads the matrix with dummy columns. Two padded solutions that differ only in which
dummy column an idle row takes are then the same real assignment, and Murty's partition would
output it twice.)

The partition, and why the output is exactly the k best
-------------------------------------------------------
A node is the set S(F, X) of maps that contain every forced pair of F and no forbidden pair of X.
The root is S({}, {}), i.e. all feasible assignments. Let sigma be an optimal map of a node and
j_1, ..., j_m its free (not forced) columns in a fixed order. The node's children are, for
q = 1..m::

    S(F + {(sigma(j_1), j_1), ..., (sigma(j_{q-1}), j_{q-1})},  X + {(sigma(j_q), j_q)})

Take any tau in S(F, X) other than sigma. It agrees with sigma on the forced columns, so it differs
from sigma at a first free column j_q. Then tau is in child q and in no other child: children
q' < q forbid a pair that tau uses, and children q' > q force a pair that tau does not use. So the
children partition S(F, X) minus {sigma}. By induction, the open nodes together with the assignments
already output always partition the feasible assignments, and each assignment is output at most
once. The open nodes sit on a heap, keyed by their optimum, with ties broken by a creation
counter. An optimum popped at cost c is no worse than anything still inside an open node, so the
j-th output is a j-th best. If there are fewer than k assignments, the heap runs dry and every
assignment is returned.

Speed: dual potentials and lazy bounds (``method="dual"``, the default)
-----------------------------------------------------------------------
Each solved node keeps LP dual potentials ``u`` (rows) and ``v`` (columns). They satisfy
``red = C - u - v >= 0`` on allowed pairs, ``red == 0`` on the node's matched pairs, ``u <= 0``,
and ``u == 0`` on unmatched rows. This is the dual of the rectangular problem, i.e. the dual of
the matrix padded with zero-cost dummy columns whose potentials are all 0. For every feasible tau
of the node::

    cost(tau) = cost(sigma) + sum of red over tau's pairs + sum of -u over the rows tau leaves idle

Every term on the right is >= 0. This gives three things:

* A lower bound for child q, obtained without solving it (``_child_bounds``). The path that
  re-places column j_q enters another row x; if x holds a column, the path continues from there
  and eventually reaches sigma(j_q). The bound takes the cheapest possible first leg, plus the
  cheaper of a direct swap and the cheapest onward legs. This refines Miller, Stone and Cox's
  (1997) bound. Children go onto the heap keyed by their bound and are solved only when they
  reach the top. Only a solved node at the top is output. Its cost is then no more than every
  key left, and every key is at most the optimum of its node, so the argument above still holds.
* An exact solve of a child by ONE shortest augmenting path (Dijkstra over the rows), instead of
  a fresh assignment. Forcing pairs removes rows and columns and keeps the potentials valid.
  Forbidding sigma(j_q)'s pair only loosens a constraint. Un-matching that pair leaves column j_q
  to place, and Dijkstra from j_q on the reduced costs finds the cheapest way to do it. In the
  padded picture the path must end at row sigma(j_q), the only free row. Since all dummy columns
  have the same potentials, they act as one pseudo-column that is scanned at most once. Through
  it, the path may end at an idle row, or swap which row is idle. After the path, the potentials
  are updated as in the Hungarian method and shifted back to the form above. This costs O(n) per
  scanned column, and at most p + 2 rows are settled.
* Pruning. Once k nodes are solved, their k distinct optima bound the k-th best cost from above
  (U). A child whose bound exceeds U is never pushed, and a Dijkstra search stops as soon as its
  distance exceeds ``U - cost(sigma)``. Such children cannot contain any of the k best.

The order of the free columns is free to choose, and it matters here: columns are branched on in
decreasing order of their bound with nothing forced. This solved the fewest children on the
benchmark. On 300 x 300 distance matrices the 10 best differ by about 2 m in 660 km, so bounds
are weak. About 180 children are searched per call, most of them cut short by U, at 50 to
80 us each.

The root is solved by ``scipy.optimize.linear_sum_assignment``. Its potentials are then recovered
as shortest-path distances in the residual graph (Bellman-Ford, vectorised over the matrix). If
that fails to settle, the code falls back to successive shortest paths.

``method="scipy"`` is the plain Murty method: every child is solved from scratch by scipy on the
reduced matrix. It serves as the reference, and it is much slower.

Ties and rounding
-----------------
The reported cost is ``math.fsum`` of the matched entries, i.e. the correctly rounded exact sum.
Equal exact sums therefore report equal floats. For integer-valued matrices (sums below 2**53)
all the arithmetic is exact, and both methods return the same sequence of costs. With general
floats, assignments whose costs differ only in the last bits may be ranked either way; the list
is sorted by reported cost before it is returned. For a given input and method the output,
including the order of equal-cost assignments, is deterministic. Which assignment among equal-cost
ones comes first may differ between the two methods.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["Assignment", "k_best_assignments"]

_INFEASIBLE = "cost matrix is infeasible"
_DUMMY = -2  # predecessor marker: reached through the dummy pseudo-column


class Assignment(NamedTuple):
    """One assignment: ``rows[i]`` is matched to ``cols[i]``; ``rows`` ascending."""

    cost: float  # sum of the matched entries, correctly rounded (math.fsum)
    rows: np.ndarray  # int (intp) row indices, ascending
    cols: np.ndarray  # int (intp) column indices


def k_best_assignments(
    cost, k: int, *, method: Literal["dual", "scipy"] = "dual"
) -> list[Assignment]:
    """The ``k`` cheapest maximum-cardinality assignments of ``cost``, in non-decreasing cost.

    ``cost`` is an ``(n, p)`` array, e.g. n agents x p passengers. Each assignment matches
    ``min(n, p)`` distinct rows to distinct columns and uses no ``+inf`` (forbidden) entry,
    as in ``scipy.optimize.linear_sum_assignment``. No assignment is repeated. If fewer than
    ``k`` exist, all of them are returned. An empty matrix (0 rows or 0 columns) has exactly one
    assignment, the empty one, with cost 0.

    ``method`` picks the solver, not the answer. Both give the same costs (see the module
    docstring on ties). "dual" is the fast default; "scipy" is the plain reference.

    Raises ValueError if ``cost`` is not 2-D, is not real numeric, contains NaN or -inf, or has
    finite entries so large that sums would overflow. Also raises ValueError ("cost matrix is
    infeasible") if the forbidden entries leave no assignment of full cardinality; the simulator
    should give such a pair a large finite cost instead. Raises TypeError if ``k`` is not an
    integer, and ValueError if ``k < 1``.
    """
    C, transposed = _check_cost(cost)
    k = _check_k(k)
    if method not in ("dual", "scipy"):
        raise ValueError(f"method must be 'dual' or 'scipy', got {method!r}")
    n, p = C.shape
    if p == 0:
        empty = np.zeros(0, dtype=np.intp)
        return [Assignment(0.0, empty, empty.copy())]
    found = _murty_dual(C, k) if method == "dual" else _murty_scipy(C, k)
    found.sort(key=lambda pair: pair[0])  # stable: only moves last-bit rounding inversions
    return [_to_assignment(c, mate, transposed) for c, mate in found]


# ----------------------------------------------------------------------------------------------
# Input checks and output


def _check_cost(cost) -> tuple[np.ndarray, bool]:
    """A float64 copy with at least as many rows as columns, and whether it was transposed."""
    a = np.asarray(cost)
    if a.ndim != 2:
        raise ValueError(f"cost must be a 2-D array, got {a.ndim} dimension(s)")
    if a.dtype.kind not in "biuf":
        raise ValueError(f"cost must hold real numbers, got dtype {a.dtype}")
    C = a.astype(np.float64)
    if np.isnan(C).any():
        raise ValueError("cost must not contain NaN")
    if np.isneginf(C).any():
        raise ValueError("cost must not contain -inf")
    finite = C[np.isfinite(C)]
    if finite.size and not math.isfinite(
        float(np.abs(finite).max()) * 4.0 * (sum(C.shape) + 1)
    ):
        raise ValueError("cost has finite entries so large that their sums would overflow")
    transposed = C.shape[0] < C.shape[1]
    if transposed:
        C = np.ascontiguousarray(C.T)
    return C, transposed


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
        raise TypeError(f"k must be an integer, got {k!r}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    return int(k)


def _to_assignment(cost: float, mate: np.ndarray, transposed: bool) -> Assignment:
    """``mate[j]`` is the (working) row of working column j; back to the caller's orientation."""
    if transposed:
        return Assignment(cost, np.arange(mate.size, dtype=np.intp), mate.astype(np.intp))
    order = np.argsort(mate, kind="stable")
    return Assignment(cost, mate[order].astype(np.intp), order.astype(np.intp))


def _total(C: np.ndarray, mate: np.ndarray) -> float:
    return math.fsum(C[mate, np.arange(mate.size)].tolist())


def _tolerance(C: np.ndarray) -> float:
    """Slack for float noise in sums and potentials: a few ulps of the largest possible sum.

    Below 1 for integer matrices whose sums are exact (largest entry * (n + p) < 1e14).
    """
    finite = C[np.isfinite(C)]
    scale = max(1.0, float(np.abs(finite).max())) if finite.size else 1.0
    return 8.0 * np.finfo(np.float64).eps * scale * (sum(C.shape) + 1)


# ----------------------------------------------------------------------------------------------
# Murty with dual potentials and lazy bounds


@dataclass(eq=False, slots=True)
class _Node:
    """A solved node: its optimum, and the potentials that certify it."""

    cost: float  # fsum of the matched entries (forced pairs included)
    mate: np.ndarray  # (p,) row matched to each column
    mate_row: np.ndarray  # (n,) column matched to each row, -1 for idle rows
    u: np.ndarray  # (n,) row potentials; meaningful on active rows
    v: np.ndarray  # (p,) column potentials; meaningful on free columns
    active: np.ndarray  # (n,) bool: rows not bound by a forced pair
    free: np.ndarray  # the free columns; put in branching order by _child_bounds
    forbidden: tuple[tuple[int, int], ...]  # forbidden (row, col) pairs among the active ones


def _murty_dual(C: np.ndarray, k: int) -> list[tuple[float, np.ndarray]]:
    CT = np.ascontiguousarray(C.T)  # column j's entries are CT[j], contiguous
    tol = _tolerance(C)
    root = _solve_root(C, CT, tol)
    counter = itertools.count()
    # Entries: (key, pending, counter, node, q). q = -1: the node itself, solved, key = its cost;
    # q >= 0: its unsolved child q, key = a lower bound on that child's optimum. On equal keys a
    # solved node goes first (pending = 0 < 1): a child whose bound merely ties with it cannot be
    # cheaper, so with many ties the children are not all solved before anything is output.
    heap: list[tuple[float, int, int, _Node, int]] = [(root.cost, 0, next(counter), root, -1)]
    found: list[tuple[float, np.ndarray]] = []
    # The k smallest costs of the nodes solved so far (negated: a max-heap). They belong to k
    # distinct assignments, none of which is ever dropped. So once there are k of them, a
    # child whose optimum exceeds the largest cannot hold any of the k best, and it is dropped.
    known = [-root.cost]
    while heap:
        _, _, _, node, q = heapq.heappop(heap)
        limit = -known[0] + tol if len(known) == k else math.inf
        if q >= 0:
            child = _solve_child(C, CT, node, q, limit)
            if child is not None:
                heapq.heappush(heap, (child.cost, 0, next(counter), child, -1))
                heapq.heappush(known, -child.cost)
                if len(known) > k:
                    heapq.heappop(known)
            continue
        found.append((node.cost, node.mate))
        if len(found) == k:
            break
        for q, bound in _child_bounds(C, node):
            if bound <= limit:
                heapq.heappush(heap, (bound, 1, next(counter), node, q))
    return found


def _child_bounds(C: np.ndarray, node: _Node) -> list[tuple[int, float]]:
    """Choose the node's branching order; ``(q, lower bound)`` for each child not surely empty.

    Let red be the reduced costs ``C - u - v`` and r_q = sigma(j_q). For each child q, the path
    that re-places column j_q enters some row x other than r_q. Row x must not be forced
    before q; it is either idle or has branching rank a > q. If x holds a column a, the path goes
    on from a, either straight into r_q (a swap of two rows) or to some other row, and later
    reaches r_q. Every leg costs at least the smallest reduced cost it could use, which gives
    the bound. Columns are branched on in decreasing order of their unforced bound. Pairs that
    are dear to break come first, and the cheap ones come last, where more forced pairs sharpen
    their bounds.
    """
    n, p = C.shape
    F = node.free
    m = F.size
    sig = node.mate[F]
    idle = node.active & (node.mate_row < 0)
    idle_rows = np.flatnonzero(idle)
    vF = node.v[F]
    S = C[np.ix_(sig, F)] - node.u[sig, None] - vF[None, :]  # S[a, b] = red(sigma(j_a), j_b)
    # The same for the idle rows (their u is 0); None when there are none.
    S_idle = C[np.ix_(idle_rows, F)] - vF[None, :] if idle_rows.size else None
    if node.forbidden:
        col_at = np.full(p, -1)
        col_at[F] = np.arange(m)
        row_at = np.full(n, -1)
        row_at[sig] = np.arange(m)
        row_at[idle_rows] = m + np.arange(idle_rows.size)
        for r, c in node.forbidden:
            a, b = row_at[r], col_at[c]
            if a < m:
                S[a, b] = np.inf
            else:
                S_idle[a - m, b] = np.inf
    stay = -node.u[sig] if n > p else None  # cost of leaving r_q idle

    # Branching order: decreasing bound with nothing forced.
    np.fill_diagonal(S, np.inf)
    into = S.min(axis=0)
    out = S.min(axis=1)
    np.fill_diagonal(S, 0.0)
    if S_idle is not None:
        into = np.minimum(into, S_idle.min(axis=0))
    if stay is not None:
        out = np.minimum(out, stay)
    order = np.argsort(-(into + out), kind="stable")
    S = S[np.ix_(order, order)]
    if S_idle is not None:
        S_idle = S_idle[:, order]
    if stay is not None:
        stay = stay[order]
    node.free = F[order]

    later = np.tri(m, k=-1, dtype=bool)  # later[a, q]: a > q
    below = np.where(later, S, np.inf)  # rows after q, column q
    beside = np.where(later.T, S, np.inf)  # row q, columns after q
    enter = below.min(axis=0)  # cheapest other row into column j_q
    leave = beside.min(axis=1)  # cheapest other column (or idleness) for r_q
    if stay is not None:
        leave = np.minimum(leave, stay)
    # g[a]: from column j_a on to some row other than its own.
    g = np.minimum(enter, beside.min(axis=0))
    if S_idle is not None:
        idle_in = S_idle.min(axis=0)
        g = np.minimum(g, idle_in)
    via = below + np.minimum(S.T, g[:, None] + leave[None, :])
    bounds = via.min(axis=0)
    if S_idle is not None:  # into an idle row, then (dummy) on to r_q or r_q idle
        bounds = np.minimum(bounds, idle_in + leave)
    bounds += node.cost
    return [(q, b) for q, b in enumerate(bounds.tolist()) if b != math.inf]


def _solve_child(C: np.ndarray, CT: np.ndarray, node: _Node, q: int, limit: float
                 ) -> _Node | None:
    """Child q of ``node`` by one augmenting path from its parent's optimum.

    None if the child is infeasible or its optimum exceeds ``limit``.
    """
    free = node.free[q:]
    c = int(free[0])
    r = int(node.mate[c])
    active = node.active.copy()
    active[node.mate[node.free[:q]]] = False
    forbid: dict[int, list[int]] = {c: [r]}
    kept = [(r, c)]
    if node.forbidden:
        is_free = np.zeros(C.shape[1], dtype=bool)
        is_free[free] = True
        for i, j in node.forbidden:
            if active[i] and is_free[j]:
                kept.append((i, j))
                forbid.setdefault(j, []).append(i)
    # Column c is free and row r idle while the path is searched.
    mate_row = node.mate_row.copy()
    mate_row[r] = -1
    path = _shortest_path(CT, node.u, node.v, mate_row, active, c, r, forbid,
                          limit - node.cost)
    if path is None:
        return None
    mate = node.mate.copy()
    mate[c] = -1
    u = node.u.copy()
    v = node.v.copy()
    _apply_path(path, u, v, mate, mate_row)
    return _Node(_total(C, mate), mate, mate_row, u, v, active, free.copy(), tuple(kept))


def _shortest_path(CT, u, v, mate_row, active, start, target, forbid, limit=math.inf):
    """Dijkstra from free column ``start``; the path as a tuple for _apply_path, or None.

    None if there is no augmenting path, or none of length <= ``limit``. Reduced costs are
    ``CT[j] - u - v[j]``, and rows outside ``active`` are never entered. ``forbid`` maps a
    column to the rows it may not take. Nothing is modified.

    ``target < 0``: the path may end at any idle row (successive shortest paths).
    ``target >= 0``: the path must end at row ``target``, which may have ``u < 0``. Every other
    idle row has ``u == 0`` and sits on an implicit zero-cost dummy column. The first of them to
    be settled opens the dummy pseudo-column. Through it, any open row i is reached at extra cost
    ``-u[i]``: row i becomes idle, and the idle row takes a real column instead.
    """
    n = u.size
    uw = np.where(active, u, -np.inf)  # -inf: row closed (CT - uw = +inf)
    work = np.full(n, np.inf)  # tentative distances of open rows
    dist = np.empty(n)
    pred = np.full(n, -1)
    better = np.empty(n, dtype=bool)
    scanned = [start]
    scanned_at = [0.0]
    settled: list[int] = []
    dummy = None  # (idle row that opened it, its distance, idle rows closed with it)

    j, dj = start, 0.0
    while True:
        newd = CT[j] - uw  # relax column j, reached at distance dj
        newd += dj - v[j]
        rows = forbid.get(j)
        if rows:
            newd[rows] = np.inf
        np.less(newd, work, out=better)
        np.copyto(work, newd, where=better)
        np.copyto(pred, j, where=better)
        while True:  # settle the nearest open row
            i = int(work.argmin())
            di = float(work[i])
            if di > limit or di == math.inf:
                return None
            work[i] = np.inf
            uw[i] = -np.inf
            dist[i] = di
            settled.append(i)
            if mate_row[i] >= 0:
                j, dj = int(mate_row[i]), di
                scanned.append(j)
                scanned_at.append(di)
                break
            if target < 0 or i == target:
                return (start, i, di, pred, dist, settled, scanned, scanned_at, dummy)
            # The first idle row other than the target: open the dummy pseudo-column. The
            # other idle rows are reached through it at this same distance and lead nowhere.
            closed = (mate_row < 0) & (uw > -np.inf)
            closed[target] = False
            uw[closed] = -np.inf
            work[closed] = np.inf
            dummy = (i, di, closed)
            newd = di - uw
            np.less(newd, work, out=better)
            np.copyto(work, newd, where=better)
            np.copyto(pred, _DUMMY, where=better)


def _apply_path(path, u, v, mate, mate_row) -> None:
    """Update the potentials, then flip the augmenting path; all in place.

    Hungarian update in the padded picture: settled rows and scanned columns move by
    ``L - distance``. Then everything is shifted by the dummies' common potential ``L - d0``,
    so that idle rows keep ``u == 0``.
    """
    start, end, L, pred, dist, settled, scanned, scanned_at, dummy = path
    d0 = L if dummy is None else dummy[1]
    t = np.full(u.size, L)
    t[settled] = dist[settled]
    if dummy is not None:
        t[dummy[2]] = d0
    u += t - d0
    s = np.full(v.size, L)
    s[scanned] = scanned_at
    v += d0 - s
    i = end
    while True:
        j = pred[i]
        if j == _DUMMY:  # row i goes idle; its column was handed on down the path already
            mate_row[i] = -1
            i = dummy[0]
            continue
        previous = mate[j]
        mate[j] = i
        mate_row[i] = j
        if j == start:
            return
        i = previous


def _solve_root(C: np.ndarray, CT: np.ndarray, tol: float) -> _Node:
    n, p = C.shape
    mate = _scipy_mate(C)
    if mate is None:
        raise ValueError(_INFEASIBLE)
    duals = _recover_potentials(C, CT, mate, tol)
    if duals is None:  # scipy's optimum could not be certified: build our own
        mate, *duals = _ssp_solve(CT)
    u, v = duals
    mate_row = np.full(n, -1)
    mate_row[mate] = np.arange(p)
    return _Node(_total(C, mate), mate, mate_row, u, v, np.ones(n, dtype=bool), np.arange(p), ())


def _recover_potentials(C, CT, mate, tol):
    """Potentials certifying ``mate`` as optimal, or None if Bellman-Ford does not settle.

    The potentials are distances ``d`` from the sink in the residual graph. Matched rows start at
    0, and a column lies one step past its row: ``d[mate[j]] - C[mate[j], j]``. Then
    ``u = min(d, 0)`` (0 on idle rows) and ``v = -d[column]``. Distances only decrease, so each
    round only needs the columns whose distance fell in the round before.
    """
    n, p = C.shape
    matched = C[mate, np.arange(p)]
    d = np.zeros(n)
    is_matched = np.zeros(n, dtype=bool)
    is_matched[mate] = True
    d[~is_matched] = np.inf
    dcol = -matched
    changed = np.arange(p)
    for _ in range(n + p + 2):
        if changed.size == 0:
            return np.where(is_matched, d, 0.0), -dcol
        d = np.minimum(d, (CT[changed] + dcol[changed, None]).min(axis=0))
        new_dcol = d[mate] - matched
        changed = np.flatnonzero(new_dcol < dcol - tol)
        dcol = new_dcol
    return None


def _ssp_solve(CT: np.ndarray):
    """``(mate, u, v)`` by successive shortest paths from the column minima.

    Raises ValueError if the matrix is infeasible.
    """
    p, n = CT.shape
    u = np.zeros(n)
    v = CT.min(axis=1)
    if not np.isfinite(v).all():
        raise ValueError(_INFEASIBLE)
    mate = np.full(p, -1)
    mate_row = np.full(n, -1)
    active = np.ones(n, dtype=bool)
    for c in range(p):
        path = _shortest_path(CT, u, v, mate_row, active, c, -1, {})
        if path is None:
            raise ValueError(_INFEASIBLE)
        _apply_path(path, u, v, mate, mate_row)
    return mate, u, v


# ----------------------------------------------------------------------------------------------
# Plain Murty: every child solved from scratch by scipy (the reference)


def _scipy_mate(C: np.ndarray) -> np.ndarray | None:
    """Optimal column -> row map of an (n >= p) matrix, or None if infeasible."""
    try:
        rows, cols = linear_sum_assignment(C)
    except ValueError:  # scipy's "cost matrix is infeasible"
        return None
    mate = np.empty(C.shape[1], dtype=np.intp)
    mate[cols] = rows
    return mate


def _active_rows(n: int, mate: np.ndarray, free: np.ndarray) -> np.ndarray:
    """Rows not bound by a forced pair (the forced columns are those not in ``free``)."""
    forced_cols = np.ones(mate.size, dtype=bool)
    forced_cols[free] = False
    active = np.ones(n, dtype=bool)
    active[mate[forced_cols]] = False
    return active


def _murty_scipy(C: np.ndarray, k: int) -> list[tuple[float, np.ndarray]]:
    n, p = C.shape
    mate = _scipy_mate(C)
    if mate is None:
        raise ValueError(_INFEASIBLE)
    counter = itertools.count()
    heap = [(_total(C, mate), next(counter), mate, np.arange(p), ())]
    found: list[tuple[float, np.ndarray]] = []
    while heap:
        total, _, mate, free, forbidden = heapq.heappop(heap)
        found.append((total, mate))
        if len(found) == k:
            break
        for q in range(free.size):
            sub_free = free[q:]
            c = int(sub_free[0])
            active = _active_rows(n, mate, sub_free)
            is_free = np.zeros(p, dtype=bool)
            is_free[sub_free] = True
            sub_forbidden = tuple(
                (i, j) for i, j in (*forbidden, (int(mate[c]), c)) if active[i] and is_free[j]
            )
            rows = np.flatnonzero(active)
            sub = C[np.ix_(rows, sub_free)]
            row_at = np.full(n, -1)
            row_at[rows] = np.arange(rows.size)
            col_at = np.full(p, -1)
            col_at[sub_free] = np.arange(sub_free.size)
            for i, j in sub_forbidden:
                sub[row_at[i], col_at[j]] = np.inf
            sub_mate = _scipy_mate(sub)
            if sub_mate is None:
                continue
            child = mate.copy()
            child[sub_free] = rows[sub_mate]
            heapq.heappush(
                heap, (_total(C, child), next(counter), child, sub_free.copy(), sub_forbidden)
            )
    return found
