"""The ``mcts`` trajectory planner: conflict resolution, greedy elsewhere, determinism, delivery,
the trigger and neighbourhood against brute force over the simulator itself."""

import copy
import math

import numpy as np
import pytest

from atnp_sumo.air.demand import Demand, poisson_demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.kinematics import bearing, wrap_angle
from atnp_sumo.air.policy import AssignmentPolicy, TrajectoryPolicy
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import DELIVERED, AirParams, AirWorld, Passengers
from atnp_sumo.control.assignment import GreedyAssignment
from atnp_sumo.control.flightlevels import RandomLevel, SingleLevel
from atnp_sumo.control.mcts import (
    DEPTH,
    TAKEOFF_HEADINGS,
    JointRollout,
    MctsTrajectory,
    _Kernel,
    joint_rollout,
)
from atnp_sumo.control.trajectory import (
    GreedyTrajectory,
    greedy_actions,
    greedy_omega,
    orbit_trapped,
)

PARAMS = AirParams()
LOS, NMAC, STEP = PARAMS.los_m, PARAMS.nmac_m, PARAMS.step_m


def grounded_world(vx, vy, agents_at, times, origins, destinations, params=PARAMS):
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    fleet = FleetState.grounded(np.asarray(agents_at), vx, vy)
    demand = Demand(np.asarray(times, float), np.asarray(origins), np.asarray(destinations))
    return AirWorld(params, vx, vy, np.ones(len(vx)), fleet, Passengers.from_demand(demand))


def scripted_world(vx, vy, x, y, heading, target, *, grounded_at=None, level=None,
                   params=PARAMS):
    """Agents placed by hand (flying unless ``grounded_at >= 0``), no passengers."""
    n = len(x)
    none = np.full(n, -1)
    fleet = FleetState(
        x=np.asarray(x, float), y=np.asarray(y, float), heading=wrap_angle(np.asarray(heading)),
        level=np.zeros(n, int) if level is None else np.asarray(level),
        grounded_at=none.copy() if grounded_at is None else np.asarray(grounded_at),
        passenger=none.copy(), target=np.asarray(target), assigned=none.copy())
    empty = Demand(np.empty(0), np.empty(0, np.int64), np.empty(0, np.int64))
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    return AirWorld(params, vx, vy, np.ones(len(vx)), fleet, Passengers.from_demand(empty))


def random_world(rng, n=40, side=10_000.0, m=6, levels=2):
    """A dense random fleet: flying agents with targets, agents taking off, idle ones."""
    params = AirParams(flight_levels=levels)
    vx, vy = rng.uniform(0, side, m), rng.uniform(0, side, m)
    kind = rng.choice(3, size=n, p=[0.7, 0.2, 0.1])  # flying, departing, idle
    at = rng.integers(0, m, n)
    x = np.where(kind == 0, rng.uniform(0, side, n), vx[at])
    y = np.where(kind == 0, rng.uniform(0, side, n), vy[at])
    target = np.where(kind == 2, at, (at + 1 + rng.integers(0, m - 1, n)) % m)
    target = np.where(kind == 0, rng.integers(0, m, n), target)
    return scripted_world(vx, vy, x, y, rng.uniform(-np.pi, np.pi, n), target,
                          grounded_at=np.where(kind == 0, -1, at),
                          level=rng.integers(0, levels, n), params=params)


def busy_world(seed=3, n=8, side=15_000.0, passengers=40):
    """n agents at the four corners of a square, Poisson passengers: greedy assignment sends
    several agents to the same passenger, so they fly together."""
    rng = np.random.default_rng(seed)
    vx, vy = np.array([0.0, side, 0.0, side]), np.array([0.0, 0.0, side, side])
    rates = np.full(4, 40.0)
    demand = poisson_demand(rates, passengers, rng)
    fleet = FleetState.grounded(np.arange(n) % 4, vx, vy)
    return AirWorld(PARAMS, vx, vy, rates, fleet, Passengers.from_demand(demand))


