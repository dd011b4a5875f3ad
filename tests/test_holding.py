"""Ground-hold rules (control.hold): each cross-checked against a direct reference."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.kinematics import wrap_angle
from atnp_sumo.air.metrics import hold_metrics
from atnp_sumo.air.operations import Operations, OpsParams
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import DELIVERED, AirParams, AirWorld, Passengers
from atnp_sumo.config import load_scenario
from atnp_sumo.control.assignment import GreedyAssignment
from atnp_sumo.control.density import DensityLevel, Prediction, lookahead_steps, predict
from atnp_sumo.control.flightlevels import RandomLevel, SingleLevel
from atnp_sumo.control.holding import (
    AuthorsHold,
    HoldingLevel,
    MeteredHold,
    authors_sigmas,
    opencv_gaussian_kernel,
)
from atnp_sumo.control.registry import build_controllers
from atnp_sumo.control.trajectory import GreedyTrajectory
from atnp_sumo.errors import InputError

PROJECT = Path(__file__).resolve().parents[1]


def make_world(vx, vy, *, levels=1, x=(), y=(), heading=(), level=(), grounded_at=(),
               target=(), pax_times=None, pax_origin=None, pax_destination=None):
    """Vertiports and agents (grounded agents stand at their vertiport)."""
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    grounded_at = np.asarray(grounded_at, np.int64)
    n = grounded_at.size
    x = np.where(grounded_at >= 0, vx[np.maximum(grounded_at, 0)],
                 np.asarray(x, float) if len(x) else 0.0)
    y = np.where(grounded_at >= 0, vy[np.maximum(grounded_at, 0)],
                 np.asarray(y, float) if len(y) else 0.0)
    none = np.full(n, -1, np.int64)
    fleet = FleetState(x=x, y=y, heading=wrap_angle(np.asarray(heading, float)),
                       level=np.asarray(level, np.int64), grounded_at=grounded_at,
                       passenger=none, target=np.asarray(target, np.int64), assigned=none)
    times = np.zeros(0) if pax_times is None else np.asarray(pax_times, float)
    origin = np.zeros(times.size, np.int64) if pax_origin is None else np.asarray(pax_origin)
    dest = np.ones(times.size, np.int64) if pax_destination is None else np.asarray(
        pax_destination)
    demand = Demand(times, origin, dest)
    return AirWorld(AirParams(flight_levels=levels), vx, vy, np.ones(vx.size), fleet,
                    Passengers.from_demand(demand))


# ----------------------------------------------------------------------------------------------
# The authors' rule against a dense re-implementation of their heat maps


def blur(grid, sigma):
    """A 2-D convolution with OpenCV's kernel, written out (zero outside the grid)."""
    g = opencv_gaussian_kernel(sigma)
    half = (g.size - 1) // 2
    out = np.zeros_like(grid)
    rows, cols = grid.shape
    for i, j in zip(*np.nonzero(grid), strict=True):
        for a in range(-half, half + 1):
            for b in range(-half, half + 1):
                if 0 <= i + a < rows and 0 <= j + b < cols:
                    out[i + a, j + b] += grid[i, j] * g[a + half] * g[b + half]
    return out


def dense_authors_scores(world, departing, steps=20, cell_m=1000.0, origin=-60):
    """Their loop on an explicit grid: blurred level maps, scores read at the cells, departures
    in index order, committed ones add their own blurred track. Returns (scores, held)."""
    f = world.fleet
    size = 160  # cells; the grid starts at cell `origin` and reaches far past every kernel
    sigmas = 3.0 * np.arange(steps) / steps + 1.0
    airborne = np.flatnonzero(f.flying)
    sky, cand = predict(world, airborne, steps), predict(world, departing, steps)

    def cell(p):
        return (int(math.floor(p[0] / cell_m)) - origin, int(math.floor(p[1] / cell_m)) - origin)

    levels_n = world.params.flight_levels
    maps = np.zeros((steps, levels_n, size, size))
    for t in range(steps):
        for q, a in enumerate(airborne):
            if sky.airborne[t, q]:
                cx, cy = cell(sky.positions[t, q])
                maps[t, f.level[a], cx, cy] += 1.0
        for lv in range(levels_n):
            maps[t, lv] = blur(maps[t, lv], sigmas[t])
    scores = np.zeros((departing.size, levels_n))
    held = np.zeros(departing.size, bool)
    for i in np.argsort(departing):
        for lv in range(levels_n):
            scores[i, lv] = sum(maps[t, lv][cell(cand.positions[t, i])] for t in range(steps))
        if scores[i].min() > steps / 30:
            held[i] = True
            continue
        lv = 0  # the tests give every departure level 0
        for t in range(steps):
            own = np.zeros((size, size))
            own[cell(cand.positions[t, i])] = 1.0
            maps[t, lv] += blur(own, sigmas[t])
    return scores, held


def test_opencv_kernel_size_and_sum():
    # OpenCV: ksize = round(sigma * 4 * 2 + 1) | 1 for a float image
    assert opencv_gaussian_kernel(1.0).size == 9
    assert opencv_gaussian_kernel(1.3).size == 11  # round(11.4) = 11
    assert opencv_gaussian_kernel(3.85).size == 33  # round(31.8) = 32, | 1 = 33
    for s in authors_sigmas(20):
        g = opencv_gaussian_kernel(s)
        assert g.sum() == pytest.approx(1.0) and np.argmax(g) == (g.size - 1) // 2
    np.testing.assert_allclose(authors_sigmas(20)[[0, 10, 19]], [1.0, 2.5, 3.85])


def stream_world(levels=1):
    """Departures at vertiport 0 (east-bound), a stream crossing north on level 0."""
    vx, vy = [0.0, 30_000.0, 9_000.0], [0.0, 0.0, 80_000.0]
    ys = -9_000.0 + 900.0 * np.arange(-1, 2)
    n_dep = 3
    return make_world(
        vx, vy, levels=levels,
        x=np.r_[np.zeros(n_dep), np.full(ys.size, 9_000.0)],
        y=np.r_[np.zeros(n_dep), ys],
        heading=np.r_[np.zeros(n_dep), np.full(ys.size, np.pi / 2)],
        level=np.zeros(n_dep + ys.size, np.int64),
        grounded_at=np.r_[np.zeros(n_dep, np.int64), np.full(ys.size, -1)],
        target=np.r_[np.ones(n_dep, np.int64), np.full(ys.size, 2)])


