"""The k best distinct flows against brute-force enumeration of every flow."""

from __future__ import annotations

import functools
import itertools

import numpy as np
import pytest

from atnp_sumo.control.transport import k_best_flows


def all_flows(cost, supply, capacity):
    """Every flow (as a tuple) with its cost: each agent unit picks a column or, when agents
    outnumber passengers, stays free; every column within capacity; min(agents, passengers)
    passengers served."""
    R, C = cost.shape
    units = [r for r in range(R) for _ in range(supply[r])]
    served = min(len(units), int(capacity.sum()))
    flows = {}
    for choice in itertools.product(range(C + 1), repeat=len(units)):
        flow = np.zeros((R, C), np.int64)
        for r, c in zip(units, choice, strict=True):
            if c < C:
                flow[r, c] += 1
        if (flow.sum(axis=0) > capacity).any() or flow.sum() != served:
            continue
        flows[tuple(flow.ravel())] = float((flow * cost).sum())
    return flows


def distinct_costs(flows) -> list[float]:
    """The authors' rule over every flow's cost: keep one only if it exceeds the last kept."""
    want, last = [], -np.inf
    for value in sorted(flows.values()):
        if value > last + 1e-5:
            want.append(value)
            last = value
    return want


@pytest.mark.parametrize("seed", range(12))
def test_k_best_flows_equal_enumeration(seed):
    rng = np.random.default_rng(seed)
    R, C = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    supply = rng.integers(1, 3, R)
    capacity = rng.integers(0, 4, C)
    if capacity.sum() == 0:
        capacity[0] = 1
    cost = rng.uniform(0, 100, (R, C)).round(3)
    flows = all_flows(cost, supply, capacity)
    ranked = sorted(flows.items(), key=lambda item: item[1])
    # The authors' rule: walk the ranking, keep a cost only if it differs from the last kept.
    want, last = [], -np.inf
    for flow, c in ranked:
        if c > last + 1e-5:
            want.append((c, flow))
            last = c
    for k in (1, 3, 50):
        got = k_best_flows(cost, supply, capacity, k)
        assert [c for c, _ in got] == pytest.approx([c for c, _ in want[:k]], abs=1e-9)
        for (c, flow), (_, wflow) in zip(got, want[:k], strict=True):
            assert flows[tuple(flow.ravel())] == pytest.approx(c)  # a real flow at that cost
            assert tuple(flow.ravel()) == wflow


def test_ties_between_flows_count_once():
    # Two agents, two identical vertiports: both flows cost the same, so one candidate.
    cost = np.array([[1.0, 1.0], [2.0, 2.0]])
    got = k_best_flows(cost, np.array([1, 1]), np.array([1, 1]), 10)
    assert len(got) == 1 and got[0][0] == 3.0


def test_identical_agents_are_one_row_class():
    # Three idle agents at one vertiport (one class of supply 3), two vertiports of 2 passengers.
    cost = np.array([[10.0, 20.0]])
    got = k_best_flows(cost, np.array([3]), np.array([2, 2]), 10)
    assert [c for c, _ in got] == [40.0, 50.0]  # 2 + 1, then 1 + 2; no relabelled twins
    assert [f.tolist() for _, f in got] == [[[2, 1]], [[1, 2]]]


@pytest.mark.parametrize("seed", range(6))
def test_k_best_costs_with_ties_equal_enumeration(seed):
    # Integer costs: many flows tie, and only the distinct cost levels are candidates.
    rng = np.random.default_rng(100 + seed)
    R, C = 4, 3
    supply = rng.integers(1, 3, R)
    capacity = rng.integers(1, 4, C)
    cost = rng.integers(0, 6, (R, C)).astype(float)
    flows = all_flows(cost, supply, capacity)
    levels = sorted(set(flows.values()))
    got = k_best_flows(cost, supply, capacity, 8)
    assert [c for c, _ in got] == levels[:8]
    for c, flow in got:
        assert flows[tuple(flow.ravel())] == c