class Recorder(TrajectoryPolicy):
    """Wraps a policy; keeps a copy of every joint action it returns."""

    def __init__(self, policy):
        self.policy = policy
        self.name = policy.name
        self.actions = []

    def plan(self, world):
        actions = self.policy.plan(world)
        self.actions.append(copy.deepcopy(actions))
        return actions


class Frozen(AssignmentPolicy):
    """Keeps every target as it is (the trigger rollout's assumption)."""


def run(world, trajectory, max_steps=2000, level=None):
    sim = AirTaxiSim(world, GreedyAssignment(), level or SingleLevel(), trajectory)
    separations = []  # per step: distance of every airborne same-level pair
    for _ in range(max_steps):
        sim.step()
        f = world.fleet
        up = np.flatnonzero(f.flying)
        i, j = np.triu_indices(up.size, 1)
        i, j = up[i], up[j]
        same = f.level[i] == f.level[j]
        separations.append(np.hypot(f.x[i] - f.x[j], f.y[i] - f.y[j])[same])
        if sim.finished:
            break
    return sim, np.concatenate(separations) if separations else np.empty(0)


def mcts(**kwargs):
    return MctsTrajectory(np.random.default_rng(0), **kwargs)


# ----------------------------------------------------------------------------------------------
# Conflict resolution on scripted encounters


def head_on():
    # Each agent flies to the other's vertiport: on the greedy plan they meet 100 m apart.
    return grounded_world([0, 19_900], [0, 0], [0, 1], [0.0, 0.0], [0, 1], [1, 0])


def crossing():
    # Two routes crossing at right angles, flown at the same time.
    return grounded_world([0, 20_000, 10_000, 10_000], [0, 0, -10_000, 10_000], [0, 2],
                          [0.0, 0.0], [0, 2], [1, 3])


def formation():
    # Two agents at one vertiport take passengers to the same destination at the same time.
    return grounded_world([0, 20_000], [0, 0], [0, 0], [0.0, 0.0], [0, 0], [1, 1])


@pytest.mark.parametrize("make", [head_on, crossing, formation])
def test_mcts_keeps_separation_where_greedy_loses_it(make):
    greedy_sim, greedy_sep = run(make(), GreedyTrajectory())
    assert greedy_sim.finished
    assert greedy_sep.min() < NMAC  # greedy flies into a near mid-air collision
    assert greedy_sim.tracker.counts["nmac"] == 1

    policy = mcts()
    sim, sep = run(make(), policy)
    assert sim.finished  # both passengers delivered
    assert sep.min() >= LOS  # measured: 2.1 km head-on, 1.6 km crossing, 1.27 km formation
    assert sim.tracker.counts == {"los": 0, "nmac": 0}
    assert policy.stats["searches"] > 0 and policy.stats["changed"] > 0
    # The detour costs at most two steps on either trip (measured: none, none, one).
    late = sim.world.passengers.dropoff_s - greedy_sim.world.passengers.dropoff_s
    assert late.max() <= 2 * PARAMS.dt_s


def test_without_a_conflict_penalty_the_search_flies_into_the_conflict():
    # The penalties, not some side effect of searching, are what separate the pair.
    _, sep = run(head_on(), mcts(r_los=0.0, r_nmac=0.0))
    assert sep.min() < LOS


@pytest.mark.parametrize("make", [head_on, crossing])
def test_the_nmac_penalty_alone_avoids_the_nmac_only(make):
    # Measured: the pairs then pass 343 m (head-on) and 433 m (crossing) apart.
    _, sep = run(make(), mcts(r_los=0.0))
    assert NMAC <= sep.min() < LOS


