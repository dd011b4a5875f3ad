"""Wind: the air-mass drift, the crab angle of the greedy plan, the planners' predictions in the
same wind, the scenario keys, and calm air as the paper's model to the last bit."""

import copy

import numpy as np
import pytest
from test_mcts import (
    LOS,
    RandomFor,
    Recorder,
    busy_world,
    joint_rollout,
    random_world,
    run,
    scripted_world,
    sim_samples,
)

from atnp_sumo.air.kinematics import advance, crab_angle, greedy_turn_rate
from atnp_sumo.air.wind import Wind, wind_from_scenario
from atnp_sumo.air.world import AirParams
from atnp_sumo.config import parse_scenario
from atnp_sumo.control import mcts_kernel
from atnp_sumo.control.density import predict
from atnp_sumo.control.mcts import DEPTH, MctsTrajectory, _Kernel
from atnp_sumo.control.trajectory import GreedyTrajectory, greedy_actions
from atnp_sumo.errors import InputError

V = AirParams().speed_m_s


def steady(speed, from_deg, levels=1):
    return Wind(np.full((1, levels), float(speed)), np.array([float(from_deg)]))


def test_meteorological_direction():
    # A westerly (from 270) blows toward the east (+x); a northerly toward the south (-y).
    wx, wy = steady(10, 270).velocity(0.0, [0])
    assert wx[0] == pytest.approx(10.0) and wy[0] == pytest.approx(0.0, abs=1e-12)
    wx, wy = steady(10, 0).velocity(0.0, [0])
    assert wx[0] == pytest.approx(0.0, abs=1e-12) and wy[0] == pytest.approx(-10.0)


def test_advance_adds_the_wind_drift():
    x, y, h = np.array([0.0, 5.0]), np.array([0.0, -3.0]), np.array([0.3, -2.0])
    kw = {"speed": V, "dt": 10.0, "omega_max": 0.04}
    calm = advance(x, y, h, 0.01, **kw)
    windy = advance(x, y, h, 0.01, wind=(np.array([3.0, -4.0]), np.array([1.0, 2.0])), **kw)
    np.testing.assert_allclose(windy[0] - calm[0], [30.0, -40.0], atol=1e-9)
    np.testing.assert_allclose(windy[1] - calm[1], [10.0, 20.0], atol=1e-9)
    np.testing.assert_array_equal(windy[2], calm[2])  # the heading is the air's


@pytest.mark.parametrize("from_deg", [0.0, 90.0, 180.0, 233.0])
def test_the_crab_angle_points_the_ground_velocity_at_the_target(from_deg):
    rng = np.random.default_rng(int(from_deg))
    track = rng.uniform(-np.pi, np.pi, 500)
    wx, wy = steady(25.0, from_deg).velocity(0.0, np.zeros(500, int))
    heading = track + crab_angle(track, (wx, wy), V)
    gx, gy = V * np.cos(heading) + wx, V * np.sin(heading) + wy
    np.testing.assert_allclose(np.arctan2(gy, gx), track, atol=1e-12)
    # the ground speed is v cos(crab) plus the wind along the track
    along = wx * np.cos(track) + wy * np.sin(track)
    np.testing.assert_allclose(np.hypot(gx, gy), V * np.cos(heading - track) + along,
                               atol=1e-9)


def fly_greedy(world, steps=200):
    """Flies the world's agents on the greedy plan in the simulator until they land."""
    samples = sim_samples(world, GreedyTrajectory(), steps)
    return samples


@pytest.mark.parametrize("from_deg", [0.0, 180.0])
def test_a_crosswind_flight_keeps_its_ground_track_and_lands(from_deg):
    # East from (0, 0) to (40 km, 0) in a 20 m/s wind from the north or the south.
    world = scripted_world([0.0, 40_000.0], [0.0, 0.0], [0.0], [0.0], [0.0], [1],
                           grounded_at=[0])
    world.wind = steady(20.0, from_deg)
    samples = fly_greedy(world, 80)
    ys = np.array([s[1][0] for s in samples if s[3][0]])
    # The takeoff step crabs already, so the track never strays more than a rounding error.
    assert np.abs(ys).max() < 1e-6
    assert not samples[-1][3][0]  # landed


