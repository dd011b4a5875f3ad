"""The proposed assignment: GetCosts, candidate truncation, distribution choice, reassignment."""

import itertools

import numpy as np
import pytest

from atnp_sumo.air.demand import Demand, poisson_demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import DELIVERED, RIDING, WAITING, AirParams, AirWorld, Passengers
from atnp_sumo.control.flightlevels import SingleLevel
from atnp_sumo.control.murty import k_best_assignments
from atnp_sumo.control.proposed import ProposedAssignment, matching_costs
from atnp_sumo.control.trajectory import GreedyTrajectory

P = AirParams()


def make_world(vx, vy, rates, agents_at, times, origins, destinations):
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    fleet = FleetState.grounded(np.asarray(agents_at), vx, vy)
    pax = Passengers.from_demand(Demand(np.asarray(times, float), np.asarray(origins),
                                        np.asarray(destinations)))
    return AirWorld(P, vx, vy, np.asarray(rates, float), fleet, pax)


def test_get_costs_by_hand():
    w = make_world([0, 3000, 0], [0, 0, 4000], [1, 1, 1], [0, 1], [0.0, 0.0], [2, 1], [1, 0])
    w.passengers.released = 2
    w.passengers.state[:] = WAITING
    # agent 1 carries a passenger to vertiport 0 (3 km away)
    w.fleet.passenger[1] = 1
    w.passengers.state[1] = RIDING
    c = matching_costs(w, np.array([0]))  # passenger 0 waits at vertiport 2
    assert c[0, 0] == pytest.approx(4000.0)  # agent 0 at vertiport 0 -> vertiport 2
    assert c[1, 0] == pytest.approx(3000.0 + 4000.0)  # to its destination, then to vertiport 2


def test_candidates_are_the_k_best_of_the_full_matrix():
    rng = np.random.default_rng(5)
    m, n, p = 5, 6, 9
    vx, vy = rng.uniform(0, 30_000, m), rng.uniform(0, 30_000, m)
    origins = rng.integers(0, m, p)
    dests = (origins + 1 + rng.integers(0, m - 1, p)) % m
    w = make_world(vx, vy, np.ones(m), rng.integers(0, m, n), [0.0] * p, origins, dests)
    w.passengers.released = p
    w.passengers.state[:] = WAITING
    policy = ProposedAssignment(k=10, candidates="all")
    policy.assign(w)
    full = matching_costs(w, w.passengers.waiting())
    assert full.shape == (n, p)
    assert np.allclose(policy.last_costs, [c.cost for c in k_best_assignments(full, 10)])


def brute_force_choice(w, k):
    """Enumerate the k best assignments by brute force and pick by the paper's L1 rule."""
    f, pax = w.fleet, w.passengers
    waiting = pax.waiting()
    cost = matching_costs(w, waiting)
    n, p = cost.shape
    options = []
    if n >= p:
        for rows in itertools.permutations(range(n), p):
            options.append((sum(cost[r, c] for c, r in enumerate(rows)), rows, tuple(range(p))))
    else:
        for cols in itertools.permutations(range(p), n):
            options.append((sum(cost[r, c] for r, c in enumerate(cols)), tuple(range(n)), cols))
    options.sort(key=lambda o: o[0])
    best_cost = options[:k]
    target = w.arrival_rate_per_h / w.arrival_rate_per_h.sum() * n
    scores = []
    for _, rows, cols in best_cost:
        end = np.where(f.grounded_at >= 0, f.grounded_at, 0)
        for r, c in zip(rows, cols, strict=True):
            end[r] = pax.destination[waiting[c]]
        scores.append(np.abs(np.bincount(end, minlength=w.m) - target).sum())
    return min(scores)