def test_many_small_problems_equal_enumeration():
    # Up to 4 row classes of up to 2 agents (6 in all), up to 4 vertiports, float and tied costs.
    rng = np.random.default_rng(7)
    for trial in range(120):
        R, C = int(rng.integers(1, 5)), int(rng.integers(1, 5))
        supply = rng.integers(1, 3, R)
        while supply.sum() > 6:
            supply[np.argmax(supply)] -= 1
        supply = supply[supply > 0]
        capacity = rng.integers(0, 4, C)
        if capacity.sum() == 0:
            capacity[0] = 1
        cost = (rng.uniform(0, 100, (len(supply), C)) if trial % 2
                else rng.integers(0, 5, (len(supply), C)).astype(float))
        want = distinct_costs(all_flows(cost, supply, capacity))
        got = k_best_flows(cost, supply, capacity, 12)
        assert [c for c, _ in got] == pytest.approx(want[:12], abs=1e-9)


def test_exact_ties_between_different_flows_are_bounded():
    # Twelve agents whose rows differ by a constant (carrying passengers to one destination),
    # twelve vertiports: every permutation of the agents over the same columns ties, 12! flows.
    rng = np.random.default_rng(3)
    base = rng.uniform(0, 10_000, 12)
    owed = rng.uniform(0, 5_000, 12)
    cost = owed[:, None] + base[None, :]
    got = k_best_flows(cost, np.ones(12, np.int64), np.ones(12, np.int64), 3, max_pops=200)
    assert 1 <= len(got) <= 3
    assert got[0][0] == pytest.approx(owed.sum() + base.sum())  # every full assignment
    assert got.truncated
    assert not k_best_flows(cost[:3, :3], np.ones(3, np.int64), np.ones(3, np.int64), 3).truncated


@pytest.mark.parametrize("seed", range(8))
def test_many_agents_few_passengers_equal_enumeration(seed):
    # The root solves only the rows among each column's cheapest units; the rest are free.
    rng = np.random.default_rng(300 + seed)
    R, C = 8, int(rng.integers(1, 3))
    supply = np.ones(R, np.int64)
    capacity = rng.integers(1, 3, C)
    cost = (rng.uniform(0, 100, (R, C)) if seed % 2 else rng.integers(0, 4, (R, C)).astype(float))
    flows = all_flows(cost, supply, capacity)
    want = distinct_costs(flows)
    got = k_best_flows(cost, supply, capacity, 10)
    # Integer costs over 8 agents tie combinatorially: the tie bound may stop early, with a
    # prefix of the right costs (and says so).
    expected = want[:len(got)] if got.truncated else want[:10]
    assert [c for c, _ in got] == pytest.approx(expected, abs=1e-9)
    for c, flow in got:
        assert flows[tuple(flow.ravel())] == pytest.approx(c)


@pytest.mark.parametrize("seed", range(5))
def test_the_root_is_the_full_hungarian_optimum_at_scale(seed):
    from scipy.optimize import linear_sum_assignment

    rng = np.random.default_rng(seed)
    R, C = 400, 6
    supply = rng.integers(1, 4, R)
    capacity = rng.integers(1, 12, C)
    cost = rng.uniform(0, 5e4, (R, C))
    cost[rng.random(R) < 0.3] += rng.uniform(0, 2e4)  # rows that differ by a constant: ties
    rows = np.repeat(np.arange(R), supply)
    slots = np.repeat(np.arange(C), capacity)
    rr, cc = linear_sum_assignment(cost[rows][:, slots])
    best = k_best_flows(cost, supply, capacity, 1)[0]
    assert best[0] == pytest.approx(cost[rows[rr], slots[cc]].sum(), rel=1e-12)
    assert best[1].sum() == capacity.sum()
    assert (best[1].sum(axis=1) <= supply).all() and (best[1].sum(axis=0) == capacity).all()