def test_one_iteration_keeps_the_greedy_plan_exactly():
    # With one iteration only the first root action (the greedy one) is ever tried.
    greedy = Recorder(GreedyTrajectory())
    run(head_on(), greedy)
    one = Recorder(mcts(iterations=1))
    run(head_on(), one)
    assert one.policy.stats["searches"] > 0
    assert len(one.actions) == len(greedy.actions)
    for a, b in zip(one.actions, greedy.actions, strict=True):
        for name in ("omega", "land", "takeoff", "takeoff_heading"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_the_greedy_action_is_a_root_candidate():
    # Conflicted agents whose greedy actions are none of the discrete ones: turns of +-0.01
    # rad/s (0 and 1, head-on), an orbit escape (2: omega 0 where the plain rule says 0.04; 4
    # flies at it) and takeoffs on a bearing of 0.50 rad (3 and 5 leave one vertiport together).
    # One iteration tries only the first root action, which must be the greedy one.
    world = scripted_world(
        [20_000.0, -20_000.0, 50_000.0, 30_000.0, 50_000.0],
        [0.0, 0.0, 2_000.0, 30_000.0, 41_000.0],
        x=[0, 6_000, 50_000, 30_000, 53_000, 30_000], y=[0, 0, 0, 30_000, 0, 30_000],
        heading=[-0.1, np.pi + 0.1, 0, 0, np.pi, 0],
        target=[0, 1, 2, 4, 1, 4], grounded_at=[-1, -1, -1, 3, -1, 3])
    greedy = greedy_actions(world)
    assert np.allclose(greedy.omega[:2], [0.01, -0.01])
    assert greedy.omega[2] == 0.0 and orbit_trapped(0.0, 0.0, 0.0, 0.0, 2_000.0, PARAMS)
    assert greedy.takeoff[[3, 5]].all()
    assert greedy.takeoff_heading[3] == pytest.approx(math.atan2(11, 20))
    policy = mcts(iterations=1)
    actions = policy.plan(world)
    assert policy.last_searched.tolist() == [0, 1, 2, 3, 4, 5]
    for name in ("omega", "land", "takeoff", "takeoff_heading"):
        np.testing.assert_array_equal(getattr(actions, name), getattr(greedy, name))
    # With the full search the conflicted agents do move off the greedy plan.
    searched = mcts().plan(world)
    assert not np.array_equal(searched.omega[:2], greedy.omega[:2])
    assert searched.takeoff_heading[3] != searched.takeoff_heading[5]


def test_the_tree_lands_when_it_can():
    # Agent 0 is 2.5 km out, so after one straight step it may land; agent 1 reaches the point
    # it would fly on to one step later. Landing in the tree makes straight-then-land the best
    # plan; a tree without the land action would have to turn away (omega +0.04) instead.
    world = scripted_world([2_500.0, 1_800.0], [0.0, -50_000.0], x=[0, 1_800], y=[0, 1_800],
                           heading=[0, -np.pi / 2], target=[0, 1])
    actions = greedy_actions(world)
    roll = joint_rollout(world, actions, DEPTH)
    assert roll.x[2].tolist() == [1_800.0, 1_800.0] and roll.y[2].tolist() == [0.0, 0.0]
    for iterations in (50, 200):
        policy = mcts(iterations=iterations)
        assert policy._search(roll, _Kernel(PARAMS), 0, float(actions.omega[0])) == 0.0


def test_agents_out_of_conflict_get_exactly_the_greedy_action():
    world = scripted_world(
        [0.0, 30_000.0, 60_000.0, 50_000.0, 0.0], [0.0, 0.0, 0.0, 32_000.0, 40_000.0],
        x=[12_000, 18_000, 45_000, 50_000, 0, 60_000, 58_800],
        y=[0, 0, 20_000, 30_000, 40_000, 0, 0],
        heading=[0, np.pi, 1.0, 0, 0, 0, 0],
        # 0 <-> 1 head-on 6 km apart; 2 alone; 3 orbit-trapped (its target 2 km abeam);
        # 4 takes off from vertiport 4; 5 idle at vertiport 2; 6 lands there now.
        target=[1, 0, 1, 3, 2, 2, 2],
        grounded_at=[-1, -1, -1, -1, 4, 2, -1])
    f = world.fleet
    assert orbit_trapped(f.x[3], f.y[3], f.heading[3], 50_000.0, 32_000.0, PARAMS)
    greedy = greedy_actions(world)
    assert greedy.omega[3] == 0.0 and greedy.takeoff[4] and greedy.land[6]

    policy = mcts()
    actions = policy.plan(world)
    assert policy.last_searched.tolist() == [0, 1]
    others = np.arange(2, f.n)
    for name in ("omega", "land", "takeoff", "takeoff_heading"):
        np.testing.assert_array_equal(getattr(actions, name)[others],
                                      getattr(greedy, name)[others])
    # The pair: greedy closes to within LOS in three steps; the search turns at least one away.
    assert not np.array_equal(actions.omega[:2], greedy.omega[:2])
    assert set(np.round(actions.omega[:2], 12)) <= {0.0, 0.04, -0.04, *greedy.omega[:2]}


def test_no_conflict_means_the_greedy_plan_everywhere():
    rng = np.random.default_rng(5)
    side, n = 200_000.0, 12
    # Agents on a coarse grid, 30 km apart, so nobody comes near anybody within 60 s.
    gx, gy = np.meshgrid(np.arange(4) * 30_000.0, np.arange(3) * 30_000.0)
    world = scripted_world(rng.uniform(0, side, 5), rng.uniform(0, side, 5), gx.ravel(),
                           gy.ravel(), rng.uniform(-np.pi, np.pi, n), rng.integers(0, 5, n))
    greedy = greedy_actions(world)
    policy = mcts()
    actions = policy.plan(world)
    assert policy.stats["searches"] == 0 and policy.stats["steps"] == 1
    for name in ("omega", "land", "takeoff", "takeoff_heading"):
        np.testing.assert_array_equal(getattr(actions, name), getattr(greedy, name))


def test_takeoff_headings_come_from_the_paper_set_or_greedy():
    policy = Recorder(mcts())
    run(formation(), policy)
    first = policy.actions[0]
    assert first.takeoff.tolist() == [True, True]
    greedy_heading = bearing(0.0, 0.0, 20_000.0, 0.0)
    allowed = {greedy_heading, *TAKEOFF_HEADINGS}
    assert set(first.takeoff_heading.tolist()) <= allowed
    assert first.takeoff_heading[0] != first.takeoff_heading[1]  # they leave apart


# ----------------------------------------------------------------------------------------------
# Runs: determinism, delivery


def test_same_seed_same_actions_over_a_run():
    runs = []
    for _ in range(2):
        rng = np.random.default_rng(11)
        before = copy.deepcopy(rng.bit_generator.state)
        policy = Recorder(MctsTrajectory(rng))
        run(busy_world(), policy, max_steps=60)
        assert rng.bit_generator.state == before  # the search draws nothing
        runs.append(policy)
    a, b = runs
    assert a.policy.stats["searches"] > 0
    assert a.policy.stats == b.policy.stats
    assert len(a.actions) == len(b.actions) == 60
    for x, y in zip(a.actions, b.actions, strict=True):
        for name in ("omega", "land", "takeoff", "takeoff_heading"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))