@pytest.mark.parametrize("from_deg", [0.0, 180.0])
def test_a_take_off_roll_crabs_too(from_deg):
    # With vertiport operations a departure first holds its pad for the take-off roll; the
    # heading it then leaves on is crabbed into the wind like any other take-off.
    from test_mcts import grounded_world

    from atnp_sumo.air.operations import Operations, OpsParams

    world = grounded_world([0.0, 40_000.0], [0.0, 0.0], [0], [0.0], [0], [1])
    world.ops = Operations(OpsParams(takeoff_s=60.0), 1, 2, 10.0, grounded_at=np.array([0]))
    world.wind = steady(20.0, from_deg)
    samples = fly_greedy(world, 120)
    ys = np.array([s[1][0] for s in samples if s[3][0]])
    assert len(ys) > 10
    assert np.abs(ys).max() < 1e-6  # the ground track stays on the line to the target


@pytest.mark.parametrize("from_deg, faster", [(270.0, True), (90.0, False)])
def test_tail_and_head_winds_change_the_flight_time_by_the_ground_speed(from_deg, faster):
    def airborne_steps(wind):
        world = scripted_world([0.0, 45_000.0], [0.0, 0.0], [0.0], [0.0], [0.0], [1],
                               grounded_at=[0])
        world.wind = wind
        return sum(s[3][0] for s in fly_greedy(world, 200))

    calm, windy = airborne_steps(None), airborne_steps(steady(20.0, from_deg))
    ground = V + (20.0 if faster else -20.0)
    # (D - d_land) flown at the ground speed, give or take a step
    expected = (45_000.0 - 1700.0) / (ground * 10.0)
    assert abs(windy - expected) <= 1.5
    assert (windy < calm) == faster


def test_landing_is_tested_on_the_ground_position():
    # 2,650 m short of the target: a calm step leaves it 1,750 m away (no landing yet), a 10 m/s
    # tailwind step 1,650 m away, within d_land (1,700 m): it lands one step earlier.
    def flying_after(wind):
        world = scripted_world([0.0, 10_000.0], [0.0, 0.0], [7_350.0], [0.0], [0.0], [1])
        world.wind = wind
        return [bool(up[0]) for _, _, _, up in sim_samples(world, GreedyTrajectory(), 3)]

    assert flying_after(None) == [True, True, False]
    assert flying_after(steady(10.0, 270.0)) == [True, False, False]


def zero_wind(levels=1):
    return Wind(np.zeros((1, levels)), np.array([270.0]))


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_a_zero_wind_through_the_wind_code_is_calm_to_the_last_bit(engine):
    # wind_from_scenario never builds a calm Wind, but if the wind code ran with zeros it must
    # change nothing: the same actions, positions and encounters as calm air.
    runs = []
    for wind in (None, zero_wind()):
        world = busy_world(n=12, passengers=60)
        world.wind = wind
        policy = Recorder(MctsTrajectory(np.random.default_rng(0), engine=engine))
        sim, separations = run(world, policy, max_steps=300)
        runs.append((policy, sim, separations, world))
    (a, sim_a, sep_a, wa), (b, sim_b, sep_b, wb) = runs
    assert a.policy.stats == b.policy.stats and a.policy.stats["changed"] > 0
    for x, y in zip(a.actions, b.actions, strict=True):
        for name in ("omega", "land", "takeoff", "takeoff_heading"):
            np.testing.assert_array_equal(getattr(x, name), getattr(y, name))
    np.testing.assert_array_equal(sep_a, sep_b)
    np.testing.assert_array_equal(wa.fleet.x, wb.fleet.x)
    # (a windy step measures its ground distance from the positions: equal to rounding)
    np.testing.assert_allclose(wa.flown_m, wb.flown_m, rtol=1e-12)
    assert sim_a.tracker.counts == sim_b.tracker.counts


def windy_random_world(seed, n=60, side=12_000.0, levels=2):
    world = random_world(np.random.default_rng(seed), n=n, side=side, levels=levels)
    rng = np.random.default_rng(1000 + seed)
    world.wind = Wind(rng.uniform(5.0, 30.0, (1, levels)), np.array([rng.uniform(0, 360)]))
    return world


@pytest.mark.parametrize("seed", range(4))
def test_a_windy_plan_is_the_reference_plan_bit_for_bit(seed):
    world = windy_random_world(seed)
    plans = {}
    for engine in ("compiled", "reference"):
        policy = MctsTrajectory(np.random.default_rng(0), engine=engine)
        plans[engine] = (policy.plan(copy.deepcopy(world)), policy.stats)
    (ours, our_stats), (theirs, their_stats) = plans["compiled"], plans["reference"]
    assert our_stats == their_stats and their_stats["searches"] > 0
    for name in ("omega", "land", "takeoff", "takeoff_heading"):
        np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))


