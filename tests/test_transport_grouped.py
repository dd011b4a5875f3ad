"""The k best distinct flows over groups of rows equal up to a constant, against brute force."""

from __future__ import annotations

import numpy as np
import pytest

from atnp_sumo.control.transport import k_best_flows
from atnp_sumo.control.transport_grouped import groups_of, k_best_grouped_flows, unique_rows
from tests.test_transport import all_flows, distinct_costs


def grouped_problem(rng, *, groups: int, rows: int, cols: int, max_supply: int,
                    max_capacity: int):
    """Rows ``offset + base[group]`` with some groups shared by several rows (the ties)."""
    base = np.round(rng.uniform(0, 10, (groups, cols)), 2)
    group = rng.integers(0, groups, rows)
    offset = np.round(rng.uniform(0, 5, rows), 2)
    offset[rng.random(rows) < 0.3] = 0.0
    supply = rng.integers(1, max_supply + 1, rows)
    capacity = rng.integers(0, max_capacity + 1, cols)
    # one row per (group, offset) pair, as groups_of makes them
    keys, inverse = np.unique(np.column_stack([group, offset]), axis=0, return_inverse=True)
    supply = np.bincount(inverse.reshape(-1), weights=supply).astype(np.int64)
    return base, keys[:, 0].astype(np.int64), keys[:, 1], supply, capacity


def check_flow(flow, supply, capacity):
    served = min(int(supply.sum()), int(capacity.sum()))
    assert (flow >= 0).all()
    assert (flow.sum(axis=1) <= supply).all()
    assert (flow.sum(axis=0) <= capacity).all()
    assert flow.sum() == served


