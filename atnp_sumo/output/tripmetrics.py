"""Trip metrics from a SUMO tripinfo file, one function for both modes.

:func:`tripinfo_metrics` reads any SUMO tripinfo file (ours, ``air-tripinfo.xml``, or SUMO's own,
``ground-tripinfo.xml`` from ``--tripinfo-output``) and returns the same metric names for both, so
air taxis and SUMO's ground taxis are compared by one definition:

* ``passengers_delivered``: ``<personinfo>`` whose ride arrived (``ride@arrival`` >= 0) in a
  vehicle (SUMO writes a person removed through TraCI with an arrival and ``vehicle="NULL"``);
* ``wait_mean_s`` / ``wait_max_s``: ``ride@waitingTime`` (appearing at the origin to boarding)
  over all persons in the file, delivered or not (an unfinished person's wait so far);
* ``in_vehicle_mean_s``: ``ride@duration`` of delivered persons;
* ``door_to_door_mean_s``: waiting plus in-vehicle time of delivered persons;
* ``passengers_per_vehicle_hour``: deliveries / (taxis x hours), hours = ``sim_time_s``;
* ``trip_ratio_mean``: ride route length over the straight-line distance between the persons'
  origin and destination vertiports (``od_distance_m``, a mapping person id -> metres);
* ``occupied_distance_m`` / ``occupied_time_s``: sums of the taxis' ``<taxi>`` totals;
* ``mean_speed_m_s``: the taxis' total route length over their total time in service.

Only the standard library and numpy: SUMO's own tools can read the same files.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from atnp_sumo.errors import number_field


def _mean(values) -> float | None:
    return float(np.mean(values)) if len(values) else None


def _arrived(ride) -> bool:
    return number_field(ride, "arrival", missing=-1.0) >= 0 and ride.get("vehicle") != "NULL"


def _person_ride(element):
    """``(person id, wait or None, delivered, ride element)`` of a ``<personinfo>``, or None
    when it has no ride."""
    ride = element.find("ride")
    if ride is None:
        return None
    wait = number_field(ride, "waitingTime", missing=math.nan)
    return (element.get("id"), wait if math.isfinite(wait) and wait >= 0 else None,
            _arrived(ride), ride)


def tripinfo_metrics(path: str | Path, *, sim_time_s: float,
                     od_distance_m: Mapping[str, float] | None = None,
                     taxi_types: tuple[str, ...] | None = None,
                     person_ids: frozenset[str] | None = None) -> dict:
    """Metrics of the persons and taxis in a tripinfo file (see the module docstring).

    ``taxi_types`` limits the vehicles counted as taxis (default: every vehicle with a ``<taxi>``
    child); ``person_ids`` the persons counted (default: all; a user's own scenario has persons
    of its own beside the passengers).
    """
    waits, in_vehicle, door, ratios = [], [], [], []
    delivered = persons = 0
    taxis = 0
    occupied_m = occupied_s = route_m = service_s = 0.0
    for _, element in ET.iterparse(str(path), events=("end",)):
        if element.tag == "personinfo":
            if person_ids is not None and element.get("id") not in person_ids:
                element.clear()
                continue
            persons += 1
            person = _person_ride(element)
            if person is not None:
                pid, wait, arrived, ride = person
                if wait is not None:
                    waits.append(wait)
                if arrived:
                    delivered += 1
                    duration = float(ride.get("duration"))
                    in_vehicle.append(duration)
                    door.append((wait or 0.0) + duration)
                    straight = (od_distance_m or {}).get(pid)
                    if straight:
                        ratios.append(float(ride.get("routeLength")) / straight)
            element.clear()
        elif element.tag == "tripinfo":
            taxi = element.find("taxi")
            if taxi is not None and (taxi_types is None or element.get("vType") in taxi_types):
                taxis += 1
                occupied_m += float(taxi.get("occupiedDistance"))
                occupied_s += float(taxi.get("occupiedTime"))
                route_m += float(element.get("routeLength"))
                service_s += float(element.get("duration"))
            element.clear()
    vehicle_hours = taxis * sim_time_s / 3600.0
    return {
        "passengers_total": persons,
        "passengers_delivered": delivered,
        "taxis": taxis,
        "passengers_per_vehicle_hour": delivered / vehicle_hours if vehicle_hours else None,
        "wait_mean_s": _mean(waits),
        "wait_max_s": float(max(waits)) if waits else None,
        "in_vehicle_mean_s": _mean(in_vehicle),
        "door_to_door_mean_s": _mean(door),
        "trip_ratio_mean": _mean(ratios),
        "occupied_distance_m": occupied_m,
        "occupied_time_s": occupied_s,
        "mean_speed_m_s": route_m / service_s if service_s else None,
    }


def ride_times(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(waits of every person in the file, door-to-door times of the delivered ones) [s]."""
    waits, door = [], []
    for _, element in ET.iterparse(str(path), events=("end",)):
        if element.tag == "personinfo":
            person = _person_ride(element)
            if person is not None and person[1] is not None:
                _, wait, arrived, ride = person
                waits.append(wait)
                if arrived:
                    door.append(wait + number_field(ride, "duration"))
            element.clear()
    return np.asarray(waits), np.asarray(door)


def delivery_times(path: str | Path) -> np.ndarray:
    """Sorted times [s] at which the persons of a tripinfo file were delivered."""
    times = []
    for _, element in ET.iterparse(str(path), events=("end",)):
        if element.tag == "personinfo":
            person = _person_ride(element)
            if person is not None and person[2]:
                times.append(number_field(person[3], "arrival"))
            element.clear()
    return np.sort(np.asarray(times, float))
