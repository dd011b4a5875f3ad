"""What a run will need, checked before anything is allocated.

The scenario's keys have their own limits (``docs/scenario.md``); this is the check of their
combination: a memory estimate made from the sizes alone, refused with one line when it exceeds
what the machine has free. The estimate is deliberately rough and on the high side; its terms
are the arrays that grow with the sizes:

* the fixed part: Python, numpy, scipy and, with SUMO, the road network (``BASE_BYTES``);
* per passenger: the schedule, the passenger arrays and their ids (``PASSENGER_BYTES``);
* per agent: the fleet arrays, the ids and the controllers' per-agent state (``AGENT_BYTES``);
* agent x vertiport cost matrices of the assignment and the flight levels (8 bytes a cell,
  ``MATRIX_COPIES`` of them, times the flight levels);
* the proposed and first-dispatch assignments' agent x waiting-passenger cost matrices, the
  waiting passengers taken as many as the agents (at most all passengers);
* density flight levels: departing x airborne risk matrices, a tenth of the fleet departing;
* SUMO's ground side: a person for every passenger and a taxi per ground taxi
  (``SUMO_OBJECT_BYTES`` each), and the background traffic's cars over the run
  (``ground.background_vehicles_per_hour`` x the time the demand spans).

The passengers are counted the way the demand will be drawn (:func:`demand_size`): with
``demand.duration_h``, the network's arrival rate times the hourly profile over the duration,
before a single arrival is drawn; the hours the schedule spans are bounded too (a profile of
tiny multipliers would otherwise make the drawing allocate years of hourly knots).
"""

from __future__ import annotations

import math
import os
import resource

import numpy as np

from atnp_sumo.config import Scenario
from atnp_sumo.errors import InputError

BASE_BYTES = 600e6
PASSENGER_BYTES = 400.0
AGENT_BYTES = 4000.0
MATRIX_COPIES = 4
SUMO_OBJECT_BYTES = 20e3
#: refuse when the estimate is above this share of the memory available
HEADROOM = 0.8


#: the most passengers a run may have, however its demand is given (demand.passengers' limit)
MAX_PASSENGERS = 10_000_000
#: the longest a schedule may span [s]: the longest time cap (demand.time_cap_s' limit)
MAX_SPAN_S = 1e7
#: the largest hourly multiplier of a demand profile
MAX_MULTIPLIER = 1e6


def demand_size(scenario: Scenario) -> tuple[float, float]:
    """(passengers, seconds the schedule spans), expected, from the keys alone; refuses with
    one line a demand beyond :data:`MAX_PASSENGERS` or :data:`MAX_SPAN_S`, and a profile whose
    multipliers exceed :data:`MAX_MULTIPLIER` or whose product with the rate overflows."""
    from atnp_sumo.maps.regions import load_region
    from atnp_sumo.maps.vertiports import nominal_network_rate_per_h
    from atnp_sumo.runs.airrun import demand_profile, passenger_count

    region = load_region(scenario.region, scenario.networks_dir)
    rate = nominal_network_rate_per_h(region.side_m, scenario["air.speed_m_s"],
                                      scenario["air.agents"], scenario["demand.arrival_rate_scale"])
    profile = demand_profile(scenario)
    hourly = np.ones(24) if profile is None else np.asarray(profile, dtype=float)
    if hourly.max() > MAX_MULTIPLIER:
        raise InputError(f"an hourly multiplier of {hourly.max():g}, more than "
                         f"{MAX_MULTIPLIER:g}", file=scenario.source, key="demand.profile",
                         value=scenario["demand.profile"])
    with np.errstate(over="ignore", invalid="ignore"):
        per_hour = np.roll(hourly, -scenario["demand.start_hour"]) * rate
        day = float(per_hour.sum())
    if not (np.all(np.isfinite(per_hour)) and math.isfinite(day)):
        raise InputError("the hourly multipliers times the arrival rate overflow",
                         file=scenario.source, key="demand.profile",
                         value=scenario["demand.profile"])
    duration_s = scenario["demand.duration_h"] * 3600.0
    if duration_s > 0:
        whole, part = divmod(scenario["demand.duration_h"], 1.0)
        days, hours = divmod(int(whole), 24)
        passengers = days * day + float(per_hour[:hours].sum()) + part * float(
            per_hour[hours % 24])
        span = duration_s
        if passengers > MAX_PASSENGERS:
            raise InputError(f"draws about {passengers:,.0f} passengers in its "
                             f"{scenario['demand.duration_h']:g} h, more than "
                             f"{MAX_PASSENGERS:,}: shorten it or lower the rate",
                             file=scenario.source, key="demand.duration_h",
                             value=scenario["demand.duration_h"])
        return passengers, span
    passengers = float(passenger_count(scenario))
    span = passengers / day * 86400.0 if day > 0 else math.inf
    if span > MAX_SPAN_S:
        raise InputError(f"{passengers:,.0f} passengers at this rate and profile span about "
                         f"{span:,.0f} s, more than {MAX_SPAN_S:,.0f} s (the longest time "
                         "cap): raise the rate or the multipliers", file=scenario.source,
                         key="demand.profile" if profile is not None
                         else "demand.arrival_rate_scale",
                         value=scenario["demand.profile"] if profile is not None
                         else scenario["demand.arrival_rate_scale"])
    return passengers, span


