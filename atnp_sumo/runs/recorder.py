"""Writing a run's air files as it goes, so that a run stopped at any moment leaves valid files.

:class:`AirRecorder` observes an :class:`~atnp_sumo.runs.airrun.AirRun`: every step it appends
the delivered passengers to ``air-tripinfo.xml``, the airborne taxis to the FCD files and the
encounters to ``conflicts.csv``; at the end it adds the unfinished passengers and the taxis, and
writes ``passengers.csv``.
"""

from __future__ import annotations

import contextlib
import csv
import io
from pathlib import Path

import numpy as np

from atnp_sumo.air.sim import StepReport
from atnp_sumo.air.world import DELIVERED
from atnp_sumo.files import atomic_write_text
from atnp_sumo.output.airstates import FILE_NAME as STATES_FILE
from atnp_sumo.output.airstates import StateLog, taxi_states
from atnp_sumo.output.events import ConflictLog
from atnp_sumo.output.fcd import FcdWriter
from atnp_sumo.output.operations import BATTERY_FILE, EVENTS_FILE, BatteryWriter, VertiportEventLog
from atnp_sumo.output.tripinfo import TripinfoWriter
from atnp_sumo.runs.airrun import CONFLICTS, FCD, FCD_GEO, PASSENGERS, TRIPINFO, AirRun


class AirRecorder:
    """The air files of ``run`` in ``out_dir``; ``finish()`` completes and closes them."""

    def __init__(self, run: AirRun, out_dir: Path):
        self.run = run
        self.directory = Path(out_dir)
        scenario, fly = run.scenario, run.fly
        self.tripinfo = self.conflicts = self.fcd = self.fcd_geo = self.states = None
        self.vertiport_events = self.battery = None
        self._altitude = (scenario["air.lowest_level_m"] + scenario["air.level_spacing_m"]
                          * np.arange(run.world.params.flight_levels))
        self.finished = False
        try:
            self._open(scenario, fly)
            if self.states is not None:  # where every taxi starts
                f = run.world.fleet
                self.states.write_changes(run.world.t, taxi_states(f.flying, f.passenger, []),
                                          f.x, f.y, run.altitude_m())
        except BaseException:
            self.close()  # those already open: none left behind
            raise
        run.observers.append(self.record)

    def _open(self, scenario, fly: bool) -> None:
        run = self.run
        self.tripinfo = TripinfoWriter(self.path(TRIPINFO)) if fly else None
        self.conflicts = (ConflictLog(self.path(CONFLICTS))
                          if scenario["output.conflict_log"] and fly else None)
        self.fcd = self.fcd_geo = self.states = None
        if scenario["output.fcd"] and fly:
            self.fcd = FcdWriter(self.path(FCD))
            self.fcd_geo = FcdWriter(self.path(FCD_GEO), geo=True)
            self.states = StateLog(self.path(STATES_FILE), run.agent_ids)
        ops = run.world.ops
        self.vertiport_events = (VertiportEventLog(self.path(EVENTS_FILE))
                                 if ops is not None and fly else None)
        self.battery = (BatteryWriter(self.path(BATTERY_FILE), run.agent_ids, run.table.ids,
                                      ops.params.battery_kwh)
                        if ops is not None and fly and scenario["output.battery"] else None)

    def path(self, name: str) -> Path:
        return self.directory / name

    def record(self, report: StepReport) -> None:
        run = self.run
        w, f = run.world, run.world.fleet
        if self.fcd is not None:
            airborne = np.flatnonzero(f.flying)
            ids = [run.agent_ids[a] for a in airborne.tolist()]
            z = self._altitude[f.level[airborne]]
            speed = np.full(len(airborne), w.params.speed_m_s)
            self.fcd.write_step(report.t_end, ids, f.x[airborne], f.y[airborne], z,
                                f.heading[airborne], speed)
            lon, lat = run.table.region.to_lonlat(f.x[airborne], f.y[airborne])
            self.fcd_geo.write_step(report.t_end, ids, f.x[airborne], f.y[airborne], z,
                                    f.heading[airborne], speed, lon=lon, lat=lat)
            state = taxi_states(f.flying, f.passenger, report.held)
            self.states.write_changes(report.t_end, state, f.x, f.y, run.altitude_m())
        if self.vertiport_events is not None:
            self.vertiport_events.write_events(report.operations, run.table.ids, run.agent_ids)
        if self.battery is not None:
            ops = w.ops
            grounded = f.grounded_at >= 0
            self.battery.write_step(
                report.t_end, ops.soc, ops.step_used, ops.used_kwh, ops.step_charged,
                np.where(ops.charging, f.grounded_at, -1), f.x, f.y,
                np.where(grounded, 0.0, w.params.speed_m_s),
                np.where(grounded, report.t_end - ops.parked_since, 0.0))
        if self.conflicts is not None:
            for kind, events in report.events.items():
                if len(events) == 0:
                    continue
                lon, lat = run.table.region.to_lonlat(events.x, events.y)
                self.conflicts.write_events(
                    kind, events.t, [run.agent_ids[i] for i in events.i.tolist()],
                    [run.agent_ids[j] for j in events.j.tolist()], events.distance,
                    events.level, events.x, events.y, lon, lat)
        if self.tripinfo is None:
            return
        pax = w.passengers
        for j in report.delivered.tolist():
            self.tripinfo.write_person(
                run.passenger_ids[j], float(pax.time_s[j]), float(pax.dropoff_s[j]),
                {"vehicle": run.agent_ids[int(pax.agent[j])], "depart": float(pax.pickup_s[j]),
                 "arrival": float(pax.dropoff_s[j]),
                 "waitingTime": float(pax.pickup_s[j] - pax.time_s[j]),
                 "duration": float(pax.dropoff_s[j] - pax.pickup_s[j]),
                 "routeLength": float(pax.flown_m[j])})

    def _write_unfinished_passengers(self) -> None:
        """Passengers who had arrived but were not delivered when the run ended, as SUMO's
        ``--tripinfo-output.write-unfinished`` writes them: the wait so far, -1 for what did
        not happen."""
        run = self.run
        pax, t = run.world.passengers, run.world.t
        for j in np.flatnonzero((pax.time_s <= t) & (pax.state != DELIVERED)).tolist():
            picked = not np.isnan(pax.pickup_s[j])
            self.tripinfo.write_person(
                run.passenger_ids[j], float(pax.time_s[j]), None,
                {"vehicle": run.agent_ids[int(pax.agent[j])] if picked else "",
                 "depart": float(pax.pickup_s[j]) if picked else None, "arrival": None,
                 "waitingTime": float((pax.pickup_s[j] if picked else t) - pax.time_s[j]),
                 # on board: SUMO's ride duration is the time since boarding
                 "duration": float(t - pax.pickup_s[j]) if picked else None,
                 "routeLength": float(pax.flown_m[j]) if picked else None})

    def _write_taxis(self) -> None:
        run = self.run
        w = run.world
        vp = run.table.ids
        # A taxi never arrives: like SUMO's taxi device, each is in service until the end
        # (arrival -1, vaporized "end"). Held for traffic is SUMO's waiting; the rest of the
        # time on a pad is its stop time.
        for a, aid in enumerate(run.agent_ids):
            held_s = float(run.holds[a] * w.params.dt_s)
            self.tripinfo.write_vehicle(
                aid, 0.0, None, w.t, float(w.flown_m[a]),
                taxi={"customers": int(w.customers[a]), "occupiedDistance": float(w.occupied_m[a]),
                      "occupiedTime": float(w.occupied_s[a])},
                departLane=vp[int(run.start_vertiport[a])],
                waitingTime=held_s, waitingCount=int(run.holds[a]),
                # (max: sums of a dt like 0.1 may round below the product)
                stopTime=max(0.0, float(w.grounded_s[a]) - held_s), vaporized="end")

    def finish(self) -> None:
        """Write the taxis' tripinfos and ``passengers.csv``; close every file, each even when
        another fails (a full disk). Once only: a second call does nothing."""
        if self.finished:
            return
        self.finished = True
        with self._closing():
            if self.tripinfo is not None:
                self._write_unfinished_passengers()
                self._write_taxis()
        atomic_write_text(self.path(PASSENGERS), passengers_csv(self.run))

    def _closing(self) -> contextlib.ExitStack:
        """Every writer closed when the block ends, each in its own guard: the first error
        is raised, and no file is left open behind it."""
        stack = contextlib.ExitStack()
        for writer in (self.tripinfo, self.conflicts, self.fcd, self.fcd_geo, self.states,
                       self.vertiport_events, self.battery):
            if writer is not None:
                stack.callback(writer.close)
        return stack

    def close(self) -> None:
        with self._closing():
            pass


