import numpy as np
import pytest

from atnp_sumo.air.demand import Demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.metrics import air_metrics
from atnp_sumo.air.world import DELIVERED, RIDING, WAITING, AirParams, AirWorld, Passengers


def test_metrics_by_hand():
    p = AirParams()
    vx, vy = np.array([0.0, 20_000.0, 0.0]), np.array([0.0, 0.0, 11_000.0])
    fleet = FleetState.grounded(np.array([0, 1]), vx, vy)
    pax = Passengers.from_demand(Demand(np.array([0.0, 100.0, 200.0, 900.0, 5000.0]),
                                        np.array([0, 1, 0, 2, 0]), np.array([1, 0, 2, 0, 1])))
    w = AirWorld(p, vx, vy, np.ones(3), fleet, pax, t=3600.0)
    pax.released = 4
    pax.state[:] = [DELIVERED, DELIVERED, RIDING, WAITING, 0]
    pax.pickup_s[:3] = [10.0, 100.0, 500.0]
    pax.dropoff_s[:2] = [230.0, 600.0]
    m = air_metrics(w, los_events=4, nmac_events=1)
    assert m["passengers_total"] == 5 and m["passengers_delivered"] == 2
    assert m["passengers_waiting"] == 1 and m["passengers_riding"] == 1
    # 2 agents x 1 h
    assert m["los_per_agent_hour"] == 2.0 and m["nmac_per_agent_hour"] == 0.5
    assert m["passengers_per_agent_hour"] == 1.0
    # waits: 10, 0, 300, and 3600 - 900 = 2700 for the one still waiting; the future one is out
    assert m["wait_mean_s"] == pytest.approx((10 + 0 + 300 + 2700) / 4)
    assert m["wait_max_s"] == 2700.0
    # both delivered legs are 20 km: min flight = (floor(18300 / 900) + 2) * 10 = 220 s
    assert m["trip_ratio_mean"] == pytest.approx((220 / 220 + 500 / 220) / 2)
    assert m["trip_ratio_max"] == pytest.approx(500 / 220)


def test_metrics_of_an_empty_run_are_null_not_nan():
    p = AirParams()
    vx, vy = np.array([0.0, 5000.0]), np.array([0.0, 0.0])
    w = AirWorld(p, vx, vy, np.ones(2), FleetState.grounded(np.array([0]), vx, vy),
                 Passengers.from_demand(Demand(np.array([10.0]), np.array([0]), np.array([1]))))
    m = air_metrics(w, 0, 0)
    assert m["wait_mean_s"] is None and m["trip_ratio_mean"] is None
    assert m["los_per_agent_hour"] is None


def test_a_passenger_arriving_during_the_last_step_counts_as_waiting():
    p = AirParams()
    vx, vy = np.array([0.0, 5000.0]), np.array([0.0, 0.0])
    w = AirWorld(p, vx, vy, np.ones(2), FleetState.grounded(np.array([0]), vx, vy),
                 Passengers.from_demand(Demand(np.array([5.0]), np.array([0]), np.array([1]))))
    w.t = 10.0  # the arrival at 5 s is released only at the next decision
    m = air_metrics(w, 0, 0)
    assert m["passengers_waiting"] == 1 and m["wait_mean_s"] == 5.0


def test_the_time_cap_rule_is_the_documented_one():
    from pathlib import Path

    from atnp_sumo.config import SCHEMA, load_scenario
    from atnp_sumo.runs.airrun import time_cap_s

    scenario = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "nyc")
    demand = Demand(np.array([0.0, 1000.0, 4000.0]), np.array([0, 1, 0]), np.array([1, 0, 1]))
    assert time_cap_s(scenario, demand) == 2 * 4000.0 + 7200.0
    assert "2 x the last arrival + 2 h" in SCHEMA["demand"]["time_cap_s"].doc
