"""The figures of vertiport operations (pads, charge) and of door-to-door trips, when the run
wrote their files.
"""

from __future__ import annotations

import csv
import math
import xml.etree.ElementTree as ET
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from atnp_sumo.errors import (
    InputError,
    number_field,
    text_field,
)
from atnp_sumo.experiments.plot_figures import region_backdrop
from atnp_sumo.experiments.plot_folder import RunFolder, read_passengers, read_vertiports, reading
from atnp_sumo.runs.airrun import PASSENGERS
from atnp_sumo.runs.door import DOOR_TRIPS
from atnp_sumo.runs.pipeline import VERTIPORTS_CSV as VERTIPORTS


def operations_figures(run: RunFolder) -> tuple[list, list[str]]:
    """pad-occupancy.png (vertiport-events.csv), aircraft-charge.png (air-battery.xml) and
    demand-profile.png (passengers.csv), for runs with vertiport operations."""
    from atnp_sumo.output import plots
    from atnp_sumo.output.operations import BATTERY_FILE, EVENTS_FILE

    s = run.scenario
    figures, notes = [], []
    end_s = float(run.summary.get("sim_time_s") or 0.0)
    events_path = run.path(EVENTS_FILE)
    if events_path.is_file():
        times, occupancy, holding, ids = pad_timeline(events_path, read_vertiports(
            run.path(VERTIPORTS)).ids, end_s)
        figures.append(("pad-occupancy.png", partial(
            plots.plot_pad_occupancy, title=f"{run.label}: aircraft on pads and holding, per "
            "vertiport", times_s=times, occupancy=occupancy, holding=holding,
            vertiport_ids=ids, pads=s["vertiports.pads"], start_hour=s["demand.start_hour"])))
    else:
        notes.append(f"no {EVENTS_FILE} (no vertiport operations): no pad-occupancy.png")
    battery_path = run.path(BATTERY_FILE)
    if battery_path.is_file():
        series = charge_series(battery_path, s["air.battery_kwh"])
        figures.append(("aircraft-charge.png", partial(
            plots.plot_aircraft_charge, title=f"{run.label}: charge of {len(series)} aircraft "
            "(the lowest first)", series=series, reserve=s["air.reserve_fraction"],
            limit=s["air.charge_limit_fraction"])))
    elif s["air.battery_kwh"] > 0:
        notes.append(f"no {BATTERY_FILE} (output.battery is off): no aircraft-charge.png")
    if run.path(PASSENGERS).is_file():
        pax = read_passengers(run.path(PASSENGERS))
        hours = max(1, math.ceil(max(end_s, float(np.nanmax(pax.arrival_s, initial=0))) / 3600))
        edges = np.arange(hours + 1) * 3600.0
        arrivals = np.histogram(pax.arrival_s[np.isfinite(pax.arrival_s)], bins=edges)[0]
        deliveries = np.histogram(pax.dropoff_s[np.isfinite(pax.dropoff_s)], bins=edges)[0]
        expected = None
        try:
            from atnp_sumo.runs.airrun import demand_profile

            profile = demand_profile(s)
            rates = read_vertiport_rates(run.path(VERTIPORTS))
            hourly = np.ones(24) if profile is None else profile
            expected = rates.sum() * hourly[(s["demand.start_hour"] + np.arange(hours)) % 24]
            if s["demand.duration_h"] > 0:
                expected[np.arange(hours) >= s["demand.duration_h"]] = 0.0
        except InputError as error:
            notes.append(f"demand-profile.png without the expected line: {error}")
        figures.append(("demand-profile.png", partial(
            plots.plot_demand_profile, title=f"{run.label}: demand ({s['demand.profile']}) against "
            "deliveries", hour_edges_s=edges, arrivals=arrivals, deliveries=deliveries,
            expected=expected)))
    return figures, notes


