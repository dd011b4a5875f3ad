"""The air model's step on scripted worlds: boarding, flights, delivery, the baselines."""

import numpy as np
import pytest

from atnp_sumo.air.demand import Demand, poisson_demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import DELIVERED, RIDING, WAITING, AirParams, AirWorld, Passengers
from atnp_sumo.control.assignment import FirstDispatch, GreedyAssignment
from atnp_sumo.control.flightlevels import RandomLevel, SingleLevel
from atnp_sumo.control.trajectory import GreedyTrajectory, orbit_trapped

PARAMS = AirParams()


def world(vx, vy, agents_at, times, origins, destinations, params=PARAMS):
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    fleet = FleetState.grounded(np.asarray(agents_at), vx, vy)
    demand = Demand(np.asarray(times, float), np.asarray(origins), np.asarray(destinations))
    return AirWorld(params, vx, vy, np.ones(len(vx)), fleet, Passengers.from_demand(demand))


def run(sim, max_steps=2000):
    reports = []
    for _ in range(max_steps):
        reports.append(sim.step())
        if sim.finished:
            break
    return reports


def test_one_passenger_flies_the_minimum_time():
    w = world([0, 20_000], [0, 0], [0], [5.0], [0], [1])
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    reports = run(sim)
    pax = w.passengers
    assert pax.state[0] == DELIVERED
    # Arrives at 5 s, boards at the first decision after it (t = 10 s).
    assert pax.pickup_s[0] == 10.0
    flight = pax.dropoff_s[0] - pax.pickup_s[0]
    # (20,000 - 1,700) / 900 = 20.3 -> 20 straight steps + takeoff + landing step
    assert flight == PARAMS.min_flight_time_s(20_000.0) == 220.0
    assert reports[-1].delivered.tolist() == [0]
    assert w.fleet.grounded_at[0] == 1 and w.customers[0] == 1
    # flown: 21 full steps, then the remaining gap to the pad (x 18,900 -> 20,000)
    assert w.flown_m[0] == pytest.approx(20_000.0)
    assert w.occupied_m[0] == pytest.approx(20_000.0)


def test_agent_first_flies_to_a_passenger_elsewhere():
    w = world([0, 20_000, 10_000], [0, 0, 15_000], [0], [0.0], [2], [1])
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    run(sim)
    pax = w.passengers
    assert pax.state[0] == DELIVERED
    d = np.hypot(10_000, 15_000)
    assert pax.pickup_s[0] == PARAMS.min_flight_time_s(d)  # empty leg, then boards on landing
    assert w.occupied_m[0] < w.flown_m[0]


def test_greedy_sends_everyone_to_the_nearest_passenger():
    # Three agents at vertiport 0, one passenger at 1, another at 2 (farther).
    w = world([0, 10_000, 30_000], [0, 0, 0], [0, 0, 0], [0.0, 0.0], [1, 2], [0, 0])
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    sim.step()
    assert w.fleet.target.tolist() == [1, 1, 1]  # all chase the nearest one
    fd = world([0, 10_000, 30_000], [0, 0, 0], [0, 0, 0], [0.0, 0.0], [1, 2], [0, 0])
    sim = AirTaxiSim(fd, FirstDispatch(), SingleLevel(), GreedyTrajectory())
    sim.step()
    assert sorted(fd.fleet.target.tolist()) == [0, 1, 2]  # one each, the third stays home
    assert sorted(fd.passengers.agent.tolist()) == [0, 1]


def test_first_dispatch_never_changes_an_assignment():
    # Agent 0 is assigned to a far passenger; a nearer one appears later: no switch.
    w = world([0, 30_000, 3_000], [0, 0, 0], [0], [0.0, 50.0], [1, 2], [0, 0])
    sim = AirTaxiSim(w, FirstDispatch(), SingleLevel(), GreedyTrajectory())
    sim.step()
    assert w.fleet.assigned[0] == 0
    for _ in range(10):
        sim.step()
        assert w.fleet.target[0] == 1 and w.passengers.agent[0] == 0
    run(sim)
    assert np.all(w.passengers.state == DELIVERED)
    assert w.passengers.pickup_s[0] < w.passengers.pickup_s[1]