@pytest.mark.parametrize("levels", [1, 2])
def test_authors_rule_matches_their_heat_maps(levels):
    w = stream_world(levels)
    departing = np.array([0, 1, 2])
    rule = AuthorsHold()
    held = rule.hold(w, departing, np.zeros(3, np.int64))
    ref_scores, ref_held = dense_authors_scores(w, departing)
    np.testing.assert_allclose(rule.last_score, ref_scores, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(held, ref_held)
    # The case is not trivial: on one level the first departure goes and the two on its
    # track are held (they share its cells at every step); a second, empty level scores 0
    # (the test is on the least score), so nobody is held.
    assert held.tolist() == ([False, True, True] if levels == 1 else [False, False, False])
    if levels == 2:
        assert (rule.last_score[:, 1] == 0.0).all() and (rule.last_score[:, 0] > 0).all()


def test_authors_threshold_is_steps_over_30():
    # One companion in the same cell at every step scores sum_t g_t(0)^2: above 20/30.
    companion = sum(opencv_gaussian_kernel(s)[(opencv_gaussian_kernel(s).size - 1) // 2] ** 2
                    for s in authors_sigmas(20))
    assert companion > 20 / 30
    w = make_world([0.0, 30_000.0], [0.0, 0.0], grounded_at=[0, 0], target=[1, 1],
                   heading=[0, 0], level=[0, 0])
    rule = AuthorsHold()
    assert rule.hold(w, np.array([0, 1]), np.zeros(2, np.int64)).tolist() == [False, True]
    assert rule.last_score[1, 0] == pytest.approx(companion)
    alone = make_world([0.0, 30_000.0], [0.0, 0.0], grounded_at=[0], target=[1], heading=[0],
                       level=[0])
    assert rule.hold(alone, np.array([0]), np.zeros(1, np.int64)).tolist() == [False]


# ----------------------------------------------------------------------------------------------
# Metering


def queue_world(n, capacity_target=1):
    """``n`` agents at vertiport 0, all for vertiport 1 (one route), passengers waiting since
    t = 0, 1, ..., n - 1 (agent a serves passenger a)."""
    w = make_world([0.0, 40_000.0], [0.0, 0.0], grounded_at=np.zeros(n, np.int64),
                   target=np.ones(n, np.int64), heading=np.zeros(n), level=np.zeros(n, np.int64),
                   pax_times=np.arange(n, dtype=float))
    w.fleet.assigned[:] = np.arange(n)
    return w


def brute_occupancy(world, agents, levels, steps, cell_m):
    """{(k, level, cx, cy): count} over the predicted tracks, counted one by one."""
    pred = predict(world, np.asarray(agents, np.int64), steps)
    counts = {}
    for q in range(len(agents)):
        for k in range(steps):
            if pred.airborne[k, q]:
                cx, cy = (int(math.floor(v / cell_m)) for v in pred.positions[k, q])
                key = (k, int(levels[q]), cx, cy)
                counts[key] = counts.get(key, 0) + 1
    return counts


@pytest.mark.parametrize("capacity", [1, 2, 3])
def test_metering_keeps_every_cell_under_capacity(capacity):
    # two routes out of vertiport 0 (east, north) and a stream crossing the east one
    vx, vy = [0.0, 40_000.0, 0.0, 12_000.0], [0.0, 0.0, 40_000.0, 90_000.0]
    ys = -6_000.0 + 2_000.0 * np.arange(4)
    n_dep = 8
    w = make_world(
        vx, vy,
        x=np.r_[np.zeros(n_dep), np.full(ys.size, 12_000.0)], y=np.r_[np.zeros(n_dep), ys],
        heading=np.r_[np.zeros(n_dep), np.full(ys.size, np.pi / 2)],
        level=np.zeros(n_dep + ys.size, np.int64),
        grounded_at=np.r_[np.zeros(n_dep, np.int64), np.full(ys.size, -1)],
        target=np.r_[np.tile([1, 2], n_dep // 2), np.full(ys.size, 3)])
    rule = MeteredHold(capacity=capacity, cell_m=2000.0, max_hold_s=math.inf)
    departing = np.arange(n_dep)
    steps = lookahead_steps(rule.lookahead_s, w.params.dt_s)
    sky = np.arange(n_dep, w.fleet.n)
    assert max(brute_occupancy(w, sky, np.zeros(sky.size), steps, 2000.0).values()) <= capacity
    held = rule.hold(w, departing, np.zeros(n_dep, np.int64))
    released = departing[~held]
    everyone = np.r_[sky, released]
    counts = brute_occupancy(w, everyone, np.zeros(everyone.size), steps, 2000.0)
    assert max(counts.values()) <= capacity
    # and the meter is not idle: it released as many as fit, one route at a time
    assert 0 < released.size < n_dep
    for extra in departing[held]:  # no held departure would have fitted
        trial = brute_occupancy(w, np.r_[everyone, extra], np.zeros(everyone.size + 1), steps,
                                2000.0)
        assert max(trial.values()) > capacity


def test_metering_serves_first_held_first():
    w = queue_world(4)
    rule = MeteredHold(capacity=1, max_hold_s=math.inf)
    departing = np.arange(4)
    # first call: nobody held before, so the longest-waiting passenger's agent (0) goes
    assert rule.hold(w, departing, np.zeros(4, np.int64)).tolist() == [False, True, True, True]
    assert rule.last_order.tolist() == [0, 1, 2, 3]
    # agent 3 was held before the others: it is served first, whatever its passenger
    w.t = 10.0
    rule.held_since[:] = [np.nan, 10.0, 10.0, 0.0]
    held = rule.hold(w, np.array([1, 2, 3]), np.zeros(3, np.int64))
    assert held.tolist() == [True, True, False]
    assert rule.last_order.tolist() == [2, 0, 1]


def test_metered_queue_leaves_in_fifo_order_and_no_hold_exceeds_the_bound():
    n, bound = 12, 60.0
    w = queue_world(n)
    w.passengers.released = n
    rule = MeteredHold(capacity=1, max_hold_s=bound)
    sim = AirTaxiSim(w, GreedyAssignment(), HoldingLevel(SingleLevel(), rule),
                     GreedyTrajectory())
    took_off_at = np.full(n, np.nan)
    run_of_holds = np.zeros(n)
    longest = np.zeros(n)
    for _ in range(400):
        report = sim.step()
        took_off_at[report.took_off[np.isnan(took_off_at[report.took_off])]] = report.t_end
        held = np.zeros(n, bool)
        held[report.held] = True
        run_of_holds = np.where(held, run_of_holds + w.params.dt_s, 0.0)
        longest = np.maximum(longest, run_of_holds)
        if sim.finished:
            break
    assert np.all(w.passengers.state == DELIVERED)
    first = took_off_at
    assert np.all(np.diff(first) >= 0)  # agents leave in the order of their passengers
    assert longest.max() <= bound + w.params.dt_s
    assert longest.max() > 0  # the meter held someone


def test_a_hold_is_counted_from_its_first_step_whatever_the_targets():
    # Two routes east (vertiports 1, 2 side by side) out of vertiport 0. Agent 0 goes first and
    # fills the route; agents 1 and 2 are held. Agent 1's target flips every step, as the greedy
    # assignment re-targets an empty aircraft: it keeps its hold's start, so it stays ahead
    # of agent 2 (held later) and is released at the bound.
    w = make_world([0.0, 40_000.0, 40_000.0], [0.0, 0.0, 500.0], grounded_at=[0, 0, 0, -1],
                   x=[0, 0, 0, 200.0], y=[0, 0, 0, 0.0], target=[1, 1, 1, 1],
                   heading=np.zeros(4), level=np.zeros(4, np.int64))
    dt, bound = w.params.dt_s, 30.0
    rule = MeteredHold(capacity=1, max_hold_s=bound)
    # the aircraft already flying east keeps the route full for the whole test
    assert rule.hold(w, np.array([0, 1]), np.zeros(2, np.int64)).tolist() == [True, True]
    w.t += dt
    released_at = None
    for step in range(1, 8):
        w.fleet.target[1] = 1 + step % 2
        held = rule.hold(w, np.array([0, 1, 2]), np.zeros(3, np.int64))
        assert rule.held_since[1] == 0.0
        assert rule.last_order[:2].tolist() == [0, 1]  # first held, first served
        if not held[1]:
            released_at = w.t
            break
        assert held.tolist() == [True, True, True]
        w.t += dt
    assert released_at == bound
    # a step not held ends the hold: the next one starts a new hold
    w.t += 2 * dt
    rule.hold(w, np.array([1]), np.zeros(1, np.int64))
    assert rule.held_since[1] == w.t


def longest_holds(run):
    """Steps the run ``run`` (an AirRun) through to the end; per agent, its longest run of
    consecutive held steps [s]."""
    n, dt = run.world.fleet.n, run.world.params.dt_s
    current, longest = np.zeros(n), np.zeros(n)
    while not run.done:
        held = np.zeros(n, bool)
        held[run.advance().held] = True
        current = np.where(held, current + dt, 0.0)
        longest = np.maximum(longest, current)
    return longest


def test_no_metered_hold_exceeds_the_bound_under_greedy_assignment():
    # The greedy assignment gives empty aircraft a new target at almost every step.
    from atnp_sumo.maps.vertiport_map import build_map
    from atnp_sumo.runs.airrun import AirRun

    bound = 40.0
    scenario = load_scenario(PROJECT / "scenarios" / "nyc").with_overrides(small(**{
        "air.agents": 20, "demand.passengers": 80, "control.assignment": "greedy",
        "control.hold": "metered", "control.hold_capacity": 1, "control.hold_max_s": bound}))
    rng = np.random.default_rng(scenario["seed"])
    run = AirRun(scenario, build_map(scenario, rng), rng)
    longest = longest_holds(run)
    assert run.delivered_all
    assert longest.max() > 0  # the meter held someone
    assert longest.max() <= bound + run.world.params.dt_s


def test_metering_keeps_high_levels_apart():
    # 100 levels (the most a scenario allows): an aircraft on level 64 just ahead of the
    # departure is traffic on level 64 only
    w = make_world([0.0, 40_000.0], [0.0, 0.0], levels=100, grounded_at=[0, -1], x=[0, 200.0],
                   y=[0, 0.0], target=[1, 1], heading=[0, 0], level=[0, 64])
    rule = MeteredHold(capacity=1, max_hold_s=math.inf)
    assert rule.hold(w, np.array([0]), np.array([64])).tolist() == [True]
    for lv in (0, 1, 63, 65, 99):
        assert rule.hold(w, np.array([0]), np.array([lv])).tolist() == [False], lv


@pytest.mark.parametrize("steps", [3, 40_000])
def test_occupancy_keys_are_distinct_per_sample_level_and_cell(steps):
    # against the tuples themselves: up to 100 levels, more samples than 2**15
    rng = np.random.default_rng(7)
    n, levels_n = 5, 100
    cells = rng.integers(-3, 4, size=(steps, n, 2))
    airborne = rng.random((steps, n)) < 0.9
    levels = np.array([0, 1, 63, 64, 99])
    origin, shape = MeteredHold.occupancy_frame(levels_n, (cells, airborne))
    keys = MeteredHold.occupancy_keys(cells, airborne, levels, origin, shape)
    assert (keys[airborne] >= 0).all() and (keys[~airborne] == -1).all()
    k, q = np.nonzero(airborne)
    rows = np.c_[k, levels[q], cells[k, q]]
    assert np.unique(rows, axis=0).shape[0] == np.unique(keys[airborne]).size


def test_metering_applies_with_the_density_selection_too():
    w = queue_world(3)
    level = HoldingLevel(DensityLevel(hold_threshold=math.inf),
                         MeteredHold(capacity=1, max_hold_s=math.inf))
    assert level.choose(w, np.arange(3)).tolist() == [0, -1, -1]
    assert level.last_risk.shape == (3, 1)  # the selection's attributes read through
    level.level_cost = np.zeros(1)
    assert level.inner.level_cost is not None


class RecordedRandomLevel(RandomLevel):
    """Random levels, remembering what it chose."""

    def choose(self, world, departing):
        self.chosen = super().choose(world, departing)
        return self.chosen


def test_a_released_pad_blocker_flies_the_level_its_controller_chose():
    n = 6
    w = queue_world(n)
    w.params = AirParams(flight_levels=3)
    w.passengers.released = n
    w.ops = Operations(OpsParams(), n, 2, w.params.dt_s, grounded_at=w.fleet.grounded_at)
    w.ops.blocking = lambda world, agents: np.ones(len(agents), bool)  # every one blocks
    inner = RecordedRandomLevel(np.random.default_rng(5))
    level = HoldingLevel(inner, MeteredHold(capacity=1, max_hold_s=math.inf))
    sim = AirTaxiSim(w, GreedyAssignment(), level, GreedyTrajectory())
    report = sim.step()
    # the meter held those behind another on their level; the simulator released them as
    # pad-blockers, on the levels their controller chose
    held = np.isfinite(level.rule.held_since)
    assert held.any() and (inner.chosen[held] > 0).any()
    assert report.took_off.tolist() == list(range(n)) and report.held.size == 0
    np.testing.assert_array_equal(w.fleet.level, inner.chosen)
    np.testing.assert_array_equal(level.last_chosen, inner.chosen)
    assert len(set(inner.chosen.tolist())) > 1  # not all level 0, the old fallback


def test_a_holding_controller_survives_copy_and_pickle():
    import copy
    import pickle

    w = queue_world(3)
    level = HoldingLevel(DensityLevel(hold_threshold=math.inf), MeteredHold(capacity=1))
    blank = HoldingLevel.__new__(HoldingLevel)  # as copy and pickle build it
    with pytest.raises(AttributeError):
        blank.inner  # noqa: B018
    for twin in (copy.deepcopy(level), pickle.loads(pickle.dumps(level))):
        assert twin.name == "density" and twin.rule.capacity == 1
        assert twin.choose(copy.deepcopy(w), np.arange(3)).tolist() == [0, -1, -1]
    sim = AirTaxiSim(w, GreedyAssignment(), level, GreedyTrajectory())
    sim.step()
    twins = [copy.deepcopy(sim), pickle.loads(pickle.dumps(sim))]
    b = sim.step()
    for twin in twins:
        a = twin.step()
        assert a.t_end == b.t_end and a.took_off.tolist() == b.took_off.tolist()
        np.testing.assert_array_equal(twin.world.fleet.x, sim.world.fleet.x)


# ----------------------------------------------------------------------------------------------
# Rules from the scenario's settings


def control_settings(**extra):
    s = load_scenario(PROJECT / "scenarios" / "nyc")
    return {**s.values["control"], **extra}


def test_off_never_holds():
    w = queue_world(5)
    settings = control_settings(hold="off")
    _, level, _ = build_controllers(settings, np.random.default_rng(1))
    assert level.hold_threshold == math.inf
    assert (level.choose(w, np.arange(5)) >= 0).all()
    # today's threshold does hold the same queue
    _, level, _ = build_controllers(control_settings(hold="threshold"), np.random.default_rng(1))
    assert (level.choose(w, np.arange(5)) < 0).any()


def test_authors_and_metered_wrap_any_level_controller():
    for flight_level in ("single", "random", "density"):
        for rule in ("authors", "metered"):
            _, level, _ = build_controllers(control_settings(hold=rule, flight_level=flight_level),
                                            np.random.default_rng(1))
            assert isinstance(level, HoldingLevel) and level.rule.name == rule
            assert level.name == flight_level


def small(**extra):
    return {"mode": "air", "air.agents": 10, "map.vertiports": 5, "demand.passengers": 60,
            "output.fcd": False, "seed": 3, **extra}


def test_threshold_is_todays_rule_bit_for_bit(tmp_path):
    from atnp_sumo import run

    old = run(PROJECT / "scenarios" / "nyc", sumo=False, output_dir=tmp_path / "old",
              overrides=small(**{"control.level_hold_threshold": 0.5}))
    new = run(PROJECT / "scenarios" / "nyc", sumo=False, output_dir=tmp_path / "new",
              overrides=small(**{"control.hold": "threshold", "control.hold_threshold": 0.5}))
    looser = run(PROJECT / "scenarios" / "nyc", sumo=False, output_dir=tmp_path / "looser",
                 overrides=small(**{"control.hold": "threshold"}))
    assert old.summary["air"] == new.summary["air"]
    assert (old.files["passengers.csv"].read_bytes()
            == new.files["passengers.csv"].read_bytes())
    # the threshold matters: 0.5 holds more than today's 4.0
    assert old.summary["air"]["hold_time_s"] > looser.summary["air"]["hold_time_s"]


def test_hold_mean_counts_the_holds_with_a_passenger_on_board(tmp_path):
    from atnp_sumo import run

    result = run(PROJECT / "scenarios" / "nyc", sumo=False, output_dir=tmp_path / "r",
                 overrides=small(**{"control.hold": "metered", "control.hold_capacity": 1,
                                    "control.hold_max_s": 60.0}))
    air = result.summary["air"]
    assert air["hold_time_s"] > 0 and 0 < air["hold_mean_s"] <= air["hold_max_s"] <= 70.0
    # a held trip's ride is longer by its hold: the rides' mean includes the holds' mean
    assert air["ride_mean_s"] > air["hold_mean_s"]


def test_hold_metrics_by_hand():
    w = make_world([0.0, 1.0], [0.0, 0.0], grounded_at=[0, 0], target=[1, 1], heading=[0, 0],
                   level=[0, 0], pax_times=[0.0, 0.0, 0.0])
    w.passengers.state[:] = [DELIVERED, DELIVERED, 0]
    out = hold_metrics(w, [30.0, 0.0, 50.0], [3, 2], takeoffs=4)
    assert out == {"hold_mean_s": 15.0, "hold_max_s": 30.0, "hold_per_takeoff_s": 12.5,
                   "hold_time_s": 50.0}
    none = hold_metrics(w, [0.0, 0.0, 0.0], [0, 0], takeoffs=0)
    assert none["hold_per_takeoff_s"] is None and none["hold_mean_s"] == 0.0


# ----------------------------------------------------------------------------------------------
# Scenario keys


def test_the_old_threshold_key_is_an_alias(tmp_path):
    base = load_scenario(PROJECT / "scenarios" / "nyc")
    s = base.with_overrides({"control.level_hold_threshold": 2.0})
    assert s["control.hold_threshold"] == 2.0
    s = base.with_overrides({"control.hold_threshold": 3.0})
    assert s["control.level_hold_threshold"] == 3.0
    s = base.with_overrides({"control.hold_threshold": 3.0, "control.level_hold_threshold": 3.0})
    assert s["control.hold_threshold"] == 3.0
    # a threshold alone selects the rule that reads it; beside an explicit rule it does not
    assert base.with_overrides({"control.hold_threshold": 3.0})["control.hold"] == "threshold"
    assert base["control.hold"] == "threshold"  # the default (by measurement, issue #25)
    assert base.with_overrides({"control.hold_threshold": 3.0, "control.hold": "off"})[
        "control.hold"] == "off"
    # a threshold onto a file's explicit rule does not switch it: it is refused, naming both
    folder = tmp_path / "metered"
    folder.mkdir()
    (folder / "scenario.toml").write_text('region = "nyc"\n[control]\nhold = "metered"\n')
    explicit = load_scenario(folder)
    for key in ("control.hold_threshold", "control.level_hold_threshold"):
        with pytest.raises(InputError, match="control.hold is given as 'metered'") as error:
            explicit.with_overrides({key: 3.0})
        assert error.value.key == key
        # nor after another override in between
        with pytest.raises(InputError, match="read only by control.hold = 'threshold'"):
            explicit.with_overrides({"air.agents": 5}).with_overrides({key: 3.0})
    assert explicit.with_overrides({"control.hold": "threshold"}).with_overrides(
        {"control.hold_threshold": 3.0})["control.hold"] == "threshold"
    # an explicit rule given later wins over a threshold that selected the old rule
    (folder / "scenario.toml").write_text('region = "nyc"\n[control]\nhold_threshold = 2.0\n')
    legacy = load_scenario(folder)
    assert legacy["control.hold"] == "threshold"
    assert legacy.with_overrides({"control.hold": "metered"})["control.hold"] == "metered"
    assert legacy.with_overrides({"control.hold_threshold": 1.0})["control.hold"] == "threshold"
    with pytest.raises(InputError, match="older name of control.hold_threshold"):
        base.with_overrides({"control.hold_threshold": 3.0, "control.level_hold_threshold": 2.0})
    folder = tmp_path / "s"
    folder.mkdir()
    (folder / "scenario.toml").write_text(
        'region = "nyc"\n[control]\nlevel_hold_threshold = 2.0\nhold_threshold = 1.0\n')
    with pytest.raises(InputError, match="control.level_hold_threshold"):
        load_scenario(folder)
    (folder / "scenario.toml").write_text('region = "nyc"\n[control]\nlevel_hold_threshold = 2.0\n')
    assert load_scenario(folder)["control.hold_threshold"] == 2.0


def test_an_unknown_rule_is_refused_with_a_suggestion():
    base = load_scenario(PROJECT / "scenarios" / "nyc")
    with pytest.raises(InputError) as error:
        base.with_overrides({"control.hold": "meterd"})
    assert "did you mean metered?" in str(error.value) and "control.hold" in str(error.value)
    with pytest.raises(InputError, match="must be one of threshold, authors, metered, off$"):
        base.with_overrides({"control.hold": "zzz"})


@pytest.mark.parametrize("rule", ["authors", "off"])
def test_every_rule_runs_a_whole_scenario(tmp_path, rule):
    from atnp_sumo import run

    result = run(PROJECT / "scenarios" / "nyc", sumo=False, output_dir=tmp_path / rule,
                 overrides=small(**{"control.hold": rule, "control.flight_level": "single"}))
    air = result.summary["air"]
    assert air["passengers_delivered"] == air["passengers_total"] == 60
    if rule == "off":
        assert air["hold_time_s"] == 0.0


def random_traffic(rng, m=6, n=80, levels=2, side_m=12_000.0):
    """A world with about half of ``n`` agents airborne anywhere and half at vertiports."""
    vx, vy = rng.uniform(0, side_m, m), rng.uniform(0, side_m, m)
    grounded = rng.random(n) < 0.5
    at = rng.integers(0, m, n)
    target = (at + rng.integers(1, m, n)) % m
    w = make_world(vx, vy, levels=levels, x=rng.uniform(0, side_m, n),
                   y=rng.uniform(0, side_m, n), heading=rng.uniform(-np.pi, np.pi, n),
                   level=rng.integers(0, levels, n), grounded_at=np.where(grounded, at, -1),
                   target=target)
    return w, np.flatnonzero(grounded)


def same_prediction(a, b) -> bool:
    return (np.array_equal(a.agents, b.agents) and np.array_equal(a.positions, b.positions)
            and np.array_equal(a.airborne, b.airborne))


def test_sky_prediction_reuses_only_a_prediction_of_the_same_agents_moment_and_length():
    from atnp_sumo.control.holding import sky_prediction

    w, _ = random_traffic(np.random.default_rng(5))
    w.t = 30.0
    airborne = np.flatnonzero(w.fleet.flying)
    shared = predict(w, airborne, 20)
    assert shared.made_at_s == 30.0
    # the same agents at the same moment: a view of the shared arrays, equal to predicting anew
    got = sky_prediction(w, airborne, 6, shared)
    assert np.shares_memory(got.positions, shared.positions)
    assert np.shares_memory(got.airborne, shared.airborne)
    assert same_prediction(got, predict(w, airborne, 6))
    fresh = []

    def is_fresh(got, steps):
        fresh.append(not np.shares_memory(got.positions, shared.positions)
                     and not np.shares_memory(got.airborne, shared.airborne)
                     and same_prediction(got, predict(w, np.flatnonzero(w.fleet.flying),
                                                      steps)))
        return fresh[-1]

    # a shared prediction shorter than the rule needs
    assert is_fresh(sky_prediction(w, airborne, 21, shared), 21)
    # another moment (same agents, nothing moved: only the clock tells)
    w.t = 40.0
    assert is_fresh(sky_prediction(w, airborne, 6, shared), 6)
    w.t = 30.0
    # one of the airborne agents landed: another airborne set
    f = w.fleet
    f.grounded_at[airborne[0]] = 0
    f.x[airborne[0]], f.y[airborne[0]] = w.vertiport_x[0], w.vertiport_y[0]
    landed = np.flatnonzero(f.flying)
    assert is_fresh(sky_prediction(w, landed, 6, shared), 6)
    # a prediction without its moment is never reused
    stamped_nothing = Prediction(shared.agents, shared.positions, shared.airborne)
    f.grounded_at[airborne[0]] = -1
    assert not np.shares_memory(sky_prediction(w, airborne, 6, stamped_nothing).positions,
                                shared.positions)
    assert len(fresh) == 3


@pytest.mark.parametrize("make_rule", [lambda: MeteredHold(capacity=2, max_hold_s=20.0),
                                       AuthorsHold], ids=["metered", "authors"])
def test_a_rule_reading_the_density_selections_prediction_decides_the_same(monkeypatch,
                                                                           make_rule):
    # HoldingLevel hands the density selection's sky prediction (300 s: 30 samples) to the
    # rule, which reads its first 6 (meter) or 20 (authors) samples: the same holds, orders,
    # hold clocks and scores as predicting anew, and the rule predicts no airborne track again.
    from atnp_sumo.control import holding

    predicted = []
    real_predict = holding.predict

    def counting_predict(world, agents, steps):
        predicted.append(np.asarray(agents).copy())
        return real_predict(world, agents, steps)

    monkeypatch.setattr(holding, "predict", counting_predict)
    rng = np.random.default_rng(3)
    held_any = released_any = False
    for trial in range(6):
        w, departing = random_traffic(rng)
        airborne = np.flatnonzero(w.fleet.flying)
        shared = HoldingLevel(DensityLevel(lookahead_s=300.0, hold_threshold=math.inf),
                              make_rule())
        handed = []
        real_hold = shared.rule.hold

        def spy(world, departing, levels, sky=None, real_hold=real_hold, handed=handed):
            handed.append(sky)
            return real_hold(world, departing, levels, sky)

        shared.rule.hold = spy
        alone = make_rule()
        for step in range(3):  # the meter's hold clocks carry over steps
            w.t = 10.0 * step
            predicted.clear()
            levels = shared.choose(w, departing)
            assert handed[-1].positions.shape[0] == 30 and handed[-1].made_at_s == w.t
            assert not any(np.array_equal(agents, airborne) for agents in predicted)
            assert shared.inner.last_sky is None and shared.last_sky is None  # not kept
            chosen = shared.last_chosen
            going = chosen >= 0
            held = np.zeros(departing.size, bool)
            held[going] = alone.hold(w, departing[going], chosen[going])
            assert any(np.array_equal(agents, airborne) for agents in predicted)
            assert np.array_equal(levels < 0, held | ~going), (trial, step)
            if isinstance(alone, MeteredHold):
                assert np.array_equal(shared.rule.last_order, alone.last_order)
                assert np.array_equal(shared.rule.held_since, alone.held_since, equal_nan=True)
            else:
                assert alone.last_score.shape == (going.sum(), 2)
                assert np.array_equal(shared.rule.last_score, alone.last_score)
            held_any |= bool(held.any())
            released_any |= bool((going & ~held).any())
    assert held_any and released_any


def random_queue(seed):
    """Random queues on few keys: ties in the serving order (many departures on one track),
    counts that reach the capacity exactly, due departures released over full cells."""
    rng = np.random.default_rng(seed)
    steps, d, distinct = int(rng.integers(1, 7)), int(rng.integers(0, 60)), int(rng.integers(1, 30))
    routes = rng.integers(0, distinct, (steps, max(1, d // 3)))
    cand = routes[:, rng.integers(0, routes.shape[1], d)]  # departures sharing whole tracks
    cand[rng.random(cand.shape) < 0.15] = -1  # landed before the end of the lookahead
    sky = rng.integers(-1, distinct, int(rng.integers(0, 200)))
    capacity = int(rng.integers(1, 5))
    due = rng.random(d) < 0.2
    order = rng.permutation(d)
    return cand, order, due, sky, capacity


@pytest.mark.parametrize("seed", range(40))
def test_the_compiled_release_loop_holds_as_the_reference(seed):
    from atnp_sumo.control import holding_kernel
    from atnp_sumo.control.holding import release_reference

    cand, order, due, sky, capacity = random_queue(seed)
    got = holding_kernel.release(cand, order, due, sky, capacity)
    assert np.array_equal(got, release_reference(cand, order, due, sky, capacity))
    assert not got[due].any()


def test_the_random_queues_both_hold_and_release():
    # the seeds above are not degenerate: a loop that never (or always) holds cannot pass them
    from atnp_sumo.control.holding import release_reference

    held = released = mixed = 0
    for seed in range(40):
        cand, order, due, sky, capacity = random_queue(seed)
        out = release_reference(cand, order, due, sky, capacity)
        held += int(out.sum())
        released += int((~out & ~due).sum())  # released on the counts, not by the bound
        mixed += bool(out.any() and (~out & ~due).any())
    assert held > 0 and released > 0 and mixed >= 10, (held, released, mixed)


def test_the_release_loop_refuses_an_order_that_is_not_a_permutation():
    from atnp_sumo.control import holding_kernel

    cand, due, sky = np.array([[1, 2, 3]]), np.zeros(3, bool), np.zeros(0, np.int64)
    for order in ([0, 1, 1], [0, 1], [0, 1, 3], [-1, 1, 2]):
        with pytest.raises(ValueError, match=r"permutation of range\(3\)"):
            holding_kernel.release(cand, np.array(order), due, sky, 1)
    with pytest.raises(ValueError, match="due have 3 entries"):
        holding_kernel.release(cand, np.arange(3), np.zeros(2, bool), sky, 1)


def test_release_cases_by_hand():
    from atnp_sumo.control import holding_kernel

    # one key with 1 aircraft already there, capacity 3: two fit exactly, the third is held,
    # the fourth is due and goes anyway, the fifth (another key) goes
    cand = np.array([[7, 7, 7, 7, 9]])
    held = holding_kernel.release(cand, np.arange(5), np.array([0, 0, 0, 1, 0], bool),
                                  np.array([7, -1]), 3)
    assert held.tolist() == [False, False, True, False, False]
    # the order decides who of two equal tracks goes
    held = holding_kernel.release(np.array([[4, 4]]), np.array([1, 0]), np.zeros(2, bool),
                                  np.zeros(0, np.int64), 1)
    assert held.tolist() == [True, False]
    empty = holding_kernel.release(np.zeros((6, 0), np.int64), np.zeros(0, np.int64),
                                   np.zeros(0, bool), np.array([3, 4]), 1)
    assert empty.shape == (0,)


def random_fleet_world(rng, m, n, side, grounded_share):
    """``m`` vertiports and ``n`` aircraft over a square of ``side`` metres on two levels, a
    share of them grounded at a vertiport, each with another as its target: (world,
    grounded)."""
    vx, vy = rng.uniform(0, side, m), rng.uniform(0, side, m)
    grounded = rng.random(n) < grounded_share
    at = rng.integers(0, m, n)
    w = make_world(vx, vy, levels=2, x=rng.uniform(0, side, n), y=rng.uniform(0, side, n),
                   heading=rng.uniform(-np.pi, np.pi, n), level=rng.integers(0, 2, n),
                   grounded_at=np.where(grounded, at, -1),
                   target=(at + rng.integers(1, m, n)) % m)
    return w, grounded


def test_the_compiled_meter_decides_as_the_reference_over_steps():
    rng = np.random.default_rng(11)
    w, grounded = random_fleet_world(rng, 5, 120, 10_000, 0.6)
    departing = np.flatnonzero(grounded)
    compiled = MeteredHold(capacity=2, max_hold_s=30.0)
    reference = MeteredHold(capacity=2, max_hold_s=30.0, engine="reference")
    levels = rng.integers(0, 2, departing.size)
    for step in range(6):
        w.t = 10.0 * step
        a, b = compiled.hold(w, departing, levels), reference.hold(w, departing, levels)
        assert np.array_equal(a, b), step
    assert a.any() and not a.all()
    with pytest.raises(ValueError, match="engine must be one of"):
        MeteredHold(engine="fast")


# ----------------------------------------------------------------------------------------------
# The meter with the density selection's risk (control.hold_risk)


def test_the_meter_bounds_the_density_selections_risk_holds():
    # One route out of vertiport 0: agent 0 leaves first and its path puts agents 1 and 2 over
    # the (low) risk threshold. The cells' capacity never binds here; the risk holds them,
    # the meter counts those holds, and at the bound it makes the selection release them
    # though their risk is still over the threshold.
    w = queue_world(3)
    dt, bound = w.params.dt_s, 30.0
    level = HoldingLevel(DensityLevel(hold_threshold=0.5),
                         MeteredHold(capacity=100, max_hold_s=bound))
    for _ in range(3):
        assert level.choose(w, np.arange(3)).tolist() == [0, -1, -1]
        assert level.rule.held_since[1:].tolist() == [0.0, 0.0]
        w.t += dt
    assert w.t == bound
    chosen = level.choose(w, np.arange(3))
    assert chosen.tolist() == [0, 0, 0]
    assert (level.last_risk[1:].min(axis=1) > 0.5).all()  # released by the bound, not the risk
    assert level.inner.must_leave is None  # told for one call only
    # the meter's cells alone hold nobody: the same queue with the risk off leaves at once
    free = HoldingLevel(DensityLevel(hold_threshold=math.inf),
                        MeteredHold(capacity=100, max_hold_s=bound))
    w.t = 0.0
    assert free.choose(w, np.arange(3)).tolist() == [0, 0, 0]


@pytest.mark.parametrize("seed", range(8))
def test_must_leave_is_obeyed_alike_by_the_compiled_and_reference_selections(seed):
    rng = np.random.default_rng(seed)
    w, departing = random_traffic(rng, n=60)
    must = departing[rng.random(departing.size) < 0.5]
    out = {}
    for engine in ("compiled", "reference"):
        level = DensityLevel(hold_threshold=0.3, engine=engine)
        level.must_leave = must
        chosen = level.choose(w, departing)
        out[engine] = chosen, level.last_risk
        forced = np.isin(departing, must)
        assert (chosen[forced] >= 0).all()
        held_by_risk = (level.last_risk.min(axis=1) > 0.3) & ~forced
        np.testing.assert_array_equal(chosen < 0, held_by_risk)
    assert (out["compiled"][0] < 0).any() and (out["compiled"][0] >= 0).any()
    np.testing.assert_array_equal(out["compiled"][0], out["reference"][0])
    np.testing.assert_allclose(out["compiled"][1], out["reference"][1], rtol=1e-9, atol=1e-12)


def test_the_density_selection_under_the_meter_holds_at_control_hold_risk():
    rng = np.random.default_rng(1)
    _, level, _ = build_controllers(control_settings(hold="metered"), rng)
    assert level.inner.hold_threshold == 4.0 == control_settings()["hold_risk"]
    _, level, _ = build_controllers(control_settings(hold="metered", hold_risk=math.inf), rng)
    assert level.inner.hold_threshold == math.inf
    _, level, _ = build_controllers(control_settings(hold="metered", hold_risk=1.5,
                                                     flight_level="single"), rng)
    assert not hasattr(level.inner, "must_leave")  # one level: the cells alone decide


def test_no_hold_of_the_meter_with_its_defaults_exceeds_its_bound():
    from atnp_sumo.maps.vertiport_map import build_map
    from atnp_sumo.runs.airrun import AirRun

    scenario = load_scenario(PROJECT / "scenarios" / "nyc").with_overrides(small(**{
        "air.agents": 30, "map.vertiports": 4, "demand.passengers": 150,
        "control.assignment": "greedy", "control.flight_level": "density",
        "control.hold": "metered"}))
    assert scenario["control.hold_max_s"] == 60.0
    rng = np.random.default_rng(scenario["seed"])
    run = AirRun(scenario, build_map(scenario, rng), rng)
    longest = longest_holds(run)
    assert run.delivered_all
    assert longest.max() == 60.0  # reached, never passed (240 s here with hold_max_s = inf)


def random_predictions(seed, spread_m=20_000.0):
    """A step's airborne traffic and departures as the meter sees them: shared routes, NaN
    positions where an aircraft no longer flies, a few levels."""
    rng = np.random.default_rng(seed)
    steps, m, d = int(rng.integers(1, 8)), int(rng.integers(0, 300)), int(rng.integers(0, 80))
    levels_n = int(rng.integers(1, 4))

    def tracks(count):
        routes = rng.uniform(-spread_m, spread_m, (steps, max(1, count // 4), 2))
        positions = routes[:, rng.integers(0, routes.shape[1], count)]
        positions = positions + rng.normal(0, 300.0, positions.shape)
        airborne = rng.random((steps, count)) < 0.85
        positions[~airborne] = np.nan
        return positions, airborne, rng.integers(0, levels_n, count)

    sky, cand = tracks(m), tracks(d)
    order, due = rng.permutation(d), rng.random(d) < 0.15
    return sky, cand, order, due, levels_n, int(rng.integers(1, 4))


def keyed_holds(sky, cand, order, due, levels_n, capacity, cell_m):
    from atnp_sumo.control.holding import release_reference

    sky_cells = np.floor(np.nan_to_num(sky[0]) / cell_m).astype(np.int64)
    cand_cells = np.floor(np.nan_to_num(cand[0]) / cell_m).astype(np.int64)
    origin, shape = MeteredHold.occupancy_frame(levels_n, (sky_cells, sky[1]),
                                                (cand_cells, cand[1]))
    sky_keys = MeteredHold.occupancy_keys(sky_cells, sky[1], sky[2], origin, shape)
    cand_keys = MeteredHold.occupancy_keys(cand_cells, cand[1], cand[2], origin, shape)
    return release_reference(cand_keys, order, due, sky_keys, capacity)


@pytest.mark.parametrize("seed", range(30))
def test_the_dense_meter_holds_as_the_keyed_reference(seed):
    from atnp_sumo.control import holding_kernel

    sky, cand, order, due, levels_n, capacity = random_predictions(seed)
    for cell_m in (700.0, 2000.0):
        got = holding_kernel.meter(*sky, *cand, order, due, cell_m, levels_n, capacity)
        assert got is not None
        assert got.tolist() == keyed_holds(sky, cand, order, due, levels_n, capacity,
                                           cell_m).tolist()


def test_the_dense_meter_hands_a_frame_too_large_back():
    from atnp_sumo.control import holding_kernel

    sky, cand, order, due, levels_n, capacity = random_predictions(3)
    assert holding_kernel.meter(*sky, *cand, order, due, 2000.0, levels_n, capacity) is not None
    # 1 m cells over 40 km: 1.6e9 counters a sample
    assert holding_kernel.meter(*sky, *cand, order, due, 1.0, levels_n, capacity) is None
    # a level the frame does not have: the keyed way decides (and refuses it)
    bad = (cand[0], cand[1], np.full_like(cand[2], levels_n))
    assert cand[1].any()
    assert holding_kernel.meter(*sky, *bad, order, due, 2000.0, levels_n, capacity) is None
    # levels or positions not shaped as the flags: handed back, not read out of bounds
    for bad in ((cand[0], cand[1], cand[2][:-1]), (cand[0], cand[1], np.zeros(1, np.int64)),
                (cand[0][:, :-1], cand[1], cand[2])):
        assert holding_kernel.meter(*sky, *bad, order, due, 2000.0, levels_n, capacity) is None
    # an airborne sample beyond an int64 cell (or not finite): handed back too
    for far in (1e25, np.inf, np.nan, -1e300):
        positions = cand[0].copy()
        k, a = np.argwhere(cand[1])[0]
        positions[k, a, 0] = far
        assert holding_kernel.meter(*sky, positions, cand[1], cand[2], order, due, 2000.0,
                                    levels_n, capacity) is None, far


def test_the_seeds_of_the_dense_meter_both_hold_and_release():
    from atnp_sumo.control import holding_kernel

    held = released = 0
    for seed in range(30):
        sky, cand, order, due, levels_n, capacity = random_predictions(seed)
        got = holding_kernel.meter(*sky, *cand, order, due, 2000.0, levels_n, capacity)
        held += int(got.sum())
        released += int((~got & ~due).sum())
    assert held > 20 and released > 20, (held, released)


def test_the_meter_takes_the_keyed_way_beyond_the_dense_frame(monkeypatch):
    # the rule's decisions with the dense counters, the keyed loop and the reference agree
    from atnp_sumo.control import holding_kernel

    rng = np.random.default_rng(5)
    w, grounded = random_fleet_world(rng, 6, 150, 12_000, 0.5)
    departing, levels = np.flatnonzero(grounded), rng.integers(0, 2, grounded.sum())
    keyed_calls = []
    release = holding_kernel.release
    monkeypatch.setattr(holding_kernel, "release",
                        lambda *args: keyed_calls.append(1) or release(*args))
    dense = MeteredHold(capacity=1).hold(w, departing, levels)
    assert not keyed_calls  # the dense counters decided
    reference = MeteredHold(capacity=1, engine="reference").hold(w, departing, levels)
    monkeypatch.setattr(holding_kernel, "DENSE_LIMIT", 1)
    keyed = MeteredHold(capacity=1).hold(w, departing, levels)
    assert keyed_calls == [1]
    assert dense.tolist() == reference.tolist() == keyed.tolist()
    assert dense.any() and not dense.all()
    # levels of the wrong length: the keyed way refuses them as it always did
    monkeypatch.setattr(holding_kernel, "DENSE_LIMIT", 1 << 20)
    with pytest.raises(ValueError, match="broadcast"):
        MeteredHold(capacity=1).hold(w, departing, levels[:3])