def test_choice_minimises_the_l1_distance_among_the_candidates():
    rng = np.random.default_rng(9)
    for _ in range(20):
        m, n, p = 4, 3, 4
        vx, vy = rng.uniform(0, 30_000, m), rng.uniform(0, 30_000, m)
        origins = rng.integers(0, m, p)
        dests = (origins + 1 + rng.integers(0, m - 1, p)) % m
        w = make_world(vx, vy, rng.uniform(1, 5, m), rng.integers(0, m, n), [0.0] * p,
                       origins, dests)
        w.passengers.released = p
        w.passengers.state[:] = WAITING
        policy = ProposedAssignment(k=10, candidates="all")
        policy.assign(w)
        assert policy.last_scores.min() == pytest.approx(brute_force_choice(w, 10))
        chosen = np.flatnonzero(w.fleet.assigned >= 0)
        assert len(chosen) == min(n, p)
        assert len(set(w.fleet.assigned[chosen].tolist())) == len(chosen)


def test_distribution_matching_can_prefer_a_costlier_matching():
    # Two agents at vertiport 0; passengers at 1 (to 0) and 2 (to 3). Vertiport 3 is where the
    # demand is: the matching that sends an agent to serve the passenger going there wins.
    vx, vy = [0.0, 5000.0, 5200.0, 40_000.0], [0.0, 0.0, 0.0, 0.0]
    w = make_world(vx, vy, [1.0, 0.1, 0.1, 10.0], [0], [0.0, 0.0], [1, 2], [0, 3])
    w.passengers.released = 2
    w.passengers.state[:] = WAITING
    policy = ProposedAssignment(k=10)
    policy.assign(w)
    assert w.fleet.assigned[0] == 1  # not the nearest passenger (at 5.0 km) but the one to 3


def test_dynamic_reassignment_never_drops_or_doubles_a_passenger():
    rng = np.random.default_rng(2)
    m, n = 6, 7
    vx, vy = rng.uniform(0, 40_000, m), rng.uniform(0, 40_000, m)
    rates = rng.uniform(5, 40, m)
    demand = poisson_demand(rates, 90, rng)
    fleet = FleetState.grounded(rng.integers(0, m, n), vx, vy)
    w = AirWorld(P, vx, vy, rates, fleet, Passengers.from_demand(demand))
    policy = ProposedAssignment(k=10)
    sim = AirTaxiSim(w, policy, SingleLevel(), GreedyTrajectory())
    switched = 0
    previous = w.fleet.assigned.copy()
    boarded, delivered = [], []
    for _ in range(6000):
        r = sim.step()
        boarded += r.boarded.tolist()
        delivered += r.delivered.tolist()
        f, pax = w.fleet, w.passengers
        # exclusive: no passenger assigned to two agents; assignments point at waiting ones
        a = f.assigned[f.assigned >= 0]
        assert len(a) == len(set(a.tolist()))
        assert np.all(pax.state[a] == WAITING)
        both = (previous >= 0) & (f.assigned >= 0) & (previous != f.assigned)
        switched += int(both.sum())
        previous = f.assigned.copy()
        if sim.finished:
            break
    assert sim.finished and np.all(w.passengers.state == DELIVERED)
    assert sorted(boarded) == sorted(delivered) == list(range(90))
    assert switched > 0  # reassignment really happens


def test_twin_candidates_have_the_k_best_costs_of_the_full_matrix():
    from atnp_sumo.control.proposed import k_best_candidates

    rng = np.random.default_rng(21)
    fast_path = 0
    for _ in range(200):
        m = int(rng.integers(1, 4))
        n, p = int(rng.integers(1, 7)), int(rng.integers(1, 9))
        agents = rng.uniform(0, 20_000, (n, 2))
        vps = rng.uniform(0, 20_000, (m, 2))
        origin = np.sort(rng.integers(0, m, p))
        cost = np.hypot(*(agents[:, None, :] - vps[None, origin, :]).transpose(2, 0, 1))
        k = int(rng.integers(1, 12))
        got = k_best_candidates(cost, origin, k)
        want = k_best_assignments(cost, k)
        assert np.allclose([g.cost for g in got], [w.cost for w in want])
        seen = set()
        for g in got:
            assert len(g.rows) == len(g.cols) == min(n, p)
            assert len(set(g.rows.tolist())) == len(g.rows)
            assert len(set(g.cols.tolist())) == len(g.cols)
            assert g.cost == pytest.approx(cost[g.rows, g.cols].sum())
            seen.add((tuple(g.rows.tolist()), tuple(g.cols.tolist())))
        assert len(seen) == len(got)
        fast_path += len(set(np.round([g.cost for g in got], 6))) == 1 and len(got) == k
    assert fast_path > 50  # the twin path is the common one