def pad_timeline(path: Path, vertiport_ids: list[str], end_s: float):
    """From vertiport-events.csv: times, aircraft on pads ``(m, T)`` and aircraft holding
    ``(m, T)`` after each time (a landing or a move to a pad adds one, a takeoff or a move to a
    stand takes one away)."""
    index = {v: k for k, v in enumerate(vertiport_ids)}
    pad_delta = {"land": 1, "to_pad": 1, "takeoff": -1, "to_stand": -1}
    hold_delta = {"hold_start": 1, "hold_end": -1}
    with reading(path), path.open(encoding="utf-8", newline="") as f:
        rows = [(number_field(r, "time_s"), index[r["vertiport"]], text_field(r, "event"))
                for r in csv.DictReader(f) if text_field(r, "vertiport") in index]
    times = sorted({0.0, end_s, *(t for t, _, _ in rows)})
    slot = {t: k for k, t in enumerate(times)}
    on_pads = np.zeros((len(vertiport_ids), len(times)))
    holding = np.zeros_like(on_pads)
    for t, v, event in rows:
        on_pads[v, slot[t]] += pad_delta.get(event, 0)
        holding[v, slot[t]] += hold_delta.get(event, 0)
    return np.asarray(times), np.cumsum(on_pads, axis=1), np.cumsum(holding, axis=1), \
        vertiport_ids


def charge_series(path: Path, battery_kwh: float, count: int = 5) -> dict[str, tuple]:
    """State of charge (share) over time of ``count`` aircraft from air-battery.xml: the one
    that went lowest, then the first ids."""
    soc: dict[str, list] = {}
    times: list[float] = []
    with reading(path):
        for _, element in ET.iterparse(path, events=("end",)):
            if element.tag == "vehicle":
                soc.setdefault(text_field(element, "id"), []).append(
                    number_field(element, "actualBatteryCapacity") / 1000.0 / battery_kwh)
            elif element.tag == "timestep":
                times.append(number_field(element, "time"))
                element.clear()
    if not soc:
        return {}
    lowest = min(soc, key=lambda k: min(soc[k]))
    chosen = [lowest] + [k for k in soc if k != lowest][: count - 1]
    return {k: (np.asarray(times[: len(soc[k])]), np.asarray(soc[k])) for k in chosen}


def read_vertiport_rates(path: Path) -> np.ndarray:
    with reading(path), path.open(encoding="utf-8", newline="") as f:
        return np.array([number_field(r, "arrival_rate_per_h") for r in csv.DictReader(f)])


def door_figures(run: RunFolder) -> list[tuple[str, Callable[[Path], None]]]:
    """door-time-saved.png, door-legs.png and door-map.png from door-trips.csv."""
    from atnp_sumo.output.plots import plot_door_legs, plot_door_map, plot_door_time_saved
    from atnp_sumo.runs.door import read_door_trips

    trips = read_door_trips(run.path(DOOR_TRIPS))
    if not trips:
        return []
    block = run.summary.get("door_to_door") or {}
    saved = trips["car_total_s"] - trips["total_s"]
    label = f"{run.label}: door to door"
    vertiports = read_vertiports(run.path(VERTIPORTS))
    delivered = np.isfinite(trips["total_s"])

    def mean(values):
        values = values[np.isfinite(values)]
        return float(values.mean()) if len(values) else None

    legs = {k: mean(trips[k][delivered]) for k in ("access_s", "vertiport_wait_s", "flight_s",
                                                   "egress_s")}
    return [
        ("door-time-saved.png", partial(
            plot_door_time_saved, title=f"{label}: time saved by air against the car, per "
            "traveller", straight_m=trips["straight_m"], saved_s=saved,
            access_mode=trips["access_mode"], break_even_m=block.get("break_even_straight_m"))),
        ("door-legs.png", partial(
            plot_door_legs, title=f"{label}: where the time goes ({int(delivered.sum())} "
            "travellers by air)", legs_s=legs, car_s=mean(trips["car_total_s"]),
            taxi_s=mean(trips["taxi_total_s"]), taxi_wait_s=mean(trips["taxi_wait_s"]))),
        ("door-map.png", partial(
            plot_door_map, backdrop=region_backdrop(run.scenario),
            title=f"{label}: origins coloured by the time air saves against the car",
            origin_x=trips["origin_x"],
            origin_y=trips["origin_y"], saved_s=saved, vertiport_x=vertiports.x,
            vertiport_y=vertiports.y, vertiport_ids=vertiports.ids)),
    ]