def expansion_optimum(cost, supply, capacity) -> float:
    """The reference optimum: the Hungarian algorithm on every agent unit x passenger slot,
    with free slots (cost 0) for the agents left over when they outnumber the passengers."""
    from scipy.optimize import linear_sum_assignment

    rows = np.repeat(np.arange(cost.shape[0]), supply)
    slots = np.repeat(np.arange(cost.shape[1]), capacity)
    matrix = cost[rows][:, slots]
    spare = rows.size - slots.size
    if spare > 0:
        matrix = np.hstack([matrix, np.zeros((rows.size, spare))])
    rr, cc = linear_sum_assignment(matrix)
    return float(matrix[rr, cc].sum())


def random_problem(rng, max_rows: int, max_cols: int, max_capacity: int):
    """``(R, C, supply, capacity)``: 1 to 3 agents per row class, 0 to ``max_capacity - 1``
    passengers per column, at least one passenger in all."""
    R, C = int(rng.integers(1, max_rows)), int(rng.integers(1, max_cols))
    supply = rng.integers(1, 4, R)
    capacity = rng.integers(0, max_capacity, C)
    if capacity.sum() == 0:
        capacity[0] = 1
    return R, C, supply, capacity


def assert_same_flows(got, want):
    """Two k-best lists alike: the same costs in the same order, the same flows."""
    assert [c for c, _ in got] == [c for c, _ in want]
    for (_, a), (_, b) in zip(got, want, strict=True):
        np.testing.assert_array_equal(a, b)


ROOTS = ("auto", "flow", "expansion")


def assert_feasible(flow, supply, capacity):
    served = min(int(supply.sum()), int(capacity.sum()))
    assert flow.min() >= 0 and flow.sum() == served
    assert (flow.sum(axis=1) <= supply).all() and (flow.sum(axis=0) <= capacity).all()
    if supply.sum() <= capacity.sum():
        assert (flow.sum(axis=1) == supply).all()


@functools.cache
def optimum_problem(seed: int):
    """Seed ``seed``'s problem and its expansion optimum, made once for the three roots.
    Backlogs (more passengers than agents) and surpluses, float costs and small integer costs
    (ties everywhere)."""
    rng = np.random.default_rng(1000 + seed)
    R, C, supply, capacity = random_problem(rng, 9, 6, 7)
    if seed % 3 == 0:
        cost = rng.integers(0, 3, (R, C)).astype(float)
    elif seed % 3 == 1:
        cost = rng.uniform(0, 1e5, (R, C))
        cost[rng.random(R) < 0.5] += 777.25  # rows that differ by a constant: ties
    else:
        cost = rng.uniform(-50, 50, (R, C)).round(1)
    return cost, supply, capacity, expansion_optimum(cost, supply, capacity)


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("seed", range(40))
def test_min_cost_flow_root_equals_the_expansion_optimum(seed, root):
    # against the Hungarian algorithm on the expansion
    cost, supply, capacity, want = optimum_problem(seed)
    cost_found, flow = k_best_flows(cost, supply, capacity, 1, root=root)[0]
    assert cost_found == pytest.approx(want, rel=1e-12, abs=1e-9)
    assert float((flow * cost).sum()) == pytest.approx(want, rel=1e-12, abs=1e-9)
    assert_feasible(flow, supply, capacity)


@functools.cache
def enumerated_problem(seed: int):
    """Seed ``seed``'s small problem with every one of its flows (the brute-force
    enumeration, made once for the three roots) and their distinct costs."""
    rng = np.random.default_rng(2000 + seed)
    R, C = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    supply = rng.integers(1, 3, R)
    capacity = rng.integers(1, 4, C)
    cost = rng.integers(0, 4, (R, C)).astype(float) if seed % 2 else rng.uniform(0, 100, (R, C))
    flows = all_flows(cost, supply, capacity)
    return cost, supply, capacity, flows, distinct_costs(flows)