def test_a_second_pass_searches_everyone_again():
    one, two = mcts(), mcts(passes=2)
    run(busy_world(), one, max_steps=30)
    run(busy_world(), two, max_steps=30)
    assert one.stats["searches"] == one.stats["conflicted"] > 0
    assert two.stats["searches"] == 2 * two.stats["conflicted"]


def test_a_busy_run_delivers_everyone_with_fewer_conflicts():
    greedy_sim, _ = run(busy_world(), GreedyTrajectory())
    policy = mcts()
    sim, _ = run(busy_world(), policy)
    assert sim.finished
    assert np.all(sim.world.passengers.state == DELIVERED)
    assert policy.stats["searches"] > 0
    # Measured: greedy 38 LOS / 5 NMAC encounters, mcts none; finished 20 s later.
    assert greedy_sim.tracker.counts["los"] >= 10
    assert sim.tracker.counts["los"] <= greedy_sim.tracker.counts["los"] // 5
    assert sim.tracker.counts["nmac"] == 0
    assert sim.world.t <= 1.1 * greedy_sim.world.t


# ----------------------------------------------------------------------------------------------
# The trigger rollout and the neighbourhood against the simulator


def sim_samples(world, trajectory, steps, level=None):
    """Positions, levels and airborne masks after each of ``steps`` real simulator steps."""
    world = copy.deepcopy(world)
    sim = AirTaxiSim(world, Frozen(), level or SingleLevel(), trajectory)
    out = []
    for _ in range(steps):
        sim.step()
        f = world.fleet
        out.append((f.x.copy(), f.y.copy(), f.level.copy(), f.flying.copy()))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_rollout_is_the_simulator_flying_greedy(seed):
    world = random_world(np.random.default_rng(seed), levels=1)
    steps = 6
    roll = joint_rollout(world, greedy_actions(world), steps)
    samples = sim_samples(world, GreedyTrajectory(), steps)
    a = roll.agents
    for k, (x, y, _, up) in enumerate(samples, start=1):
        np.testing.assert_array_equal(roll.airborne[k], up[a])
        assert not up[np.setdiff1d(np.arange(world.fleet.n), a)].any()  # nobody else flies
        np.testing.assert_array_equal(roll.x[k][up[a]], x[a][up[a]])
        np.testing.assert_array_equal(roll.y[k][up[a]], y[a][up[a]])
    # The trigger: exactly the agents with a loss of separation in those samples.
    expected = set()
    for x, y, level, up in samples:
        idx = np.flatnonzero(up)
        i, j = np.triu_indices(idx.size, 1)
        i, j = idx[i], idx[j]
        hit = (np.hypot(x[i] - x[j], y[i] - y[j]) < LOS) & (level[i] == level[j])
        expected |= set(i[hit].tolist()) | set(j[hit].tolist())
    got = roll.agents[roll.conflicted(steps)]
    assert expected and set(got.tolist()) == expected


