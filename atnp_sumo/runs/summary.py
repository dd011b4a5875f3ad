"""``summary.json``: what a run was (configuration, seed, version) and what it measured."""

from __future__ import annotations

import numpy as np

from atnp_sumo import __version__
from atnp_sumo.air.world import CANCELLED
from atnp_sumo.config import Scenario
from atnp_sumo.errors import InputError
from atnp_sumo.provenance import provenance
from atnp_sumo.runs.airrun import SUMMARY, AirRun
from atnp_sumo.sumo.binaries import SumoError


def failed_summary(scenario: Scenario, written: list[str], error: BaseException, *,
                   wall_time_s: float) -> dict:
    """The summary of a run that failed: what it was, ``"status": "failed"`` and the error's
    one line; no metrics (the files it left are whatever it wrote before the failure)."""
    line = (str(error).strip().splitlines() or [type(error).__name__])[0]
    if not isinstance(error, InputError | SumoError):
        line = f"{type(error).__name__}: {line}"
    return {
        "atnp_sumo_version": __version__,
        "provenance": provenance(),
        "scenario": str(scenario.directory),
        "seed": scenario["seed"],
        "config": scenario.flat(),
        "wall_time_s": wall_time_s,
        "interrupted": False,
        "status": "failed",
        "error": line,
        "files": sorted({*written, SUMMARY}),
    }


def run_summary(run: AirRun, written: list[str], *, interrupted: bool, wall_time_s: float,
                extra: dict | None = None) -> dict:
    """The summary of ``run``, whose files (``written``: the names of those it wrote, the
    user's own files in its folder left out) are complete. ``extra`` (the mode, SUMO's timing,
    the ground block) is added at the top level."""
    air = run.metrics()
    air["end_reason"] = ("interrupted" if interrupted else "all delivered" if run.delivered_all
                         else "all delivered or cancelled" if run.sim.finished else "time cap")
    cancelled = int(np.count_nonzero(run.world.passengers.state == CANCELLED))
    if cancelled:  # door to door: travellers who never reached their vertiport
        air["passengers_cancelled"] = cancelled
    air["time_cap_s"] = run.cap_s
    # the run's clock is SUMO's: it may go on after the air side is done (ground taxis)
    sim_end = max(run.world.t, float((extra or {}).get("timing_s", {}).get("end_time_s", 0)))
    summary = {
        "atnp_sumo_version": __version__,
        "provenance": provenance(),
        "scenario": str(run.scenario.directory),
        "seed": run.scenario["seed"],
        "config": run.scenario.flat(),
        "wall_time_s": wall_time_s,
        "sim_time_s": sim_end,
        "real_time_factor": (sim_end / wall_time_s) if wall_time_s > 0 else None,
        "interrupted": interrupted,
        "status": "interrupted" if interrupted else "complete",
        "files": sorted({*written, SUMMARY}),
    }
    if run.fly:
        summary["air"] = air
    if extra:
        summary.update(extra)
    return summary


def _show(value, fmt: str, unit: str = "") -> str:
    return "-" if value is None else format(value, fmt) + unit


def results_table(summary: dict) -> str:
    """Air and ground side by side (whichever ran), same metric names; then the vertiport
    operations (air.operations) and the door-to-door block, whichever the run has. Labels say
    what each figure measures (docs/metrics.md, docs/door-to-door.md); the summary's keys stay
    as they are."""
    air, ground = summary.get("air"), summary.get("ground")
    rows = [("", "air" if air else None, "ground" if ground else None)]

    def row(label, air_text, ground_text):
        rows.append((label, air_text if air else None, ground_text if ground else None))

    a, g = air or {}, ground or {}
    row("passengers delivered", f"{a.get('passengers_delivered')} / {a.get('passengers_total')}",
        f"{g.get('passengers_delivered')} / {g.get('passengers_total')}")
    row("end", a.get("end_reason"), g.get("end_reason"))
    row("simulated time", f"{a.get('sim_time_s', 0) / 3600:.2f} h",
        f"{g.get('sim_time_s', 0) / 3600:.2f} h")
    row("LOS events (per agent-hour)",
        f"{a.get('los_events')} ({_show(a.get('los_per_agent_hour'), '.3f')})", "-")
    row("NMAC events (per agent-hour)",
        f"{a.get('nmac_events')} ({_show(a.get('nmac_per_agent_hour'), '.3f')})", "-")
    row("passengers per vehicle-hour", _show(a.get("passengers_per_agent_hour"), ".2f"),
        _show(g.get("passengers_per_vehicle_hour"), ".2f"))
    row("wait mean / max", f"{_show(a.get('wait_mean_s'), '.0f')} s / "
        f"{_show(a.get('wait_max_s'), '.0f')} s", f"{_show(g.get('wait_mean_s'), '.0f')} s / "
        f"{_show(g.get('wait_max_s'), '.0f')} s")
    # door_to_door_mean_s: from the arrival at the vertiport to the drop-off at the other
    row("wait + ride mean (vertiport to vertiport)", _show(a.get("door_to_door_mean_s"), ".0f",
                                                           " s"),
        _show(g.get("door_to_door_mean_s"), ".0f", " s"))
    row("trip ratio mean (time, paper)", _show(a.get("trip_ratio_mean"), ".3f"), "-")
    row("route / straight line mean", _show(a.get("route_ratio_mean"), ".3f"),
        _show(g.get("route_ratio_mean"), ".3f"))
    if "landings" in a:  # vertiport operations (air.operations)
        rows.extend(_operations_rows(a))
    door = summary.get("door_to_door")
    if door:
        rows.extend(_door_rows(door))
    rows.append(("wall time", f"{summary['wall_time_s']:.1f} s "
                 f"({_show(summary['real_time_factor'], ',.0f')}x real time)", None))
    width = max(len(r[0]) for r in rows)
    col = max((len(r[1] or "") for r in rows if r[2]), default=0)
    return "\n".join(
        f"  {r[0]:<{width}}  {r[1] or '':<{col}}  {r[2] or ''}".rstrip() for r in rows)