def test_twins_prefer_the_longest_waiting_passengers():
    from atnp_sumo.control.proposed import k_best_candidates

    # one agent, five passengers at the same vertiport: the first candidate serves the oldest
    cost = np.full((1, 5), 1000.0)
    got = k_best_candidates(cost, np.zeros(5, dtype=int), 3)
    assert [g.cols.tolist() for g in got] == [[0], [1], [2]]


def test_twins_vary_the_served_passengers_before_their_pairing():
    from atnp_sumo.control.proposed import k_best_candidates

    # two agents, four interchangeable passengers at one vertiport: six different pairs of
    # passengers come first, each paired with the agents in order
    cost = np.array([[100.0] * 4, [200.0] * 4])
    got = k_best_candidates(cost, np.zeros(4, dtype=int), 8)
    sets = [frozenset(g.cols.tolist()) for g in got]
    assert len(set(sets[:6])) == 6
    assert all(list(g.cols) == sorted(g.cols) for g in got[:6])
    assert len({(tuple(g.rows), tuple(g.cols)) for g in got}) == 8


# ----------------------------------------------------------------------------------------------
# Distinct candidates, idle rebalancing, the cheapest choice after the demand (the authors' code)


def distinct_levels(cost, k):
    """The authors' rule over the full ranking: keep a Murty solution only when its cost
    differs from the last kept by more than 1e-5."""
    out, last = [], -np.inf
    for a in k_best_assignments(cost, 5000):
        if a.cost > last + 1e-5:
            out.append(a.cost)
            last = a.cost
    return out[:k]


def test_distinct_candidates_have_the_distinct_costs_of_the_full_ranking():
    from atnp_sumo.control.proposed import distinct_candidates

    rng = np.random.default_rng(33)
    for _ in range(25):
        m = int(rng.integers(2, 4))
        n, p = int(rng.integers(1, 5)), int(rng.integers(1, 6))
        vx, vy = rng.uniform(0, 20_000, m), rng.uniform(0, 20_000, m)
        origins = rng.integers(0, m, p)
        dests = (origins + 1) % m
        w = make_world(vx, vy, np.ones(m), rng.integers(0, m, n), [0.0] * p, origins, dests)
        w.passengers.released = p
        w.passengers.state[:] = WAITING
        waiting = w.passengers.waiting()
        full = matching_costs(w, waiting)
        k = int(rng.integers(1, 8))
        got = distinct_candidates(w, waiting, k)
        assert [g.cost for g in got] == pytest.approx(distinct_levels(full, k))
        for g in got:
            assert len(g.rows) == len(g.cols) == min(n, p)
            assert len(set(g.cols.tolist())) == len(g.cols)
            assert g.cost == pytest.approx(full[g.rows, g.cols].sum())
            # first come, first served: at each vertiport the oldest passengers are taken
            for v in np.unique(origins[g.cols]).tolist():
                here = np.flatnonzero(origins == v)
                taken = np.sort(g.cols[origins[g.cols] == v])
                assert taken.tolist() == here[: len(taken)].tolist()