def test_waiting_agent_boards_a_passenger_arriving_where_it_stands():
    w = world([0, 20_000], [0, 0], [0], [95.0], [0], [1])
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    for _ in range(9):
        sim.step()
        assert w.fleet.grounded_at[0] == 0  # nobody waiting: stays
    sim.step()  # t = 90 -> 100: the arrival at 95 s is seen at the next decision
    assert w.passengers.state[0] != WAITING and w.fleet.grounded_at[0] == 0
    sim.step()  # t = 100: released, boards and leaves
    assert w.passengers.state[0] == RIDING and w.passengers.pickup_s[0] == 100.0
    assert w.fleet.flying[0]


@pytest.mark.parametrize("policy", [GreedyAssignment, FirstDispatch])
def test_random_demand_is_served_exactly_once(policy):
    rng = np.random.default_rng(4)
    m, n = 6, 8
    vx, vy = rng.uniform(0, 40_000, m), rng.uniform(0, 40_000, m)
    demand = poisson_demand(rng.uniform(5, 40, m), 80, rng)
    fleet = FleetState.grounded(rng.integers(0, m, n), vx, vy)
    w = AirWorld(PARAMS, vx, vy, np.ones(m), fleet, Passengers.from_demand(demand))
    sim = AirTaxiSim(w, policy(), SingleLevel(), GreedyTrajectory())
    boarded, delivered = [], []
    for _ in range(5000):
        r = sim.step()
        boarded += r.boarded.tolist()
        delivered += r.delivered.tolist()
        # invariants: who rides is on exactly one agent
        riding = np.flatnonzero(w.passengers.state == RIDING)
        assert sorted(w.fleet.passenger[w.fleet.passenger >= 0].tolist()) == riding.tolist()
        if sim.finished:
            break
    assert sim.finished
    assert sorted(boarded) == sorted(delivered) == list(range(80))
    pax = w.passengers
    assert np.all(pax.pickup_s >= pax.time_s) and np.all(pax.dropoff_s > pax.pickup_s)
    # every passenger leg takes at least the model's minimum for its route
    d = np.hypot(vx[pax.destination] - vx[pax.origin], vy[pax.destination] - vy[pax.origin])
    assert np.all(pax.dropoff_s - pax.pickup_s >= PARAMS.min_flight_time_s(d) - 1e-9)
    assert w.customers.sum() == 80


def test_random_levels_use_every_level_and_single_uses_one():
    rng = np.random.default_rng(0)
    p = AirParams(flight_levels=3)
    w = world([0, 50_000], [0, 0], [0] * 30, [0.0] * 30, [0] * 30, [1] * 30, params=p)
    sim = AirTaxiSim(w, GreedyAssignment(), RandomLevel(rng), GreedyTrajectory())
    sim.step()
    assert set(w.fleet.level.tolist()) == {0, 1, 2}
    w = world([0, 50_000], [0, 0], [0] * 5, [0.0] * 5, [0] * 5, [1] * 5, params=p)
    AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory()).step()
    assert set(w.fleet.level.tolist()) == {0}


def test_orbit_escape_reaches_a_target_that_plain_greedy_circles():
    # Target abeam at 2,000 m: inside the trap (see kinematics), plain greedy circles for ever.
    p = PARAMS
    x, y, h = np.array([0.0]), np.array([0.0]), np.array([0.0])
    assert orbit_trapped(x, y, h, np.array([0.0]), np.array([2000.0]), p)[0]
    assert not orbit_trapped(x, y, h, np.array([0.0]), np.array([2800.0]), p)[0]
    w = world([0.0, 50_000.0], [2000.0, 0.0], [1], [], [], [])
    w.fleet.x[:] = 0.0
    w.fleet.y[:] = 0.0
    w.fleet.heading[:] = 0.0
    w.fleet.grounded_at[:] = -1
    w.fleet.target[:] = 0
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    for _ in range(30):
        sim.step()
        if w.fleet.grounded_at[0] == 0:
            break
    assert w.fleet.grounded_at[0] == 0


