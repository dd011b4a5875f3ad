"""One air-taxi run: the world built from a scenario, stepped, and logged as it goes.

No SUMO here: :mod:`atnp_sumo.sumo.cosim` drives :meth:`AirRun.advance` from SUMO's clock, and
tests drive it directly. Outputs (in the run's output folder), all complete at every moment:

* ``air-tripinfo.xml``: one ``<personinfo>`` per delivered passenger (when delivered) and, at the
  end, one ``<tripinfo vType="airtaxi">`` per air taxi with its ``<taxi>`` totals;
* ``air-fcd.xml``: every airborne taxi at every dt (network x/y, altitude z of its flight
  level, SUMO angle, speed); ``air-fcd-geo.xml``: the same with lon/lat as x/y, as SUMO's
  ``--fcd-output.geo`` writes (SUMO's FCD schema has no separate lon/lat attributes);
* ``conflicts.csv``: every LOS and NMAC encounter, appended per step;
* ``passengers.csv``: every passenger of the schedule with origin, destination and times;
* ``summary.json``: configuration, seed, metrics (:mod:`atnp_sumo.metrics`), wall time.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo import __version__
from atnp_sumo.config import Scenario
from atnp_sumo.control.registry import build_controllers
from atnp_sumo.demand import Demand, poisson_demand
from atnp_sumo.fleet import FleetState
from atnp_sumo.metrics import air_metrics
from atnp_sumo.output.events import ConflictLog
from atnp_sumo.output.fcd import FcdWriter
from atnp_sumo.output.summary import write_summary_json
from atnp_sumo.output.tripinfo import TripinfoWriter
from atnp_sumo.sim import AirTaxiSim, StepReport
from atnp_sumo.vertiport_map import VertiportTable, write_text_atomic
from atnp_sumo.world import DELIVERED, AirParams, AirWorld, Passengers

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


@dataclass
class RunOutputs:
    directory: Path

    def path(self, name: str) -> Path:
        return self.directory / name


class AirRun:
    """Builds the world from a scenario and its vertiport map, steps it, writes the logs."""

    def __init__(self, scenario: Scenario, table: VertiportTable, rng: np.random.Generator,
                 out_dir: Path, *, fly: bool = True):
        self.scenario = scenario
        self.table = table
        self.out = RunOutputs(Path(out_dir))
        params = air_params(scenario)
        self.demand = poisson_demand(table.arrival_rate_per_h, passenger_count(scenario), rng)
        start = initial_vertiports(table.arrival_rate_per_h, scenario["air.agents"])
        fleet = FleetState.grounded(start, table.x, table.y)
        self.start_vertiport = start
        self.world = AirWorld(params, table.x, table.y, table.arrival_rate_per_h, fleet,
                              Passengers.from_demand(self.demand))
        assignment, level, trajectory = build_controllers(dict(scenario.values["control"]), rng)
        self.sim = AirTaxiSim(self.world, assignment, level, trajectory)
        self.agent_ids = [f"air{a}" for a in range(fleet.n)]
        self.passenger_ids = self.demand.ids()
        self.cap_s = time_cap_s(scenario, self.demand)
        self.holds = np.zeros(fleet.n, dtype=np.int64)
        self._altitude = (scenario["air.lowest_level_m"]
                          + scenario["air.level_spacing_m"] * np.arange(params.flight_levels))
        # fly=False (``--mode ground``): the same demand, but no air fleet and no air files.
        self.fly = fly
        self.tripinfo = TripinfoWriter(self.out.path(TRIPINFO)) if fly else None
        self.conflicts = (ConflictLog(self.out.path(CONFLICTS))
                          if scenario["output.conflict_log"] and fly else None)
        self.fcd = self.fcd_geo = None
        if scenario["output.fcd"] and fly:
            self.fcd = FcdWriter(self.out.path(FCD))
            self.fcd_geo = FcdWriter(self.out.path(FCD_GEO), geo=True)
        self.counts = {"los": 0, "nmac": 0}
        self.finished_outputs = False

    @property
    def t(self) -> float:
        return self.world.t

    @property
    def done(self) -> bool:
        return self.sim.finished or self.world.t >= self.cap_s

    def advance(self) -> StepReport:
        report = self.sim.step()
        self._record(report)
        return report

    def _record(self, report: StepReport) -> None:
        w, f = self.world, self.world.fleet
        self.holds[report.held] += 1
        airborne = np.flatnonzero(f.flying)
        if self.fcd is not None:
            ids = [self.agent_ids[a] for a in airborne.tolist()]
            z = self._altitude[f.level[airborne]]
            speed = np.full(len(airborne), w.params.speed_m_s)
            self.fcd.write_step(report.t_end, ids, f.x[airborne], f.y[airborne], z,
                                f.heading[airborne], speed)
            lon, lat = self.table.region.to_lonlat(f.x[airborne], f.y[airborne])
            self.fcd_geo.write_step(report.t_end, ids, f.x[airborne], f.y[airborne], z,
                                    f.heading[airborne], speed, lon=lon, lat=lat)
        for kind, events in report.events.items():
            self.counts[kind] += len(events)
            if len(events) == 0 or self.conflicts is None:
                continue
            lon, lat = self.table.region.to_lonlat(events.x, events.y)
            self.conflicts.write_events(
                kind, events.t, [self.agent_ids[i] for i in events.i.tolist()],
                [self.agent_ids[j] for j in events.j.tolist()], events.distance, events.level,
                events.x, events.y, lon, lat)
        pax = w.passengers
        for j in report.delivered.tolist():
            self.tripinfo.write_person(
                self.passenger_ids[j], float(pax.time_s[j]), float(pax.dropoff_s[j]),
                {"vehicle": self.agent_ids[int(pax.agent[j])], "depart": float(pax.pickup_s[j]),
                 "arrival": float(pax.dropoff_s[j]),
                 "waitingTime": float(pax.pickup_s[j] - pax.time_s[j]),
                 "duration": float(pax.dropoff_s[j] - pax.pickup_s[j]),
                 "routeLength": float(pax.flown_m[j])})

    def _write_unfinished_passengers(self) -> None:
        """Passengers who had arrived but were not delivered when the run ended, as SUMO's
        ``--tripinfo-output.write-unfinished`` writes them: the wait so far, -1 for what did
        not happen."""
        pax, t = self.world.passengers, self.world.t
        for j in np.flatnonzero((pax.time_s <= t) & (pax.state != DELIVERED)).tolist():
            picked = not np.isnan(pax.pickup_s[j])
            self.tripinfo.write_person(
                self.passenger_ids[j], float(pax.time_s[j]), None,
                {"vehicle": self.agent_ids[int(pax.agent[j])] if picked else "",
                 "depart": float(pax.pickup_s[j]) if picked else None, "arrival": None,
                 "waitingTime": float((pax.pickup_s[j] if picked else t) - pax.time_s[j]),
                 "duration": None, "routeLength": float(pax.flown_m[j]) if picked else None})

    def _write_taxis(self) -> None:
        w, f = self.world, self.world.fleet
        vp = self.table.ids
        for a, aid in enumerate(self.agent_ids):
            in_service = w.t
            self.tripinfo.write_vehicle(
                aid, 0.0, in_service, in_service, float(w.flown_m[a]),
                taxi={"customers": int(w.customers[a]), "occupiedDistance": float(w.occupied_m[a]),
                      "occupiedTime": float(w.occupied_s[a])},
                departLane=vp[int(self.start_vertiport[a])],
                arrivalLane=vp[int(f.grounded_at[a])] if f.grounded_at[a] >= 0 else "",
                waitingTime=float(self.holds[a] * w.params.dt_s), waitingCount=int(self.holds[a]),
                vaporized="" if f.grounded_at[a] >= 0 else "end")

    def _passengers_csv(self) -> str:
        pax = self.world.passengers
        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["id", "origin", "destination", "arrival_s", "pickup_s", "dropoff_s",
                         "agent", "flown_m", "state"])
        states = {0: "future", 1: "waiting", 2: "riding", 3: "delivered"}

        def fmt(v):
            return "" if np.isnan(v) else f"{v:.2f}"

        for j, pid in enumerate(self.passenger_ids):
            writer.writerow([
                pid, self.table.ids[pax.origin[j]], self.table.ids[pax.destination[j]],
                fmt(pax.time_s[j]), fmt(pax.pickup_s[j]), fmt(pax.dropoff_s[j]),
                self.agent_ids[pax.agent[j]] if pax.agent[j] >= 0 else "", f"{pax.flown_m[j]:.2f}",
                states[int(pax.state[j])]])
        return out.getvalue()

    def metrics(self) -> dict:
        air = air_metrics(self.world, self.counts["los"], self.counts["nmac"],
                          sampled=self.sim.tracker.sampled_counts,
                          cooldown=self.sim.cooldown.counts)
        assignment = self.sim.assignment
        if hasattr(assignment, "matchings"):  # the proposed assignment's candidate sets
            air["candidate_sets"] = int(assignment.matchings)
            air["candidate_sets_truncated"] = int(assignment.truncated)
        return air

    def finish(self, *, interrupted: bool, wall_time_s: float, extra: dict | None = None
               ) -> dict:
        """Write the taxis' tripinfos, passengers.csv and summary.json; close every file."""
        if not self.finished_outputs:
            if self.fly:
                self._write_unfinished_passengers()
                self._write_taxis()
            self.close()
            write_text_atomic(self.out.path(PASSENGERS), self._passengers_csv())
            self.finished_outputs = True
        air = self.metrics()
        delivered_all = bool(np.all(self.world.passengers.state == DELIVERED))
        air["end_reason"] = ("interrupted" if interrupted else "all delivered" if delivered_all
                             else "time cap")
        air["time_cap_s"] = self.cap_s
        # the run's clock is SUMO's: it may go on after the air side is done (ground taxis)
        sim_end = max(self.world.t, float((extra or {}).get("timing_s", {}).get("end_time_s", 0)))
        summary = {
            "atnp_sumo_version": __version__,
            "scenario": str(self.scenario.directory),
            "seed": self.scenario["seed"],
            "config": self.scenario.flat(),
            "wall_time_s": wall_time_s,
            "sim_time_s": sim_end,
            "real_time_factor": (sim_end / wall_time_s) if wall_time_s > 0 else None,
            "interrupted": interrupted,
            "files": sorted(p.name for p in self.out.directory.iterdir()
                            if p.is_file() and not p.name.startswith(".")) + [SUMMARY],
        }
        summary["files"] = sorted(set(summary["files"]))
        if self.fly:
            summary["air"] = air
        if extra:
            summary.update(extra)
        write_summary_json(self.out.path(SUMMARY), summary)
        return summary

    def close(self) -> None:
        for writer in (self.tripinfo, self.conflicts, self.fcd, self.fcd_geo):
            if writer is not None:
                writer.close()
