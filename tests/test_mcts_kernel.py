"""The compiled MCTS (control/mcts_kernel.py) against its oracle, the pure-Python reference
search: the elementary functions bit for bit, then whole plans and whole runs."""

import copy
import math

import numpy as np
import pytest
from test_mcts import Recorder, busy_world, random_world, run

from atnp_sumo.air.world import AirParams
from atnp_sumo.control import mcts_kernel
from atnp_sumo.control.mcts import NEIGHBOUR_SLACK_M, JointRollout, MctsTrajectory, _Kernel
from atnp_sumo.control.trajectory import greedy_actions


def test_hypot_is_cpythons_to_the_last_bit():
    rng = np.random.default_rng(0)
    n = 200_000
    a = rng.normal(size=n) * rng.choice([1e-3, 1.0, 1e3, 1e5, 1e150], n)
    b = rng.normal(size=n) * rng.choice([1e-2, 1.0, 1e4, 1e-150], n)
    special = [0.0, -0.0, 5e-324, -3e-310, 1e-308, 1.7e308, math.inf, -math.inf, math.nan, 3.0]
    a = np.concatenate((a, np.repeat(special, len(special))))
    b = np.concatenate((b, np.tile(special, len(special))))
    ours = np.array([mcts_kernel.cpython_hypot(x, y) for x, y in zip(a, b, strict=True)])
    theirs = np.array([math.hypot(x, y) for x, y in zip(a.tolist(), b.tolist(), strict=True)])
    assert np.array_equal(ours, theirs, equal_nan=True)
    # The C library's hypot (numpy's) does differ from CPython's: the reason for this function.
    assert np.count_nonzero(np.hypot(a[:n], b[:n]) != theirs[:n]) > 0


def test_remainder_is_exact():
    rng = np.random.default_rng(1)
    x = np.concatenate((rng.normal(size=100_000) * rng.choice([1.0, 10.0, 1e3], 100_000),
                        [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, 3 * math.pi, -3 * math.pi]))
    ours = np.array([mcts_kernel.ieee_remainder(v, 2 * math.pi) for v in x])
    theirs = np.array([math.remainder(v, 2 * math.pi) for v in x.tolist()])
    assert np.array_equal(ours, theirs)
    assert np.array_equal(np.signbit(ours), np.signbit(theirs))


@pytest.mark.parametrize("params", [AirParams(), AirParams(landing_radius_m=3000.0)])
def test_greedy_turn_is_the_reference_kernel(params):
    kernel = _Kernel(params)
    rng = np.random.default_rng(2)
    for _ in range(20_000):
        x, y, tx, ty = rng.uniform(-5000, 5000, 4)
        h = rng.uniform(-4, 4)
        ours = mcts_kernel.greedy_turn(x, y, h, tx, ty, kernel.dt, kernel.omega_max,
                                       kernel.radius, kernel.half_turn, kernel.trap, 0.0, 0.0,
                                       kernel.step_m)
        theirs = kernel.greedy(x, y, h, tx, ty)
        assert ours == theirs and math.copysign(1, ours) == math.copysign(1, theirs)


def numpy_trig_is_the_c_librarys() -> bool:
    from test_kinematics import numpy_trig_is_the_c_librarys as check

    return check()


@pytest.mark.skipif(not numpy_trig_is_the_c_librarys(),
                    reason="numpy's trigonometry is not the C library's on this machine: the "
                           "compiled flight follows the C library")
