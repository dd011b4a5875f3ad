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
    from atnp_sumo.runs.pipeline import prepare

    scenario = nyc.with_overrides({**SMALL, "mode": mode, KEY: 500.0})
    assert ignored_ground_settings(prepare(scenario)) == []


@pytest.mark.parametrize("mode", ["ground", "both"])
def test_sumo_off_names_itself_as_the_cause_not_the_scenarios_mode(nyc, tmp_path, mode):
    said = []
    run(nyc, {**SMALL, "mode": mode, KEY: 500.0}, sumo=False, output_dir=tmp_path / "run",
        notify=said.append)
    mentions = [line for line in said if KEY in line]
    assert len(mentions) == 1 and mentions[0] == said[0]
    assert "500 ignored: sumo=False" in mentions[0]
    assert f'the scenario\'s mode = "{mode}"' in mentions[0]
    assert 'mode = "air" runs' not in mentions[0]  # the scenario did not ask for mode air


def test_the_air_mode_cause_is_the_scenarios_own_mode_with_or_without_sumo(nyc):
    from atnp_sumo.runs.pipeline import prepare

    scenario = nyc.with_overrides({**SMALL, "mode": "air", KEY: 500.0})
    for sumo in (False, True):
        [line] = ignored_ground_settings(prepare(scenario, sumo=sumo))
        assert 'mode = "air" runs no ground traffic' in line and "sumo=False" not in line


def test_a_notify_that_raises_on_the_warning_still_takes_the_failure_path(nyc, tmp_path,
                                                                         monkeypatch):
    from atnp_sumo.runs import pipeline

    failed = []
    real_fail = pipeline._fail

    def fail(attempt, exc):
        failed.append(exc)
        real_fail(attempt, exc)

    monkeypatch.setattr(pipeline, "_fail", fail)
    out = tmp_path / "run"

    def notify(line: str) -> None:
        if KEY in line:
            raise RuntimeError("the terminal went away")

    with pytest.raises(RuntimeError, match="the terminal went away"):
        run(nyc, {**SMALL, "mode": "air", KEY: 500.0}, sumo=False, output_dir=out,
            notify=notify)
    assert [str(exc) for exc in failed] == ["the terminal went away"]
    # nothing simulated: nothing of the run's left behind
    assert not out.exists() or list(out.iterdir()) == []
