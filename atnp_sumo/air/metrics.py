"""The paper's metrics, defined once (Evaluation Metrics section).

* **NMAC and LOS per agent-hour**: encounters in continuous time (see
  :mod:`atnp_sumo.air.conflicts`) divided by the number of agents times the simulated hours (the
  paper normalises "by hour and number of agents"; we use the whole fleet's hours, airborne or
  not). ``los_events_sampled`` / ``nmac_events_sampled`` count the same encounters seen at the step
  ends only.
* **The paper's own rules** (facts of the authors' public code, not of the paper's text):
  ``los_events_cooldown`` / ``nmac_events_cooldown`` count with the authors' pair cooldown
  (:class:`~atnp_sumo.air.conflicts.CooldownCounter`, halved ordered-pair events), and the paper's
  tables' "per (hr agent)" columns are those counts **divided by the number of agents only**:
  ``los_per_agent_paper``, ``nmac_per_agent_paper``. ``trip_ratio_paper`` is the authors' trip
  distance, the cruise speed times the time the passenger is on board (their agent adds
  ``speed x dt`` every step it carries one, holding on the ground included), over (straight
  distance between the vertiports - 2 d_land), averaged over the delivered passengers whose
  vertiports are more than 2 d_land apart (the others would divide by zero or less;
  ``trip_ratio_paper_excluded`` counts them). ``trip_ratio_paper_flown`` puts the distance
  really flown with the passenger over the same denominator (what ``trip_ratio_paper`` was
  before version 0.2.0: blind to holding). ``trip_ratio_paper_std`` is
  its spread over those trips (ddof 0) and ``trip_ratio_paper_trips`` their number, so a table
  can pool the per-trip spread over seeds as the authors' ``np.std(trip_ratios)`` does.
* **Passengers delivered per agent-hour**: deliveries / (agents x simulated hours).
* **Wait**: from a passenger's arrival at its origin vertiport to its pickup. A passenger still
  waiting at the end counts with its wait so far (end time - arrival); one that has not yet
  arrived does not count. Mean and max over all that count.
* **Trip ratio**: a delivered passenger's realised time on board (pickup to delivery, ground
  holding included) over the shortest possible flight for its route in this model,
  :meth:`~atnp_sumo.air.world.AirParams.min_flight_time_s` of the straight distance between the two
  vertiports: ``(floor((D - d_land) / (v dt)) + 2) dt``. It is >= 1 by construction.
"""

from __future__ import annotations

import math

import numpy as np

from atnp_sumo.air.world import CANCELLED, DELIVERED, AirWorld