class RandomFor(TrajectoryPolicy):
    """Greedy for everyone but ``agent``, which turns (or takes off) at random and never lands."""

    def __init__(self, agent, rng):
        self.agent, self.rng = agent, rng

    def plan(self, world):
        actions = greedy_actions(world)
        a = self.agent
        if world.fleet.flying[a]:
            actions.omega[a] = self.rng.uniform(-1.0, 1.0) * world.params.omega_max_rad_s
            actions.land[a] = False
        else:
            actions.takeoff_heading[a] = self.rng.uniform(-np.pi, np.pi)
        return actions


@pytest.mark.parametrize("seed", range(3))
def test_neighbourhood_holds_everyone_who_can_come_within_los(seed):
    rng = np.random.default_rng(100 + seed)
    world = random_world(rng)
    roll = joint_rollout(world, greedy_actions(world), DEPTH)
    found = smaller = 0
    for li, agent in enumerate(roll.agents.tolist()):
        near = set(roll.agents[roll.neighbours(li, DEPTH)].tolist())
        compatible = [j for j in range(len(roll)) if j != li and
                      (roll.level[j] == roll.level[li] or min(roll.level[j], roll.level[li]) < 0)]
        smaller += len(near) < len(compatible)
        for trial in range(3):
            policy = RandomFor(agent, np.random.default_rng([seed, agent, trial]))
            samples = sim_samples(world, policy, DEPTH, level=RandomLevel(rng))
            for x, y, level, up in samples:
                if not up[agent]:
                    continue
                close = up & (level == level[agent]) & (np.hypot(x - x[agent], y - y[agent]) < LOS)
                close[agent] = False
                hits = set(np.flatnonzero(close).tolist())
                assert hits <= near, (agent, hits - near)
                found += len(hits)
    assert found > 20  # the brute force does find encounters ...
    assert smaller > 0  # ... and the neighbourhood does leave agents out