@pytest.mark.parametrize("engine", ["compiled", "reference"])
@pytest.mark.parametrize("seed", range(40))
def test_grouped_k_best_costs_equal_enumeration(seed, engine):
    rng = np.random.default_rng(seed)
    cols = int(rng.integers(1, 4))
    base, group, offset, supply, capacity = grouped_problem(
        rng, groups=int(rng.integers(1, 4)), rows=int(rng.integers(2, 6)), cols=cols,
        max_supply=2, max_capacity=3)
    while supply.sum() > 6:  # keep the enumeration small
        supply[np.argmax(supply)] -= 1
    cost = offset[:, None] + base[group]
    want = distinct_costs(all_flows(cost, supply, capacity))
    k = int(rng.integers(1, 12))
    got = k_best_grouped_flows(base, group, offset, supply, capacity, k, engine=engine)
    assert not got.truncated
    assert [c for c, _ in got] == pytest.approx(want[:k], abs=1e-9)
    for value, flow in got:
        check_flow(flow, supply, capacity)
        assert float(np.sum(flow * cost)) == pytest.approx(value, abs=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_grouped_equals_the_rows_search_where_it_is_not_truncated(seed):
    # Larger problems than brute force reaches: the rows' own search, given pops enough, has
    # the same distinct costs.
    rng = np.random.default_rng(100 + seed)
    base, group, offset, supply, capacity = grouped_problem(
        rng, groups=4, rows=10, cols=4, max_supply=3, max_capacity=6)
    cost = offset[:, None] + base[group]
    want = k_best_flows(cost, supply, capacity, 10, max_pops=200_000)
    assert not want.truncated
    got = k_best_grouped_flows(base, group, offset, supply, capacity, 10)
    assert [c for c, _ in got] == pytest.approx([c for c, _ in want], abs=1e-7)


def test_ties_between_members_of_a_group_do_not_truncate_the_search():
    # 40 agents carrying to one destination (one group, 40 offsets), 4 vertiports with 5
    # waiting each: the rows' search drowns in equal-cost swaps, the grouped one does not.
    rng = np.random.default_rng(7)
    base = np.round(rng.uniform(1, 10, (1, 4)), 3)
    base = np.vstack([base, np.round(rng.uniform(1, 10, (3, 4)), 3)])
    group = np.r_[np.zeros(40, np.int64), [1, 2, 3]]
    offset = np.r_[np.round(rng.uniform(0, 5, 40), 3), 0.0, 0.0, 0.0]
    supply = np.ones(43, np.int64)
    capacity = np.full(4, 5)
    cost = offset[:, None] + base[group]
    rows = k_best_flows(cost, supply, capacity, 10)
    got = k_best_grouped_flows(base, group, offset, supply, capacity, 10)
    assert not got.truncated
    assert len(got) == 10
    assert got[0][0] == pytest.approx(rows[0][0], abs=1e-9)
    values = [c for c, _ in got]
    assert all(b > a + 1e-5 for a, b in zip(values, values[1:], strict=False))
    # the rows' search, bounded as in a run, found fewer than 10 or the same ones
    assert rows.truncated or [c for c, _ in rows] == pytest.approx(values, abs=1e-7)


def test_groups_of_splits_agents_into_rows_and_groups():
    base_rows = np.array([[1.0, 2.0], [1.0, 2.0], [3.0, 1.0], [1.0, 2.0]])
    offset = np.array([0.5, 0.0, 0.0, 0.5])
    base, group, row_offset, supply, row_of_agent = groups_of(base_rows, offset)
    assert base.tolist() == [[1.0, 2.0], [3.0, 1.0]]
    assert group.tolist() == [0, 0, 1]
    assert row_offset.tolist() == [0.0, 0.5, 0.0]
    assert supply.tolist() == [1, 2, 1]
    assert row_of_agent.tolist() == [1, 0, 2, 1]


@pytest.mark.parametrize("seed", range(30))
def test_compiled_grouped_k_best_is_the_reference_bit_for_bit(seed):
    rng = np.random.default_rng(500 + seed)
    big = seed >= 20  # a run's size: hundreds of rows in tens of groups, agents to spare
    base, group, offset, supply, capacity = grouped_problem(
        rng, groups=40 if big else 5, rows=300 if big else 12, cols=10 if big else 4,
        max_supply=3, max_capacity=12 if big else 4)
    if seed % 3 == 0:  # exact ties between groups too
        base[1::2] = base[0::2][: base[1::2].shape[0]]
    got = k_best_grouped_flows(base, group, offset, supply, capacity, 10, engine="compiled")
    want = k_best_grouped_flows(base, group, offset, supply, capacity, 10, engine="reference")
    assert got.truncated == want.truncated
    assert [c for c, _ in got] == [c for c, _ in want]
    for (_, a), (_, b) in zip(got, want, strict=True):
        assert np.array_equal(a, b)


def test_the_bit_for_bit_cases_reach_the_grouped_search_and_infeasible_children(monkeypatch):
    import atnp_sumo.control.transport_grouped as grouped

    solved, infeasible = [0], [0]
    original = grouped._GroupedSolver.solve

    def counting(self, child):
        out = original(self, child)
        solved[0] += 1
        infeasible[0] += out is None
        return out

    monkeypatch.setattr(grouped._GroupedSolver, "solve", counting)
    for seed in range(30):
        test_compiled_grouped_k_best_is_the_reference_bit_for_bit(seed)
    assert solved[0] > 500
    assert infeasible[0] > 0


@pytest.mark.parametrize("seed", range(12))
def test_unique_rows_are_numpys(seed):
    rng = np.random.default_rng(seed)
    distinct = rng.integers(1, 40)
    width = int(rng.integers(1, 25))
    pool = rng.choice([rng.uniform(0, 5e4, (distinct, width)),
                       rng.normal(0, 1e3, (distinct, width)),  # negatives
                       np.round(rng.uniform(0, 3, (distinct, width)))])  # ties column by column
    cases = [pool[rng.integers(0, distinct, rng.integers(1, 800))], np.empty((0, width))]
    special = cases[0].copy()
    special[rng.integers(0, special.shape[0]), 0] = -0.0  # bytes and values part here
    special[0, -1] = np.nan
    cases.append(special)
    # -0.0 alone, beside a +0.0 row otherwise equal: numpy merges them, bytes would not
    signed = np.array([[0.0, 1.0], [-0.0, 1.0], [2.0, 3.0], [0.0, 1.0]])
    cases.append(np.vstack((signed, cases[0][:, :2] if width >= 2 else signed)))
    for a in cases:
        rows, inverse, counts = unique_rows(a)
        want_rows, want_inverse, want_counts = np.unique(a, axis=0, return_inverse=True,
                                                         return_counts=True)
        np.testing.assert_array_equal(rows, want_rows)
        np.testing.assert_array_equal(inverse, want_inverse.reshape(-1))
        np.testing.assert_array_equal(counts, want_counts)


def test_expand_keeps_each_groups_flow_and_each_rows_serving():
    rng = np.random.default_rng(3)
    base, group, offset, supply, capacity = grouped_problem(
        rng, groups=6, rows=40, cols=5, max_supply=3, max_capacity=10)
    got = k_best_grouped_flows(base, group, offset, supply, capacity, 5)
    for _, flow in got:
        check_flow(flow, supply, capacity)
        # within a group, a row of smaller offset never serves a dearer column while a row of
        # larger offset serves a cheaper one (the staircase)
        for g in np.unique(group):
            rows = np.flatnonzero(group == g)
            rows = rows[np.argsort(offset[rows], kind="stable")]
            rank = np.argsort(np.argsort(base[g], kind="stable"), kind="stable")
            last = -1
            for r in rows:
                used = rank[flow[r] > 0]
                if used.size:
                    assert used.min() >= last
                    last = used.max()


def grouped_state(flow, group, supply, n_groups):
    """A rows' flow as the grouped search's variables: (F per group and column, D per row)."""
    F = np.zeros((n_groups, flow.shape[1]), np.int64)
    np.add.at(F, group, flow)
    return tuple(F.ravel().tolist()), tuple((supply - flow.sum(axis=1)).tolist())


@pytest.mark.parametrize("engine", ["compiled", "reference"])
@pytest.mark.parametrize("seed", range(25))
def test_the_partition_lists_every_grouped_flow_once_in_cost_order(seed, engine):
    # With a negative tolerance every node popped is returned: the partition must give each
    # (F, D) of the problem exactly once (agents to spare, rows sharing groups).
    rng = np.random.default_rng(900 + seed)
    while True:  # draw until the problem takes the grouped solver's path
        base, group, offset, supply, capacity = grouped_problem(
            rng, groups=2, rows=int(rng.integers(3, 6)), cols=int(rng.integers(1, 4)),
            max_supply=2, max_capacity=2)
        while supply.sum() > 6:
            supply[np.argmax(supply)] -= 1
        if supply.sum() > capacity.sum() and np.bincount(group).max() >= 2:
            break
    cost = offset[:, None] + base[group]
    groups = int(group.max()) + 1
    want = {grouped_state(np.array(f, np.int64).reshape(cost.shape), group, supply, groups)
            for f in all_flows(cost, supply, capacity)}
    got = k_best_grouped_flows(base, group, offset, supply, capacity, len(want) + 5, tol=-1.0,
                               engine=engine)
    states = [grouped_state(flow, group, supply, groups) for _, flow in got]
    assert len(states) == len(set(states)) == len(want)
    assert set(states) == want
    values = [c for c, _ in got]
    assert values == sorted(values)


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_expand_lays_each_groups_flow_over_its_rows_exactly(engine):
    from atnp_sumo.control.transport_grouped import _GroupedSolver

    rng = np.random.default_rng(11)
    for _ in range(30):
        base, group, offset, supply, capacity = grouped_problem(
            rng, groups=4, rows=12, cols=5, max_supply=4, max_capacity=6)
        group = np.unique(group, return_inverse=True)[1].reshape(-1)
        base = base[: group.max() + 1]
        solver = _GroupedSolver(base, group, offset, supply, capacity, engine=engine)
        serving = rng.integers(0, supply + 1)
        # a group flow with each group's total equal to its rows' serving
        F = np.zeros(base.shape, np.int64)
        for g in range(base.shape[0]):
            total = int(serving[group == g].sum())
            F[g] = np.bincount(rng.integers(0, base.shape[1], total), minlength=base.shape[1])
        rows = solver.expand(F, serving)
        assert (rows.sum(axis=1) == serving).all()
        back = np.zeros_like(F)
        np.add.at(back, group, rows)
        assert (back == F).all()


def test_the_compiled_layout_refuses_rows_that_serve_more_than_the_group_flow():
    from atnp_sumo.control import transport_grouped_kernel as kernel

    kernel.warm_up()  # its own tiny problem is consistent (a wrong one wrote past a row once)
    one_unit = np.ones((1, 1), np.int64)
    args = (np.arange(2), np.zeros(1, np.int64), np.zeros(2, np.int64), np.zeros((1, 1), np.int64))
    assert kernel.expand(one_unit, np.array([0, 1]), *args).tolist() == [[0], [1]]
    with pytest.raises(ValueError, match="serve more units"):
        kernel.expand(one_unit, np.array([1, 1]), *args)