def _finite(value: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def air_metrics(world: AirWorld, los_events: int, nmac_events: int, *,
                sampled: dict | None = None, cooldown: dict | None = None) -> dict:
    """The ``air`` block of ``summary.json``. ``sampled`` and ``cooldown`` are the other rules'
    counts (``{"los": .., "nmac": ..}``); their keys are left out when not given."""
    pax, t = world.passengers, world.t
    n = world.fleet.n
    agent_hours = n * t / 3600.0
    delivered = pax.state == DELIVERED
    # arrived by the end, released or not; a cancelled passenger (out of every aircraft's
    # range, or a door-to-door traveller who never came) has no wait
    arrived = (pax.time_s <= t) & (pax.state != CANCELLED)
    wait = np.where(np.isnan(pax.pickup_s), t - pax.time_s, pax.pickup_s - pax.time_s)[arrived]
    o, d = pax.origin[delivered], pax.destination[delivered]
    distance = np.hypot(world.vertiport_x[d] - world.vertiport_x[o],
                        world.vertiport_y[d] - world.vertiport_y[o])
    ride_s = pax.dropoff_s[delivered] - pax.pickup_s[delivered]
    ratio = ride_s / world.params.min_flight_time_s(distance)
    per_hour = (lambda count: count / agent_hours) if agent_hours > 0 else (lambda count: None)
    out = {
        "passengers_total": int(len(pax)),
        "passengers_delivered": int(delivered.sum()),
        "passengers_waiting": int((arrived & np.isnan(pax.pickup_s)).sum()),
        "passengers_riding": int((~np.isnan(pax.pickup_s) & ~delivered).sum()),
        "sim_time_s": float(t),
        "agents": int(n),
        "los_events": int(los_events),
        "nmac_events": int(nmac_events),
        "los_per_agent_hour": per_hour(los_events),
        "nmac_per_agent_hour": per_hour(nmac_events),
        "passengers_per_agent_hour": per_hour(int(delivered.sum())),
        "wait_mean_s": _finite(wait.mean()) if len(wait) else None,
        "wait_max_s": _finite(wait.max()) if len(wait) else None,
        "ride_mean_s": _finite(ride_s.mean()) if len(ride_s) else None,
        "in_vehicle_mean_s": _finite(ride_s.mean()) if len(ride_s) else None,  # ground's name
        "door_to_door_mean_s": _finite((pax.dropoff_s[delivered] - pax.time_s[delivered]).mean())
        if delivered.any() else None,
        "trip_ratio_mean": _finite(ratio.mean()) if len(ratio) else None,
        "trip_ratio_max": _finite(ratio.max()) if len(ratio) else None,
        # the ground block's trip ratio, by the same definition: distance travelled over the
        # straight line between the vertiports (below 1 on short trips: landing starts d_land out)
        "route_ratio_mean": _finite((pax.flown_m[delivered] / distance).mean())
        if delivered.any() else None,
        "distance_flown_m": float(world.flown_m.sum()),
    }
    if sampled is not None:
        out["los_events_sampled"] = int(sampled["los"])
        out["nmac_events_sampled"] = int(sampled["nmac"])
    if cooldown is not None:
        out["los_events_cooldown"] = float(cooldown["los"])
        out["nmac_events_cooldown"] = float(cooldown["nmac"])
        out["los_per_agent_paper"] = float(cooldown["los"]) / n if n else None
        out["nmac_per_agent_paper"] = float(cooldown["nmac"]) / n if n else None
    span = distance - 2.0 * world.params.landing_radius_m
    counted = span > 0
    # The authors' trip distance is the cruise speed times every step the passenger is on board,
    # on the ground (holding) included: their agent adds speed x dt each step it carries one.
    paper_ratio = world.params.speed_m_s * ride_s[counted] / span[counted]
    out["trip_ratio_paper"] = _finite(paper_ratio.mean()) if counted.any() else None
    out["trip_ratio_paper_flown"] = (_finite((pax.flown_m[delivered][counted]
                                              / span[counted]).mean())
                                     if counted.any() else None)
    out["trip_ratio_paper_excluded"] = int((~counted).sum())
    # the spread over trips (ddof 0) and their number: what pools the authors' per-trip
    # np.std(trip_ratios) over several seeds (atnp_sumo.experiments.report)
    out["trip_ratio_paper_std"] = _finite(paper_ratio.std()) if counted.any() else None
    out["trip_ratio_paper_trips"] = int(counted.sum())
    return out


def hold_metrics(world: AirWorld, passenger_hold_s, agent_hold_steps, takeoffs: int) -> dict:
    """The ground-hold keys of the ``air`` block. A *hold* is a step an aircraft about to take
    off stays on the ground for traffic: held by the hold rule (``control.hold``), or by ground
    holding for a full vertiport (``air.operations``); its time is ``dt`` per such step.

    * ``hold_mean_s`` / ``hold_max_s``: per delivered passenger, the time its aircraft was held
      with it on board (part of its ride, so of ``trip_ratio_mean`` and ``trip_ratio_paper``);
      mean and max over the delivered passengers (0 for a trip never held). None when nobody
      was delivered.
    * ``hold_per_takeoff_s``: every aircraft's held time, with or without a passenger, over the
      number of take-offs (None without one).
    * ``hold_time_s``: that total held time.
    """
    pax = world.passengers
    delivered = pax.state == DELIVERED
    per_trip = np.asarray(passenger_hold_s, float)[delivered]
    total = float(np.asarray(agent_hold_steps).sum() * world.params.dt_s)
    return {
        "hold_mean_s": float(per_trip.mean()) if per_trip.size else None,
        "hold_max_s": float(per_trip.max()) if per_trip.size else None,
        "hold_per_takeoff_s": total / takeoffs if takeoffs else None,
        "hold_time_s": total,
    }


def operations_metrics(world: AirWorld) -> dict:
    """The vertiport-operations and energy keys of the ``air`` block (air.operations is on).

    * ``landing_delay_mean_s`` / ``_max_s``: time in holding per landing (0 for a landing
      that found a pad; a holder that diverted counts with the time it held).
    * ``pad_utilization_max``: over the vertiports, occupied pad time / (pads x run time);
      ``passengers_per_pad_hour_max``: boardings / (pads x run hours). None with unlimited
      pads.
    * ``energy_kwh``: energy used by the fleet; ``charging_time_share``: aircraft-time on a
      charger / (aircraft x run time); ``soc_min``: the lowest charge of any aircraft, as a
      share of the battery. The three are None without a battery. ``reserve_breaches``:
      aircraft whose charge ever went below the reserve. No trip is *given* that would
      (air.operations), but holding longer than the planned allowance, or a conflict
      avoidance detour, is paid from the reserve.
    """
    ops, t = world.ops, world.t
    p = ops.params
    delays = np.asarray(ops.landing_delays, float)
    out = {
        "landings": int(ops.landings.sum()),
        "holdings": int(np.count_nonzero(delays > 0)),
        "landing_delay_mean_s": float(delays.mean()) if len(delays) else None,
        "landing_delay_max_s": float(delays.max()) if len(delays) else None,
        "pad_utilization_max": None,
        "passengers_per_pad_hour_max": None,
        "energy_kwh": None,
        "energy_charged_kwh": None,
        "charging_time_share": None,
        "soc_min": None,
        "reserve_breaches": None,
        "passengers_out_of_range": None,
    }
    if p.pads and t > 0:
        out["pad_utilization_max"] = float(ops.pad_busy_s.max() / (p.pads * t))
        out["passengers_per_pad_hour_max"] = float(ops.boardings.max() / (p.pads * t / 3600))
    if p.battery:
        n = world.fleet.n
        out["energy_kwh"] = float(ops.used_kwh.sum())
        out["energy_charged_kwh"] = float(ops.charged_kwh.sum())
        out["charging_time_share"] = float(ops.charging_s.sum() / (n * t)) if t > 0 else None
        out["soc_min"] = float(ops.soc_min.min() / p.battery_kwh)
        out["reserve_fraction"] = p.reserve_fraction
        out["passengers_out_of_range"] = int(len(ops.out_of_range(world)))
        # aircraft whose charge ever went below the reserve (holding beyond the allowance)
        out["reserve_breaches"] = int(np.count_nonzero(
            ops.soc_min < p.reserve_fraction * p.battery_kwh - 1e-9))
    return out
