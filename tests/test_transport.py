"""The k best distinct flows against brute-force enumeration of every flow."""

from __future__ import annotations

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
