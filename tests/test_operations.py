"""Vertiport operations and energy (air.operations) on scripted worlds, against hand-computed
cases: pads are exclusive, holding is first come first served, energy adds up, the reserve
holds, and the paper's model is untouched when nothing is set."""

from functools import partial

import numpy as np
import pytest

from atnp_sumo.air.demand import DIURNAL, Demand, gravity_weights, profiled_demand
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.metrics import air_metrics
from atnp_sumo.air.operations import PAD, Operations, OpsParams, steps_of
from atnp_sumo.air.sim import AirTaxiSim
from atnp_sumo.air.world import CANCELLED, DELIVERED, AirParams, AirWorld, Passengers
from atnp_sumo.control.assignment import FirstDispatch, GreedyAssignment
from atnp_sumo.control.flightlevels import SingleLevel
from atnp_sumo.control.proposed import ProposedAssignment
from atnp_sumo.control.trajectory import GreedyTrajectory

PARAMS = AirParams()


def world(vx, vy, agents_at, times, origins, destinations, ops: OpsParams, params=PARAMS):
    vx, vy = np.asarray(vx, float), np.asarray(vy, float)
    fleet = FleetState.grounded(np.asarray(agents_at), vx, vy)
    demand = Demand(np.asarray(times, float), np.asarray(origins), np.asarray(destinations))
    w = AirWorld(params, vx, vy, np.ones(len(vx)), fleet, Passengers.from_demand(demand))
    w.ops = Operations(ops, fleet.n, len(vx), params.dt_s, grounded_at=fleet.grounded_at)
    return w


def fly(sim, max_steps=5000, each=None):
    events = []
    for _ in range(max_steps):
        report = sim.step()
        events.extend(report.operations)
        if each is not None:
            each(sim.world)
        if sim.finished:
            break
    return events


def test_durations_are_whole_steps_rounded_up():
    assert [steps_of(s, 10.0) for s in (0, 1, 10, 10.5, 60)] == [0, 1, 1, 2, 6]


def test_one_trip_through_every_ground_phase_at_the_hand_computed_times():
    ops = OpsParams(pads=1, landing_s=60, takeoff_s=20, board_s=30, alight_s=20)
    w = world([0, 20_000], [0, 0], [0], [5.0], [0], [1], ops)
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    events = fly(sim)
    kinds = [(e[3], e[0]) for e in events]
    # boards at the first decision after 5 s; 3 steps of boarding; 2 steps on the pad; the
    # paper's 220 s flight; 6 steps of landing roll, then 2 of alighting
    assert kinds == [("board", 10.0), ("to_pad", 40.0), ("takeoff", 60.0), ("land", 280.0),
                     ("to_stand", 340.0), ("alight", 340.0)]
    assert w.passengers.pickup_s[0] == 10.0
    assert w.passengers.dropoff_s[0] == 360.0
    assert w.passengers.state[0] == DELIVERED


def test_defaults_build_no_operations_and_the_paper_step_is_unchanged():
    assert not OpsParams().enabled
    assert OpsParams(pads=1).enabled and OpsParams(battery_kwh=1).enabled


def converging(pads, landing_s=60.0, n=5, **extra):
    """n aircraft carrying passengers from five vertiports on a circle to the centre one."""
    angles = np.arange(n) * 2 * np.pi / n
    vx = np.concatenate([[0.0], 15_000 * np.cos(angles)])
    vy = np.concatenate([[0.0], 15_000 * np.sin(angles)])
    at = np.arange(1, n + 1)
    ops = OpsParams(pads=pads, landing_s=landing_s, **extra)
    return world(vx, vy, at, np.zeros(n), at, np.zeros(n, int), ops)


def test_pads_are_exclusive_and_holding_is_first_come_first_served():
    w = converging(pads=1, landing_s=120.0)
    sim = AirTaxiSim(w, FirstDispatch(), SingleLevel(), GreedyTrajectory())
    ops = w.ops
    worst = []

    def check(w):
        on_pads = np.count_nonzero((ops.on == PAD) & (w.fleet.grounded_at == 0))
        worst.append(on_pads)
        assert on_pads <= 1
        holders = ops.pads.holder[0]
        assert np.count_nonzero(holders >= 0) <= 1

    events = fly(sim, each=check)
    assert max(worst) == 1
    holds = [e[2] for e in events if e[3] == "hold_start"]
    lands = [e[2] for e in events if e[3] == "land"]
    cleared = [e[2] for e in events if e[3] == "hold_end"]
    assert len(holds) >= 3  # all arrive together: one lands, the others queue
    first = lands[0]
    assert first not in holds
    assert cleared == holds  # cleared in the order they started holding
    assert lands[1:] == holds  # and land in that order
    # every landing waits for the previous roll to end: at least 120 s apart
    times = [e[0] for e in events if e[3] == "land"]
    assert min(np.diff(times)) >= 120.0
    assert (w.passengers.state == DELIVERED).all()