def test_the_compiled_greedy_turn_crabs_like_the_reference():
    kernel = _Kernel(AirParams())
    rng = np.random.default_rng(5)
    for _ in range(5_000):
        x, y, tx, ty = rng.uniform(-5000, 5000, 4)
        h = rng.uniform(-4, 4)
        wdx, wdy = rng.uniform(-300, 300, 2)
        ours = mcts_kernel.greedy_turn(x, y, h, tx, ty, kernel.dt, kernel.omega_max,
                                       kernel.radius, kernel.half_turn, kernel.trap, wdx, wdy,
                                       kernel.step_m)
        assert ours == kernel.greedy(x, y, h, tx, ty, wdx, wdy)


def test_the_scalar_crab_is_the_vectorised_one():
    rng = np.random.default_rng(6)
    n = 3000
    x, y, tx, ty = (rng.uniform(-20_000, 20_000, n) for _ in range(4))
    h = rng.uniform(-np.pi, np.pi, n)
    wx, wy = rng.uniform(-30, 30, n), rng.uniform(-30, 30, n)
    expected = greedy_turn_rate(x, y, h, tx, ty, omega_max=0.04, dt=10.0, wind=(wx, wy),
                                speed=V)
    kernel = _Kernel(AirParams())
    kernel.trap = 0.0  # compare the turn itself, not the orbit escape
    got = [kernel.greedy(*args) for args in zip(x, y, h, tx, ty, wx * 10.0, wy * 10.0,
                                                  strict=True)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(2))
def test_the_windy_rollout_is_the_windy_simulator(seed):
    world = windy_random_world(seed, n=40, side=10_000.0, levels=1)
    steps = 6
    roll = joint_rollout(world, greedy_actions(world), steps)
    samples = sim_samples(world, GreedyTrajectory(), steps)
    a = roll.agents
    for k, (x, y, _, up) in enumerate(samples, start=1):
        np.testing.assert_array_equal(roll.airborne[k], up[a])
        np.testing.assert_allclose(roll.x[k][up[a]], x[a][up[a]], rtol=0, atol=1e-6)
        np.testing.assert_allclose(roll.y[k][up[a]], y[a][up[a]], rtol=0, atol=1e-6)


def test_density_predictions_fly_in_the_wind():
    world = scripted_world([0.0, 60_000.0], [0.0, 0.0], [0.0], [0.0], [0.0], [1],
                           grounded_at=[0])
    calm = predict(world, [0], 5).positions[:, 0]
    world.wind = steady(20.0, 270.0)  # a tailwind: 110 m/s over the ground
    windy = predict(world, [0], 5).positions[:, 0]
    np.testing.assert_allclose(calm[:, 0], 900.0 * np.arange(1, 6), atol=1e-6)
    np.testing.assert_allclose(windy[:, 0], 1100.0 * np.arange(1, 6), atol=1e-6)


@pytest.mark.parametrize("seed", range(2))
def test_the_windy_neighbourhood_holds_everyone_who_can_come_within_los(seed):
    # Two levels with different winds: the neighbourhood must allow for the drift.
    rng = np.random.default_rng(200 + seed)
    world = random_world(rng)
    world.wind = Wind(np.array([[5.0, 40.0]]), np.array([90.0]))
    roll = joint_rollout(world, greedy_actions(world), DEPTH)
    found = 0
    for li, agent in enumerate(roll.agents.tolist()[:15]):
        near = set(roll.agents[roll.neighbours(li, DEPTH)].tolist())
        policy = RandomFor(agent, np.random.default_rng([seed, agent]))
        for x, y, level, up in sim_samples(world, policy, DEPTH):
            if not up[agent]:
                continue
            close = up & (level == level[agent]) & (np.hypot(x - x[agent], y - y[agent]) < LOS)
            close[agent] = False
            hits = set(np.flatnonzero(close).tolist())
            assert hits <= near, (agent, hits - near)
            found += len(hits)
    assert found > 0


# ----------------------------------------------------------------------------------------------
# Scenario keys


def scenario(tmp_path, **wind):
    data = {"region": "nyc", "air": {"flight_levels": 2}, "wind": wind}
    return parse_scenario(data, source=tmp_path / "scenario.toml", directory=tmp_path)


def test_calm_is_no_wind_and_the_default(tmp_path):
    assert wind_from_scenario(scenario(tmp_path)) is None
    assert wind_from_scenario(scenario(tmp_path, speed_m_s=0.0, from_deg=90.0)) is None
    assert wind_from_scenario(scenario(tmp_path, level_speeds_m_s=[0, 0])) is None


