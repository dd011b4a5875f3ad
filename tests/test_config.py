import re
from pathlib import Path

import pytest

from atnp_sumo.config import SCHEMA, load_scenario
from atnp_sumo.errors import InputError

PROJECT = Path(__file__).resolve().parents[1]


def write(tmp_path, text):
    (tmp_path / "scenario.toml").write_text(text)
    return tmp_path


def test_committed_scenarios_load_with_the_paper_defaults():
    nyc = load_scenario(PROJECT / "scenarios" / "nyc")
    assert (nyc.region, nyc["air.agents"], nyc["map.vertiports"]) == ("nyc", 40, 12)
    assert nyc["air.dt_s"] == 10.0 and nyc["air.speed_m_s"] == 90.0
    assert nyc["air.landing_radius_m"] == 1700.0 and nyc["air.omega_max_rad_s"] == 0.04
    assert nyc["control.k_best"] == 10 and nyc["control.mcts_iterations"] == 50
    assert nyc["control.mcts_depth"] == 4 and nyc["control.level_lookahead_s"] == 200.0
    bay = load_scenario(PROJECT / "scenarios" / "bayarea")
    assert (bay.region, bay["air.agents"], bay["map.vertiports"]) == ("bayarea", 80, 16)


@pytest.mark.parametrize(("text", "match"), [
    ('region = "nyc"\n[air]\nagnets = 3\n', r"air\.agnets = 3: unknown key in \[air\]"),
    ('region = "nyc"\ncolour = "red"\n', r"colour = 'red': unknown key"),
    ('region = "nyc"\n[sky]\nx = 1\n', r"\[sky\].*unknown section"),
    ('region = "nyc"\n[air]\nagents = "many"\n', r"air\.agents = 'many': must be an int"),
    ('region = "nyc"\n[air]\nagents = 0\n', r"air\.agents = 0: must be >= 1"),
    ('region = "nyc"\n[air]\nagents = true\n', r"air\.agents = True: must be an int"),
    ('region = "nyc"\n[map]\nvertiports = 1\n', r"map\.vertiports = 1: must be >= 2"),
    ('region = "nyc"\n[air]\nspeed_m_s = -90\n', r"air\.speed_m_s = -90.0: must be > 0"),
    ('region = "nyc"\n[air]\nflight_levels = 0\n', r"air\.flight_levels = 0: must be >= 1"),
    ('region = "nyc"\n[air]\ndt_s = nan\n', r"air\.dt_s = nan: must be finite"),
    ('region = "nyc"\nmode = "sea"\n', r"mode = 'sea': must be one of air, ground, both"),
    ('region = "nyc"\n[ground]\ndropoff_duration_s = -1\n',
     r"ground\.dropoff_duration_s = -1.0: must be >= 0"),
    ('[air]\nagents = 3\n', r"region = None: missing key"),
    ('region = "nyc"\n[air\n', r"not valid TOML"),
])
def test_bad_scenarios_name_file_key_and_value(tmp_path, text, match):
    write(tmp_path, text)
    with pytest.raises(InputError, match=match) as info:
        load_scenario(tmp_path)
    assert str(info.value).startswith(str(tmp_path / "scenario.toml"))
    assert "\n" not in str(info.value)


def test_missing_scenario_file(tmp_path):
    with pytest.raises(InputError, match="scenario file not found"):
        load_scenario(tmp_path / "nowhere")


def test_overrides_are_checked_like_the_file(tmp_path):
    scenario = load_scenario(write(tmp_path, 'region = "nyc"\n'))
    assert scenario.with_overrides({"air.agents": 7})["air.agents"] == 7
    assert scenario.with_overrides({"air.agents": None})["air.agents"] == 40
    with pytest.raises(InputError, match=r"command line: air\.agents = 0: must be >= 1"):
        scenario.with_overrides({"air.agents": 0})


def test_the_reference_page_is_the_generated_one():
    from atnp_sumo.config import reference_markdown

    assert (PROJECT / "docs" / "scenario.md").read_text() == reference_markdown(), (
        "regenerate: python -m atnp_sumo.config --docs docs/scenario.md")


def test_every_key_is_documented():
    doc = (PROJECT / "docs" / "scenario.md").read_text()
    for section, keys in SCHEMA.items():
        for key in keys:
            dotted = f"{section}.{key}" if section else key
            assert re.search(rf"`{re.escape(dotted)}`", doc), dotted


@pytest.mark.parametrize(("where", "dotted", "suggested"), [
    ("set", "air.agent", "air.agents"), ("set", "control.asignment", "control.assignment"),
    ("file", "air.agnets", "air.agents"), ("set", "foo.bar", None),
    ("set", "demand.pasengers", "demand.passengers")])
def test_a_misspelled_key_gets_the_closest_one(tmp_path, where, dotted, suggested):
    section, _, key = dotted.rpartition(".")
    if where == "file":
        write(tmp_path, f'region = "nyc"\n[{section}]\n{key} = 3\n')
        with pytest.raises(InputError) as caught:
            load_scenario(tmp_path)
    else:
        base = load_scenario(PROJECT / "scenarios" / "nyc")
        with pytest.raises(InputError) as caught:
            base.with_overrides({dotted: 3})
    text = str(caught.value)
    if suggested is None:
        assert "did you mean" not in text
    else:
        assert f"(did you mean {suggested}?)" in text
    assert "\n" not in text