@pytest.mark.parametrize("root", ROOTS)
@pytest.mark.parametrize("seed", range(6))
def test_k_best_from_the_flow_root_equal_enumeration(seed, root):
    # The partition works from whichever optimum the root returns: the distinct costs are the
    # enumeration's, with either root.
    cost, supply, capacity, flows, want = enumerated_problem(seed)
    got = k_best_flows(cost, supply, capacity, 50, root=root)
    assert [c for c, _ in got] == pytest.approx(want[:50], abs=1e-9)
    for c, flow in got:
        assert flows[tuple(flow.ravel())] == pytest.approx(c)


def test_a_backlog_at_scale_is_the_expansion_optimum():
    # 300 agents (60 cost classes), 20 vertiports with 900 waiting passengers: the backlog
    # regime where the expansion is 300 x 900.
    rng = np.random.default_rng(7)
    R, C = 60, 20
    supply = rng.integers(1, 10, R)
    capacity = rng.integers(10, 80, C)
    cost = rng.uniform(0, 8e4, (R, C))
    got_cost, flow = k_best_flows(cost, supply, capacity, 1)[0]
    assert got_cost == pytest.approx(expansion_optimum(cost, supply, capacity), rel=1e-12)
    assert_feasible(flow, supply, capacity)


def test_integer_costs_stay_clear_of_overflow_and_keep_the_order():
    from atnp_sumo.control.transport import integer_costs

    rng = np.random.default_rng(3)
    cost = rng.uniform(0, 2e5, (10_000, 101))
    scaled = integer_costs(cost, units=10_000)
    assert scaled.dtype == np.int64 and scaled.min() == 0
    assert float(scaled.max()) * (10_000 + 101 + 2) < 2.0 ** 62
    assert float(scaled.max()) * 10_000 < 2.0 ** 62
    # finer than a millimetre per unit at these sizes
    row = 5
    shifted = cost[row] - cost[row].min()
    step = shifted.max() / scaled[row][np.argmax(shifted)]
    assert step < 1e-3
    assert (np.diff(scaled[row][np.argsort(shifted)]) >= 0).all()
    assert (integer_costs(np.full((3, 2), 4.5), 6) == 0).all()


def test_a_root_not_optimal_in_floats_falls_back_to_the_exact_solve(monkeypatch):
    # Integer costs that rank the flows wrongly (what too coarse a rounding could do in the
    # extreme): the float check sees the flow is not optimal and the exact solve decides.
    from atnp_sumo.control import transport

    def inverted(cost, units):
        return np.rint(cost.max() - cost).astype(np.int64)

    monkeypatch.setattr(transport, "integer_costs", inverted)
    rng = np.random.default_rng(11)
    cost = rng.uniform(0, 1000, (6, 4))
    supply, capacity = np.ones(6, np.int64), np.array([2, 2, 3, 3])
    want = expansion_optimum(cost, supply, capacity)
    wrong = transport._min_cost_flow(cost, supply, capacity)
    assert float((wrong * cost).sum()) > want + 1.0
    got_cost, flow = k_best_flows(cost, supply, capacity, 1)[0]
    assert got_cost == pytest.approx(want, rel=1e-12)
    assert_feasible(flow, supply, capacity)


@pytest.mark.parametrize("seed", range(30))
def test_compiled_moves_equal_the_numpy_reference(seed):
    # The residual graph's moves and their rows, entry for entry, on flows of k-best nodes
    # (bounds included), then the whole k-best list.
    from atnp_sumo.control import transport

    rng = np.random.default_rng(4000 + seed)
    R, C, supply, capacity = random_problem(rng, 12, 7, 6)
    cost = (rng.integers(0, 3, (R, C)).astype(float) if seed % 2
            else rng.uniform(0, 1e4, (R, C)))
    spare = int(supply.sum()) - int(capacity.sum())
    c, cap = cost, capacity
    if spare > 0:
        c, cap = np.hstack([cost, np.zeros((R, 1))]), np.append(capacity, spare)
    solvers = [transport._Solver(c, supply, cap, dummy=spare > 0, engine=e)
               for e in ("compiled", "reference")]
    node = solvers[1].root()
    lower = np.where(rng.random(node.flow.shape) < 0.3, node.flow, 0)
    upper = np.where(rng.random(node.flow.shape) < 0.3, node.flow, node.upper)
    for flow, lo, up in ((node.flow, node.lower, node.upper), (node.flow, lower, upper)):
        got, want = (s._moves(flow, lo, up) for s in solvers)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        np.testing.assert_array_equal(got[2], want[2])
    assert_same_flows(k_best_flows(cost, supply, capacity, 20),
                      k_best_flows(cost, supply, capacity, 20, engine="reference"))