def test_per_level_speeds(tmp_path):
    wind = wind_from_scenario(scenario(tmp_path, level_speeds_m_s=[5, 15.5], from_deg=180))
    wx, wy = wind.velocity(0.0, [0, 1, -1])
    np.testing.assert_allclose(wy, [5.0, 15.5, 5.0])  # from the south: toward +y
    np.testing.assert_allclose(wx, 0.0, atol=1e-12)


def test_an_hourly_csv_follows_the_runs_clock(tmp_path):
    rows = ["hour,speed_m_s,from_deg"] + [f"{h},{h},90" for h in range(24)]
    (tmp_path / "wind.csv").write_text("\n".join(rows) + "\n")
    data = {"region": "nyc", "wind": {"hourly_csv": "wind.csv"}, "demand": {"start_hour": 22}}
    s = parse_scenario(data, source=tmp_path / "scenario.toml", directory=tmp_path)
    wind = wind_from_scenario(s)
    for t, hour in ((0.0, 22), (3599.0, 22), (3600.0, 23), (7200.0, 0), (3 * 3600.0, 1)):
        wx, _ = wind.velocity(t, [0])
        assert wx[0] == pytest.approx(-hour)  # from the east: toward -x


@pytest.mark.parametrize("wind, message", [
    ({"speed_m_s": 45.0}, "airspeed"),
    ({"level_speeds_m_s": [1.0]}, "one speed per flight level"),
    ({"level_speeds_m_s": [1.0, "x"]}, "list of numbers"),
    ({"level_speeds_m_s": [1.0, -2.0]}, "within"),
    ({"hourly_csv": "missing.csv"}, "not found"),
    ({"from_deg": 400.0}, "<= 360"),
])
def test_bad_wind_is_refused_with_the_key(tmp_path, wind, message):
    with pytest.raises(InputError, match=message):
        wind_from_scenario(scenario(tmp_path, **wind))


def test_a_malformed_hourly_csv_is_refused(tmp_path):
    (tmp_path / "wind.csv").write_text("hour,speed_m_s,from_deg\n0,5,90\n")
    with pytest.raises(InputError, match="each hour"):
        wind_from_scenario(scenario(tmp_path, hourly_csv="wind.csv"))


# ----------------------------------------------------------------------------------------------
# Energy in a wind


def test_energy_is_paid_per_air_kilometre():
    # One passenger 45 km east; no take-off or landing energy: what is used is the cruise,
    # v dt = 900 m of air (0.54 kWh) a step whatever the wind, so a headwind leg costs more.
    from test_mcts import grounded_world

    from atnp_sumo.air.operations import Operations, OpsParams

    energy = {}
    for name, wind in (("calm", None), ("head", steady(20.0, 90.0)),
                       ("tail", steady(20.0, 270.0))):
        world = grounded_world([0.0, 45_000.0], [0.0, 0.0], [0], [0.0], [0], [1])
        world.ops = Operations(OpsParams(battery_kwh=144.0, takeoff_kwh=0.0, landing_kwh=0.0),
                               1, 2, 10.0, grounded_at=np.array([0]))
        world.wind = wind
        sim, _ = run(world, GreedyTrajectory(), max_steps=200)
        assert sim.finished
        airborne_steps = round(world.passengers.dropoff_s[0] - world.passengers.pickup_s[0]) // 10
        energy[name] = float(world.ops.used_kwh[0])
        # every step but the landing one flies 900 m of air; the landing step covers its gap
        # (under 1.7 km) at its ground speed: at most 1.7 km x v / (v - w) of air
        landing = energy[name] - (airborne_steps - 1) * 0.54
        assert 0.0 < landing < 1.7 * 0.6 * 90.0 / 70.0
    assert energy["head"] > energy["calm"] > energy["tail"]


def test_energy_checks_plan_into_the_strongest_wind():
    from atnp_sumo.air.operations import Operations, OpsParams

    ops = Operations(OpsParams(battery_kwh=144.0), 1, 2, 10.0, grounded_at=np.array([0]))
    calm = float(ops.arrival_kwh(20_000.0))
    ops.headwind_factor = 90.0 / (90.0 - 20.0)
    windy = float(ops.arrival_kwh(20_000.0))
    p = ops.params
    cruise = p.cruise_kwh_per_km * p.energy_margin * 20.0
    assert windy - calm == pytest.approx(cruise * (90.0 / 70.0 - 1.0))
