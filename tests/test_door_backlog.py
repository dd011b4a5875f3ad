"""The warning when a ground-taxi fleet's queue dominates door-to-door times."""

from __future__ import annotations

from pathlib import Path

import pytest

from atnp_sumo.config import load_scenario
from atnp_sumo.runs.door import backlog_warnings, door_taxi_wait_share

TRIPINFO = """<tripinfos>
    <personinfo id="p0.access" depart="0.00">
        <ride waitingTime="900.00" vehicle="dtaxi1" depart="0.00" arrival="1200.00"/>
    </personinfo>
    <personinfo id="p0.egress" depart="1500.00">
        <ride waitingTime="100.00" vehicle="dtaxi2" depart="1500.00" arrival="1800.00"/>
    </personinfo>
    <personinfo id="p1.access" depart="100.00">
        <walk depart="100.00" arrival="700.00"/>
    </personinfo>
    <personinfo id="p2.access" depart="2000.00">
        <ride waitingTime="1000.00" vehicle="NULL" depart="-1" arrival="-1"/>
    </personinfo>
    <personinfo id="p3.access" depart="0.00">
        <ride waitingTime="0.00" vehicle="car.p3.access" depart="0.00" arrival="600.00"/>
    </personinfo>
    <personinfo id="p0.taxi" depart="0.00">
        <ride waitingTime="5000.00" vehicle="gtaxi0" depart="0.00" arrival="6000.00"/>
    </personinfo>
</tripinfos>
"""


#: the door fleet's warning at a wait share of 0.8, as it starts
DOOR_FLEET_SHORT = "warning: the 40 door taxis cannot keep up: waiting for one was 80%"


def ground_block(taxi_wait_mean_s, taxi_total_mean_s, **more) -> dict:
    """A door run's ground summary as :func:`backlog_warnings` reads it: no leg stranded
    unless ``more`` says so."""
    return {"stranded_legs": 0, "taxi_wait_mean_s": taxi_wait_mean_s,
            "taxi_total_mean_s": taxi_total_mean_s, **more}


@pytest.fixture(scope="module")
def scenario():
    return load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "nyc")


def test_the_wait_share_counts_door_taxi_legs_only_to_their_arrival_or_the_end(tmp_path):
    path = tmp_path / "ground-tripinfo.xml"
    path.write_text(TRIPINFO)
    share, legs = door_taxi_wait_share(path, end_s=3000.0)
    # p0's two rides (1,200 s and 300 s) and p2's, still waiting at the end (1,000 s of
    # 2000 -> 3000); the walk, the car and the taxi alternative are left out
    assert legs == 3
    assert share == pytest.approx((900 + 100 + 1000) / (1200 + 300 + 1000))
    assert door_taxi_wait_share(tmp_path / "missing.xml", 3000.0) == (None, 0)


def test_a_door_fleet_backlog_is_one_line_naming_the_way_out(scenario):
    block = ground_block(60.0, 1500.0)
    assert backlog_warnings(block, scenario, 0.4) == []
    [line] = backlog_warnings(block, scenario, 0.8)
    assert line.startswith(DOOR_FLEET_SHORT)
    assert "door.ride" in line and "\n" not in line
    [line] = backlog_warnings({**block, "stranded_legs": 7}, scenario, 0.8)
    assert line.startswith(DOOR_FLEET_SHORT)
    assert "and 7 leg(s) were stranded waiting" in line
    # stranded legs while waits do not dominate: said as measured, not as a fleet shortage
    [line] = backlog_warnings({**block, "stranded_legs": 7}, scenario, 0.3)
    assert line.startswith("warning: 7 door-taxi leg(s) were stranded waiting")
    assert "cannot keep up" not in line and "was 30% of the access and egress legs' time" in line
    assert "no taxi could reach" in line and "\n" not in line
    assert backlog_warnings(block, scenario, None) == []  # no door taxis (by car)


def test_a_taxi_alternative_backlog_is_one_line(scenario):
    block = ground_block(6000.0, 7200.0, taxi_fleet=40)
    [line] = backlog_warnings(block, scenario, None)
    assert line == ("warning: the taxi alternative's 40 ground taxis cannot keep up: its "
                    "travellers waited 100 min of their 120 min door to door; "
                    "--ground-taxis auto sizes the fleet (docs/door-to-door.md)")
    assert backlog_warnings({**block, "taxi_wait_mean_s": 3000.0}, scenario, None) == []
    assert backlog_warnings({**block, "taxi_wait_mean_s": None}, scenario, None) == []