class HoldFirst(SingleLevel):
    """Holds every departure for the first ``n`` decisions."""

    def __init__(self, n):
        self.n = n

    def choose(self, world, departing):
        self.n -= 1
        return np.full(len(departing), -1 if self.n >= 0 else 0)


def test_occupied_time_counts_holds_with_a_passenger_aboard():
    w = world([0, 20_000], [0, 0], [0], [0.0], [0], [1])
    sim = AirTaxiSim(w, GreedyAssignment(), HoldFirst(3), GreedyTrajectory())
    run(sim)
    pax = w.passengers
    assert pax.dropoff_s[0] - pax.pickup_s[0] == PARAMS.min_flight_time_s(20_000.0) + 30.0
    assert w.occupied_s[0] == pax.dropoff_s[0] - pax.pickup_s[0]  # as the ride's duration


def test_the_clock_is_a_whole_number_of_steps():
    p = AirParams(dt_s=0.1)
    w = world([0, 20_000], [0, 0], [0], [1e9], [0], [1], params=p)
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    for _ in range(20_000):
        sim.step()
    assert w.t == 20_000 * 0.1  # a float sum of 0.1 would be 1999.9999999997


def claimed_from_afar():
    """A passenger waiting at vertiport 0 beside idle agent 0, whom last step's matching gave to
    agent 1, 60 km away."""
    w = world([0, 30_000, 60_000], [0, 0, 0], [0, 2], [0.0], [0], [1])
    w.passengers.released = 1
    w.passengers.state[0] = WAITING
    w.fleet.assigned[1] = 0
    w.passengers.agent[0] = 1
    return w


def test_an_idle_agent_boards_a_passenger_provisionally_claimed_from_afar():
    from atnp_sumo.control.proposed import ProposedAssignment

    w = claimed_from_afar()
    sim = AirTaxiSim(w, ProposedAssignment(), SingleLevel(), GreedyTrajectory())
    report = sim.step()
    assert report.boarded.tolist() == [0]
    assert w.passengers.agent[0] == 0 and w.fleet.passenger[0] == 0
    assert w.fleet.assigned[1] == -1


def test_first_dispatch_claims_stay_binding():
    w = claimed_from_afar()
    sim = AirTaxiSim(w, FirstDispatch(), SingleLevel(), GreedyTrajectory())
    report = sim.step()
    assert report.boarded.tolist() == [] and w.passengers.agent[0] == 1


