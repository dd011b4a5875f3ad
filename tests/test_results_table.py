"""The end-of-run table: every operations and door-to-door figure, each labelled for what it
measures (the summary's keys stay as they are)."""

from __future__ import annotations

from atnp_sumo.runs.summary import results_table

AIR = {"passengers_delivered": 390, "passengers_total": 400, "end_reason": "time cap",
       "sim_time_s": 7200.0, "los_events": 12, "los_per_agent_hour": 0.15, "nmac_events": 1,
       "nmac_per_agent_hour": 0.0125, "passengers_per_agent_hour": 4.87, "wait_mean_s": 61.0,
       "wait_max_s": 400.0, "door_to_door_mean_s": 321.0, "trip_ratio_mean": 1.1,
       "route_ratio_mean": 1.05}
OPERATIONS = {"landings": 377, "holdings": 23, "landing_delay_mean_s": 14.0,
              "landing_delay_max_s": 250.0, "pad_utilization_max": 0.42,
              "passengers_per_pad_hour_max": 3.25, "energy_kwh": 1234.5,
              "energy_charged_kwh": 987.6, "charging_time_share": 0.125, "soc_min": 0.183,
              "reserve_breaches": 2, "passengers_out_of_range": 3, "reserve_fraction": 0.2}
DOOR = {"passengers_total": 200, "passengers_delivered": 180, "air_total_mean_s": 2111.0,
        "air_total_p90_s": 3222.0, "car_total_mean_s": 2333.0, "taxi_total_mean_s": 2444.0,
        "time_saved_vs_car_mean_s": 222.0, "share_faster_than_car": 0.61,
        "break_even_straight_m": 8700.0, "break_even_status": "crossing",
        "access_mean_s": 555.0, "vertiport_wait_mean_s": 66.0, "flight_mean_s": 777.0,
        "egress_mean_s": 888.0, "taxi_wait_mean_s": 299.0, "walk_access_share": 0.37,
        "legs_of_delivered_mean_s": {"access_s": 551.0, "vertiport_wait_s": 61.0,
                                     "flight_s": 771.0, "egress_s": 728.0},
        "unreachable_passengers": 4, "unroutable_legs": 5, "stranded_legs": 6,
        "stranded_alternatives": 7, "no_road_between_doors": 8, "car_delivered": 196,
        "taxi_delivered": 190, "taxi_fleet": 80, "taxi_fleet_sized": False,
        "status_counts": {"delivered": 180}, "end_time_s": 9000.0}


def _summary(air: dict, door: dict | None = None) -> dict:
    out = {"air": air, "wall_time_s": 10.0, "real_time_factor": 720.0}
    if door is not None:
        out["door_to_door"] = door
    return out


def _rows(text: str) -> dict[str, str]:
    """label -> the rest of its row (labels and values are two or more spaces apart)."""
    out = {}
    for line in text.splitlines():
        parts = [p for p in line.strip().split("  ") if p.strip()]
        if parts:
            out[parts[0].strip()] = "  ".join(p.strip() for p in parts[1:])
    return out


def test_operations_figures_are_in_the_table():
    rows = _rows(results_table(_summary({**AIR, **OPERATIONS})))
    assert rows["landings, of which held"] == "377, 23"
    assert rows["landing delay mean / max"] == "14 s / 250 s"
    assert rows["pad utilisation max"] == "42%"
    assert rows["passengers per pad-hour max"] == "3.25"
    assert rows["energy used / charged"] == "1,234.5 kWh / 987.6 kWh"
    assert rows["charging time share"] == "12.5%"
    assert rows["lowest charge"] == "18.3%"
    assert rows["reserve breaches (aircraft)"] == "2"
    assert rows["passengers out of range"] == "3"


def test_operations_without_a_battery_show_no_energy_rows_and_runs_without_none():
    no_battery = {**OPERATIONS, "energy_kwh": None, "energy_charged_kwh": None,
                  "charging_time_share": None, "soc_min": None, "reserve_breaches": None}
    rows = _rows(results_table(_summary({**AIR, **no_battery})))
    assert "landing delay mean / max" in rows and "energy used / charged" not in rows
    plain = _rows(results_table(_summary(AIR)))
    assert "vertiport operations" not in plain and "landing delay mean / max" not in plain


def test_every_door_to_door_figure_is_in_the_table():
    rows = _rows(results_table(_summary(AIR, DOOR)))
    assert rows["travellers delivered"] == "180 / 200  196 / 190"
    assert rows["door-to-door time mean"] == "2111 s  2333 s / 2444 s"
    assert rows["door-to-door time p90"] == "3222 s"
    assert rows["access / wait / flight / egress mean"] == "555 / 66 / 777 / 888 s"
    assert rows["of the delivered (sum: door to door)"] == "551 / 61 / 771 / 728 s"
    assert rows["walked to the vertiport"] == "37%"
    assert rows["time saved against the car mean"] == "222 s"
    assert rows["faster than by car"] == "61%"
    assert rows["break-even straight distance"] == "8.7 km (crossing)"
    assert rows["ground taxi wait mean / fleet"] == "299 s / 80"
    assert rows["faults"] == ("4 unreachable, 5 unroutable legs, 6 stranded legs, "
                              "7 stranded alternatives, 8 no road door to door")
    sized = _rows(results_table(_summary(AIR, {**DOOR, "taxi_fleet_sized": True,
                                               "taxi_fleet_met_target": False})))
    assert sized["ground taxi wait mean / fleet"] == ("299 s / 80 (sized automatically, "
                                                      "short of the target)")


def test_the_two_trip_times_are_named_for_what_each_measures():
    rows = _rows(results_table(_summary(AIR, DOOR)))
    # the air block's door_to_door_mean_s starts at the vertiport: the wait and the ride
    assert rows["wait + ride mean (vertiport to vertiport)"] == "321 s"
    assert "door-to-door mean" not in rows and "total time mean" not in rows
    assert rows["door-to-door time mean"].startswith("2111 s")