@pytest.mark.parametrize("seed", range(8))
def test_the_compiled_joint_flight_is_numpys_to_the_bit(seed):
    from test_wind import windy_random_world

    rng = np.random.default_rng(300 + seed)
    if seed % 2:
        world = windy_random_world(seed, n=300, side=20_000.0)
    else:
        world = random_world(rng, n=300, side=20_000.0, levels=2)
    f = world.fleet
    flying = np.flatnonzero(f.grounded_at < 0)
    f.target[flying[:15]] = -1  # no target: straight on
    # targets near the centre of the turning circle (orbit escape) and at the landing radius
    kernel = _Kernel(world.params)
    for a in flying[15:60]:
        side = rng.choice([-1.0, 1.0])
        centre = f.heading[a] + side * (np.pi / 2 + world.params.omega_max_rad_s
                                        * world.params.dt_s / 2)
        v = f.target[a]
        world.vertiport_x[v] = f.x[a] + kernel.radius * np.cos(centre) + rng.uniform(-300, 300)
        world.vertiport_y[v] = f.y[a] + kernel.radius * np.sin(centre) + rng.uniform(-300, 300)
    f.heading[flying[60:80]] = rng.choice([np.pi, np.nextafter(np.pi, 0), -np.pi + 1e-12, 0.0,
                                           -0.0], 20)
    actions = greedy_actions(world)
    for steps in (1, 6, 20):
        compiled = JointRollout(world, actions, steps)
        reference = JointRollout(world, actions, steps, flight="numpy")
        for name in ("x", "y", "airborne"):
            got, expected = getattr(compiled, name), getattr(reference, name)
            assert got.dtype == expected.dtype and got.tobytes() == expected.tobytes(), name
    assert reference.airborne[1:].any() and not reference.airborne[-1].all()  # some land
    assert (reference.x[1:] != reference.x[:-1]).all()  # and everyone moves