@pytest.mark.parametrize("seed", range(10))
def test_auto_root_is_the_expansion_with_agents_to_spare_and_the_flow_in_a_backlog(seed):
    # Small problems with agents to spare keep exactly the flows they had before issue #25.
    rng = np.random.default_rng(5000 + seed)
    R, C = int(rng.integers(2, 10)), int(rng.integers(1, 5))
    supply = rng.integers(1, 4, R)
    capacity = rng.integers(0, 3, C)
    capacity[0] += 1
    cost = rng.integers(0, 3, (R, C)).astype(float)  # ties everywhere
    backlog = capacity.sum() >= supply.sum()
    assert_same_flows(k_best_flows(cost, supply, capacity, 10),
                      k_best_flows(cost, supply, capacity, 10,
                                   root="flow" if backlog else "expansion"))
    if not backlog:
        from atnp_sumo.control import transport

        assert int(supply.sum()) <= transport.EXPANSION_MAX_UNITS


@pytest.mark.parametrize("seed", range(20))
def test_compiled_bellman_ford_equals_the_numpy_rounds(seed):
    from atnp_sumo.control.transport_kernel import bellman_ford

    rng = np.random.default_rng(6000 + seed)
    n = int(rng.integers(2, 12))
    G = rng.uniform(0, 50, (n, n)).round(0 if seed % 2 else 6)  # ties on even seeds
    G[rng.random((n, n)) < 0.4] = np.inf
    np.fill_diagonal(G, np.inf)
    dist = np.where(rng.random(n) < 0.5, rng.uniform(0, 100, n).round(1), np.inf)
    want_dist, want_pred = dist.copy(), np.full(n, -1)
    for _ in range(n):  # the reference: transport._Solver._path's numpy rounds
        cand = want_dist[:, None] + G
        best = np.argmin(cand, axis=0)
        value = cand[best, np.arange(n)]
        finite = np.isfinite(want_dist)
        limit = np.where(finite, want_dist - 1e-9 * (1.0 + np.abs(np.where(finite, want_dist,
                                                                            0.0))), np.inf)
        better = value < limit
        if not better.any():
            break
        want_dist = np.where(better, value, want_dist)
        want_pred = np.where(better, best, want_pred)
    got_dist, got_pred = bellman_ford(dist, G)
    np.testing.assert_array_equal(got_dist, want_dist)
    np.testing.assert_array_equal(got_pred, want_pred)


