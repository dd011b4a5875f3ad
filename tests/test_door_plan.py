"""Door-to-door planning and bookkeeping, against brute force and hand-computed cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.world import CANCELLED, DELIVERED, FUTURE, WAITING, Passengers
from atnp_sumo.maps.doors import draw_points
from atnp_sumo.maps.population import PopulationGrid
from atnp_sumo.runs.door import break_even_m, door_summary
from atnp_sumo.sumo.doorplan import choose_vertiports, leg_estimate


@pytest.mark.parametrize("seed", range(5))
def test_vertiport_choice_is_the_cheapest_distinct_pair_by_enumeration(seed):
    rng = np.random.default_rng(seed)
    p, m = 30, 5
    access = rng.uniform(0, 1000, (p, m))
    egress = rng.uniform(0, 1000, (p, m))
    flight = rng.uniform(100, 500, (m, m))
    access[rng.random((p, m)) < 0.3] = np.inf  # some vertiports out of reach
    access[0] = np.inf  # traveller 0 reaches none
    egress[1, :] = np.inf
    egress[1, 2] = 5.0  # traveller 1 can only end at vertiport 2
    o, d, estimate = choose_vertiports(access, flight, egress)
    for k in range(p):
        best, pair = np.inf, (-1, -1)
        for a, b in itertools.product(range(m), range(m)):
            if a != b and access[k, a] + flight[a, b] + egress[k, b] < best:
                best, pair = access[k, a] + flight[a, b] + egress[k, b], (a, b)
        assert (o[k], d[k]) == pair
        assert estimate[k] == best or (np.isinf(best) and np.isinf(estimate[k]))
    assert o[0] == d[0] == -1
    assert d[1] == 2 or o[1] == -1


def test_a_leg_is_walked_up_to_the_limit_and_ridden_beyond():
    distance = np.array([0.0, 999.0, 1000.0, 1001.0, 5000.0])
    drive = np.array([1.0, 80.0, 80.0, 81.0, 400.0])
    time_s, walked = leg_estimate(distance, drive, 1000.0)
    assert walked.tolist() == [True, True, True, False, False]
    assert time_s[1] == pytest.approx(999.0 / 1.3) and time_s[3] == 81.0


def test_door_points_follow_the_population():
    people = np.zeros((4, 5))
    people[1, 2] = 300.0
    people[3, 0] = 100.0
    grid = PopulationGrid(people, 1000.0, x0=500.0, y0=-200.0)
    x, y = draw_points(grid, 20_000, np.random.default_rng(1))
    row, col = grid.cell_of(x, y)
    assert set(zip(row.tolist(), col.tolist(), strict=True)) == {(1, 2), (3, 0)}
    share = np.mean((row == 1) & (col == 2))
    assert share == pytest.approx(0.75, abs=0.015)
    inside = x[(row == 1) & (col == 2)] - (500.0 + 2000.0)
    assert inside.min() >= 0 and inside.max() < 1000 and inside.std() == pytest.approx(
        1000 / np.sqrt(12), rel=0.05)  # uniform inside the cell
    with pytest.raises(ValueError, match="nobody"):
        draw_points(grid.with_people(np.zeros((4, 5))), 3, np.random.default_rng(1))


def _future(p: int) -> Passengers:
    return Passengers.from_demand(Demand(np.full(p, np.inf), np.arange(p) % 3,
                                         (np.arange(p) + 1) % 3))


def test_passengers_told_during_the_run_take_the_next_slot_in_arrival_order():
    pax = _future(5)
    origins = pax.origin.copy()
    assert pax.arrive(3, 10.0) == 0  # passenger of slot 3 arrives first
    assert pax.time_s[0] == 10.0 and pax.origin[0] == origins[3] and pax.origin[3] == origins[0]
    assert pax.arrive(3, 10.0) == 1  # slot 3 now holds the first slot's passenger
    assert pax.time_s[:2].tolist() == [10.0, 10.0]
    with pytest.raises(ValueError, match="before the last"):
        pax.arrive(4, 9.0)
    with pytest.raises(ValueError, match="not a future"):
        pax.arrive(0, 20.0)
    assert np.all(np.diff(pax.time_s[: pax.arrived]) >= 0)


def test_a_cancelled_passenger_never_arrives_and_the_run_does_not_wait():
    pax = _future(3)
    pax.cancel(1)
    assert pax.state.tolist() == [FUTURE, CANCELLED, FUTURE]
    # the next arrival's free slot holds... the first slot; a cancelled one moves with its row
    assert pax.arrive(2, 5.0) == 0
    assert pax.state.tolist() == [FUTURE, CANCELLED, FUTURE]
    assert pax.arrive(2, 6.0) == 1  # slot 2 is now the first slot's passenger; 1 is cancelled
    assert pax.state.tolist() == [FUTURE, FUTURE, CANCELLED]
    pax.state[:2] = DELIVERED
    assert pax.settled.all()
    with pytest.raises(ValueError):
        pax.cancel(0)


def test_air_run_ids_follow_their_passengers(tmp_path):
    from atnp_sumo.config import load_scenario
    from atnp_sumo.maps.vertiport_map import build_map
    from atnp_sumo.runs.airrun import AirRun

    scenario = load_scenario("scenarios/nyc").with_overrides({
        "map.vertiports": 4, "air.agents": 2, "control.assignment": "greedy",
        "control.flight_level": "single", "control.trajectory": "greedy"})
    rng = np.random.default_rng(1)
    table = build_map(scenario, rng)
    demand = Demand(np.full(3, np.inf), np.array([0, 1, 2]), np.array([1, 2, 3]))
    run = AirRun(scenario, table, rng, demand=demand, passenger_ids=["a", "b", "c"],
                 cap_s=5000.0)
    run.arrive("c", 0.0)
    run.cancel("a")
    assert run.passenger_ids[0] == "c" and run.world.passengers.origin[0] == 2
    assert not run.done
    run.arrive("b", 20.0)
    assert run.passenger_ids[:2] == ["c", "b"]
    while not run.done:
        run.advance()
    pax = run.world.passengers
    assert [run.passenger_ids[j] for j in np.flatnonzero(pax.state == DELIVERED)] == ["c", "b"]
    assert run.t < 5000.0  # the cancelled one is not waited for
    assert pax.pickup_s[1] >= 20.0 and pax.state[2] == CANCELLED
    assert WAITING not in pax.state.tolist()


def test_break_even_distance_of_a_known_line():
    d = np.linspace(1000, 30000, 50)
    saved = 0.05 * (d - 12000.0)  # air gains 50 s per km beyond 12 km
    assert break_even_m(d, saved) == pytest.approx(12000.0)
    assert break_even_m(d, saved + 10_000) is None  # always faster: no crossing in range
    assert break_even_m(d, -saved) is None  # air loses more with distance
    assert break_even_m(d[:2], saved[:2]) is None


def test_the_legs_sum_to_the_total_and_the_summary_counts_everyone():
    n = 6
    nan = np.nan
    cols = {
        "access_s": np.array([100.0, 200.0, 50.0, nan, nan, 70.0]),
        "vertiport_wait_s": np.array([10.0, 0.0, 5.0, nan, nan, nan]),
        "flight_s": np.array([300.0, 200.0, 100.0, nan, nan, nan]),
        "egress_s": np.array([90.0, 100.0, 45.0, nan, nan, nan]),
        "car_total_s": np.array([900.0, 400.0, 150.0, 700.0, nan, 300.0]),
        "taxi_total_s": np.array([950.0, 500.0, 300.0, nan, nan, 400.0]),
        "taxi_wait_s": np.array([100.0, 100.0, 150.0, nan, nan, 50.0]),
        "straight_m": np.array([20e3, 10e3, 2e3, 5e3, 1e3, 3e3]),
        "access_mode": np.array(["car", "walk", "walk", "", "car", "car"], dtype=object),
        "status": np.array(["delivered"] * 3 + ["unreachable", "access stranded", "waiting"],
                           dtype=object),
    }
    cols["total_s"] = (cols["access_s"] + cols["vertiport_wait_s"] + cols["flight_s"]
                       + cols["egress_s"])
    s = door_summary(cols, {"taxi_fleet": 3})
    assert s["passengers_total"] == n and s["passengers_delivered"] == 3
    assert s["air_total_mean_s"] == pytest.approx((500 + 500 + 200) / 3)
    assert s["time_saved_vs_car_mean_s"] == pytest.approx((400 - 100 - 50) / 3)
    assert s["share_faster_than_car"] == pytest.approx(1 / 3)
    legs = s["legs_of_delivered_mean_s"]
    assert sum(legs.values()) == pytest.approx(s["air_total_mean_s"])
    assert s["unreachable_passengers"] == 1 and s["stranded_legs"] == 1
    assert s["status_counts"] == {"access stranded": 1, "delivered": 3, "unreachable": 1,
                                  "waiting": 1}
    assert s["walk_access_share"] == pytest.approx(2 / 5) and s["taxi_fleet"] == 3