def estimate_bytes(scenario: Scenario, *, sumo: bool = True) -> dict[str, float]:
    """The estimate's terms, in bytes (see the module docstring)."""
    n = scenario["air.agents"]
    m = scenario["map.vertiports"]
    levels = scenario["air.flight_levels"]
    passengers, span_s = demand_size(scenario)
    terms = {
        "base": BASE_BYTES,
        "passengers": PASSENGER_BYTES * passengers,
        "agents": AGENT_BYTES * n,
        "agent x vertiport matrices": 8.0 * MATRIX_COPIES * n * m * levels,
    }
    assignment = scenario["control.assignment"]
    if assignment in ("proposed", "first-dispatch"):  # greedy's is agent x vertiport, above
        waiting = min(float(n), float(passengers))
        terms[f"{assignment} assignment matrices"] = 8.0 * MATRIX_COPIES * n * waiting
    if scenario["control.flight_level"] == "density":
        terms["density level matrices"] = 8.0 * 3 * (0.1 * n) * n * levels
    if sumo and scenario["mode"] != "air":
        taxis = scenario["ground.taxis"]
        taxis = n if taxis in (0, "auto") else taxis  # auto: sized in re-runs, one at a time
        persons = passengers
        if scenario["demand.trips"] == "door-to-door":  # four SUMO persons per traveller
            persons = 4 * passengers
            taxis += scenario["door.taxis"] or n
        terms["SUMO persons and taxis"] = SUMO_OBJECT_BYTES * (persons + taxis)
        # the cars of the background traffic over the whole schedule (and its time cap)
        cap = scenario["demand.time_cap_s"] or 2.0 * span_s + 7200.0
        cars = scenario["ground.background_vehicles_per_hour"] * cap / 3600.0
        if cars > 0:
            terms["background traffic"] = SUMO_OBJECT_BYTES * cars
    return terms


def available_bytes() -> float:
    """The memory this process may still use: the kernel's MemAvailable, or less when an
    address-space limit (``ulimit -v``) is set."""
    available = float("inf")
    try:
        with open("/proc/meminfo", encoding="ascii") as info:
            for line in info:
                if line.startswith("MemAvailable:"):
                    available = float(line.split()[1]) * 1024
                    break
    except OSError:
        pages = os.sysconf("SC_AVPHYS_PAGES") if hasattr(os, "sysconf") else -1
        if pages > 0:
            available = float(pages * os.sysconf("SC_PAGE_SIZE"))
    soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    if soft != resource.RLIM_INFINITY:
        available = min(available, float(soft))
    # a container's limit (cgroup v2, else v1), less what the group already uses
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
                                   ("/sys/fs/cgroup/memory/memory.limit_in_bytes",
                                    "/sys/fs/cgroup/memory/memory.usage_in_bytes")):
        try:
            with open(limit_file, encoding="ascii") as f:
                limit = f.read().strip()
            with open(usage_file, encoding="ascii") as f:
                usage = float(f.read().strip())
        except (OSError, ValueError):
            continue
        if limit.isdigit() and float(limit) < 2**60:
            available = min(available, float(limit) - usage)
        break
    return available


def check_memory(scenario: Scenario, *, sumo: bool = True,
                 available: float | None = None) -> float:
    """Raise an :class:`InputError` naming the largest term when the run would need more than
    ``HEADROOM`` of the available memory; returns the estimate (bytes)."""
    terms = estimate_bytes(scenario, sumo=sumo)
    need = sum(terms.values())
    have = available_bytes() if available is None else available
    if need > HEADROOM * have:
        largest = max(terms, key=terms.get)
        raise InputError(
            f"this run needs about {need / 1e9:,.1f} GB of memory ({largest}: "
            f"{terms[largest] / 1e9:,.1f} GB), more than the {have / 1e9:,.1f} GB available; "
            "make it smaller (docs/scenario.md: limits)", file=scenario.source,
            key="air.agents", value=scenario["air.agents"])
    return need