@pytest.mark.parametrize("seed", range(6))
def test_neighbourhoods_are_the_reference_ones(seed):
    world = random_world(np.random.default_rng(seed), n=300, side=40_000.0, levels=2)
    roll = JointRollout(world, greedy_actions(world), 6)
    searched = np.arange(len(roll), dtype=np.int64)
    depth = 4
    reach = world.params.los_m + 2.0 * depth * world.params.step_m + NEIGHBOUR_SLACK_M
    start, index = mcts_kernel.neighbourhoods(
        np.vstack((roll.x[0], roll.y[0])), roll.level.astype(np.int64),
        np.ascontiguousarray(roll.airborne[1]), searched, reach)
    for li in searched:
        expected = roll.neighbours(int(li), depth)
        np.testing.assert_array_equal(index[start[li]:start[li + 1]], expected)
    assert start[-1] > len(roll)  # the worlds are dense enough to test something
    # the threaded version (large plans) gives the same rows, for any subset searched
    some = np.sort(np.random.default_rng(seed).choice(len(roll), len(roll) // 2, replace=False))
    for chosen in (searched, some):
        args = (np.vstack((roll.x[0], roll.y[0])), roll.level.astype(np.int64),
                np.ascontiguousarray(roll.airborne[1]), chosen, reach)
        for got, want in zip(mcts_kernel.neighbourhoods_parallel(*args),
                             mcts_kernel.neighbourhoods(*args), strict=True):
            np.testing.assert_array_equal(got, want)
        # unordered rows (the planner's): the same members, row by row, in cell order
        want_start, want_index = mcts_kernel.neighbourhoods(*args)
        for kernel in (mcts_kernel.neighbourhoods, mcts_kernel.neighbourhoods_parallel):
            got_start, got_index = kernel(*args, False)
            np.testing.assert_array_equal(got_start, want_start)
            rows = np.split(got_index, got_start[1:-1])
            assert any((np.diff(row) < 0).any() for row in rows)  # unordered indeed
            for row, want in zip(rows, np.split(want_index, want_start[1:-1]), strict=True):
                np.testing.assert_array_equal(np.sort(row), want)


@pytest.mark.parametrize("seed", range(20))
def test_sorting_by_runs_is_sorting(seed):
    rng = np.random.default_rng(seed)
    tmp, bounds = np.empty(600, np.int64), np.empty(601, np.int64)
    for runs in (0, 1, 2, 3, 8, 9, 10, 40):
        values = rng.permutation(600)[:rng.integers(0, 600)] if runs else np.empty(0, np.int64)
        cuts = np.sort(rng.choice(np.arange(1, values.size), min(runs - 1, values.size - 1),
                                  replace=False)) if values.size > 1 else np.empty(0, np.int64)
        row = np.concatenate([np.sort(part) for part in np.split(values, cuts)] or [values])
        row = row.astype(np.int64)
        got = row.copy()
        mcts_kernel._sort_runs(got, tmp, bounds)
        np.testing.assert_array_equal(got, np.sort(row))


@pytest.mark.parametrize("seed", range(10))
def test_a_column_of_cells_is_its_three_cells_in_order(seed):
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(-8e4, 8e4, (2, 2000))
    cell = rng.uniform(500.0, 9000.0)
    cx, cy, order, key = mcts_kernel.cell_index(x, y, cell)
    for i in rng.choice(x.size, 50):
        for dx in (-1, 0, 1):
            lo, hi = mcts_kernel.column_members(key, cx[i] + dx, cy[i])
            cells = [order[slice(*mcts_kernel.cell_members(key, cx[i] + dx, cy[i] + dy))]
                     for dy in (-1, 0, 1)]
            np.testing.assert_array_equal(order[lo:hi], np.concatenate(cells))


def _same_plans(plans):
    assert plans[0][1]["conflicted"] > 0  # the trigger found something to search
    for plan, stats in plans[1:]:
        assert stats == plans[0][1]
        for name in ("omega", "land", "takeoff", "takeoff_heading"):
            np.testing.assert_array_equal(getattr(plan, name), getattr(plans[0][0], name))


def test_a_plan_with_a_threaded_kernel_is_the_same_plan(monkeypatch):
    from atnp_sumo.control import mcts

    monkeypatch.setattr(mcts, "kernel_threads", lambda: 2)  # as on two cores, whatever here
    world = random_world(np.random.default_rng(3), n=200, side=20_000.0, levels=2)
    calls = []
    original = mcts_kernel.neighbourhoods_parallel
    monkeypatch.setattr(mcts_kernel, "neighbourhoods_parallel",
                        lambda *args: calls.append(args[3].size) or original(*args))
    plans = []
    for value in (10**9, 0):
        monkeypatch.setattr(mcts, "PARALLEL_MIN_SEARCHED", value)
        policy = MctsTrajectory(np.random.default_rng(0))
        plans.append((policy.plan(copy.deepcopy(world)), policy.stats))
    assert len(calls) == 1 and calls[0] > 0
    _same_plans(plans)


def test_the_trigger_spreads_over_threads_from_its_threshold_only_and_plans_the_same(
        monkeypatch):
    import numba

    from atnp_sumo.control import mcts

    monkeypatch.setattr(mcts, "kernel_threads", lambda: 2)
    world = random_world(np.random.default_rng(4), n=200, side=20_000.0, levels=2)
    calls = []
    for name in ("conflicted", "conflicted_parallel"):
        original = getattr(mcts_kernel, name)
        monkeypatch.setattr(mcts_kernel, name, lambda *args, name=name, original=original:
                            calls.append((name, numba.get_num_threads())) or original(*args))
    before = numba.get_num_threads()
    plans = []
    # below the threshold, from it, and outside the main thread (where numba's own thread
    # pool must not be entered)
    for threshold, main_thread in ((10**9, True), (0, True), (0, False)):
        monkeypatch.setattr(mcts, "PARALLEL_MIN_PARTICIPANTS", threshold)
        monkeypatch.setattr(mcts, "may_thread", lambda main_thread=main_thread: main_thread)
        policy = MctsTrajectory(np.random.default_rng(0))
        plans.append((policy.plan(copy.deepcopy(world)), policy.stats))
    both = min(2, numba.config.NUMBA_NUM_THREADS)
    assert calls == [("conflicted_parallel", 1), ("conflicted_parallel", both),
                     ("conflicted", before)]
    assert numba.get_num_threads() == before  # restored after each call
    _same_plans(plans)


@pytest.mark.parametrize("case", ["nobody searched", "nobody airborne", "one participant"])
def test_neighbourhoods_and_trigger_of_degenerate_rollouts(case):
    n = 1 if case == "one participant" else 6
    x0 = np.vstack((np.arange(n) * 100.0, np.zeros(n)))
    level = np.zeros(n, np.int64)
    airborne1 = np.full(n, case != "nobody airborne")
    searched = np.empty(0, np.int64) if case == "nobody searched" else np.arange(n)
    for kernel in (mcts_kernel.neighbourhoods, mcts_kernel.neighbourhoods_parallel):
        for ascending in (True, False):
            start, index = kernel(x0, level, airborne1, searched, 5000.0, ascending)
            # nobody to search, nobody to find, or nobody but oneself: empty rows
            assert start.tolist() == [0] * (searched.size + 1) and index.size == 0
    steps = 2
    x = np.repeat(x0[0][None, :], steps + 1, axis=0)
    y = np.zeros_like(x)
    up = np.repeat(airborne1[None, :], steps + 1, axis=0)
    for kernel in (mcts_kernel.conflicted, mcts_kernel.conflicted_parallel):
        hit = kernel(x, y, up, level, steps, 150.0, 5000.0, True, 500.0)
        # 100 m apart, all on one level: everyone airborne is in conflict with a neighbour
        assert hit.tolist() == ([False] * n if n == 1 or case == "nobody airborne"
                                else [True] * n)


def test_a_column_at_the_keys_wrap_is_never_negative():
    # cells (-1, 2^31 - 1) and (-1, 2^31 - 2): the one place where a column's keys are not
    # consecutive (the int64 wrap); the run comes back empty, never with hi < lo
    cy = np.array([2**31 - 1, 2**31 - 2], np.int64)
    cx = np.array([-1, -1], np.int64)
    key = np.sort(mcts_kernel._cell_key(cx, cy))
    lo, hi = mcts_kernel.column_members(key, np.int64(-1), np.int64(2**31 - 1))
    assert lo <= hi
    assert mcts_kernel._column_total(key, np.int64(-1), np.int64(2**31 - 1)) >= 0


SETTINGS = [
    {},
    {"conflict_check": "continuous"},
    {"distance_reward": "inverse"},
    {"iterations": 3},
    {"iterations": 200, "depth": 6, "passes": 2},
    {"depth": 1, "lookahead_s": 20.0},
]


@pytest.mark.parametrize("settings", SETTINGS,
                         ids=lambda s: ",".join(map(str, s.items())) or "default")
@pytest.mark.parametrize("seed", range(5))
def test_a_plan_is_the_reference_plan_bit_for_bit(settings, seed):
    world = random_world(np.random.default_rng(seed), n=60, side=12_000.0, levels=2)
    plans = {}
    for engine in ("compiled", "reference"):
        policy = MctsTrajectory(np.random.default_rng(0), engine=engine, **settings)
        plans[engine] = (policy.plan(copy.deepcopy(world)), policy.stats)
    (ours, our_stats), (theirs, their_stats) = plans["compiled"], plans["reference"]
    assert our_stats == their_stats
    assert their_stats["searches"] > 0
    for name in ("omega", "land", "takeoff", "takeoff_heading"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))


@pytest.mark.parametrize("check", ["samples", "continuous"])
def test_a_run_is_the_reference_run_bit_for_bit(check):
    runs = {}
    for engine in ("compiled", "reference"):
        policy = Recorder(MctsTrajectory(np.random.default_rng(0), engine=engine,
                                         conflict_check=check))
        sim, separations = run(busy_world(n=12, passengers=60), policy, max_steps=300)
        runs[engine] = (policy, sim, separations)
    (a, sim_a, sep_a), (b, sim_b, sep_b) = runs["compiled"], runs["reference"]
    assert a.policy.stats == b.policy.stats and a.policy.stats["changed"] > 0
    assert len(a.actions) == len(b.actions)
    for x, y in zip(a.actions, b.actions, strict=True):
        for name in ("omega", "land", "takeoff", "takeoff_heading"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
    np.testing.assert_array_equal(sep_a, sep_b)
    assert sim_a.tracker.counts == sim_b.tracker.counts


def test_the_engine_is_checked():
    with pytest.raises(ValueError, match="engine"):
        MctsTrajectory(np.random.default_rng(0), engine="fast")
    assert MctsTrajectory.from_settings({"engine": "reference"},
                                        np.random.default_rng(0)).engine == "reference"
    assert MctsTrajectory(np.random.default_rng(0)).engine == "compiled"


@pytest.mark.parametrize("continuous", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_the_compiled_trigger_flags_the_reference_set(seed, continuous):
    world = random_world(np.random.default_rng(seed), n=400, side=30_000.0, levels=2)
    roll = JointRollout(world, greedy_actions(world), 6)
    for steps in (1, 3, 6):
        expected = roll.conflicted(steps, continuous=continuous)
        got = roll.conflicted(steps, continuous=continuous, compiled=True)
        np.testing.assert_array_equal(got, expected)
        assert 0 < expected.size < len(roll)
        for kernel in (mcts_kernel.conflicted, mcts_kernel.conflicted_parallel):
            hit = trigger_kernel(kernel, roll, steps, continuous)
            np.testing.assert_array_equal(np.flatnonzero(hit), expected)


def trigger_kernel(kernel, roll, steps, continuous):
    # a compiled trigger on the rollout, as JointRollout.conflicted calls it
    reach = roll.params.los_m + 2.0 * steps * roll.reach_step + NEIGHBOUR_SLACK_M
    return kernel(roll.x, roll.y, roll.airborne, roll.level.astype(np.int64), steps,
                  roll.params.los_m, reach, continuous, roll.reach_step)


def crowded_world(rng, n=80, m=3):
    """Most agents stand at three vertiports taking off for the two others (as when the hold
    rule keeps them on the ground): many share a vertiport, a target and so a greedy path."""
    world = random_world(rng, n=n, side=8_000.0, m=m, levels=2)
    f = world.fleet
    departing = rng.random(n) < 0.7
    at = rng.integers(0, m, n)
    f.grounded_at[departing] = at[departing]
    f.x[departing], f.y[departing] = world.vertiport_x[at[departing]], world.vertiport_y[
        at[departing]]
    f.target[departing] = (at[departing] + 1 + rng.integers(0, m - 1, departing.sum())) % m
    return world


@pytest.mark.parametrize("check", ["samples", "continuous"])
@pytest.mark.parametrize("seed", range(4))
def test_a_crowded_plan_with_repeated_samples_is_the_reference_plan(check, seed):
    # The regime of the hold rule's ground stops: searches whose neighbourhoods hold many
    # copies of one path (aircraft held at a vertiport for one destination).
    world = crowded_world(np.random.default_rng(100 + seed))
    roll = JointRollout(world, greedy_actions(world), 6)
    rows = np.vstack((roll.x, roll.y)).T
    assert len(np.unique(rows, axis=0)) < len(rows) - 10  # twins are there to be merged
    plans = {}
    for engine in ("compiled", "reference"):
        policy = MctsTrajectory(np.random.default_rng(0), engine=engine, conflict_check=check)
        plans[engine] = (policy.plan(copy.deepcopy(world)), policy.stats)
    (ours, our_stats), (theirs, their_stats) = plans["compiled"], plans["reference"]
    assert our_stats == their_stats and their_stats["changed"] > 0
    for name in ("omega", "land", "takeoff", "takeoff_heading"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))


def ring_at(rng, centre, radius, n):
    """Points at distances within a few metres of ``radius`` from ``centre``, many within a few
    ulps of it: where the kernels' squared-distance shortcuts hand over to the exact hypot."""
    near = radius * (1.0 + rng.integers(-8, 9, n) * np.finfo(float).eps)
    offset = np.concatenate((rng.uniform(-3.0, 3.0, n // 2), near[n // 2:] - radius))
    angle = rng.uniform(-np.pi, np.pi, n)
    return centre[0] + (radius + offset) * np.cos(angle), centre[1] + (radius + offset) * np.sin(
        angle)


@pytest.mark.parametrize("seed", range(4))
def test_neighbourhoods_at_the_reach_are_the_reference_ones(seed):
    rng = np.random.default_rng(50 + seed)
    reach = 8127.0 + rng.uniform(0, 1)
    x, y = ring_at(rng, (1234.5, -987.25), reach, 400)
    x0 = np.vstack((np.concatenate(([1234.5], x)), np.concatenate(([-987.25], y))))
    n = x0.shape[1]
    level = np.zeros(n, np.int64)
    start, index = mcts_kernel.neighbourhoods(x0, level, np.ones(n, np.bool_),
                                              np.zeros(1, np.int64), reach)
    d = np.hypot(x0[0] - x0[0, 0], x0[1] - x0[1, 0])
    expected = np.flatnonzero(d < reach)
    np.testing.assert_array_equal(index[start[0]:start[1]], expected[expected != 0])
    assert 0 < start[1] < n - 1  # both sides of the reach are there


@pytest.mark.parametrize("continuous", [False, True])
@pytest.mark.parametrize("seed", range(8))
def test_the_trigger_at_the_los_is_the_reference_one(seed, continuous):
    # Pairs whose gap at one sample lies within metres or ulps of LOS, on random straight
    # tracks: the trigger's squares must hand the close calls to the exact hypot.
    rng = np.random.default_rng(70 + seed)
    params = AirParams()
    steps, pairs = 3, 300
    ax, ay = rng.uniform(-20_000, 20_000, (2, pairs))
    hit_at = rng.integers(1, steps + 1, pairs)
    bx, by = ring_at(rng, (0.0, 0.0), params.los_m, pairs)
    x = np.empty((steps + 1, 2 * pairs))
    y = np.empty_like(x)
    heading = rng.uniform(-np.pi, np.pi, (2, pairs))
    for k in range(steps + 1):
        along = (k - hit_at) * params.step_m
        x[k, :pairs] = ax + along * np.cos(heading[0])
        y[k, :pairs] = ay + along * np.sin(heading[0])
        x[k, pairs:] = ax + bx + along * np.cos(heading[1])
        y[k, pairs:] = ay + by + along * np.sin(heading[1])
    airborne = np.ones_like(x, dtype=bool)
    level = np.zeros(2 * pairs, np.int64)
    roll = JointRollout.__new__(JointRollout)  # the rollout's arrays, without a world
    roll.params, roll.steps, roll.reach_step = params, steps, params.step_m
    roll.x, roll.y, roll.airborne, roll.level = x, y, airborne, level
    roll.agents = np.arange(2 * pairs)
    expected = roll.conflicted(steps, continuous=continuous)
    got = roll.conflicted(steps, continuous=continuous, compiled=True)
    np.testing.assert_array_equal(got, expected)
    assert 0 < expected.size < 2 * pairs
    for kernel in (mcts_kernel.conflicted, mcts_kernel.conflicted_parallel):
        np.testing.assert_array_equal(
            np.flatnonzero(trigger_kernel(kernel, roll, steps, continuous)), expected)


@pytest.mark.parametrize("continuous", [False, True])
def test_the_trigger_finds_a_pair_brought_together_by_a_jump(continuous):
    # The trigger's cells per sample are as wide as LOS plus the longest segment of that
    # sample, measured: an agent moved far between two samples (no flight does, a rollout
    # given by hand can) still meets its partner, as the reference, which assumes nothing
    # about the moves, says.
    params = AirParams()
    steps, n = 4, 40
    rng = np.random.default_rng(5)
    x = np.repeat(rng.uniform(0, 60_000, n)[None, :], steps + 1, axis=0)
    y = np.repeat(rng.uniform(0, 60_000, n)[None, :], steps + 1, axis=0)
    x[:, 1], y[:, 1] = 30_000.0, 30_000.0  # agent 1 stands still
    x[0, 0], y[0, 0] = 30_000.0 + 0.8 * (params.los_m + 2 * steps * params.step_m), 30_000.0
    x[1:, 0] = x[0, 0]
    y[1:, 0] = y[0, 0]
    x[3:, 0], y[3:, 0] = 30_000.0 + 0.5 * params.los_m, 30_000.0  # one jump, at sample 3
    roll = JointRollout.__new__(JointRollout)
    roll.params, roll.steps, roll.reach_step = params, steps, params.step_m
    roll.x, roll.y = x, y
    roll.airborne = np.ones_like(x, dtype=bool)
    roll.level = np.zeros(n, np.int64)
    roll.agents = np.arange(n)
    expected = roll.conflicted(steps, continuous=continuous)
    assert {0, 1} <= set(expected.tolist())
    np.testing.assert_array_equal(roll.conflicted(steps, continuous=continuous, compiled=True),
                                  expected)
    for kernel in (mcts_kernel.conflicted, mcts_kernel.conflicted_parallel):
        np.testing.assert_array_equal(
            np.flatnonzero(trigger_kernel(kernel, roll, steps, continuous)), expected)


@pytest.mark.parametrize("bound", [0.0, -0.0, -5.0, 0.5, 1.0, 1.5, 150.0, 8127.3, 1.2e5, 3e6,
                                   math.nan])
def test_closer_is_the_exact_hypot_comparison(bound):
    # Gaps within metres and within ulps of the bound, in every direction: the squares decide
    # only far from it, the exact hypot near it.
    rng = np.random.default_rng(11)
    angle = rng.uniform(-np.pi, np.pi, 4000)
    base = 0.0 if math.isnan(bound) else abs(bound)
    gaps = np.concatenate([base + rng.uniform(-3.0, 3.0, 2000),
                           base * (1.0 + rng.integers(-64, 65, 2000) * 2.0 ** -52)])
    dx, dy = gaps * np.cos(angle), gaps * np.sin(angle)
    got = [mcts_kernel._closer(a, b, bound) for a, b in zip(dx, dy, strict=True)]
    np.testing.assert_array_equal(got, np.hypot(dx, dy) < bound)