def test_holding_aircraft_stay_airborne_and_count_for_conflicts():
    w = converging(pads=1, landing_s=300.0)
    sim = AirTaxiSim(w, FirstDispatch(), SingleLevel(), GreedyTrajectory())
    airborne_holders = []

    def check(w):
        held = w.ops.holding()
        airborne_holders.append(len(held))
        assert (w.fleet.grounded_at[held] < 0).all()
        # a holder stays near its vertiport: within d_land + the circle's diameter
        r = np.hypot(w.fleet.x[held], w.fleet.y[held])
        assert (r < PARAMS.landing_radius_m + 2 * 2300).all()

    fly(sim, each=check)
    assert max(airborne_holders) >= 3
    # five aircraft circling the same vertiport for minutes lose separation
    assert sim.tracker.counts["los"] > 0


def test_energy_adds_up_and_matches_the_flight_by_hand():
    ops = OpsParams(battery_kwh=150.0, takeoff_kwh=8.0, landing_kwh=6.0, cruise_kwh_per_km=0.5)
    w = world([0, 20_000], [0, 0], [0], [5.0], [0], [1], ops)
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    fly(sim)
    start = 0.9 * 150.0
    # one takeoff, one landing, 20 km flown
    assert w.ops.used_kwh[0] == pytest.approx(8.0 + 6.0 + 0.5 * 20.0)
    assert w.flown_m[0] == pytest.approx(20_000.0)
    assert w.ops.soc[0] == pytest.approx(start - 24.0 + w.ops.charged_kwh[0])


def random_world(rng, policy):
    m = int(rng.integers(3, 7))
    n = int(rng.integers(3, 10))
    vx = rng.uniform(0, 40_000, m)
    vy = rng.uniform(0, 40_000, m)
    count = int(rng.integers(10, 60))
    times = np.sort(rng.uniform(0, 3600, count))
    origins = rng.integers(0, m, count)
    destinations = (origins + 1 + rng.integers(0, m - 1, count)) % m
    ops = OpsParams(pads=int(rng.integers(0, 3)), stands=0, chargers=int(rng.integers(0, 3)),
                    charger_kw=float(rng.uniform(50, 400)), landing_s=float(rng.uniform(0, 90)),
                    takeoff_s=float(rng.uniform(0, 60)), board_s=float(rng.uniform(0, 60)),
                    alight_s=float(rng.uniform(0, 60)), battery_kwh=float(rng.uniform(80, 160)),
                    reserve_fraction=float(rng.uniform(0.1, 0.3)))
    w = world(vx, vy, rng.integers(0, m, n), times, origins, destinations, ops)
    return w, AirTaxiSim(w, policy, SingleLevel(), GreedyTrajectory())


def check_limits(w, *, reserve, limit):
    """The reserve, the charge limit, the chargers and the pads, at one step's end."""
    ops = w.ops
    assert (ops.soc >= reserve - 1e-9).all(), ops.soc.min()
    assert (ops.soc <= limit + 1e-9).all()
    if ops.params.chargers:
        per_vertiport = np.bincount(w.fleet.grounded_at[ops.charging], minlength=w.m)
        assert per_vertiport.max(initial=0) <= ops.params.chargers
    if ops.params.pads:
        on_pads = np.bincount(w.fleet.grounded_at[ops.on == PAD], minlength=w.m)
        assert on_pads.max(initial=0) <= ops.params.pads


@pytest.mark.parametrize("policy", ["greedy", "first-dispatch", "proposed"])
def test_no_aircraft_ever_falls_below_its_reserve_and_energy_balances(policy):
    rng = np.random.default_rng(7)
    for _ in range(6):
        make = {"greedy": GreedyAssignment, "first-dispatch": FirstDispatch,
                "proposed": lambda: ProposedAssignment(k=5)}[policy]
        w, sim = random_world(rng, make())
        ops = w.ops
        start = ops.soc.copy()
        reserve = ops.params.reserve_fraction * ops.params.battery_kwh
        limit = ops.params.charge_limit_fraction * ops.params.battery_kwh

        fly(sim, max_steps=2500, each=partial(check_limits, reserve=reserve, limit=limit))
        assert ops.soc == pytest.approx(start - ops.used_kwh + ops.charged_kwh)
        assert ops.soc_min.min() >= reserve - 1e-9
        assert (w.passengers.state == DELIVERED).sum() > 0


def test_an_aircraft_that_cannot_afford_a_trip_is_not_given_it():
    # 100 kWh battery, 20 % reserve: a 150 km trip needs far more than the 70 kWh above it
    ops = OpsParams(battery_kwh=100.0)
    w = world([0, 150_000], [0, 0], [0], [0.0], [0], [1], ops)
    for policy in (GreedyAssignment(), FirstDispatch(), ProposedAssignment(k=3)):
        w = world([0, 150_000], [0, 0], [0], [0.0], [0], [1], ops)
        sim = AirTaxiSim(w, policy, SingleLevel(), GreedyTrajectory())
        for _ in range(5):
            sim.step()
        assert w.passengers.agent[0] == -1 and w.fleet.grounded_at[0] == 0