def test_neighbourhood_radius_is_tight_head_on():
    # Two agents straight at each other meet after DEPTH steps at exactly LOS -/+ 10 m.
    for gap, inside in ((-10.0, True), (10.0, False)):
        d = LOS + 2 * DEPTH * STEP + gap
        world = scripted_world([-100_000.0, 100_000.0], [0.0, 0.0], [0.0, d], [0.0, 0.0],
                               [0.0, np.pi], [1, 0])
        roll = joint_rollout(world, greedy_actions(world), DEPTH)
        gap_now = np.hypot(roll.x[DEPTH, 1] - roll.x[DEPTH, 0], roll.y[DEPTH, 1] - roll.y[DEPTH, 0])
        assert bool(gap_now < LOS) == inside
        assert roll.neighbours(0, DEPTH).tolist() == ([1] if inside else [])


def test_departing_agents_count_on_every_level():
    world = scripted_world([0.0, 20_000.0], [0.0, 0.0], [0.0, 2_000.0], [0.0, 0.0],
                           [0.0, np.pi], [1, 0], grounded_at=[0, -1], level=[0, 1],
                           params=AirParams(flight_levels=2))
    roll = joint_rollout(world, greedy_actions(world), DEPTH)
    assert roll.level.tolist() == [-1, 1]
    assert roll.neighbours(0, DEPTH).tolist() == [1]
    assert roll.conflicted(1).tolist() == [0, 1]


@pytest.mark.parametrize("seed", range(3))
def test_refly_with_the_greedy_action_reproduces_the_rollout(seed):
    world = random_world(np.random.default_rng(seed))
    actions = greedy_actions(world)
    roll = joint_rollout(world, actions, 8)
    reference = JointRollout(world, actions, 8)
    for li, agent in enumerate(roll.agents.tolist()):
        if roll.departing[li]:
            roll.refly(li, heading=float(actions.takeoff_heading[agent]))
        else:
            roll.refly(li, omega=float(actions.omega[agent]))
    np.testing.assert_array_equal(roll.airborne, reference.airborne)
    up = reference.airborne
    np.testing.assert_allclose(roll.x[up], reference.x[up], rtol=0, atol=1e-6)
    np.testing.assert_allclose(roll.y[up], reference.y[up], rtol=0, atol=1e-6)