@pytest.mark.parametrize("seed", range(6))
def test_grouped_candidates_have_the_distinct_costs_with_carrying_agents(seed):
    # Agents carrying passengers to one destination differ by a constant (their remaining
    # flights): the grouped search gives the full ranking's distinct costs, as the rows' does.
    from atnp_sumo.control.proposed import distinct_candidates

    rng = np.random.default_rng(700 + seed)
    for _ in range(6):
        m = int(rng.integers(2, 4))
        n, p, riding = int(rng.integers(2, 6)), int(rng.integers(1, 5)), int(rng.integers(1, 4))
        riding = min(riding, n)
        vx, vy = rng.uniform(0, 20_000, m), rng.uniform(0, 20_000, m)
        origins = rng.integers(0, m, p + riding)
        dests = np.r_[(origins[:p] + 1) % m, np.zeros(riding, np.int64)]  # riders: to 0
        w = make_world(vx, vy, np.ones(m), rng.integers(0, m, n), [0.0] * (p + riding),
                       origins, dests)
        w.passengers.released = p + riding
        w.passengers.state[:p] = WAITING
        w.passengers.state[p:] = RIDING
        carriers = rng.choice(n, riding, replace=False)
        w.fleet.passenger[carriers] = p + np.arange(riding)
        w.fleet.x[carriers] = rng.uniform(0, 20_000, riding)  # somewhere on the way
        w.fleet.y[carriers] = rng.uniform(0, 20_000, riding)
        waiting = w.passengers.waiting()
        full = matching_costs(w, waiting)
        k = int(rng.integers(1, 8))
        want = distinct_levels(full, k)
        for grouped in (False, True):
            got = distinct_candidates(w, waiting, k, grouped=grouped)
            assert [g.cost for g in got] == pytest.approx(want)
            for g in got:
                assert len(g.rows) == len(g.cols) == min(n, p)
                assert g.cost == pytest.approx(full[g.rows, g.cols].sum())


def test_idle_agents_fill_the_slots_round_robin_by_closeness():
    from atnp_sumo.control.proposed import desired_slots, rebalance_idle

    # rates 5 : 3 : 2 over 4 agents -> round(2, 1.2, 0.8) = (2, 1, 1); sums to 4.
    assert desired_slots(np.array([5.0, 3.0, 2.0]), 4).tolist() == [2, 1, 1]
    # the largest vertiport absorbs the rounding: 3 x round(1/3 * 2) = 3 -> the largest gets -1
    assert desired_slots(np.array([1.0, 1.0, 1.1]), 2).tolist() == [1, 1, 0]
    vx, vy = [0.0, 10_000.0, 20_000.0], [0.0, 0.0, 0.0]
    w = make_world(vx, vy, [5.0, 3.0, 2.0], [0, 0, 0, 0], [], [], [])
    rebalance_idle(w, np.arange(4))
    # round 1: vertiport 0 keeps agent 0, vertiport 1 takes agent 1, vertiport 2 agent 2;
    # round 2: vertiport 0 takes agent 3 (its second slot).
    assert w.fleet.target.tolist() == [0, 1, 2, 0]
    # a flying agent near vertiport 2 is the one vertiport 2 takes
    w = make_world(vx, vy, [5.0, 3.0, 2.0], [0, 0], [], [], [])
    w.fleet.grounded_at[1] = -1
    w.fleet.x[1] = 19_000.0
    rebalance_idle(w, np.arange(2))
    assert w.fleet.target.tolist() == [0, 1]  # vertiport 0: agent 0; vertiport 1: agent 1
    w.fleet.x[1] = 1_000.0
    rebalance_idle(w, np.arange(2))
    assert w.fleet.target.tolist() == [0, 1]
    # closeness decides, not the agent's index: vertiport 0 takes the agent standing on it
    w = make_world(vx, vy, [5.0, 3.0, 2.0], [2, 0], [], [], [])
    rebalance_idle(w, np.arange(2))
    assert w.fleet.target.tolist() == [1, 0]
    # more vertiports than agents: the slots still sum to the fleet
    slots = desired_slots(np.array([1.0] * 9 + [1.2]), 6)
    assert slots.sum() == 6 and slots.min() >= 0