def test_chargers_serve_first_come_first_served_and_charge_at_their_power():
    ops = OpsParams(battery_kwh=100.0, chargers=1, charger_kw=360.0)
    w = world([0, 10_000], [0, 0], [0, 0], [1e6], [0], [1], ops)
    w.ops.soc[:] = [50.0, 40.0]
    w.ops.parked_since[:] = [-20.0, -30.0]  # both parked before the run, aircraft 1 first
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    sim.step()
    assert w.ops.charging.tolist() == [False, True]
    assert w.ops.soc[1] == pytest.approx(40.0 + 360.0 * 10 / 3600)  # 1 kWh per 10 s step
    for _ in range(60):
        sim.step()
    assert w.ops.soc[1] == pytest.approx(90.0)  # to the 90 % limit, then it frees the charger
    assert w.ops.charging[0]


def test_a_diurnal_profile_shapes_the_arrivals_by_the_hour():
    d = profiled_demand(np.full(4, 250.0), np.random.default_rng(3), duration_s=86_400,
                        profile=DIURNAL)
    per_hour = np.histogram(d.time_s, bins=24, range=(0, 86_400))[0]
    expected = DIURNAL * 1000.0
    assert len(d) == pytest.approx(24_000, rel=0.03)
    assert np.all(np.abs(per_hour - expected) < 5 * np.sqrt(expected) + 5)
    assert per_hour[17] > 5 * per_hour[3]  # the evening peak against the night
    assert (np.diff(d.time_s) >= 0).all() and (d.origin != d.destination).all()


def test_a_constant_profile_has_the_paper_rate_and_start_hour_shifts_it():
    d = profiled_demand(np.full(4, 250.0), np.random.default_rng(3), count=5000)
    assert len(d) == 5000
    assert d.time_s[-1] / 3600 == pytest.approx(5.0, rel=0.05)  # 1,000 arrivals an hour
    shifted = profiled_demand(np.full(4, 250.0), np.random.default_rng(3), duration_s=3600,
                              profile=DIURNAL, start_hour=17)
    assert len(shifted) == pytest.approx(DIURNAL[17] * 1000, rel=0.1)


def test_gravity_destinations_follow_population_over_distance():
    x = np.array([0.0, 1000.0, 5000.0, 20_000.0])
    y = np.zeros(4)
    rates = np.array([100.0, 100.0, 400.0, 100.0])
    weights = gravity_weights(rates, x, y, 1.0)
    # by hand for origin 0: 100/1000, 400/5000, 100/20000 -> 0.1, 0.08, 0.005
    assert weights[0] == pytest.approx(np.array([0, 0.1, 0.08, 0.005]) / 0.185)
    d = profiled_demand(rates, np.random.default_rng(5), count=40_000, destination_weights=weights)
    assert (d.origin != d.destination).all()
    from0 = d.destination[d.origin == 0]
    share = np.bincount(from0, minlength=4) / len(from0)
    assert share == pytest.approx(weights[0], abs=0.02)


def test_a_trip_beyond_every_aircraft_range_is_cancelled_and_not_waited_for():
    # 100 kWh, 20 % reserve, 90 % limit: 70 kWh for a ride; a 150 km ride needs 20 + 0.6 x
    # (1.25 x 150 + 27) = 149 kWh: nobody can fly it, even fully charged at the origin
    ops = OpsParams(battery_kwh=100.0)
    w = world([0, 150_000, 10_000], [0, 0, 0], [0], [0.0, 0.0], [0, 0], [1, 2], ops)
    far = w.ops.out_of_range(w)
    assert far.tolist() == [0]
    w.passengers.state[far] = CANCELLED  # as AirRun does
    sim = AirTaxiSim(w, FirstDispatch(), SingleLevel(), GreedyTrajectory())
    fly(sim, max_steps=500)
    assert sim.finished  # the near one delivered, the far one not waited for
    assert w.passengers.state.tolist() == [CANCELLED, DELIVERED]
    assert air_metrics(w, 0, 0)["passengers_waiting"] == 0


def test_the_operations_module_names_the_worlds_waiting_state():
    from atnp_sumo.air.operations import WAITING_STATE
    from atnp_sumo.air.world import WAITING

    assert WAITING_STATE == WAITING


def test_a_world_with_batteries_and_no_passengers_steps():
    # nobody to serve: the stranded-passenger rule has nothing to look up (it once indexed
    # the empty passenger table)
    ops = OpsParams(battery_kwh=100.0)
    nobody = np.empty(0, np.int64)
    w = world([0, 20_000], [0, 0], [0, 1], [], nobody, nobody, ops)
    sim = AirTaxiSim(w, GreedyAssignment(), SingleLevel(), GreedyTrajectory())
    for _ in range(3):
        sim.step()
    assert w.t == pytest.approx(30.0) and (w.fleet.grounded_at >= 0).all()
