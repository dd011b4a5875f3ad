"""The Python API of docs/api.md: the documented example runs as written, and the API's run is
the command line's run."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from atnp_sumo import load_scenario, run
from atnp_sumo.errors import InputError

PROJECT = Path(__file__).resolve().parents[1]


def doc_blocks() -> list[str]:
    text = (PROJECT / "docs" / "api.md").read_text()
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_documented_example_runs(monkeypatch, capsys):
    example = next(b for b in doc_blocks() if "tests/test_api.py" in b or "small =" in b)
    monkeypatch.chdir(PROJECT)
    exec(compile(example, "docs/api.md", "exec"), {})
    printed = capsys.readouterr().out
    assert "greedy: 30/30 delivered" in printed and "proposed: 30/30 delivered" in printed


def small(tmp_path, **more):
    return {"air.agents": 4, "demand.passengers": 20, "control.flight_level": "single",
            "control.trajectory": "greedy", **more}


def test_result_holds_the_summary_file_and_the_passenger_table(tmp_path):
    result = run(PROJECT / "scenarios" / "nyc", overrides=small(tmp_path), sumo=False,
                 output_dir=tmp_path / "out")
    assert result.output_dir == tmp_path / "out"
    on_disk = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert json.loads(json.dumps(result.summary)) == on_disk
    assert result.summary["mode"] == "air" and result.summary["sumo"] is False
    cols = result.passenger_arrays
    assert len(cols["id"]) == 20 and set(cols["state"]) == {"delivered"}
    # the table is passengers.csv, column for column
    lines = (tmp_path / "out" / "passengers.csv").read_text().splitlines()
    assert lines[0].split(",") == list(cols)
    first = lines[1].split(",")
    assert first[0] == cols["id"][0] and float(first[4]) == pytest.approx(cols["pickup_s"][0],
                                                                           abs=0.005)
    assert set(result.files) >= {"air-tripinfo.xml", "passengers.csv", "summary.json",
                                 "vertiports.csv"}
    assert all(p.is_file() for p in result.files.values())
    assert np.all(cols["dropoff_s"] >= cols["pickup_s"])


def test_output_dir_none_makes_a_fresh_folder_and_cleans_it_up():
    with run(PROJECT / "scenarios" / "nyc", overrides=small(None), sumo=False) as a, \
            run(PROJECT / "scenarios" / "nyc", overrides=small(None), sumo=False) as b:
        assert a.output_dir != b.output_dir
        assert a.temporary and any(str(a.output_dir) in note for note in a.notes)
        # same seed, same bytes
        for name in ("air-tripinfo.xml", "air-fcd.xml", "passengers.csv", "conflicts.csv"):
            assert a.files[name].read_bytes() == b.files[name].read_bytes(), name
    assert not a.output_dir.exists() and not b.output_dir.exists()
    # without the context manager: cleanup() by hand, and a stranger's file is left alone
    c = run(PROJECT / "scenarios" / "nyc", overrides=small(None), sumo=False)
    (c.output_dir / "mine.txt").write_text("the user's")
    assert c.cleanup() is False
    assert (c.output_dir / "mine.txt").read_text() == "the user's"
    assert sorted(p.name for p in c.output_dir.iterdir()) == ["mine.txt"]
    (c.output_dir / "mine.txt").unlink()
    c.output_dir.rmdir()


def test_a_folder_the_user_gave_is_never_cleaned_up(tmp_path):
    result = run(PROJECT / "scenarios" / "nyc", overrides=small(None), sumo=False,
                 output_dir=tmp_path / "out")
    with result:
        pass
    assert not result.temporary and result.cleanup() is False
    assert (tmp_path / "out" / "summary.json").is_file()


def test_bad_overrides_raise_the_command_lines_error():
    nyc = load_scenario(PROJECT / "scenarios" / "nyc")
    with pytest.raises(InputError, match=r"overrides: air.agents = 0: must be >= 1"):
        run(nyc, overrides={"air.agents": 0}, sumo=False)
    with pytest.raises(InputError, match="unknown setting"):
        run(nyc, overrides={"air.agentz": 3}, sumo=False)
    with pytest.raises(InputError, match="unknown trajectory controller"):
        run(nyc, overrides={"control.trajectory": "teleport"}, sumo=False)


def test_the_air_files_do_not_depend_on_sumo(tmp_path):
    """SUMO's clock drives the air model but never feeds back into it: the same scenario with
    and without SUMO gives byte-identical air files."""
    settings = small(tmp_path, mode="air")
    # an output of SUMO's own, so that SUMO runs (an air-only run needs it for nothing else)
    with_sumo = run(PROJECT / "scenarios" / "nyc", output_dir=tmp_path / "s", overrides={
        **settings, "sumo.options": ["summary-output=sumo-summary.xml"]})
    assert with_sumo.summary["sumo_started"] is True
    alone = run(PROJECT / "scenarios" / "nyc", overrides=settings, sumo=False,
                output_dir=tmp_path / "a")
    assert alone.summary["sumo_started"] is False
    for name in ("air-tripinfo.xml", "air-fcd.xml", "air-fcd-geo.xml", "conflicts.csv",
                 "passengers.csv"):
        assert with_sumo.files[name].read_bytes() == alone.files[name].read_bytes(), name
    assert "nyc.sumocfg" in with_sumo.files and "nyc.sumocfg" not in alone.files


def test_an_air_only_run_starts_sumo_only_when_an_output_needs_it(tmp_path, monkeypatch):
    """Co-simulated (sumo=True) in mode air with nothing that needs SUMO running: libsumo is
    never started, and the folder holds what a run through SUMO leaves (its .sumocfg for
    replays, ended at the run's end). An option of SUMO's (an output of its own) starts it, and
    the air files are the same bytes either way."""
    import xml.etree.ElementTree as ET

    from atnp_sumo.sumo.session import SumoSession

    started = []
    real_start = SumoSession.start

    def start(session):
        started.append(session.sumocfg.name)
        return real_start(session)

    monkeypatch.setattr(SumoSession, "start", start)
    nyc = PROJECT / "scenarios" / "nyc"
    air = run(nyc, overrides=small(tmp_path, mode="air"), output_dir=tmp_path / "air")
    assert started == [] and air.summary["sumo_started"] is False
    assert "sumo" not in air.summary  # co-simulated all the same: not sumo=False's run
    assert air.summary["timing_s"]["sumo_s"] == 0.0
    assert {"nyc.sumocfg", "vertiports.add.xml", "vertiports.csv"} <= set(air.files)
    end = ET.parse(air.files["nyc.sumocfg"]).getroot().find("time/end").get("value")
    assert float(end) == air.summary["sim_time_s"] > 0
    asked = run(nyc, overrides=small(tmp_path, mode="air", **{
        "sumo.options": ["summary-output=sumo-summary.xml"]}), output_dir=tmp_path / "asked")
    assert started == ["nyc.sumocfg"] and asked.summary["sumo_started"] is True
    assert (tmp_path / "asked" / "sumo-summary.xml").is_file()
    for name in ("air-tripinfo.xml", "air-fcd.xml", "conflicts.csv", "passengers.csv",
                 "vertiports.csv", "vertiports.add.xml"):
        assert air.files[name].read_bytes() == asked.files[name].read_bytes(), name


@pytest.mark.parametrize("settings,gui,needs", [
    ({"mode": "air"}, False, None),
    ({"mode": "air", "sumo.mirror_pois": True}, False, None),  # seen only in sumo-gui
    ({"mode": "air"}, True, "sumo-gui"),
    ({"mode": "both"}, False, "ground taxis"),
    ({"mode": "ground"}, False, "ground taxis"),
    ({"mode": "air", "sumo.options": ["summary-output=s.xml"]}, False, "SUMO options"),
])
def test_which_runs_need_sumo_running(settings, gui, needs):
    from atnp_sumo.runs.pipeline import sumo_needed

    scenario = load_scenario(PROJECT / "scenarios" / "nyc").with_overrides(settings,
                                                                          origin="test")
    reason = sumo_needed(scenario, gui=gui)
    assert (reason is None) if needs is None else (needs in reason), reason


def test_sumo_enabled_false_runs_the_air_model_alone(tmp_path):
    settings = small(tmp_path, mode="air", **{"sumo.enabled": False})
    alone = run(PROJECT / "scenarios" / "nyc", overrides=settings, output_dir=tmp_path / "k")
    flag = run(PROJECT / "scenarios" / "nyc", overrides=small(tmp_path, mode="air"), sumo=False,
               output_dir=tmp_path / "f")
    assert alone.summary["sumo"] is False and "nyc.sumocfg" not in alone.files
    for name in ("air-tripinfo.xml", "passengers.csv", "conflicts.csv"):
        assert alone.files[name].read_bytes() == flag.files[name].read_bytes(), name
    # The ground side needs SUMO: refused before anything is written.
    with pytest.raises(InputError, match=r"sumo\.enabled.*mode = \"air\""):
        run(PROJECT / "scenarios" / "nyc", overrides=small(tmp_path, **{"sumo.enabled": False}),
            output_dir=tmp_path / "both")
    assert not (tmp_path / "both").exists()


def test_the_summary_times_each_phase_of_the_air_model(tmp_path):
    result = run(PROJECT / "scenarios" / "nyc", overrides=small(tmp_path, mode="air"),
                 sumo=False, output_dir=tmp_path / "p")
    timing = result.summary["timing_s"]
    phases = timing["phases_s"]
    assert set(phases) == {"assignment", "trajectory", "levels", "dynamics", "conflicts",
                           "output"}
    assert all(v >= 0 for v in phases.values())
    # The phases are parts of the loop's air time (the clock's own overhead is the rest).
    assert 0 < sum(phases.values()) <= timing["air_s"] + 1e-6
    assert phases["output"] > 0 and phases["dynamics"] > 0
