"""One air-taxi run: the world built from a scenario and its map, and stepped.

No SUMO and no files here: :mod:`atnp_sumo.sumo.cosim` drives :meth:`AirRun.advance` from
SUMO's clock (or :func:`atnp_sumo.runs.pipeline.fly_alone` without SUMO, or a test directly);
:class:`~atnp_sumo.runs.recorder.AirRecorder` writes the files as the run goes, and
:func:`~atnp_sumo.runs.summary.run_summary` makes ``summary.json``. The files of a run (in its
output folder), all complete at every moment:

* ``air-tripinfo.xml``: one ``<personinfo>`` per delivered passenger (when delivered) and, at the
  end, one ``<tripinfo vType="airtaxi">`` per air taxi with its ``<taxi>`` totals;
* ``air-fcd.xml``: every airborne taxi at every dt (network x/y, altitude z of its flight
  level, SUMO angle, speed); ``air-fcd-geo.xml``: the same with lon/lat as x/y, as SUMO's
  ``--fcd-output.geo`` writes (SUMO's FCD schema has no separate lon/lat attributes);
* ``conflicts.csv``: every LOS and NMAC encounter, appended per step;
* ``passengers.csv``: every passenger of the schedule with origin, destination and times;
* ``summary.json``: configuration, seed, metrics (:mod:`atnp_sumo.air.metrics`), wall time.

The file names are here, with the run that produces their content.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from atnp_sumo.air.demand import (
    DIURNAL,
    Demand,
    gravity_weights,
    poisson_demand,
    profiled_demand,
    read_hourly_table,
)
from atnp_sumo.air.fleet import FleetState
from atnp_sumo.air.metrics import air_metrics, hold_metrics, operations_metrics
from atnp_sumo.air.operations import Operations, OpsParams
from atnp_sumo.air.sim import AirTaxiSim, StepReport
from atnp_sumo.air.wind import wind_from_scenario
from atnp_sumo.air.world import CANCELLED, DELIVERED, AirParams, AirWorld, Passengers
from atnp_sumo.config import Scenario
from atnp_sumo.control.registry import build_controllers
from atnp_sumo.errors import InputError
from atnp_sumo.maps.vertiport_map import VertiportTable

TRIPINFO = "air-tripinfo.xml"
FCD = "air-fcd.xml"
FCD_GEO = "air-fcd-geo.xml"
CONFLICTS = "conflicts.csv"
PASSENGERS = "passengers.csv"
SUMMARY = "summary.json"


def air_params(scenario: Scenario) -> AirParams:
    return AirParams(
        dt_s=scenario["air.dt_s"], speed_m_s=scenario["air.speed_m_s"],
        omega_max_rad_s=scenario["air.omega_max_rad_s"],
        landing_radius_m=scenario["air.landing_radius_m"], los_m=scenario["air.los_m"],
        nmac_m=scenario["air.nmac_m"], flight_levels=scenario["air.flight_levels"],
    )


def ops_params(scenario: Scenario) -> OpsParams:
    """The vertiport operations and energy settings ([vertiports], the air.* battery keys)."""
    keys = ("pads", "stands", "chargers", "charger_kw", "landing_s", "takeoff_s", "board_s",
            "alight_s")
    battery = ("battery_kwh", "reserve_fraction", "charge_limit_fraction", "takeoff_kwh",
               "landing_kwh", "cruise_kwh_per_km", "energy_margin", "holding_allowance_s")
    params = OpsParams(**{k: scenario[f"vertiports.{k}"] for k in keys},
                       **{k: scenario[f"air.{k}"] for k in battery},
                       speed_m_s=scenario["air.speed_m_s"])
    if params.battery and params.reserve_fraction >= params.charge_limit_fraction:
        raise InputError(f"must be below air.charge_limit_fraction "
                         f"({params.charge_limit_fraction:g})", file=scenario.source,
                         key="air.reserve_fraction", value=params.reserve_fraction)
    if params.enabled and scenario["demand.trips"] == "door-to-door":
        raise InputError("vertiport operations and batteries are not available with door-to-"
                         "door trips yet (set demand.trips = \"vertiport\")",
                         file=scenario.source, key="demand.trips", value="door-to-door")
    if scenario["output.battery"] and not params.battery:
        raise InputError("needs air.battery_kwh > 0", file=scenario.source,
                         key="output.battery", value=True)
    return params


def demand_profile(scenario: Scenario) -> np.ndarray | None:
    """The 24 hourly multipliers of ``demand.profile``; None for 'constant'. A CSV has a
    header ``hour,multiplier`` and one row per hour 0..23."""
    spec = scenario["demand.profile"]
    if spec == "constant":
        return None
    if spec == "diurnal":
        return DIURNAL.copy()
    path, rows = read_hourly_table(scenario, "demand.profile", ["hour", "multiplier"],
                                   "profile file")
    values = {}
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        try:
            hour, value = int(row[0]), float(row[1])
        except (ValueError, IndexError):
            raise InputError(f"line {number}: expected an hour and a number", file=path,
                             value=",".join(row)) from None
        if not 0 <= hour <= 23 or hour in values or not (math.isfinite(value) and value >= 0):
            raise InputError(f"line {number}: hours 0..23 once each, multipliers finite and "
                             ">= 0", file=path, value=",".join(row))
        values[hour] = value
    if sorted(values) != list(range(24)) or not sum(values.values()) > 0:
        raise InputError("needs a row for each hour 0..23, not all zero", file=path)
    return np.asarray([values[h] for h in range(24)])


def draw_demand(scenario: Scenario, table: VertiportTable, rng: np.random.Generator) -> Demand:
    """The run's passengers: the paper's Poisson schedule, or with a profile, a duration or
    gravity destinations, :func:`~atnp_sumo.air.demand.profiled_demand`."""
    profile = demand_profile(scenario)
    gravity = scenario["demand.destinations"] == "gravity"
    duration = scenario["demand.duration_h"] * 3600.0
    if profile is None and not gravity and duration == 0:
        return poisson_demand(table.arrival_rate_per_h, passenger_count(scenario), rng)
    weights = (gravity_weights(table.arrival_rate_per_h, table.x, table.y,
                               scenario["demand.gravity_exponent"]) if gravity else None)
    return profiled_demand(table.arrival_rate_per_h, rng,
                           count=0 if duration else passenger_count(scenario),
                           duration_s=duration, profile=profile,
                           start_hour=scenario["demand.start_hour"],
                           destination_weights=weights)


def noise_level_cost(scenario: Scenario, weight: float) -> np.ndarray:
    """The noise-aware flight levels' cost: ``weight`` risk units per dB a level's cruise is
    louder right under it than the top level's (:mod:`atnp_sumo.air.noise`'s source model).
    Only the density selection weighs levels; another is refused with the key."""
    if scenario["control.flight_level"] != "density":
        raise InputError("needs control.flight_level = \"density\" (the selection that "
                         "weighs levels)", file=scenario.source, key="noise.level_weight_per_db",
                         value=weight)
    from atnp_sumo.runs.noise import noise_params

    altitude = (scenario["air.lowest_level_m"]
                + scenario["air.level_spacing_m"] * np.arange(scenario["air.flight_levels"]))
    beneath = noise_params(scenario).level_at(altitude)
    return weight * (beneath - beneath[-1])


def passenger_count(scenario: Scenario) -> int:
    return scenario["demand.passengers"] or (scenario["demand.passengers_per_agent"]
                                             * scenario["air.agents"])


def initial_vertiports(rates: np.ndarray, n: int) -> np.ndarray:
    """Spread n agents over the vertiports in proportion to their arrival rates (the paper's
    desired distribution), by largest remainder; ties go to the lower vertiport index."""
    share = np.asarray(rates, float) / np.sum(rates) * n
    count = np.floor(share).astype(np.int64)
    left = n - int(count.sum())
    order = np.lexsort((np.arange(len(share)), -(share - count)))
    count[order[:left]] += 1
    return np.repeat(np.arange(len(share)), count)


def time_cap_s(scenario: Scenario, demand: Demand) -> float:
    """The run stops here if passengers remain: the scenario's cap, or 2 x the last arrival
    plus 2 h (ample for any fleet that keeps up with its demand)."""
    cap = scenario["demand.time_cap_s"]
    if cap > 0:
        return cap
    last = float(demand.time_s[-1]) if len(demand) else 0.0
    return 2.0 * last + 7200.0


class AirRun:
    """Builds the world, the demand and the controllers from a scenario and its vertiport map,
    and steps them. Observers (``observers``, called with each step's report) record the run."""

    def __init__(self, scenario: Scenario, table: VertiportTable, rng: np.random.Generator, *,
                 fly: bool = True, demand: Demand | None = None,
                 passenger_ids: list[str] | None = None, cap_s: float | None = None):
        """``demand`` replaces the Poisson schedule (door to door: arrival times inf, told
        during the run through :meth:`arrive`), ``passenger_ids`` its ids (default ``p0``,
        ...) and ``cap_s`` the time cap (default :func:`time_cap_s`)."""
        self.scenario = scenario
        self.table = table
        params = air_params(scenario)
        ops = ops_params(scenario)
        if demand is None:
            demand = draw_demand(scenario, table, rng)
        self.demand = demand
        start = initial_vertiports(table.arrival_rate_per_h, scenario["air.agents"])
        fleet = FleetState.grounded(start, table.x, table.y)
        self.start_vertiport = start
        self.world = AirWorld(params, table.x, table.y, table.arrival_rate_per_h, fleet,
                              Passengers.from_demand(self.demand),
                              wind=wind_from_scenario(scenario))
        if ops.enabled:
            try:
                self.world.ops = Operations(ops, fleet.n, len(table), params.dt_s,
                                            grounded_at=start)
            except ValueError as error:
                raise InputError(str(error), file=scenario.source, key="vertiports.stands",
                                 value=ops.stands) from None
            if self.world.wind is not None:
                # energy checks plan every leg into the strongest wind (docs/wind-noise.md)
                self.world.ops.headwind_factor = params.speed_m_s / (
                    params.speed_m_s - self.world.wind.max_speed_m_s)
            # beyond any aircraft's range: cancelled, the run does not wait for them
            self.out_of_range = self.world.ops.out_of_range(self.world)
            self.world.passengers.state[self.out_of_range] = CANCELLED
        assignment, level, trajectory = build_controllers(dict(scenario.values["control"]), rng)
        weight = scenario["noise.level_weight_per_db"]
        if weight > 0:
            level.level_cost = noise_level_cost(scenario, weight)
        self.sim = AirTaxiSim(self.world, assignment, level, trajectory)
        self.agent_ids = [f"air{a}" for a in range(fleet.n)]
        self.passenger_ids = list(passenger_ids) if passenger_ids else self.demand.ids()
        self._slot = {pid: j for j, pid in enumerate(self.passenger_ids)}
        self.cap_s = time_cap_s(scenario, self.demand) if cap_s is None else cap_s
        # fly=False (``--mode ground``): the same demand, but no air fleet and no air files.
        self.fly = fly
        self.holds = np.zeros(fleet.n, dtype=np.int64)  # steps each agent was held on the ground
        # [s] per passenger: time its aircraft was held on the ground with it on board
        self.passenger_hold_s = np.zeros(len(self.world.passengers))
        self.takeoffs = 0
        self.counts = {"los": 0, "nmac": 0}
        self.observers: list[Callable[[StepReport], None]] = []
        self.output_s = 0.0  # wall seconds in the observers

    @property
    def t(self) -> float:
        return self.world.t

    def altitude_m(self) -> np.ndarray:
        """Every agent's altitude [m]: its flight level's height when flying, 0 on the ground."""
        s, f = self.scenario, self.world.fleet
        level_m = s["air.lowest_level_m"] + s["air.level_spacing_m"] * np.maximum(f.level, 0)
        return np.where(f.flying, level_m, 0.0)

    def level_altitude_m(self, levels) -> np.ndarray:
        """The altitude [m] of flight levels ``levels``."""
        s = self.scenario
        return s["air.lowest_level_m"] + s["air.level_spacing_m"] * np.asarray(levels, float)

    @property
    def done(self) -> bool:
        return self.sim.finished or self.world.t >= self.cap_s

    @property
    def delivered_all(self) -> bool:
        return bool(np.all(self.world.passengers.state == DELIVERED))

    def arrive(self, passenger_id: str, t: float) -> None:
        """The passenger is at its origin vertiport at ``t`` (told during the run: door to
        door). Slots are kept in arrival order (:meth:`Passengers.arrive`), ids with them."""
        old = self._slot[passenger_id]
        new = self.world.passengers.arrive(old, t)
        if new != old:
            ids = self.passenger_ids
            ids[new], ids[old] = ids[old], ids[new]
            self._slot[ids[new]], self._slot[ids[old]] = new, old

    def cancel(self, passenger_id: str) -> None:
        """The passenger will never reach the origin vertiport: the run does not wait."""
        self.world.passengers.cancel(self._slot[passenger_id])

    def advance(self) -> StepReport:
        return self.record(self.sim.step())

    def record(self, report: StepReport) -> StepReport:
        """Count a step the simulator took and hand it to the observers (:meth:`advance` does
        both; :mod:`atnp_sumo.env` steps the simulator's phases itself, then calls this)."""
        self.holds[report.held] += 1
        aboard = self.world.fleet.passenger[report.held]
        self.passenger_hold_s[aboard[aboard >= 0]] += self.world.params.dt_s
        self.takeoffs += len(report.took_off)
        for kind, events in report.events.items():
            self.counts[kind] += len(events)
        start = time.perf_counter()
        for observe in self.observers:
            observe(report)
        self.output_s += time.perf_counter() - start
        return report

    @property
    def phase_s(self) -> dict[str, float]:
        """Wall seconds per phase of the air model's steps, and ``output`` (the observers)."""
        return {**self.sim.phase_s, "output": self.output_s}

    def metrics(self) -> dict:
        air = air_metrics(self.world, self.counts["los"], self.counts["nmac"],
                          sampled=self.sim.tracker.sampled_counts,
                          cooldown=self.sim.cooldown.counts)
        air.update(hold_metrics(self.world, self.passenger_hold_s, self.holds, self.takeoffs))
        if self.world.ops is not None:
            air.update(operations_metrics(self.world))
        assignment = self.sim.assignment
        if hasattr(assignment, "matchings"):  # the proposed assignment's candidate sets
            air["candidate_sets"] = int(assignment.matchings)
            air["candidate_sets_truncated"] = int(assignment.truncated)
        return air
