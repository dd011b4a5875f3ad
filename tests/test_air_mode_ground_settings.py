"""A run with mode "air" says once, at start-up, which ground-traffic settings of its scenario it
ignores (no ground vehicle runs then), and says nothing when there are none."""

from __future__ import annotations

from pathlib import Path

import pytest

from atnp_sumo.api import load_scenario, run
from atnp_sumo.runs.pipeline import ignored_ground_settings

PROJECT = Path(__file__).resolve().parents[1]
SMALL = {"air.agents": 4, "map.vertiports": 4, "demand.passengers": 12, "seed": 3}
KEY = "ground.background_vehicles_per_hour"


@pytest.fixture(scope="module")
def nyc():
    return load_scenario(PROJECT / "scenarios" / "nyc")


@pytest.mark.parametrize("background", [500.0, 0.0])
def test_an_air_run_warns_once_of_the_background_traffic_it_ignores(nyc, tmp_path, background):
    said = []
    result = run(nyc, {**SMALL, "mode": "air", KEY: background}, sumo=False,
                 output_dir=tmp_path / "run", notify=said.append)
    mentions = [line for line in said if KEY in line]
    if background:
        assert len(mentions) == 1 and len(mentions[0].splitlines()) == 1
        assert mentions[0].startswith("warning: ") and "500 ignored" in mentions[0]
        assert 'mode = "air"' in mentions[0]
        assert mentions[0] == said[0]  # at start-up, before anything else the run says
        assert mentions == [note for note in result.notes if KEY in note]
    else:
        assert mentions == []


@pytest.mark.parametrize("mode", ["ground", "both"])
def test_runs_with_ground_traffic_use_the_setting_and_say_nothing(nyc, mode):
    assert ignored_ground_settings(nyc.with_overrides({"mode": mode, KEY: 500.0})) == []