def test_the_three_conflict_counts_of_a_busy_run_against_their_references():
    """A busy greedy run, recorded sample by sample: the continuous count equals a fine
    sub-sampling of the recorded segments (up to grazes), the sampled count the step-end rule,
    and the cooldown count the authors' rule written out."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_conflicts_continuous import dense_cooldown, subsampled_entries

    rng = np.random.default_rng(4)
    m, n = 4, 14
    vx, vy = rng.uniform(0, 12_000, m), rng.uniform(0, 12_000, m)
    demand = poisson_demand(np.full(m, 60.0), 60, rng)
    w = AirWorld(PARAMS, vx, vy, np.ones(m), FleetState.grounded(rng.integers(0, m, n), vx, vy),
                 Passengers.from_demand(demand))
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    f = w.fleet
    samples = [(0.0, f.x.copy(), f.y.copy(), f.level.copy(), f.flying.copy())]
    for _ in range(150):
        sim.step()
        samples.append((w.t, f.x.copy(), f.y.copy(), f.level.copy(), f.flying.copy()))
    counts, sampled = sim.tracker.counts, sim.tracker.sampled_counts
    for name, radius in (("los", PARAMS.los_m), ("nmac", PARAMS.nmac_m)):
        fine = subsampled_entries(samples, radius, 50)
        assert len(fine) <= counts[name] <= len(fine) + 2  # a graze can hide from 50 samples
        assert sampled[name] <= counts[name]
    assert counts["los"] > sampled["los"] > 0
    assert sim.cooldown.counts == dense_cooldown(samples, {"los": PARAMS.los_m,
                                                            "nmac": PARAMS.nmac_m})


def test_trip_ratio_by_the_papers_rule_on_straight_flights():
    from atnp_sumo.air.metrics import air_metrics

    # 20 km flown straight. The authors' trip distance is speed x time on board: the shortest
    # flight, (floor((20,000 - 1,700) / 900) + 2) x 10 s = 220 s, at 90 m/s, over
    # 20,000 - 2 x 1,700; the distance flown, the landing hop included, is 20 km.
    w = world([0, 20_000], [0, 0], [0], [5.0], [0], [1])
    run(AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory()))
    m = air_metrics(w, 0, 0)
    assert m["trip_ratio_paper"] == pytest.approx(90.0 * 220.0 / 16_600)
    assert m["trip_ratio_paper_flown"] == pytest.approx(20_000 / 16_600)
    assert m["trip_ratio_paper_std"] == 0.0 and m["trip_ratio_paper_trips"] == 1
    # 100 s held on the ground with the passenger on board count in the authors' distance
    # (their agent adds speed x dt every step it carries one), not in the distance flown
    w.passengers.pickup_s[0] -= 100.0
    held = air_metrics(w, 0, 0)
    assert held["trip_ratio_paper"] == pytest.approx(90.0 * 320.0 / 16_600)
    assert held["trip_ratio_paper_flown"] == m["trip_ratio_paper_flown"]
    assert m["trip_ratio_mean"] == 1.0 and m["trip_ratio_paper_excluded"] == 0
    # a 3 km route is shorter than 2 d_land: left out of the paper's ratio and counted
    w = world([0, 3_000], [0, 0], [0], [5.0], [0], [1])
    run(AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory()))
    m = air_metrics(w, 0, 0)
    assert m["trip_ratio_paper"] is None and m["trip_ratio_paper_excluded"] == 1


def test_a_whole_run_counts_the_same_with_the_reference_tracker(monkeypatch):
    """A busy greedy run with take-offs and landings over two levels, tracked by the compiled
    engine and by the numpy reference: the same encounters in every step report and the same
    counts (continuous, sampled, the authors' cooldown)."""
    import dataclasses
    import functools

    from atnp_sumo.air import sim as sim_module
    from atnp_sumo.air.conflicts import EncounterTracker

    def busy_run():
        rng = np.random.default_rng(11)
        m, n = 5, 40
        vx, vy = rng.uniform(0, 15_000, m), rng.uniform(0, 15_000, m)
        demand = poisson_demand(np.full(m, 90.0), 120, rng)
        w = AirWorld(dataclasses.replace(PARAMS, flight_levels=2), vx, vy, np.ones(m),
                     FleetState.grounded(rng.integers(0, m, n), vx, vy),
                     Passengers.from_demand(demand))
        sim = AirTaxiSim(w, GreedyAssignment(), RandomLevel(np.random.default_rng(5)),
                         GreedyTrajectory())
        events = []
        for _ in range(200):
            report = sim.step()
            events.append({name: (e.t.tolist(), e.i.tolist(), e.j.tolist(),
                                  e.distance.tolist(), e.level.tolist(), e.x.tolist())
                           for name, e in report.events.items()})
        return (sim.tracker.counts, sim.tracker.sampled_counts, sim.cooldown.counts,
                events, int((w.passengers.state == DELIVERED).sum()))

    compiled = busy_run()
    monkeypatch.setattr(sim_module, "EncounterTracker",
                        functools.partial(EncounterTracker, engine="reference"))
    reference = busy_run()
    assert compiled == reference
    assert compiled[0]["los"] > 5 and compiled[2]["los"] > 0 and compiled[4] > 20
    assert any(e["los"][4] and max(e["los"][4]) == 1 for e in compiled[3])  # both levels