def random_costs(rng, R, C, kind):
    """Costs with ties of every sort: integers, rows repeated, rows differing by a constant."""
    if kind == 0:
        return rng.integers(0, 3, (R, C)).astype(float)
    if kind == 1:
        cost = rng.uniform(0, 1e4, (R, C))
        cost[rng.random(R) < 0.5] += 777.25
        return cost
    if kind == 2:
        cost = rng.uniform(-50, 50, (R, C)).round(1)
        cost[R // 2:] = cost[0]
        return cost
    return rng.uniform(0, 1e4, (R, C))


@pytest.mark.parametrize("seed", range(60))
def test_compiled_k_best_is_the_reference_bit_for_bit(seed):
    # The compiled child solve and children's bounds (issue #25 item 5) against the numpy
    # reference: the same floats (==), the same flows, the same truncation, for every root,
    # with and without a dummy column, k up to 30, max_pops cutting some runs short.
    rng = np.random.default_rng(7000 + seed)
    R, C, supply, capacity = random_problem(rng, 15, 9, 6)
    cost = random_costs(rng, R, C, seed % 4)
    k = int(rng.integers(1, 31))
    max_pops = int(rng.integers(1, 40)) if seed % 3 == 0 else None
    for root in ROOTS:
        got = k_best_flows(cost, supply, capacity, k, max_pops=max_pops, root=root)
        want = k_best_flows(cost, supply, capacity, k, max_pops=max_pops, root=root,
                            engine="reference")
        assert_same_flows(got, want)
        assert got.truncated == want.truncated


@pytest.mark.parametrize("seed", range(4))
def test_compiled_k_best_is_the_reference_bit_for_bit_at_a_runs_size(seed):
    # Sizes like a 200-agent run's (over 128 products, where numpy's pairwise sum splits),
    # with a Fortran-ordered cost as a caller might pass one.
    rng = np.random.default_rng(7100 + seed)
    R, C = 60 + seed * 40, 12 + seed
    supply = rng.integers(1, 4, R)
    capacity = rng.integers(0, 12, C)
    cost = np.asfortranarray(random_costs(rng, R, C, seed % 4))
    assert R * C > 128
    got = k_best_flows(cost, supply, capacity, 10, max_pops=200)
    want = k_best_flows(cost, supply, capacity, 10, max_pops=200, engine="reference")
    assert_same_flows(got, want)
    assert got.truncated == want.truncated


def test_the_bit_for_bit_cases_cover_dummies_truncation_and_infeasible_children():
    # The cases above are not all alike: some have agents to spare (a dummy column), some
    # are cut short by max_pops, and some children have no flow at all.
    from atnp_sumo.control import transport

    dummy = truncated = infeasible = 0
    solve = transport._Solver.solve

    def counting_solve(self, child):
        nonlocal infeasible
        out = solve(self, child)
        infeasible += out is None
        return out

    transport._Solver.solve = counting_solve
    try:
        for seed in range(60):
            rng = np.random.default_rng(7000 + seed)
            R, C, supply, capacity = random_problem(rng, 15, 9, 6)
            cost = random_costs(rng, R, C, seed % 4)
            k = int(rng.integers(1, 31))
            max_pops = int(rng.integers(1, 40)) if seed % 3 == 0 else None
            dummy += int(supply.sum()) > int(capacity.sum())
            truncated += k_best_flows(cost, supply, capacity, k, max_pops=max_pops).truncated
    finally:
        transport._Solver.solve = solve
    assert dummy >= 10 and truncated >= 3 and infeasible >= 10


def random_node(rng, cost, supply, capacity):
    """A feasible flow (each unit to a random column with room; not an optimum, so its
    residual graph may hold negative cycles) with random bounds around it."""
    from atnp_sumo.control import transport

    R, C = cost.shape
    flow = np.zeros((R, C), np.int64)
    room = capacity.copy()
    for r in range(R):
        for _ in range(supply[r]):
            c = rng.choice(np.flatnonzero(room > 0))
            flow[r, c] += 1
            room[c] -= 1
    lower = np.where(rng.random((R, C)) < 0.2, flow, 0)
    upper = np.where(rng.random((R, C)) < 0.2, flow, np.broadcast_to(supply[:, None], (R, C)))
    return transport._Node(float(np.sum(flow * cost)), flow, lower, upper)


def any_node_problem(seed):
    """Seed ``seed``'s problem of the node-by-node tests: (rng, cost, supply, capacity, spare),
    a dummy column added where supply exceeds capacity."""
    rng = np.random.default_rng(8000 + seed)
    R, C, supply, capacity = random_problem(rng, 10, 7, 6)
    cost = random_costs(rng, R, C, seed % 4)
    spare = int(supply.sum()) - int(capacity.sum())
    if spare > 0:
        cost, capacity = np.hstack([cost, np.zeros((R, 1))]), np.append(capacity, spare)
    return rng, cost, supply, capacity, spare


@pytest.mark.parametrize("seed", range(40))
def test_compiled_solve_and_children_equal_the_reference_on_any_node(seed):
    # Node by node, also on flows that are not optima (negative cycles: the predecessor
    # cycle's RuntimeError must come from both engines alike), every child of the node.
    from atnp_sumo.control import transport

    rng, cost, supply, capacity, spare = any_node_problem(seed)
    compiled, reference = (transport._Solver(cost, supply, capacity, dummy=spare > 0, engine=e)
                           for e in ("compiled", "reference"))
    for _ in range(5):
        node = random_node(rng, cost, supply, capacity)
        bounds, got_entries = compiled.children(node)
        want_bounds, want_entries = reference.children(node)
        assert list(got_entries) == list(want_entries)
        np.testing.assert_array_equal(got_entries.rows, want_entries.rows)
        np.testing.assert_array_equal(got_entries.cols, want_entries.cols)
        if want_entries:
            got = transport._Children(node, bounds, got_entries, 0)
            want = transport._Children(node, want_bounds, want_entries, 0)
            while want.left:  # the same heap entries (bound, tick), in the same order
                assert got.entry()[:2] == want.entry()[:2]
                got_child, want_child = got.take(), want.take()
                assert got_child[1] == want_child[1]
                assert got.left == want.left
        for i in range(len(want_entries.rows) if want_entries.rows is not None else 0):
            child = (node, i, got_entries.rows, got_entries.cols)
            try:
                want = reference.solve((node, i, want_entries.rows, want_entries.cols))
            except RuntimeError:
                with pytest.raises(RuntimeError, match="predecessors form a cycle"):
                    compiled.solve(child)
                continue
            got = compiled.solve(child)
            assert (got is None) == (want is None)
            if want is not None:
                assert got.cost == want.cost
                for a, b in ((got.flow, want.flow), (got.lower, want.lower),
                             (got.upper, want.upper)):
                    np.testing.assert_array_equal(a, b)


def test_the_any_node_cases_include_predecessor_cycles_and_infeasible_children():
    from atnp_sumo.control import transport

    cycles = infeasible = 0
    for seed in range(40):
        rng, cost, supply, capacity, spare = any_node_problem(seed)
        solver = transport._Solver(cost, supply, capacity, dummy=spare > 0)
        for _ in range(5):
            node = random_node(rng, cost, supply, capacity)
            _, entries = solver.children(node)
            for i in range(len(entries.rows) if entries.rows is not None else 0):
                try:
                    infeasible += solver.solve((node, i, entries.rows, entries.cols)) is None
                except RuntimeError:
                    cycles += 1
    assert cycles >= 1 and infeasible >= 1


def test_compiled_flow_cost_is_numpys_sum_to_the_bit():
    # numpy sums pairwise (blocks of 128, eight running sums); the kernel reproduces it, so
    # a child's cost is the reference's float(np.sum(flow * cost)) exactly, signed zeros too.
    from atnp_sumo.control.transport_kernel import flow_cost, pairwise_sum

    rng = np.random.default_rng(9)
    for t in range(400):
        R, C = int(rng.integers(1, 2000 if t % 20 == 0 else 200)), int(rng.integers(1, 25))
        flow = rng.integers(0, 4, (R, C)) * (rng.random((R, C)) < 0.3)
        cost = rng.uniform(-1e4, 1e5, (R, C)) * 10.0 ** rng.integers(-3, 3)
        if t % 5 == 0:
            cost = rng.integers(-3, 3, (R, C)) * 0.1
        want, got = float(np.sum(flow * cost)), flow_cost(flow, cost)
        assert got == want and np.signbit(got) == np.signbit(want)
    for n in (0, 1, 7, 8, 9, 127, 128, 129, 255, 256, 257, 1000, 8191, 8192, 8193, 20000):
        values = rng.uniform(-1.0, 1.0, n) * 1e3
        assert pairwise_sum(values) == float(np.sum(values))
    values = np.full(1000, 0.1)  # where a plain loop differs from pairwise summation
    plain = 0.0
    for v in values:
        plain += v
    assert pairwise_sum(values) == float(np.sum(values)) != plain
