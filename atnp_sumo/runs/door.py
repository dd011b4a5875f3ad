"""Door-to-door runs (``demand.trips = "door-to-door"``): the plan, SUMO's inputs, the results.

The run is the usual co-simulation (:mod:`atnp_sumo.runs.pipeline`) with three differences:

* the air demand is not drawn up front: travellers leave their doors (:mod:`~atnp_sumo.sumo.
  doorplan`), SUMO carries them to a vertiport, and each becomes an air passenger when SUMO
  reports it there (:mod:`~atnp_sumo.sumo.doorside`);
* the same travellers also go door to door by car and by SUMO ground taxi in the same SUMO run
  (the alternatives), or, with ``ground.taxis = "auto"``, by ground taxi in re-runs of SUMO
  that size the taxi fleet (:func:`size_ground_taxis`);
* the results are per traveller: ``door-trips.csv`` (:func:`door_columns`) and the
  ``door_to_door`` block of ``summary.json`` (:func:`door_summary`).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.air.demand import Demand
from atnp_sumo.config import Scenario
from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_write_text, claim
from atnp_sumo.maps.vertiport_map import VertiportTable
from atnp_sumo.runs.airrun import air_params, initial_vertiports, passenger_count
from atnp_sumo.sumo.names import DOOR_LEGS_FILE

DOOR_TRIPS = "door-trips.csv"
DOOR_FLEETS = "door-taxis.rou.xml"
DOOR_CAR = "door-car.rou.xml"
DOOR_TAXI = "door-taxi.rou.xml"
DOOR_PLANS = "door-plans.rou.xml"
DOOR_LEGS = DOOR_LEGS_FILE  # the access and egress legs fed live, for the replay
TAXI_TRIPINFO = "ground-taxi-tripinfo.xml"
TAXI_SIZING = "ground-taxi-sizing.csv"
SIZING_FLEET = "ground-taxi-sizing.rou.xml"
SIZING_TRIAL = "ground-taxi-trial.xml"
SIZING_LOG = "ground-taxi-messages.log"
DOOR_FILES = (DOOR_TRIPS, DOOR_FLEETS, DOOR_CAR, DOOR_TAXI, DOOR_PLANS, DOOR_LEGS, TAXI_TRIPINFO,
              TAXI_SIZING, SIZING_FLEET, SIZING_TRIAL, SIZING_LOG, "door-time-saved.png",
              "door-legs.png", "door-map.png")


def is_door_to_door(scenario: Scenario) -> bool:
    return scenario["demand.trips"] == "door-to-door"


def check_door_scenario(scenario: Scenario, *, sumo: bool) -> None:
    """What a door-to-door run needs, refused with one line otherwise."""
    if not is_door_to_door(scenario):
        if scenario["ground.taxis"] == "auto":
            raise InputError("'auto' sizes the ground taxis of door-to-door trips only "
                             "(demand.trips = \"door-to-door\"); give a number",
                             file=scenario.source, key="ground.taxis", value="auto")
        return
    if not sumo:
        raise InputError("door-to-door trips need SUMO for their ground legs",
                         file=scenario.source, key="sumo.enabled", value=False)
    if scenario["mode"] != "both":
        raise InputError("door-to-door trips fly and drive the same travellers: mode must be "
                         "\"both\"", file=scenario.source, key="mode", value=scenario["mode"])


@dataclass
class DoorSetup:
    """The plan of a door-to-door run and the air demand it implies."""

    plan: object  # DoorPlan
    demand: Demand
    cap_s: float
    rng: np.random.Generator  # the run's one generator, for the background traffic


def plan_run(scenario: Scenario, table: VertiportTable, rng: np.random.Generator) -> DoorSetup:
    """Draw the travellers (from the run's generator, after the map) and their vertiports."""
    from atnp_sumo.maps.roads import network_path
    from atnp_sumo.sumo.doorplan import plan_door_trips
    from atnp_sumo.sumo.roadgraph import RoadGraph

    net = network_path(table.region)
    roads = RoadGraph.from_net(net)
    count = passenger_count(scenario)
    rate = float(np.sum(table.arrival_rate_per_h))
    params = air_params(scenario)
    if not table.population.total > 0:
        raise InputError("the population grid holds nobody: no door-to-door travellers to "
                         "draw", file=scenario.source, key="map.population",
                         value=scenario["map.population"])
    plan = plan_door_trips(table, roads, net, count=count, rate_per_h=rate, rng=rng,
                           walk_limit_m=scenario["door.walk_limit_m"], ride=scenario["door.ride"],
                           flight_time_s=params.min_flight_time_s,
                           step_length_s=scenario["sumo.step_length_s"])
    reachable = plan.reachable
    demand = Demand(np.full(count, np.inf), np.where(reachable, plan.origin_vp, 0),
                    np.where(reachable, plan.dest_vp, 1))
    cap = scenario["demand.time_cap_s"]
    if cap <= 0:
        longest = np.nanmax(plan.estimate_s) if reachable.any() else 0.0
        cap = 2.0 * (float(plan.depart_s[-1]) if count else 0.0) + 7200.0 + 2.0 * longest
    return DoorSetup(plan, demand, float(cap), rng)


def drivable(table: VertiportTable, plan) -> np.ndarray:
    """Whether a car can drive from each traveller's origin to its destination, on the
    network's junction graph: exact, through its strongly connected pieces (one search over
    the pieces per distinct origin piece; a city network has one big piece and a few small)."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components

    from atnp_sumo.maps.roads import network_path
    from atnp_sumo.sumo.roadgraph import RoadGraph

    roads = RoadGraph.from_net(network_path(table.region))
    pieces, label = connected_components(roads._matrix(), directed=True, connection="strong")
    a, b = label[roads.edge_from], label[roads.edge_to]
    between = a != b
    condensed = csr_matrix((np.ones(int(between.sum())), (a[between], b[between])),
                           shape=(pieces, pieces))
    index = {str(e): k for k, e in enumerate(roads.edge_id)}
    reach: dict[int, set] = {}
    out = np.zeros(len(plan), dtype=bool)
    for k in range(len(plan)):
        o, d = index.get(plan.origin_edge[k]), index.get(plan.dest_edge[k])
        if o is None or d is None:
            continue
        if o == d and plan.dest_pos[k] >= plan.origin_pos[k]:
            out[k] = True
            continue
        start = int(label[roads.edge_to[o]])
        if start not in reach:
            reach[start] = set(breadth_first_order(condensed, start, directed=True,
                                                   return_predecessors=False).tolist())
        out[k] = int(label[roads.edge_from[d]]) in reach[start]
    return out


def write_sumo_inputs(out_dir: Path, scenario: Scenario, table: VertiportTable, plan
                      ) -> tuple[list[str], dict]:
    """The route files of a door-to-door run: the taxi fleets, the car alternative and the
    taxi alternative. Returns the route files the main SUMO run loads and counts."""
    from atnp_sumo.sumo.doorside import (
        ALT_LINE,
        ALT_PREFIX,
        DOOR_LINE,
        DOOR_PREFIX,
        write_alternatives,
        write_fleets,
    )

    agents = scenario["air.agents"]
    rates = table.arrival_rate_per_h
    auto = scenario["ground.taxis"] == "auto"
    fleets = []
    if scenario["door.ride"] == "taxi":
        fleets.append((DOOR_PREFIX, DOOR_LINE, initial_vertiports(rates, scenario["door.taxis"]
                                                              or agents)))
    alt_taxis = 0 if auto else (scenario["ground.taxis"] or agents)
    if alt_taxis:
        fleets.append((ALT_PREFIX, ALT_LINE, initial_vertiports(rates, alt_taxis)))
    durations = {"pickup_s": scenario["ground.pickup_duration_s"],
                 "dropoff_s": scenario["ground.dropoff_duration_s"]}
    files = []
    if fleets:
        write_fleets(out_dir / DOOR_FLEETS, fleets, table.road_edge, table.road_pos,
                     **durations)
        files.append(DOOR_FLEETS)
    can_drive = drivable(table, plan)
    no_car = write_alternatives(out_dir / DOOR_CAR, plan, "car", can_drive)
    no_taxi = write_alternatives(out_dir / DOOR_TAXI, plan, "taxi", can_drive)
    files.append(DOOR_CAR)
    alternatives = len(plan) - len(no_car)
    if not auto:
        files.append(DOOR_TAXI)
        alternatives += len(plan) - len(no_taxi)
    return files, {"alternatives": alternatives, "no_road": no_car, "alt_taxis": alt_taxis,
                   "durations": durations, "drivable": can_drive}


# --- SUMO's personinfos ------------------------------------------------------------------------
@dataclass
class PersonRecord:
    depart: float
    arrival: float  # nan: not arrived
    wait: float  # [s] waiting for rides
    stages: list  # (tag, attributes)


def read_personinfos(path: Path, suffixes: tuple[str, ...]) -> dict[str, PersonRecord]:
    """SUMO's ``<personinfo>`` of the persons whose ids end in ``suffixes``."""
    out = {}
    if not path.is_file():
        return out
    for _, element in ET.iterparse(path, events=("end",)):
        if element.tag != "personinfo":
            continue
        pid = element.get("id", "")
        if pid.endswith(suffixes):
            stages = [(s.tag, dict(s.attrib)) for s in element]
            arrivals = [float(a.get("arrival", -1)) for _, a in stages]
            done = bool(stages) and all(a >= 0 for a in arrivals)
            out[pid] = PersonRecord(
                float(element.get("depart")), arrivals[-1] if done else math.nan,
                sum(float(a.get("waitingTime", 0)) for t, a in stages if t == "ride"), stages)
        element.clear()
    return out


def door_columns(out_dir: Path, plan, table: VertiportTable, air_run, door_side,
                 taxi_file: Path) -> dict[str, np.ndarray]:
    """The per-traveller table of ``door-trips.csv`` (module docstring of doorside: the ids)."""
    from atnp_sumo.sumo.doorside import ACCESS, BY_CAR, BY_TAXI, EGRESS

    main = read_personinfos(out_dir / "ground-tripinfo.xml", (ACCESS, EGRESS, BY_CAR, BY_TAXI))
    taxis = main if taxi_file == out_dir / "ground-tripinfo.xml" else read_personinfos(
        taxi_file, (BY_TAXI,))
    pax = air_run.world.passengers
    slot = {pid: j for j, pid in enumerate(air_run.passenger_ids)}
    p = len(plan)
    nan = np.full(p, np.nan)
    cols = {name: nan.copy() for name in (
        "access_s", "vertiport_wait_s", "flight_s", "egress_s", "total_s", "car_total_s",
        "taxi_total_s", "taxi_wait_s")}
    status = np.empty(p, dtype=object)
    air_taxi = np.full(p, "", dtype=object)
    ids = np.asarray(table.ids, dtype=object)
    stranded = door_side.stranded
    for k, pid in enumerate(plan.ids):
        car, taxi = main.get(pid + BY_CAR), taxis.get(pid + BY_TAXI)
        depart = float(plan.depart_s[k])
        if car is not None and not math.isnan(car.arrival):
            cols["car_total_s"][k] = car.arrival - depart
        if taxi is not None and not math.isnan(taxi.arrival):
            cols["taxi_total_s"][k] = taxi.arrival - depart
            cols["taxi_wait_s"][k] = taxi.wait
        if not plan.reachable[k]:
            status[k] = "unreachable"
            continue
        access, egress = main.get(pid + ACCESS), main.get(pid + EGRESS)
        j = slot[pid]
        if pid + ACCESS in door_side.unroutable:
            status[k] = "access unroutable"
        elif pid + ACCESS in stranded:
            status[k] = "access stranded"
        elif access is None and depart > door_side.now:
            status[k] = "not departed"  # the run ended (a stop) before they left
            continue
        elif access is None or math.isnan(access.arrival):
            status[k] = "on access"
            continue
        else:
            cols["access_s"][k] = access.arrival - depart
            if math.isnan(pax.pickup_s[j]):
                status[k] = "waiting"
                continue
            cols["vertiport_wait_s"][k] = pax.pickup_s[j] - access.arrival
            air_taxi[k] = air_run.agent_ids[int(pax.agent[j])]
            if math.isnan(pax.dropoff_s[j]):
                status[k] = "flying"
                continue
            cols["flight_s"][k] = pax.dropoff_s[j] - pax.pickup_s[j]
            if pid + EGRESS in door_side.unroutable:
                status[k] = "egress unroutable"
            elif pid + EGRESS in stranded:
                status[k] = "egress stranded"
            elif egress is None or math.isnan(egress.arrival):
                status[k] = "on egress"
            else:
                cols["egress_s"][k] = egress.arrival - pax.dropoff_s[j]
                cols["total_s"][k] = egress.arrival - depart
                status[k] = "delivered"
    lon_o, lat_o = table.region.to_lonlat(plan.origin_x, plan.origin_y)
    lon_d, lat_d = table.region.to_lonlat(plan.dest_x, plan.dest_y)
    reach = plan.reachable
    return {
        "id": np.asarray(plan.ids, dtype=object),
        "origin_lon": np.asarray(lon_o), "origin_lat": np.asarray(lat_o),
        "dest_lon": np.asarray(lon_d), "dest_lat": np.asarray(lat_d),
        "origin_vertiport": np.where(reach, ids[np.maximum(plan.origin_vp, 0)], ""),
        "dest_vertiport": np.where(reach, ids[np.maximum(plan.dest_vp, 0)], ""),
        "access_mode": np.asarray(plan.access_mode, dtype=object), "access_s": cols["access_s"],
        "vertiport_wait_s": cols["vertiport_wait_s"], "flight_s": cols["flight_s"],
        "egress_mode": np.asarray(plan.egress_mode, dtype=object), "egress_s": cols["egress_s"],
        "total_s": cols["total_s"], "car_total_s": cols["car_total_s"],
        "taxi_total_s": cols["taxi_total_s"], "taxi_wait_s": cols["taxi_wait_s"],
        "straight_m": plan.straight_m,
        # beyond the contract: when, by which air taxi, the plan's estimate, what became of it
        "depart_s": plan.depart_s, "air_taxi": air_taxi, "estimate_s": plan.estimate_s,
        "origin_x": plan.origin_x, "origin_y": plan.origin_y,
        "status": status,
    }


def door_trips_csv(columns: dict[str, np.ndarray]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(list(columns))
    decimals = {"origin_lon": 7, "origin_lat": 7, "dest_lon": 7, "dest_lat": 7}

    def cell(name, value):
        if isinstance(value, str):
            return value
        value = float(value)
        return "" if not math.isfinite(value) else f"{value:.{decimals.get(name, 2)}f}"

    for k in range(len(columns["id"])):
        writer.writerow([cell(name, col[k]) for name, col in columns.items()])
    return out.getvalue()


def read_door_trips(path: Path) -> dict[str, np.ndarray]:
    """``door-trips.csv`` back as arrays (numbers as float, NaN for empty cells)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    text = {"id", "origin_vertiport", "dest_vertiport", "access_mode", "egress_mode",
            "air_taxi", "status"}
    if not rows:
        return {}
    return {name: (np.asarray([r[name] for r in rows], dtype=object) if name in text else
                   np.asarray([float(r[name]) if r[name] else np.nan for r in rows]))
            for name in rows[0]}


def break_even_m(straight_m: np.ndarray, saved_s: np.ndarray) -> float | None:
    """The straight distance beyond which air is faster on average: where the least-squares
    line of time saved (car - air) against straight distance crosses zero, if it rises and
    crosses within the distances seen; None otherwise (air always, or never, faster)."""
    ok = np.isfinite(straight_m) & np.isfinite(saved_s)
    x, y = straight_m[ok], saved_s[ok]
    if len(x) < 3 or np.ptp(x) <= 0:
        return None
    slope, intercept = np.polyfit(x, y, 1)
    if slope <= 0:
        return None
    crossing = -intercept / slope
    return float(crossing) if x.min() <= crossing <= x.max() else None


def break_even_status(straight_m: np.ndarray, saved_s: np.ndarray) -> str:
    """What :func:`break_even_m` found: ``"crossing"``, ``"air faster at every distance"``,
    ``"air slower at every distance"`` (the line's sign over the distances seen), or ``"too
    few travellers"``."""
    ok = np.isfinite(straight_m) & np.isfinite(saved_s)
    x, y = straight_m[ok], saved_s[ok]
    if len(x) < 3 or np.ptp(x) <= 0:
        return "too few travellers"
    if break_even_m(x, y) is not None:
        return "crossing"
    slope, intercept = np.polyfit(x, y, 1)
    ends = intercept + slope * np.array([x.min(), x.max()])
    if ends.min() > 0:
        return "air faster at every distance"
    if ends.max() < 0:
        return "air slower at every distance"
    return "slower with distance"  # the line falls through zero: air gains on short trips


def _mean(values) -> float | None:
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    return float(values.mean()) if len(values) else None


def door_summary(columns: dict[str, np.ndarray], extra: dict) -> dict:
    """The ``door_to_door`` block of ``summary.json``."""
    total, car, taxi = columns["total_s"], columns["car_total_s"], columns["taxi_total_s"]
    delivered = np.isfinite(total)
    both = delivered & np.isfinite(car)
    saved = car - total
    status = columns["status"]
    counts = {}
    for s in status.tolist():
        counts[s] = counts.get(s, 0) + 1
    walked = [m == "walk" for m in columns["access_mode"].tolist() if m]
    out = {
        "passengers_total": int(len(total)),
        "passengers_delivered": int(delivered.sum()),
        "air_total_mean_s": _mean(total),
        "air_total_p90_s": float(np.percentile(total[delivered], 90)) if delivered.any()
        else None,
        "car_total_mean_s": _mean(car),
        "taxi_total_mean_s": _mean(taxi),
        "time_saved_vs_car_mean_s": _mean(saved[both]),
        "share_faster_than_car": float((saved[both] > 0).mean()) if both.any() else None,
        "break_even_straight_m": break_even_m(columns["straight_m"][both], saved[both]),
        "break_even_status": break_even_status(columns["straight_m"][both], saved[both]),
        "access_mean_s": _mean(columns["access_s"]),
        "vertiport_wait_mean_s": _mean(columns["vertiport_wait_s"]),
        "flight_mean_s": _mean(columns["flight_s"]),
        "egress_mean_s": _mean(columns["egress_s"]),
        "taxi_wait_mean_s": _mean(columns["taxi_wait_s"]),
        # the same means over the travellers who completed the air trip, comparable with
        # air_total_mean_s (the legs sum to it exactly)
        "legs_of_delivered_mean_s": {leg: _mean(columns[leg][delivered]) for leg in (
            "access_s", "vertiport_wait_s", "flight_s", "egress_s")},
        "walk_access_share": float(np.mean(walked)) if walked else None,
        "unreachable_passengers": int(counts.get("unreachable", 0)),
        "unroutable_legs": int(counts.get("access unroutable", 0)
                               + counts.get("egress unroutable", 0)),
        "stranded_legs": int(counts.get("access stranded", 0)
                             + counts.get("egress stranded", 0)),
        "status_counts": dict(sorted(counts.items())),
        "car_delivered": int(np.isfinite(car).sum()),
        "taxi_delivered": int(np.isfinite(taxi).sum()),
    }
    out.update(extra)
    return out


# --- sizing the ground-taxi fleet ----------------------------------------------------------
def _taxi_trial(out_dir: Path, net: Path, route_files: list[str], taxis: int, scenario,
                table, depart_s: list[float], cap_s: float, should_stop
                ) -> tuple[float | None, int, float]:
    """One SUMO run of the taxi alternative (with the car alternative and the background
    traffic, as in the main run) with ``taxis`` taxis: (mean wait of the taxi travellers,
    those still waiting at the end counted with their wait so far; taxi travellers delivered;
    wall s). Writes SIZING_TRIAL."""
    from atnp_sumo.sumo.binaries import binary
    from atnp_sumo.sumo.config import claim_sumo_outputs
    from atnp_sumo.sumo.doorside import ALT_LINE, ALT_PREFIX, DOOR_SUMO_OPTIONS, write_fleets
    from atnp_sumo.sumo.ground import ground_sumo_options, run_to_ground_end

    start = time.perf_counter()
    write_fleets(out_dir / SIZING_FLEET, [(ALT_PREFIX, ALT_LINE, initial_vertiports(
        table.arrival_rate_per_h, taxis))], table.road_edge, table.road_pos,
        pickup_s=scenario["ground.pickup_duration_s"],
        dropoff_s=scenario["ground.dropoff_duration_s"])
    # Every file by its path in the run folder: SUMO runs in this process, whose working
    # folder is the host's, not ours to change.
    folder = Path(out_dir).resolve()
    options = {**ground_sumo_options(tripinfo=out_dir / SIZING_TRIAL,
                                     dispatch=scenario["ground.dispatch"], seed=scenario["seed"],
                                     message_log=out_dir / SIZING_LOG),
               **DOOR_SUMO_OPTIONS}
    for key in ("log", "tripinfo-output", "statistic-output"):
        options[key] = str(folder / options[key])
    claim_sumo_outputs(options, out_dir)  # the run's, recorded before SUMO writes them
    command = [str(binary("sumo")), "-n", str(net), "-r", ",".join(
        str(folder / name) for name in [SIZING_FLEET, *route_files]), "--no-step-log", "true",
        "--duration-log.disable", "true", "--end", "1e9",
        "--step-length", f"{scenario['sumo.step_length_s']:g}"]
    for key, value in options.items():
        command += [f"--{key}", value]
    run_to_ground_end(command, depart_s, cap_s, should_stop, what="size the ground taxis")
    records = read_personinfos(out_dir / SIZING_TRIAL, (".taxi",))
    waits = [r.wait for r in records.values()]  # unfinished: SUMO writes the wait so far
    delivered = sum(1 for r in records.values() if not math.isnan(r.arrival))
    return (float(np.mean(waits)) if waits else None), delivered, time.perf_counter() - start


def size_ground_taxis(out_dir: Path, scenario, table, plan, target_wait_s: float | None,
                      background: list[str], cap_s: float, can_drive: np.ndarray, *,
                      should_stop=lambda: False) -> dict:
    """``ground.taxis = "auto"``: the smallest taxi fleet whose mean wait for the taxi
    alternative is no worse than ``target_wait_s`` (the air side's mean vertiport wait).

    A fleet meets the target when its mean wait (those never picked up counted with their wait
    until the trial ended) is at most the target and it delivers every taxi traveller.
    The wait falls as the fleet grows (more taxis, closer and free sooner), so the search
    doubles from the air fleet's size until a fleet meets the target (or every traveller has a
    taxi of its own), then bisects between the last fleet that failed and the first that met it.
    ``can_drive``: :func:`drivable`, as the route files were written. Each trial is a SUMO
    run of the taxi alternative alone, with the background traffic; the
    trials are listed in ``ground-taxi-sizing.csv`` and the chosen fleet's SUMO tripinfo is
    ``ground-taxi-tripinfo.xml``."""
    from atnp_sumo.maps.roads import network_path

    net = network_path(table.region)
    routes = [DOOR_TAXI, DOOR_CAR, *background]
    persons = [float(t) for t in plan.depart_s[can_drive]] * 2  # by taxi and by car
    expected = int(can_drive.sum())
    target = float("inf") if target_wait_s is None else target_wait_s
    ceiling = max(len(plan), 1)
    tried: dict[int, tuple] = {}

    def meets(n: int) -> bool:
        if n not in tried:
            wait, delivered, wall = _taxi_trial(out_dir, net, routes, n, scenario, table,
                                                persons, cap_s, should_stop)
            # a fleet meets the target only if it also delivers every taxi traveller
            good = (wait is not None and wait <= target and delivered == expected
                    and not should_stop())
            tried[n] = (wait, delivered, wall, good)
            best = min((m for m, t in tried.items() if t[3]), default=None)
            if good and best == n or not good and not any(t[3] for t in tried.values()) and (
                    n == max(tried)):
                claim(out_dir / TAXI_TRIPINFO)
                os.replace(out_dir / SIZING_TRIAL, out_dir / TAXI_TRIPINFO)
            else:
                (out_dir / SIZING_TRIAL).unlink(missing_ok=True)
        return tried[n][3]

    n = max(1, min(scenario["air.agents"], ceiling))
    low, high = 0, None  # low fails (0 taxis serve nobody), high meets
    while high is None and not should_stop():
        if meets(n):
            high = n
        else:
            low = n
            if n >= ceiling:
                break
            n = min(2 * n, ceiling)
    if high is not None:
        # the first fleet tried may already meet the target: look below it too
        while high - low > 1 and not should_stop():
            mid = (low + high) // 2
            if meets(mid):
                high = mid
            else:
                low = mid
    chosen = high if high is not None else max(tried, default=0)
    # no wall times here: the same seed gives the same bytes (they are in the summary)
    lines = ["taxis,wait_mean_s,delivered,meets_target"]
    for m in sorted(tried):
        wait, delivered, _, good = tried[m]
        lines.append(f"{m},{'' if wait is None else f'{wait:.2f}'},{delivered},"
                     f"{str(good).lower()}")
    atomic_write_text(out_dir / TAXI_SIZING, "\n".join(lines) + "\n")
    for name in (SIZING_FLEET, SIZING_LOG):
        (out_dir / name).unlink(missing_ok=True)
    return {"taxi_fleet": int(chosen), "taxi_fleet_sized": True,
            "taxi_fleet_target_wait_s": target_wait_s, "taxi_fleet_met_target": high is not None,
            "taxi_sizing_runs": len(tried),
            "taxi_sizing_wall_s": round(sum(t[2] for t in tried.values()), 3)}


# --- the itineraries in SUMO's route format -------------------------------------------------
def door_plans_xml(plan, table: VertiportTable, air_run) -> str:
    """Every traveller's whole trip as one SUMO ``<person>`` plan: the access leg, the flight as
    a ride on ``lines="airtaxi"`` between the vertiports' road positions, the egress leg. SUMO's
    tripinfo schema has no ``lines`` on a ride, so the air leg's line lives here; its aircraft
    is the ride's ``vehicle`` in ``air-tripinfo.xml`` (and a param here)."""
    from atnp_sumo.output.xmlutil import attr, fmt, header
    from atnp_sumo.sumo.doorside import ACCESS, DOOR_LINE, EGRESS

    pax = air_run.world.passengers
    slot = {pid: j for j, pid in enumerate(air_run.passenger_ids)}
    lines = [header("routes", "routes_file.xsd").rstrip("\n")]
    edge, pos = table.road_edge, table.road_pos
    for k, pid in enumerate(plan.ids):
        if not plan.reachable[k]:
            continue
        o, d = int(plan.origin_vp[k]), int(plan.dest_vp[k])
        lines.append(f'    <person id={attr(pid)} depart="{plan.depart_s[k]:.2f}" '
                     f'departPos={attr(fmt(plan.origin_pos[k]))}>')
        j = slot[pid]
        if pax.agent[j] >= 0:
            lines.append(f'        <param key="airtaxi" '
                         f'value={attr(air_run.agent_ids[int(pax.agent[j])])}/>')
        legs = ((plan.access_mode[k], plan.origin_edge[k], edge[o], pos[o], ACCESS),
                ("air", edge[o], edge[d], pos[d], ""),
                (plan.egress_mode[k], edge[d], plan.dest_edge[k], plan.dest_pos[k], EGRESS))
        for mode, a, b, arrival, leg in legs:
            ends = f'from={attr(a)} to={attr(b)} arrivalPos={attr(fmt(arrival))}'
            if mode == "walk":
                lines.append(f"        <walk {ends}/>")
            else:
                line = {"air": "airtaxi", "taxi": DOOR_LINE}.get(mode, f"car.{pid}{leg}")
                lines.append(f"        <ride {ends} lines={attr(line)}/>")
        lines.append("    </person>")
    lines.append("</routes>")
    return "\n".join(lines) + "\n"


def write_door_outputs(out_dir: Path, plan, table, air_run, door_side, extra: dict) -> dict:
    """``door-trips.csv``, ``door-plans.rou.xml``; returns the ``door_to_door`` block."""
    taxi_file = out_dir / TAXI_TRIPINFO if extra.get("taxi_fleet_sized") else (
        out_dir / "ground-tripinfo.xml")
    columns = door_columns(out_dir, plan, table, air_run, door_side, taxi_file)
    atomic_write_text(out_dir / DOOR_TRIPS, door_trips_csv(columns))
    atomic_write_text(out_dir / DOOR_PLANS, door_plans_xml(plan, table, air_run))
    return door_summary(columns, extra)


# --- a ground-taxi fleet too small for its travellers ---------------------------------------
#: a fleet is a backlog when waiting for its taxis is more than this share of the trips
BACKLOG_SHARE = 0.5


def door_taxi_wait_share(tripinfo: Path, end_s: float) -> tuple[float | None, int]:
    """Of the access and egress legs that rode a door taxi: the time spent waiting for it
    (SUMO's ``ride@waitingTime``) over the legs' whole time (to their arrival, or to the end
    for those still under way), and how many such legs. (None, 0) without any."""
    from atnp_sumo.sumo.doorside import ACCESS, EGRESS

    waited = spent = 0.0
    legs = 0
    for record in read_personinfos(tripinfo, (ACCESS, EGRESS)).values():
        if not any(tag == "ride" and not attrs.get("vehicle", "").startswith("car.")
                   for tag, attrs in record.stages):
            continue  # walked or drove
        legs += 1
        waited += record.wait
        spent += (end_s if math.isnan(record.arrival) else record.arrival) - record.depart
    return (waited / spent if spent > 0 else None), legs


def backlog_warnings(block: dict, scenario: Scenario, door_wait_share: float | None
                     ) -> list[str]:
    """One line for each ground-taxi fleet whose queue dominates its travellers' times: the
    door fleet (access and egress legs, door.ride = taxi) and the taxi alternative's."""
    out = []
    stranded = block.get("stranded_legs") or 0
    fleet = scenario["door.taxis"] or scenario["air.agents"]
    if door_wait_share is not None and door_wait_share > BACKLOG_SHARE:
        out.append(f"warning: the {fleet} door taxis cannot keep up: waiting for one was "
                   f"{door_wait_share:.0%} of the access and egress legs' time"
                   + (f" and {stranded} leg(s) were stranded waiting" if stranded else "")
                   + "; ride the legs by car (door.ride = \"car\") or raise door.taxis "
                   "(docs/door-to-door.md)")
    elif door_wait_share is not None and stranded:
        # stranded but waits do not dominate: a pickup no taxi reaches, as likely as a backlog
        out.append(f"warning: {stranded} door-taxi leg(s) were stranded waiting (SUMO gave up "
                   f"on them), while waiting for a taxi was {door_wait_share:.0%} of the "
                   "access and egress legs' time: a pickup or drop-off no taxi could reach is "
                   f"as likely as too few of the {fleet} door taxis; passengers.csv marks them "
                   "(status access/egress stranded; docs/door-to-door.md)")
    wait, total = block.get("taxi_wait_mean_s"), block.get("taxi_total_mean_s")
    if wait is not None and total and wait > BACKLOG_SHARE * total:
        out.append(f"warning: the taxi alternative's {block.get('taxi_fleet')} ground taxis "
                   f"cannot keep up: its travellers waited {wait / 60:.0f} min of their "
                   f"{total / 60:.0f} min door to door; --ground-taxis auto sizes the fleet "
                   "(docs/door-to-door.md)")
    return out