def test_scalar_greedy_kernel_matches_greedy_omega():
    rng = np.random.default_rng(8)
    n = 4000
    world = scripted_world(rng.uniform(-3000, 3000, n), rng.uniform(-3000, 3000, n),
                           np.zeros(n), np.zeros(n), rng.uniform(-np.pi, np.pi, n),
                           np.arange(n))
    expected = greedy_omega(world, np.arange(n))
    kernel = _Kernel(PARAMS)
    got = [kernel.greedy(0.0, 0.0, h, tx, ty) for h, tx, ty in
           zip(world.fleet.heading, world.vertiport_x, world.vertiport_y, strict=True)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    f = world.fleet
    trapped = orbit_trapped(f.x, f.y, f.heading, world.vertiport_x, world.vertiport_y, PARAMS)
    assert trapped.sum() > 100  # the escape branch is exercised


# ----------------------------------------------------------------------------------------------
# Construction


def test_from_settings_reads_the_control_keys():
    policy = MctsTrajectory.from_settings(
        {"mcts_lookahead_s": 65.0, "mcts_iterations": 7, "mcts_depth": 2}, np.random.default_rng())
    assert (policy.iterations, policy.depth, policy.lookahead_s) == (7, 2, 65.0)
    assert policy.lookahead_steps(PARAMS) == 7  # rounded up
    assert MctsTrajectory(np.random.default_rng()).lookahead_steps(PARAMS) == 6
    assert policy.name == "mcts"


@pytest.mark.parametrize("kwargs", [
    {"iterations": 0}, {"depth": 0}, {"depth": 2.0}, {"passes": 0}, {"lookahead_s": 0.0},
    {"lookahead_s": math.inf}, {"exploration": -1.0}, {"discount": 0.0}, {"discount": 1.5},
    {"r_los": math.nan}, {"r_land": math.inf}, {"iterations": True},
])
def test_bad_settings_are_rejected(kwargs):
    with pytest.raises(ValueError):
        MctsTrajectory(np.random.default_rng(), **kwargs)


def test_rng_must_be_a_generator():
    with pytest.raises(ValueError, match="Generator"):
        MctsTrajectory(np.random.RandomState(0))


# ----------------------------------------------------------------------------------------------
# Conflicts between samples (control.mcts_conflict_check = "continuous")


def test_the_trigger_can_see_a_pass_between_samples():
    from atnp_sumo.air.policy import Actions
    from atnp_sumo.control.mcts import JointRollout

    # Head-on 500 m abeam, 1,030 m apart at both samples of the step where they pass.
    w = grounded_world([0, 30_000], [0, 500], [0, 1], [0.0, 0.0], [0, 1], [1, 0])
    f = w.fleet
    f.grounded_at[:] = -1
    f.x[:] = [10_000.0, 10_900.0]
    f.y[:] = [0.0, 500.0]
    f.heading[:] = [0.0, np.pi]
    f.target[:] = [1, 0]
    roll = JointRollout(w, Actions.idle(2), 3)
    assert roll.conflicted(3).tolist() == []
    assert roll.conflicted(3, continuous=True).tolist() == [0, 1]


def test_continuous_checks_cut_the_conflicts_that_samples_hide():
    from atnp_sumo.control.mcts import JointRollout
    from atnp_sumo.control.trajectory import greedy_actions

    # On one rollout the continuous trigger flags everyone the sampled one does, and more.
    w = busy_world()
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    more = 0
    for _ in range(40):
        sim.step()
        roll = JointRollout(w, greedy_actions(w), 6)
        at_samples, between = set(roll.conflicted(6).tolist()), set(
            roll.conflicted(6, continuous=True).tolist())
        assert at_samples <= between
        more += len(between - at_samples)
    assert more > 0
    sampled_policy, swept_policy = mcts(), mcts(conflict_check="continuous")
    sampled, _ = run(busy_world(), sampled_policy)
    swept, _ = run(busy_world(), swept_policy)
    assert sampled.finished and swept.finished
    # The metric counts in continuous time: the planner that checks the same way does better.
    assert swept.tracker.counts["los"] <= sampled.tracker.counts["los"]
    assert swept.tracker.counts["nmac"] == 0


def test_conflict_check_is_checked():
    with pytest.raises(ValueError, match="conflict_check"):
        mcts(conflict_check="sometimes")


class IgnoresLeaving(TrajectoryPolicy):
    """MCTS planned as before the levels moved ahead of the plan: every departure searched."""

    def __init__(self, policy):
        self.policy = policy
        self.name = policy.name

    def plan(self, world):
        return self.policy.plan(world)


def _searched_and_held(wrap):
    """Per step of a crowded run with a strict meter: the grounded agents MCTS searched, and
    which of them took off or were held."""
    from atnp_sumo.control.holding import HoldingLevel, MeteredHold

    world = busy_world(seed=5, n=24, side=8_000.0, passengers=120)
    policy = MctsTrajectory(np.random.default_rng(0))
    levels = HoldingLevel(SingleLevel(), MeteredHold(capacity=1, max_hold_s=math.inf))
    sim = AirTaxiSim(world, GreedyAssignment(), levels, wrap(policy))
    searched_held = searched_left = held_total = 0
    for _ in range(150):
        sim.begin()
        sim.assign()
        sim.clear()
        grounded = world.fleet.grounded_at >= 0
        actions = sim.plan()
        searched = policy.last_searched[grounded[policy.last_searched]]
        report = sim.finish(actions)
        searched_held += np.isin(searched, report.held).sum()
        searched_left += np.isin(searched, report.took_off).sum()
        held_total += report.held.size
        if sim.finished:
            break
    return searched_held, searched_left, held_total


def test_a_departure_held_on_the_ground_is_never_searched():
    held, left, total = _searched_and_held(lambda policy: policy)
    assert total > 50  # the meter holds many departures in this crowd
    assert left > 0  # departures that leave are searched
    assert held == 0
    # planned as before (every departure, then the hold), the same crowd searches held ones
    held_before, _, _ = _searched_and_held(IgnoresLeaving)
    assert held_before > 0