def _operations_rows(a: dict) -> list[tuple]:
    """The vertiport-operations and energy figures of the air block (None: not modelled)."""
    rows = [("vertiport operations", "air", None),
            ("  landings, of which held", f"{a['landings']}, {a.get('holdings')}", None),
            ("  landing delay mean / max", f"{_show(a.get('landing_delay_mean_s'), '.0f')} s / "
             f"{_show(a.get('landing_delay_max_s'), '.0f')} s", None),
            ("  pad utilisation max", _show(a.get("pad_utilization_max"), ".0%"), None),
            ("  passengers per pad-hour max", _show(a.get("passengers_per_pad_hour_max"), ".2f"),
             None)]
    if a.get("energy_kwh") is not None:  # a battery is modelled
        rows += [("  energy used / charged", f"{a['energy_kwh']:,.1f} kWh / "
                  f"{_show(a.get('energy_charged_kwh'), ',.1f')} kWh", None),
                 ("  charging time share", _show(a.get("charging_time_share"), ".1%"), None),
                 ("  lowest charge", _show(a.get("soc_min"), ".1%"), None),
                 ("  reserve breaches (aircraft)", _show(a.get("reserve_breaches"), "d"), None),
                 ("  passengers out of range", _show(a.get("passengers_out_of_range"), "d"),
                  None)]
    return rows


def _door_rows(door: dict) -> list[tuple]:
    """Every figure of the door_to_door block (docs/door-to-door.md)."""
    legs = door.get("legs_of_delivered_mean_s") or {}
    fleet = str(door.get("taxi_fleet"))
    if door.get("taxi_fleet_sized"):
        fleet += (" (sized automatically" + ("" if door.get("taxi_fleet_met_target", True)
                                             else ", short of the target") + ")")
    break_even = ("-" if door.get("break_even_straight_m") is None
                  else f"{door['break_even_straight_m'] / 1000:.1f} km")
    faults = {"unreachable": door.get("unreachable_passengers"),
              "unroutable legs": door.get("unroutable_legs"),
              "stranded legs": door.get("stranded_legs"),
              "stranded alternatives": door.get("stranded_alternatives"),
              "no road door to door": door.get("no_road_between_doors")}
    return [
        ("door to door", "air", "car / ground taxi"),
        ("  travellers delivered", f"{door['passengers_delivered']} / "
         f"{door['passengers_total']}", f"{door.get('car_delivered')} / "
         f"{door.get('taxi_delivered')}"),
        ("  door-to-door time mean", _show(door["air_total_mean_s"], ".0f", " s"),
         f"{_show(door['car_total_mean_s'], '.0f')} s / "
         f"{_show(door['taxi_total_mean_s'], '.0f')} s"),
        ("  door-to-door time p90", _show(door.get("air_total_p90_s"), ".0f", " s"), None),
        ("  access / wait / flight / egress mean",
         " / ".join(_show(door.get(k), ".0f") for k in (
             "access_mean_s", "vertiport_wait_mean_s", "flight_mean_s", "egress_mean_s"))
         + " s", None),
        ("    of the delivered (sum: door to door)",
         " / ".join(_show(legs.get(k), ".0f") for k in (
             "access_s", "vertiport_wait_s", "flight_s", "egress_s")) + " s", None),
        ("  walked to the vertiport", _show(door.get("walk_access_share"), ".0%"), None),
        ("  time saved against the car mean", _show(door.get("time_saved_vs_car_mean_s"),
                                                     ".0f", " s"), None),
        ("  faster than by car", _show(door.get("share_faster_than_car"), ".0%"), None),
        ("  break-even straight distance", f"{break_even} ({door.get('break_even_status')})",
         None),
        ("  ground taxi wait mean / fleet", None,
         f"{_show(door.get('taxi_wait_mean_s'), '.0f')} s / {fleet}"),
        ("  faults", ", ".join(f"{n} {what}" for what, n in faults.items() if n) or "none",
         None),
    ]