PASSENGER_STATES = {0: "future", 1: "waiting", 2: "riding", 3: "delivered", 4: "cancelled"}


def passenger_columns(run: AirRun) -> dict[str, np.ndarray]:
    """The per-passenger table of a run, one array per column of ``passengers.csv`` (times in
    s, NaN for what did not happen; ``agent`` is "" for a passenger never picked up)."""
    pax, table = run.world.passengers, run.table
    ids = np.asarray(run.agent_ids + [""], dtype=object)
    return {
        "id": np.asarray(run.passenger_ids, dtype=object),
        "origin": np.asarray(table.ids, dtype=object)[pax.origin],
        "destination": np.asarray(table.ids, dtype=object)[pax.destination],
        "arrival_s": pax.time_s.copy(),
        "pickup_s": pax.pickup_s.copy(),
        "dropoff_s": pax.dropoff_s.copy(),
        "agent": ids[np.where(pax.agent >= 0, pax.agent, -1)],
        "flown_m": pax.flown_m.copy(),
        "state": np.asarray([PASSENGER_STATES[int(s)] for s in pax.state], dtype=object),
    }


def passengers_csv(run: AirRun) -> str:
    columns = passenger_columns(run)
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(list(columns))

    def fmt(v):
        return "" if not np.isfinite(v) else f"{v:.2f}"

    for j in range(len(columns["id"])):
        writer.writerow([
            columns["id"][j], columns["origin"][j], columns["destination"][j],
            fmt(columns["arrival_s"][j]), fmt(columns["pickup_s"][j]),
            fmt(columns["dropoff_s"][j]), columns["agent"][j], f"{columns['flown_m'][j]:.2f}",
            columns["state"][j]])
    return out.getvalue()