@pytest.mark.parametrize("seed", range(10))
def test_compiled_rebalancing_makes_the_reference_choices(seed):
    from atnp_sumo.control.proposed import rebalance_idle

    rng = np.random.default_rng(seed)
    m = int(rng.integers(2, 15))
    n = int(rng.integers(1, 400))
    vx, vy = rng.uniform(0, 30_000, m), rng.uniform(0, 30_000, m)
    if seed % 3 == 0:  # exact distance ties: agents stacked on vertiports
        vx[1:], vy[1:] = np.round(vx[1:], -4), np.round(vy[1:], -4)
    rates = rng.uniform(1, 10, m)
    at = rng.integers(0, m, n)
    flying = rng.random(n) < 0.5
    x = rng.uniform(0, 30_000, flying.sum())
    idle = np.sort(rng.choice(n, size=max(1, n // 2), replace=False))
    targets = []
    for compiled in (True, False):
        w = make_world(vx, vy, rates, at.tolist(), [], [], [])
        w.fleet.grounded_at[flying] = -1
        w.fleet.x[flying] = x
        rebalance_idle(w, idle, compiled=compiled)
        targets.append(w.fleet.target.copy())
    np.testing.assert_array_equal(targets[0], targets[1])


def test_rebalancing_spreads_an_idle_fleet_and_stay_does_not():
    vx, vy = [0.0, 10_000.0, 20_000.0], [0.0, 0.0, 0.0]
    for idle, want in (("rebalance", [0, 1, 2, 0]), ("stay", [0, 0, 0, 0])):
        w = make_world(vx, vy, [5.0, 3.0, 2.0], [0, 0, 0, 0], [100.0], [1], [2])
        ProposedAssignment(k=10, idle=idle).assign(w)  # nobody waits yet
        assert w.fleet.target.tolist() == want


def test_cheapest_after_demand_takes_the_cheapest_candidate_once_all_have_arrived():
    vx, vy = [0.0, 5000.0, 5200.0, 40_000.0], [0.0, 0.0, 0.0, 0.0]
    for released, want in ((2, 0), (3, 0)):
        w = make_world(vx, vy, [1.0, 0.1, 0.1, 10.0], [0], [0.0, 0.0, 50.0], [1, 2, 3],
                       [0, 3, 0])
        w.passengers.released = released
        w.passengers.state[:released] = WAITING
        policy = ProposedAssignment(k=10, cheapest_after_demand=True)
        policy.assign(w)
        # before the last arrival the distribution choice (passenger 1, to vertiport 3);
        # after it the cheapest (passenger 0 at 5.0 km)
        assert w.fleet.assigned[0] == (1 if released == 2 else want)


@pytest.mark.parametrize("seed", range(3))
def test_the_threaded_column_sort_is_numpys_stable_sort(seed):
    from atnp_sumo.control.assignment_kernel import by_distance_parallel

    rng = np.random.default_rng(300 + seed)
    dist = rng.uniform(0, 50_000, (int(rng.integers(500, 3000)), int(rng.integers(2, 60))))
    tied = rng.random(dist.shape[0]) < 0.5
    dist[tied] = np.round(dist[tied][0], -4)  # half the rows equal: exact ties in every column
    np.testing.assert_array_equal(by_distance_parallel(dist),
                                  np.argsort(dist, axis=0, kind="stable"))


def test_a_large_rebalancing_sorts_on_threads_with_the_same_choices(monkeypatch):
    from atnp_sumo.control import assignment_kernel, proposed
    from atnp_sumo.control.proposed import rebalance_idle

    monkeypatch.setattr(proposed, "kernel_threads", lambda: 2)  # as on two cores
    calls = []
    original = assignment_kernel.by_distance_parallel
    monkeypatch.setattr(assignment_kernel, "by_distance_parallel",
                        lambda dist: calls.append(dist.shape) or original(dist))
    rng = np.random.default_rng(12)
    m, n = 9, 300
    vx, vy = np.round(rng.uniform(0, 30_000, m), -4), np.round(rng.uniform(0, 30_000, m), -4)
    at = rng.integers(0, m, n)
    idle = np.arange(n)
    targets = []
    for threshold in (10**9, 0):
        monkeypatch.setattr(proposed, "PARALLEL_MIN_SORTED", threshold)
        w = make_world(vx, vy, np.arange(1.0, m + 1), at.tolist(), [], [], [])
        rebalance_idle(w, idle)
        targets.append(w.fleet.target.copy())
    assert calls == [(n, m)]  # only the second used the threads
    np.testing.assert_array_equal(targets[0], targets[1])


def test_the_nearest_vertiport_is_numpys_argmin_of_the_distances():
    # assignment_kernel.nearest against argmin of the hypot matrix: random maps, exact ties
    # (a vertiport twice), points a few ulps off a bisector (where the squares and hypot
    # disagree), and rows whose squares overflow, are subnormal or NaN
    from atnp_sumo.control.assignment_kernel import nearest

    def argmin_of_hypot(x, y, vx, vy):
        with np.errstate(invalid="ignore", over="ignore"):
            return np.argmin(np.hypot(x[:, None] - vx[None, :], y[:, None] - vy[None, :]),
                             axis=1)

    rng = np.random.default_rng(11)
    vx, vy = rng.uniform(-5e4, 5e4, 40), rng.uniform(-5e4, 5e4, 40)
    vx[7], vy[7] = vx[3], vy[3]  # a vertiport twice: the first wins
    x, y = rng.uniform(-6e4, 6e4, 3000), rng.uniform(-6e4, 6e4, 3000)
    x[:5], y[:5] = vx[3], vy[3]
    x[8:14] = [np.nan, np.inf, -np.inf, 1e200, 1e-170, 0.0]
    y[8:14] = [0.0, 0.0, np.nan, 1e200, -1e-170, np.nan]
    want = argmin_of_hypot(x, y, vx, vy)
    assert nearest(x, y, vx, vy).tolist() == want.tolist()
    assert want[0] == 3
    # two vertiports, points on their bisector moved by -3 to 3 ulps
    bx, by, pairs = [], [], []
    for _ in range(300):
        v = rng.uniform(-5e4, 5e4, 4)
        mid_x, mid_y = (v[0] + v[1]) / 2, (v[2] + v[3]) / 2
        along = rng.uniform(-1e4, 1e4) / np.hypot(v[1] - v[0], v[3] - v[2])
        px, py = mid_x - along * (v[3] - v[2]), mid_y + along * (v[1] - v[0])
        for k in range(-3, 4):
            bx.append(px + k * np.spacing(px))
            by.append(py)
            pairs.append(v)
    bx, by, pairs = np.array(bx), np.array(by), np.array(pairs)
    got = [nearest(bx[q:q + 1], by[q:q + 1], pairs[q, :2], pairs[q, 2:])[0]
           for q in range(bx.size)]
    want = [argmin_of_hypot(bx[q:q + 1], by[q:q + 1], pairs[q, :2], pairs[q, 2:])[0]
            for q in range(bx.size)]
    by_square = [int(np.argmin((bx[q] - pairs[q, :2]) ** 2 + (by[q] - pairs[q, 2:]) ** 2))
                 for q in range(bx.size)]
    assert got == want
    assert by_square != want  # the squares alone would have chosen otherwise
    # subnormal squares: of these two, the squares' rounding prefers the farther
    sub_x = np.array([1.887188092814843e-161, 2.1048562597080624e-161])
    sub_y = np.array([-5.527415218342788e-161, 5.4482401672745205e-161])
    want = argmin_of_hypot(np.zeros(1), np.zeros(1), sub_x, sub_y).tolist()
    assert nearest(np.zeros(1), np.zeros(1), sub_x, sub_y).tolist() == want
