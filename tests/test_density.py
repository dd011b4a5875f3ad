"""Density-based flight level selection: predictions, the closed-form risk, the decision rule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.kinematics import wrap_angle
from atnp_sumo.air.policy import AssignmentPolicy
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import AirParams, AirWorld, Passengers
from atnp_sumo.control.assignment import GreedyAssignment
from atnp_sumo.control.density import (
    DensityLevel,
    Prediction,
    density_grids,
    grid_path_risk,
    lookahead_steps,
    pair_risk,
    predict,
    step_sigmas,
)
from atnp_sumo.control.flightlevels import SingleLevel
from atnp_sumo.control.trajectory import GreedyTrajectory

LOS = AirParams().los_m
SIGMAS = step_sigmas(20, 10.0)


def make_world(vx, vy, *, levels=1, x=(), y=(), heading=(), level=(), grounded_at=(),
               target=(), passenger=None, assigned=None, pax_times=None):
    """A world with the given vertiports and agents (grounded agents stand at their vertiport)."""
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    grounded_at = np.asarray(grounded_at, np.int64)
    n = grounded_at.size
    x = np.where(grounded_at >= 0, vx[np.maximum(grounded_at, 0)], np.asarray(x, float))
    y = np.where(grounded_at >= 0, vy[np.maximum(grounded_at, 0)], np.asarray(y, float))
    none = np.full(n, -1, np.int64)
    fleet = FleetState(x=x, y=y, heading=wrap_angle(np.asarray(heading, float)),
                       level=np.asarray(level, np.int64), grounded_at=grounded_at,
                       passenger=none if passenger is None else np.asarray(passenger, np.int64),
                       target=np.asarray(target, np.int64),
                       assigned=none if assigned is None else np.asarray(assigned, np.int64))
    times = np.zeros(0) if pax_times is None else np.asarray(pax_times, float)
    demand = Demand(times, np.zeros(times.size, np.int64), np.ones(times.size, np.int64))
    return AirWorld(AirParams(flight_levels=levels), vx, vy, np.ones(vx.size), fleet,
                    Passengers.from_demand(demand))


# Vertiports: 0 = candidate's origin, 1 = its target 30 km east, 2 = far north (the stream's
# target), 3 = far south.
VX, VY = [0.0, 30_000.0, 9_000.0, 9_000.0], [0.0, 0.0, 80_000.0, -80_000.0]


def crossing_world(levels, stream_levels, per_level=11):
    """One agent departs 0 -> 1 (east along y = 0, at x = 900 k at sample k); a stream flies
    north along x = 9,000 m so that it fills the crossing at sample 10, on each stream level."""
    ys = -9_000.0 + 900.0 * np.arange(-(per_level // 2), per_level - per_level // 2)
    n_stream = ys.size * len(stream_levels)
    return make_world(
        VX, VY, levels=levels,
        x=np.r_[0.0, np.full(n_stream, 9_000.0)],
        y=np.r_[0.0, np.tile(ys, len(stream_levels))],
        heading=np.r_[0.0, np.full(n_stream, np.pi / 2)],
        level=np.r_[0, np.repeat(stream_levels, ys.size)],
        grounded_at=np.r_[0, np.full(n_stream, -1)],
        target=np.r_[1, np.full(n_stream, 2)],
    )


# ----------------------------------------------------------------------------------------------
# Decisions


def test_empty_sky_gives_the_lowest_level_and_no_holding():
    w = make_world([0.0, 30_000.0], [0.0, 0.0], levels=4, x=[0], y=[0], heading=[0],
                   level=[3], grounded_at=[1], target=[0])
    policy = DensityLevel(hold_threshold=0.0)  # even a zero threshold: the risk is exactly 0
    assert policy.choose(w, np.array([0])).tolist() == [0]
    np.testing.assert_array_equal(policy.last_risk, np.zeros((1, 4)))
    # Two agents departing in opposite directions 30 km apart: both level 0, nobody held.
    w = make_world([0.0, 30_000.0, 60_000.0, 90_000.0], [0.0] * 4, levels=4,
                   x=[0, 0], y=[0, 0], heading=[0, 0], level=[3, 3], grounded_at=[1, 2],
                   target=[0, 3])
    policy = DensityLevel()
    np.testing.assert_array_equal(policy.choose(w, np.array([0, 1])), [0, 0])
    assert policy.last_risk.max() < 1e-100


def test_path_across_a_stream_on_level_0_takes_level_1():
    w = crossing_world(levels=2, stream_levels=[0])
    policy = DensityLevel()
    assert policy.choose(w, np.array([0])).tolist() == [1]
    risk = policy.last_risk[0]
    assert risk[1] == 0.0 and risk[0] > 3.0  # eleven agents crossing at about 1 LOS spacing
    # The same stream on level 1 instead sends the agent to level 0.
    w = crossing_world(levels=2, stream_levels=[1])
    assert policy.choose(w, np.array([0])).tolist() == [0]


def test_stream_that_misses_the_path_in_time_does_not_count():
    # The stream passes the crossing 200 s before the candidate gets there: 0 -> 1 is clear.
    w = crossing_world(levels=2, stream_levels=[0])
    w.fleet.y[1:] += 18_000.0
    policy = DensityLevel()
    assert policy.choose(w, np.array([0])).tolist() == [0]
    assert policy.last_risk[0, 0] < 1e-3


def test_congestion_on_every_level_holds_the_agent():
    w = crossing_world(levels=3, stream_levels=[0, 1, 2])
    policy = DensityLevel(hold_threshold=2.0)
    assert policy.choose(w, np.array([0])).tolist() == [-1]
    assert policy.last_risk[0].min() > policy.hold_threshold
    # Without a threshold it flies, on the least-risk level (a tie: the lowest).
    assert DensityLevel(hold_threshold=math.inf).choose(w, np.array([0])).tolist() == [0]


def test_single_level_still_holds():
    w = crossing_world(levels=1, stream_levels=[0])
    assert DensityLevel(hold_threshold=2.0).choose(w, np.array([0])).tolist() == [-1]
    assert DensityLevel(hold_threshold=1e6).choose(w, np.array([0])).tolist() == [0]


def test_same_route_same_step_goes_to_different_levels():
    # Agents 0 and 1 depart together 0 -> 1; agent 1 carries the older passenger, so it decides
    # first and takes level 0; agent 0 then sees agent 1's path on level 0.
    kwargs = dict(x=[0, 0], y=[0, 0], heading=[0, 0], level=[0, 0], grounded_at=[0, 0],
                  target=[1, 1], passenger=[0, 1], pax_times=[50.0, 10.0])
    w = make_world([0.0, 40_000.0], [0.0, 0.0], levels=2, **kwargs)
    policy = DensityLevel(hold_threshold=2.0)
    assert policy.choose(w, np.array([0, 1])).tolist() == [1, 0]
    assert policy.last_order.tolist() == [1, 0]
    assert policy.last_risk[0, 0] == pytest.approx(np.sum(LOS**2 / (4 * SIGMAS**2)))
    assert policy.last_risk[1].max() == 0.0
    # One level: the second is held for the first to get ahead.
    w = make_world([0.0, 40_000.0], [0.0, 0.0], levels=1, **kwargs)
    assert policy.choose(w, np.array([0, 1])).tolist() == [-1, 0]


def test_held_agents_add_nothing_to_the_sky():
    # Agent 0 is held by the stream on the only level; agent 1, following on the same route
    # later in the order, therefore sees only the stream, not agent 0.
    w = crossing_world(levels=1, stream_levels=[0])
    n = w.fleet.n
    fleet = w.fleet
    for name in ("x", "y", "heading", "level", "grounded_at", "target", "passenger", "assigned"):
        setattr(fleet, name, np.r_[getattr(fleet, name), getattr(fleet, name)[:1]])
    policy = DensityLevel(hold_threshold=2.0)
    assert policy.choose(w, np.array([0, n])).tolist() == [-1, -1]
    np.testing.assert_allclose(policy.last_risk[0], policy.last_risk[1], rtol=1e-12)


def test_order_is_oldest_passenger_first_then_unserved_by_index():
    w = make_world([0.0, 40_000.0], [0.0, 0.0], x=[0] * 4, y=[0] * 4, heading=[0] * 4,
                   level=[0] * 4, grounded_at=[0] * 4, target=[1] * 4,
                   passenger=[-1, 1, -1, -1], assigned=[-1, -1, 0, -1], pax_times=[5.0, 9.0])
    departing = np.array([3, 0, 1, 2])
    # agent 2 (assigned passenger 0, 5 s) -> agent 1 (on board 1, 9 s) -> agents 0, 3 (none)
    assert departing[DensityLevel().order(w, departing)].tolist() == [2, 1, 0, 3]


def reference_choose(world, departing, policy):
    """The decision rule in plain Python loops over agents, levels and samples."""
    f, p = world.fleet, world.params
    sig = policy.sigmas(p.dt_s)
    steps = sig.size
    airborne = np.flatnonzero(f.flying)
    sky = predict(world, airborne, steps)
    cand = predict(world, departing, steps)
    paths = [(sky.positions[:, j], sky.airborne[:, j], int(f.level[a]))
             for j, a in enumerate(airborne)]
    order = policy.order(world, departing)
    out = [-1] * len(departing)
    for i in order:
        mine, alive = cand.positions[:, i], cand.airborne[:, i]
        risks = []
        for level in range(p.flight_levels):
            total = 0.0
            for other, other_alive, other_level in paths:
                if other_level != level:
                    continue
                for k in range(steps):
                    if alive[k] and other_alive[k]:
                        d2 = (mine[k, 0] - other[k, 0]) ** 2 + (mine[k, 1] - other[k, 1]) ** 2
                        s2 = 4.0 * sig[k] ** 2
                        total += LOS**2 / s2 * math.exp(-d2 / s2)
            risks.append(total)
        best = min(risks)
        if best > policy.hold_threshold:
            continue
        out[i] = next(lv for lv, r in enumerate(risks) if r <= best + policy.tie_tolerance)
        paths.append((mine, alive, out[i]))
    return out


def random_world(rng, n, levels, side=40_000.0, m=12, departing_share=0.25):
    vx, vy = rng.uniform(0, side, m), rng.uniform(0, side, m)
    grounded = rng.random(n) < departing_share
    at = rng.integers(0, m, n)
    target = (at + rng.integers(1, m, n)) % m  # never the vertiport it stands at
    target[rng.random(n) < 0.05] = -1  # a few airborne agents without a target fly straight
    target[grounded] = np.where(target[grounded] < 0, (at[grounded] + 1) % m, target[grounded])
    pax_times = rng.uniform(0, 1000, n)
    passenger = np.where(rng.random(n) < 0.6, np.arange(n), -1)
    w = make_world(vx, vy, levels=levels, x=rng.uniform(0, side, n), y=rng.uniform(0, side, n),
                   heading=rng.uniform(-np.pi, np.pi, n), level=rng.integers(0, levels, n),
                   grounded_at=np.where(grounded, at, -1), target=target, passenger=passenger,
                   pax_times=pax_times)
    return w, np.flatnonzero(grounded)


def test_choose_matches_plain_loops():
    mixed = spread = 0
    for seed in range(10):
        rng = np.random.default_rng(seed)
        levels = int(rng.integers(1, 5))
        w, departing = random_world(rng, n=30, levels=levels, side=15_000.0)
        policy = DensityLevel(hold_threshold=float(rng.choice([0.3, 1.0, 3.0, math.inf])))
        got = policy.choose(w, departing)
        assert got.tolist() == reference_choose(w, departing, policy), seed
        assert got.dtype == np.int64 and got.shape == departing.shape
        mixed += bool((got < 0).any() and (got >= 0).any())
        spread += len(set(got[got >= 0].tolist())) > 1
    assert mixed and spread  # the cases exercise holding next to flying, and several levels


def test_choose_is_deterministic_and_leaves_the_world_alone():
    w, departing = random_world(np.random.default_rng(7), n=80, levels=3)
    before = {k: getattr(w.fleet, k).copy() for k in ("x", "y", "heading", "level", "target")}
    a = DensityLevel().choose(w, departing)
    b = DensityLevel().choose(w, departing.copy())
    np.testing.assert_array_equal(a, b)
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(w.fleet, k), v)
    assert (a >= 0).any()  # the case is not trivial: some fly
    assert len(set(a[a >= 0].tolist())) > 1  # ... on more than one level


# ----------------------------------------------------------------------------------------------
# Predictions follow the simulator


def test_prediction_matches_the_simulated_flight():
    # Agent 0 takes off with a passenger toward a vertiport 25 km away at an angle; agent 1 is
    # already airborne heading away from its target (it turns back). Record both flights.
    vx, vy = [0.0, 20_000.0, -3_000.0], [0.0, 15_000.0, 4_000.0]
    demand = Demand(np.array([0.0]), np.array([0]), np.array([1]))
    fleet = FleetState.grounded(np.array([0, 0]), np.array(vx), np.array(vy))
    fleet.grounded_at[1] = -1
    fleet.x[1], fleet.y[1], fleet.heading[1], fleet.target[1] = 2_000.0, 9_000.0, 0.0, 2
    fleet.passenger[1] = -1
    w = AirWorld(AirParams(), np.array(vx), np.array(vy), np.ones(3), fleet,
                 Passengers.from_demand(demand))

    class Spy(SingleLevel):
        seen = None

        def choose(self, world, departing):
            self.seen = predict(world, np.r_[departing, [1]], 30)
            return super().choose(world, departing)

    spy = Spy()
    # No assignment policy: the targets stay as set (agent 0's comes from its passenger).
    sim = AirTaxiSim(w, AssignmentPolicy(), spy, GreedyTrajectory())
    pos, flying = [], []
    for _ in range(30):
        sim.step()
        pos.append(np.c_[w.fleet.x[:2], w.fleet.y[:2]])
        flying.append(w.fleet.flying[:2].copy())
    pred = spy.seen
    assert pred.agents.tolist() == [0, 1]
    flying = np.array(flying)
    np.testing.assert_array_equal(pred.airborne, flying)
    assert flying[0].all() and not flying[-1].any()  # both land within the 30 samples
    np.testing.assert_allclose(pred.positions[flying], np.array(pos)[flying], atol=1e-6)


def test_airborne_agent_about_to_land_counts_nowhere():
    w = make_world([0.0, 10_000.0], [0.0, 0.0], x=[8_500.0], y=[0.0], heading=[0.0],
                   level=[0], grounded_at=[-1], target=[1])
    assert not predict(w, [0], 20).airborne.any()


def test_lookahead_steps_and_sigmas():
    assert lookahead_steps(200.0, 10.0) == 20
    assert lookahead_steps(3.0, 10.0) == 1
    s = step_sigmas(20, 10.0)
    assert s[0] == pytest.approx(538.0) and s[-1] == pytest.approx(1963.0)
    assert DensityLevel(lookahead_s=60.0).sigmas(10.0).size == 6


# ----------------------------------------------------------------------------------------------
# The risk function against brute force, the density grid and Monte Carlo


def random_prediction(rng, n, steps, side):
    pos = np.cumsum(rng.normal(0, 900, (steps, n, 2)), axis=0) + rng.uniform(0, side, (n, 2))
    return Prediction(np.arange(n), pos, rng.random((steps, n)) < 0.8)


def test_pair_risk_matches_brute_force():
    rng = np.random.default_rng(3)
    a, b = random_prediction(rng, 7, 5, 8_000), random_prediction(rng, 9, 5, 8_000)
    sig = step_sigmas(5, 10.0)
    got = pair_risk(a, b, sig, LOS)
    want = np.zeros((7, 9))
    for i in range(7):
        for j in range(9):
            for k in range(5):
                if a.airborne[k, i] and b.airborne[k, j]:
                    d2 = float(np.sum((a.positions[k, i] - b.positions[k, j]) ** 2))
                    # Two Gaussians of variance s^2 overlap as one of variance 2 s^2.
                    var = 2.0 * sig[k] ** 2
                    want[i, j] += math.pi * LOS**2 * math.exp(-d2 / (2 * var)) / (2 * math.pi * var)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)
    assert got.max() > 0.01  # not all negligible


def test_closed_form_risk_matches_the_density_grid():
    # Airborne agents on level 1 near a departing agent's path; the grid risk read off
    # density_grids at 500 m cells agrees with the decision's closed form.
    rng = np.random.default_rng(11)
    w, departing = random_world(rng, n=40, levels=2, side=20_000.0)
    policy = DensityLevel()
    steps = policy.sigmas(10.0).size
    extent = (-20_000.0, 40_000.0, -20_000.0, 40_000.0)
    grids = density_grids(w, 1, steps, 500.0, extent)
    assert grids.shape == (20, 120, 120)
    sky = predict(w, np.flatnonzero(w.fleet.flying & (w.fleet.level == 1)), steps)
    cand = predict(w, departing, steps)
    closed = pair_risk(cand, sky, policy.sigmas(10.0), LOS).sum(axis=1)
    on_grid = [grid_path_risk(grids, cand.positions[:, i], cand.airborne[:, i],
                              policy.sigmas(10.0), LOS, 500.0, extent)
               for i in range(departing.size)]
    assert closed.max() > 0.1
    np.testing.assert_allclose(on_grid, closed, rtol=1e-4, atol=1e-9)
    # The grid integrates to the number of level-1 agents still flying (mass inside extent).
    # (an agent without a target flies straight on and leaves the extent late in the lookahead)
    np.testing.assert_allclose(grids[:12].sum(axis=(1, 2)) * 500.0**2,
                               sky.airborne[:12].sum(axis=1), rtol=1e-6)


def test_density_grid_puts_the_gaussian_where_the_agent_will_be():
    w = make_world([0.0, 30_000.0], [0.0, 0.0], levels=2, x=[1_000.0, 5_000.0], y=[2_000.0] * 2,
                   heading=[0.0, 0.0], level=[0, 1], grounded_at=[-1, -1], target=[1, 1])
    g = density_grids(w, 0, 10, 250.0, (0.0, 20_000.0, -5_000.0, 10_000.0))
    k = 9  # sample 10: the agent has flown 10 x 900 m nearly straight toward (30 km, 0)
    pos = predict(w, [0], 10).positions[k, 0]
    row, col = np.unravel_index(np.argmax(g[k]), g[k].shape)
    assert abs((col + 0.5) * 250.0 - pos[0]) <= 125.0
    assert abs(-5_000.0 + (row + 0.5) * 250.0 - pos[1]) <= 125.0
    sigma = step_sigmas(10, 10.0)[k]
    assert g[k].max() == pytest.approx(1 / (2 * np.pi * sigma**2), rel=0.05)


def test_overlap_identity_by_monte_carlo():
    # E[rho(X)] for X ~ N(c, s^2) and rho = N(p, s^2) is N(c - p; 0, 2 s^2).
    rng = np.random.default_rng(5)
    c, p, s = np.array([0.0, 0.0]), np.array([700.0, -400.0]), 600.0
    x = c + rng.normal(0, s, (400_000, 2))
    rho = np.exp(-np.sum((x - p) ** 2, axis=1) / (2 * s**2)) / (2 * np.pi * s**2)
    one = Prediction(np.arange(1), c[None, None, :], np.ones((1, 1), bool))
    two = Prediction(np.arange(1), p[None, None, :], np.ones((1, 1), bool))
    closed = pair_risk(one, two, np.array([s]), LOS)[0, 0]
    assert closed == pytest.approx(np.pi * LOS**2 * rho.mean(), rel=0.01)


@pytest.mark.parametrize("offset", [0.0, 4_000.0])
def test_risk_is_the_expected_count_within_los_for_wide_spreads(offset):
    # Sample both agents' positions; count the samples with the other within LOS.
    rng = np.random.default_rng(9)
    s, trials = 4_000.0, 1_000_000
    d = rng.normal(0, s, (trials, 2)) - rng.normal(0, s, (trials, 2)) - [offset, 0.0]
    frequency = np.mean(np.hypot(d[:, 0], d[:, 1]) < LOS)
    one = Prediction(np.arange(1), np.zeros((1, 1, 2)), np.ones((1, 1), bool))
    two = Prediction(np.arange(1), np.array([[[offset, 0.0]]]), np.ones((1, 1), bool))
    assert pair_risk(one, two, np.array([s]), LOS)[0, 0] == pytest.approx(frequency, rel=0.05)


# ----------------------------------------------------------------------------------------------
# In the simulator, input checks, speed


def test_holding_in_the_simulator_delays_but_delivers():
    # Four passengers leave vertiport 0 for 1 at once, one level: the density policy releases the
    # agents one after another; everyone is delivered.
    vx, vy = np.array([0.0, 30_000.0]), np.array([0.0, 0.0])
    demand = Demand(np.zeros(4), np.zeros(4, np.int64), np.ones(4, np.int64))
    fleet = FleetState.grounded(np.zeros(4, np.int64), vx, vy)
    w = AirWorld(AirParams(), vx, vy, np.ones(2), fleet, Passengers.from_demand(demand))
    sim = AirTaxiSim(w, GreedyAssignment(), DensityLevel(hold_threshold=2.0),
                     GreedyTrajectory())
    held, took_off = [], []
    for _ in range(200):
        report = sim.step()
        held.append(report.held.size)
        took_off.append(report.took_off.tolist())
        if sim.finished:
            break
    assert sim.finished
    assert took_off[0] == [0] and held[0] == 3  # one goes, three wait
    first = [t for t, agents in enumerate(took_off) if agents]
    assert len(first) == 4 and np.all(np.diff(first) >= 1)  # one at a time


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"lookahead_s": 0.0}, "lookahead_s"),
        ({"sigma0_m": -1.0}, "sigma0_m"),
        ({"sigma_growth_m_per_s": math.nan}, "sigma_growth"),
        ({"hold_threshold": -0.1}, "hold_threshold"),
        ({"tie_tolerance": math.inf}, "tie_tolerance"),
        ({"cell_m": 0.0}, "cell_m"),
    ],
)
def test_bad_parameters_are_rejected(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DensityLevel(**kwargs)


def test_bad_inputs_are_rejected():
    w = crossing_world(levels=2, stream_levels=[0])
    policy = DensityLevel()
    with pytest.raises(ValueError, match="grounded"):
        policy.choose(w, np.array([0, 1]))
    with pytest.raises(ValueError, match="integers"):
        policy.choose(w, np.array([0.0]))
    with pytest.raises(ValueError, match="distinct"):
        policy.choose(w, np.array([0, 0]))
    with pytest.raises(ValueError, match="lie in"):
        policy.choose(w, np.array([w.fleet.n]))
    assert policy.choose(w, np.empty(0, np.int64)).shape == (0,)
    w.fleet.level[1] = 2
    with pytest.raises(ValueError, match="only 2 flight levels"):
        policy.choose(w, np.array([0]))
    with pytest.raises(ValueError, match="extent"):
        density_grids(w, 0, 3, 500.0, (0.0, -1.0, 0.0, 1.0))


def test_300_agents_4_levels_choose_a_level_for_every_departing_agent():
    # (its speed is bench/bench_density.py's: no timed test)
    w, departing = random_world(np.random.default_rng(2), n=300, levels=4,
                                departing_share=0.3)
    assert len(departing) > 50
    chosen = DensityLevel().choose(w, departing)
    assert chosen.shape == departing.shape
    assert np.all((chosen >= -1) & (chosen < 4))  # a level, or -1: held on the ground
    assert len(np.unique(chosen[chosen >= 0])) > 1  # a crowd is spread over the levels
    # at this size too, the compiled engine chooses what the dense numpy reference does
    assert np.array_equal(chosen, DensityLevel(engine="reference").choose(w, departing))


# ----------------------------------------------------------------------------------------------
# The compiled risks (control/density_kernel.py) against the dense numpy reference


@pytest.mark.parametrize("seed", range(6))
def test_compiled_risks_equal_the_dense_reference(seed):
    from atnp_sumo.control.density_kernel import level_risk

    rng = np.random.default_rng(seed)
    levels = int(rng.integers(1, 5))
    w, departing = random_world(rng, n=400, levels=levels, side=float(rng.choice([15e3, 120e3])))
    airborne = np.flatnonzero(w.fleet.flying)
    cand, sky = predict(w, departing, SIGMAS.size), predict(w, airborne, SIGMAS.size)
    sky_level = w.fleet.level[airborne]
    on_level = (sky_level[:, None] == np.arange(levels)[None, :]).astype(float)
    expected = pair_risk(cand, sky, SIGMAS, LOS) @ on_level
    got = level_risk(cand.positions, cand.airborne, sky.positions, sky.airborne,
                     sky_level.astype(np.int64), levels, SIGMAS, LOS)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14)
    mutual = level_risk(cand.positions, cand.airborne, cand.positions, cand.airborne,
                        np.arange(departing.size, dtype=np.int64), departing.size, SIGMAS, LOS)
    np.testing.assert_allclose(mutual, pair_risk(cand, cand, SIGMAS, LOS), rtol=1e-12,
                               atol=1e-14)
    assert expected.max() > 0.1  # close pairs exist


@pytest.mark.parametrize("seed", range(8))
def test_compiled_decisions_are_the_reference_decisions(seed):
    rng = np.random.default_rng(100 + seed)
    w, departing = random_world(rng, n=int(rng.choice([60, 400])), levels=int(rng.integers(1, 5)),
                                side=float(rng.choice([15e3, 40e3])))
    threshold = float(rng.choice([0.3, 1.0, 4.0, math.inf]))
    compiled = DensityLevel(hold_threshold=threshold)
    reference = DensityLevel(hold_threshold=threshold, engine="reference")
    np.testing.assert_array_equal(compiled.choose(w, departing), reference.choose(w, departing))
    np.testing.assert_allclose(compiled.last_risk, reference.last_risk, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="engine"):
        DensityLevel(engine="fast")


@pytest.mark.parametrize("windy", [False, True])
def test_a_shorter_prediction_is_exactly_the_prefix_of_a_longer_one(windy):
    # The metered hold reads the first 6 samples of the density selection's 20 (HoldingLevel
    # hands them on): that is only the same result if they are bit for bit the same arrays.
    from atnp_sumo.air.wind import Wind

    for seed in range(5):
        rng = np.random.default_rng(seed)
        w, _ = random_world(rng, n=60, levels=3, side=8_000.0)  # many land within 20 samples
        if windy:
            w.wind = Wind(speed_m_s=[[6.0, 9.0, 12.0]], from_deg=[rng.uniform(0, 360)])
        everyone = np.arange(w.fleet.n)
        long, short = predict(w, everyone, 20), predict(w, everyone, 6)
        assert np.array_equal(long.positions[:6], short.positions)
        assert np.array_equal(long.airborne[:6], short.airborne)
        prefix = long.prefix(6)
        assert np.array_equal(prefix.positions, short.positions)
        assert np.array_equal(prefix.airborne, short.airborne)
        assert long.airborne[:6].any() and not long.airborne.all()  # landings in the window
    with pytest.raises(ValueError, match="no prefix of 21"):
        long.prefix(21)


def ordered_level_risk(cand, other, column, columns, sigmas, los_m):
    """The compiled risks' summation order, in plain Python: per sample, per candidate, the
    3 x 3 cells around it (x then y offsets), in each the agents by index, every term added
    as it comes. A kernel that keeps this order gives these numbers to the bit."""
    from atnp_sumo.control.density_kernel import CUTOFF

    out = np.zeros((cand.agents.size, columns))
    for k in range(cand.positions.shape[0]):
        inv = 1.0 / (4.0 * sigmas[k] ** 2)
        cell = math.sqrt(CUTOFF / inv) * 1.001 + 1.0
        pos = other.positions[k]
        ocx, ocy = np.floor(pos[:, 0] / cell), np.floor(pos[:, 1] / cell)
        for c in range(cand.agents.size):
            if not cand.airborne[k, c]:
                continue
            px, py = cand.positions[k, c]
            ccx, ccy = math.floor(px / cell), math.floor(py / cell)
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    for o in np.flatnonzero((ocx == ccx + dx) & (ocy == ccy + dy)):
                        if column[o] < 0 or not other.airborne[k, o]:
                            continue
                        ex, ey = px - pos[o, 0], py - pos[o, 1]
                        d2 = (ex * ex + ey * ey) * inv
                        if d2 < CUTOFF:
                            out[c, column[o]] += los_m * los_m * inv * math.exp(-d2)
    return out


@pytest.mark.parametrize("seed", range(4))
def test_compiled_risks_keep_their_summation_order_to_the_bit(seed):
    # the kernel copies the agents that can add out per sample (a speed-up of issue 25): the
    # numbers must stay those of the order above, bit for bit, or runs would change
    from atnp_sumo.control.density_kernel import level_risk

    rng = np.random.default_rng(50 + seed)
    levels = int(rng.integers(1, 4))
    w, departing = random_world(rng, n=90, levels=levels, side=float(rng.choice([8e3, 30e3])))
    airborne = np.flatnonzero(w.fleet.flying)
    cand, sky = predict(w, departing, SIGMAS.size), predict(w, airborne, SIGMAS.size)
    column = w.fleet.level[airborne].astype(np.int64)
    column[rng.random(column.size) < 0.2] = -1  # some left out
    got = level_risk(cand.positions, cand.airborne, sky.positions, sky.airborne, column, levels,
                     SIGMAS, LOS)
    np.testing.assert_array_equal(got, ordered_level_risk(cand, sky, column, levels, SIGMAS,
                                                          LOS))
    own = np.arange(departing.size, dtype=np.int64)
    mutual = level_risk(cand.positions, cand.airborne, cand.positions, cand.airborne, own,
                        own.size, SIGMAS, LOS)
    np.testing.assert_array_equal(mutual, ordered_level_risk(cand, cand, own, own.size, SIGMAS,
                                                             LOS))
    assert (~sky.airborne).any() and got.max() > 0.1


# ----------------------------------------------------------------------------------------------
# The departures' table across steps, and the threaded airborne table (issue 25, bit-identical)


@pytest.mark.parametrize("seed", range(4))
def test_the_paths_table_is_the_cell_search_table_to_the_bit(seed):
    from atnp_sumo.control.density_kernel import level_risk, path_mutual

    rng = np.random.default_rng(70 + seed)
    w, departing = random_world(rng, n=200, levels=2, side=float(rng.choice([8e3, 30e3])),
                                departing_share=0.5)
    cand = predict(w, departing, SIGMAS.size)
    own = np.arange(departing.size, dtype=np.int64)
    searched = level_risk(cand.positions, cand.airborne, cand.positions, cand.airborne, own,
                          own.size, SIGMAS, LOS)
    fresh = path_mutual(cand.positions, cand.airborne, SIGMAS, LOS, np.full(own.size, -1),
                        np.zeros((0, 0)))
    np.testing.assert_array_equal(fresh, searched)
    assert (fresh > 0.1).sum() > own.size  # pairs beside the diagonal add
    # reused entries come from the table handed in, the others are summed
    reuse = np.where(rng.random(own.size) < 0.7, rng.permutation(own.size), -1)
    previous = rng.random((own.size, own.size))
    mixed = path_mutual(cand.positions, cand.airborne, SIGMAS, LOS, reuse, previous)
    both = (reuse[:, None] >= 0) & (reuse[None, :] >= 0)
    np.testing.assert_array_equal(mixed[both],
                                  previous[np.ix_(np.maximum(reuse, 0),
                                                  np.maximum(reuse, 0))][both])
    np.testing.assert_array_equal(mixed[~both], fresh[~both])


@pytest.mark.parametrize("seed", range(3))
def test_the_threaded_tables_are_the_serial_ones_to_the_bit(seed):
    from atnp_sumo.control.density_kernel import (
        level_risk,
        level_risk_parallel,
        path_mutual,
        path_mutual_parallel,
    )

    rng = np.random.default_rng(80 + seed)
    levels = int(rng.integers(1, 4))
    w, departing = random_world(rng, n=500, levels=levels, side=20e3)
    airborne = np.flatnonzero(w.fleet.flying)
    cand, sky = predict(w, departing, SIGMAS.size), predict(w, airborne, SIGMAS.size)
    column = w.fleet.level[airborne].astype(np.int64)
    column[rng.random(column.size) < 0.1] = -1
    args = (cand.positions, cand.airborne, sky.positions, sky.airborne, column, levels, SIGMAS,
            LOS)
    serial = level_risk(*args)
    np.testing.assert_array_equal(level_risk_parallel(*args), serial)
    assert serial.max() > 0.1
    # and the paths table, fresh entries and reused ones
    reuse = np.where(rng.random(departing.size) < 0.5, rng.permutation(departing.size), -1)
    previous = rng.random((departing.size, departing.size))
    for use in (np.full(departing.size, -1), reuse):
        np.testing.assert_array_equal(
            path_mutual_parallel(cand.positions, cand.airborne, SIGMAS, LOS, use, previous),
            path_mutual(cand.positions, cand.airborne, SIGMAS, LOS, use, previous))


def moved_on(w, rng, departing, *, wind=None):
    """The world one step on, roughly: the airborne agents a little further, some departures
    gone and a few new ones (grounded agents standing at their vertiport)."""
    from copy import deepcopy

    w2 = deepcopy(w)
    f = w2.fleet
    flying = f.grounded_at < 0
    f.x[flying] += 900.0 * np.cos(f.heading[flying])
    f.y[flying] += 900.0 * np.sin(f.heading[flying])
    keep = departing[rng.random(departing.size) < 0.8]
    fresh = np.flatnonzero(flying)[:5]
    f.grounded_at[fresh] = rng.integers(0, w2.m, fresh.size)
    f.target[fresh] = (f.grounded_at[fresh] + 1) % w2.m
    f.x[fresh], f.y[fresh] = w2.vertiport_x[f.grounded_at[fresh]], w2.vertiport_y[
        f.grounded_at[fresh]]
    w2.wind = wind
    return w2, np.sort(np.r_[keep, fresh])


@pytest.mark.parametrize("windy", [False, True])
def test_decisions_over_steps_equal_a_fresh_policy_each_step(windy, monkeypatch):
    # one policy keeps the last step's table of the departures' paths; its decisions and the
    # risks it saw must be those of a policy deciding every step from scratch, bit for bit
    from atnp_sumo.air.wind import Wind
    from atnp_sumo.control import density_kernel

    density_kernel.warm_up()  # before the count: it calls path_mutual once, on a toy
    reused = []
    original = density_kernel.path_mutual

    def counting(pos, air, sigmas, los_m, reuse, previous):
        reused.append(int((reuse >= 0).sum()))
        return original(pos, air, sigmas, los_m, reuse, previous)

    monkeypatch.setattr(density_kernel, "path_mutual", counting)
    rng = np.random.default_rng(5)
    w, departing = random_world(rng, n=300, levels=3, side=25e3, departing_share=0.4)
    kept = DensityLevel(hold_threshold=2.0)
    for step in range(4):
        # with wind, a steady one from step 2 on: step 2's paths are new, step 3's repeat them
        wind = (Wind(speed_m_s=[[7.0, 8.0, 11.0]], from_deg=[80.0])
                if windy and step >= 2 else None)
        if step:
            w, departing = moved_on(w, rng, departing, wind=wind)
        chosen = kept.choose(w, departing)
        fresh = DensityLevel(hold_threshold=2.0)
        np.testing.assert_array_equal(chosen, fresh.choose(w, departing))
        np.testing.assert_array_equal(kept.last_risk, fresh.last_risk)
        assert (chosen >= 0).any() and (chosen < 0).any()
    # kept's calls are 0, 2, 4, 6: a path reused from the step before in every calm step; a
    # step whose wind changed (2, with wind) has new paths and reuses none of them
    kept_calls = reused[0::2]
    assert kept_calls[0] == 0 and kept_calls[1] > 10 and kept_calls[3] > 10
    assert (kept_calls[2] == 0) if windy else (kept_calls[2] > 10)


def test_a_large_problem_decides_with_the_threaded_table_as_with_the_serial_one(monkeypatch):
    from atnp_sumo.control import density, density_kernel

    monkeypatch.setattr(density, "kernel_threads", lambda: 2)  # as on two cores, whatever here
    calls = []

    def counting(original):
        def counted(*args):
            calls.append(original.__name__)
            return original(*args)
        return counted

    for name in ("level_risk_parallel", "path_mutual_parallel"):
        monkeypatch.setattr(density_kernel, name, counting(getattr(density_kernel, name)))
    rng = np.random.default_rng(9)
    w, departing = random_world(rng, n=400, levels=3, side=30e3)
    serial = DensityLevel(hold_threshold=1.0)
    want = serial.choose(w, departing)
    assert not calls  # 400 agents are below the size that starts the threads
    monkeypatch.setattr(density, "PARALLEL_MIN_TERMS", 0)
    threaded = DensityLevel(hold_threshold=1.0)
    np.testing.assert_array_equal(threaded.choose(w, departing), want)
    np.testing.assert_array_equal(threaded.last_risk, serial.last_risk)
    assert sorted(calls) == ["level_risk_parallel", "path_mutual_parallel"]
    assert (want >= 0).any() and (want < 0).any()


def test_the_paths_table_is_reused_only_for_the_same_spreads_los_and_flags():
    # each change below must make the policy sum its paths table afresh: a table reused across
    # it would give the last step's numbers (compared with a policy that never reuses)
    from copy import deepcopy

    rng = np.random.default_rng(21)
    w, departing = random_world(rng, n=200, levels=2, side=15e3, departing_share=0.5)
    kept = DensityLevel(hold_threshold=1.5)
    kept.choose(w, departing)
    assert kept._last_mutual is not None
    changes = []
    tighter = deepcopy(w)
    tighter.params = AirParams(flight_levels=2, los_m=700.0)
    changes.append((tighter, kept))
    longer = DensityLevel(hold_threshold=1.5, lookahead_s=150.0)  # fewer samples, new spreads
    longer._last_mutual = kept._last_mutual
    changes.append((w, longer))
    wider = DensityLevel(hold_threshold=1.5, sigma_growth_m_per_s=12.0)  # same samples
    wider._last_mutual = kept._last_mutual
    changes.append((w, wider))
    for world, policy in changes:
        fresh = DensityLevel(hold_threshold=1.5, lookahead_s=policy.lookahead_s,
                             sigma_growth_m_per_s=policy.sigma_growth_m_per_s)
        np.testing.assert_array_equal(policy.choose(world, departing),
                                      fresh.choose(world, departing))
        np.testing.assert_array_equal(policy.last_risk, fresh.last_risk)
        policy._last_mutual = kept._last_mutual
    # the same positions with other airborne flags: no entry of a changed path is reused
    from atnp_sumo.control.density import _MutualTable

    last = kept._last_mutual
    flags = last.airborne.copy()
    flags[-1, 0] = not flags[-1, 0]
    tampered = DensityLevel(hold_threshold=1.5)
    tampered._last_mutual = _MutualTable(last.keys, last.positions, flags, last.sigmas,
                                         last.los_m, np.full_like(last.table, 99.0))
    table = tampered._mutual_table(last.keys, last.positions, last.airborne, last.sigmas,
                                   last.los_m)
    assert (table[0] != 99.0).all() and (table[:, 0] != 99.0).all()
    assert (table[1:, 1:] == 99.0).all()  # every other pair was reused, as it should be


def test_the_threaded_kernels_are_for_the_main_thread_only():
    import threading

    from atnp_sumo.threads import kernel_threads

    seen = []
    worker = threading.Thread(target=lambda: seen.append(kernel_threads()))
    worker.start()
    worker.join()
    assert seen == [1]
    import numba

    assert kernel_threads() == numba.get_num_threads()
