"""The one metrics function for air and ground tripinfo files, on a hand-made file."""

import pytest

from atnp_sumo.output.tripmetrics import tripinfo_metrics

SAMPLE = """<?xml version="1.0" encoding="UTF-8"?>
<tripinfos>
    <personinfo id="p0" depart="10.00" type="DEFAULT_PEDTYPE" speedFactor="1.00" duration="1062.00"
                waitingTime="136.00" timeLoss="0.00" traveltime="926.00">
        <ride waitingTime="136.00" vehicle="t0" depart="146.00" arrival="1072.00" arrivalPos="9.0"
              duration="926.00" routeLength="20000.00" timeLoss="0.00"/>
    </personinfo>
    <personinfo id="p1" depart="40.00" type="DEFAULT_PEDTYPE" speedFactor="1.00" duration="600.00"
                waitingTime="100.00" timeLoss="0.00" traveltime="500.00">
        <ride waitingTime="100.00" vehicle="t1" depart="140.00" arrival="640.00" arrivalPos="1.0"
              duration="500.00" routeLength="12000.00" timeLoss="0.00"/>
    </personinfo>
    <personinfo id="p2" depart="3000.00" type="DEFAULT_PEDTYPE" speedFactor="1.00" duration="-1"
                waitingTime="600.00" timeLoss="-1" traveltime="-1">
        <ride waitingTime="600.00" vehicle="" depart="-1" arrival="-1" arrivalPos="-1"
              duration="-1" routeLength="-1" timeLoss="-1"/>
    </personinfo>
    <tripinfo id="t0" depart="0.00" departLane="a_0" departPos="0" departSpeed="0" departDelay="0"
              arrival="-1" arrivalLane="" arrivalPos="-1" arrivalSpeed="-1" duration="3600.00"
              routeLength="36000.00" waitingTime="0" waitingCount="0" stopTime="0" timeLoss="0"
              rerouteNo="0" devices="taxi_t0" vType="groundtaxi" speedFactor="1" vaporized="">
        <taxi customers="1" occupiedDistance="20000.00" occupiedTime="926.00"/>
    </tripinfo>
    <tripinfo id="t1" depart="0.00" departLane="b_0" departPos="0" departSpeed="0" departDelay="0"
              arrival="-1" arrivalLane="" arrivalPos="-1" arrivalSpeed="-1" duration="3600.00"
              routeLength="18000.00" waitingTime="0" waitingCount="0" stopTime="0" timeLoss="0"
              rerouteNo="0" devices="taxi_t1" vType="groundtaxi" speedFactor="1" vaporized="">
        <taxi customers="1" occupiedDistance="12000.00" occupiedTime="500.00"/>
    </tripinfo>
    <tripinfo id="car" depart="0.00" departLane="b_0" departPos="0" departSpeed="0" departDelay="0"
              arrival="50" arrivalLane="" arrivalPos="-1" arrivalSpeed="-1" duration="50.00"
              routeLength="500.00" waitingTime="0" waitingCount="0" stopTime="0" timeLoss="0"
              rerouteNo="0" devices="" vType="car" speedFactor="1" vaporized=""/>
</tripinfos>
"""


def test_metrics_by_hand(tmp_path):
    path = tmp_path / "t.xml"
    path.write_text(SAMPLE)
    m = tripinfo_metrics(path, sim_time_s=3600.0, od_distance_m={"p0": 16000.0, "p1": 10000.0})
    assert m["passengers_total"] == 3 and m["passengers_delivered"] == 2 and m["taxis"] == 2
    assert m["wait_mean_s"] == pytest.approx((136 + 100 + 600) / 3)  # the unfinished one too
    assert m["wait_max_s"] == 600.0
    assert m["in_vehicle_mean_s"] == pytest.approx((926 + 500) / 2)
    assert m["door_to_door_mean_s"] == pytest.approx((1062 + 600) / 2)
    assert m["passengers_per_vehicle_hour"] == pytest.approx(2 / 2)  # 2 taxis x 1 h
    assert m["trip_ratio_mean"] == pytest.approx((20000 / 16000 + 12000 / 10000) / 2)
    assert m["occupied_distance_m"] == 32000.0 and m["occupied_time_s"] == 1426.0
    assert m["mean_speed_m_s"] == pytest.approx(54000 / 7200)  # the plain car is no taxi
