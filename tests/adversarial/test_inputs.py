"""Hostile scenario files and command lines: every key by type and by range, malformed files,
absurd sizes, names that are paths. Each gets one line naming the file, key and value, exit code
2, no traceback, and the output folder is never created."""

from __future__ import annotations

import pytest
from hostile import PROJECT, assert_one_line_error, run_in_process, scenario_text

from atnp_sumo.config import SCHEMA


def wrong_type(spec):
    """A TOML value of another type than the key's."""
    if spec.kind is bool:
        return 3
    if spec.kind is str:
        return 5
    return "many"


KEYS = [(section, key, spec) for section, keys in SCHEMA.items() for key, spec in keys.items()]


def sections_with(section: str, key: str, value) -> dict:
    return {key: value} if not section else {section: {key: value}}


def expect_refused(make_scenario, tmp_path, fragments, **sections):
    folder = make_scenario(**sections)
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [folder, "--output-dir", out])
    assert_one_line_error(code, err, *fragments)
    assert not out.exists(), "a refused run created its output folder"
    return err


@pytest.mark.parametrize("section,key,spec", KEYS, ids=[f"{s}.{k}" if s else k for s, k, _ in KEYS])
def test_every_key_refuses_a_value_of_the_wrong_type(make_scenario, tmp_path, section, key, spec):
    dotted = f"{section}.{key}" if section else key
    expect_refused(make_scenario, tmp_path, ["scenario.toml", dotted],
                   **sections_with(section, key, wrong_type(spec)))


RANGED = [(s, k, spec) for s, k, spec in KEYS if spec.maximum is not None]


@pytest.mark.parametrize("section,key,spec", RANGED,
                         ids=[f"{s}.{k}" if s else k for s, k, _ in RANGED])
def test_every_limit_is_enforced(make_scenario, tmp_path, section, key, spec):
    dotted = f"{section}.{key}" if section else key
    if spec.kind is list:  # a list key's limit is its items' (wind speeds per level)
        item = spec.item(spec.maximum * 10 + 1)
        absurd = [item]
    else:
        item = absurd = spec.kind(spec.maximum * 10 + 1)
    limit = "within" if spec.kind is list else "must be <="
    err = expect_refused(make_scenario, tmp_path, ["scenario.toml", dotted, limit],
                         **sections_with(section, key, absurd))
    assert repr(item) in err or f"{item}" in err


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -1e308, 1e308])
def test_non_finite_and_huge_time_steps(make_scenario, tmp_path, value):
    expect_refused(make_scenario, tmp_path, ["air.dt_s"], air={"dt_s": value})


@pytest.mark.parametrize("flag,value", [("--agents", 10**9), ("--passengers", 10**9),
                                        ("--vertiports", 10**7), ("--levels", 10**6),
                                        ("--seed", 2**40), ("--ground-taxis", 10**9)])
def test_absurd_sizes_on_the_command_line_are_refused_at_once(make_scenario, tmp_path, flag,
                                                               value):
    folder = make_scenario()
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out", flag, value])
    assert_one_line_error(code, err, flag, str(value), "must be <=")
    assert not (tmp_path / "out").exists()  # refused before anything was built or claimed


def test_sizes_within_each_limit_but_too_big_together_are_refused_by_the_memory_estimate(
        make_scenario, tmp_path):
    folder = make_scenario(air={"agents": 200_000}, control={"assignment": "proposed"})
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, "GB of memory", "proposed assignment matrices")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("overrides", [
    {},  # the default NYC run
    {"air.agents": 300, "map.vertiports": 20},  # the Bay Area sweeps' largest
    {"air.agents": 1000, "map.vertiports": 20},  # issue 13's proposed/density/mcts target
    {"air.agents": 10_000, "map.vertiports": 100},  # issue 13's full controller
    {"air.agents": 100_000, "map.vertiports": 500, "control.assignment": "greedy",
     "control.flight_level": "single", "control.trajectory": "greedy", "mode": "air"},
])
def test_the_memory_estimate_lets_the_documented_sizes_run_on_16_gb(overrides):
    from atnp_sumo import load_scenario
    from atnp_sumo.runs.resources import check_memory

    scenario = load_scenario(PROJECT / "scenarios" / "nyc").with_overrides(overrides)
    assert check_memory(scenario, available=16e9) < 0.8 * 16e9


def test_a_demand_too_thin_to_end_is_refused_before_stepping(make_scenario, tmp_path):
    folder = make_scenario(air={"dt_s": 0.01}, demand={"arrival_rate_scale": 0.001})
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out",
                                          "--mode", "air", "--agents", "3", "--passengers",
                                          "50", "--set", "sumo.step_length_s=0.01"])
    assert_one_line_error(code, err, "steps of air.dt_s")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("name", ["../outside", "a/b", "/tmp/abs", ".hidden", "..", "-rf",
                                  "x" * 101, "tab\tname", "nul\x00", "sp ace"])
def test_a_scenario_name_must_be_a_plain_name(make_scenario, tmp_path, name):
    text = scenario_text(name=name) if "\x00" not in name else scenario_text().replace(
        'region = "nyc"', 'region = "nyc"\nname = "nul\\u0000"')
    folder = make_scenario(text)
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, "scenario.toml", "name", "plain name")
    assert not (tmp_path / "outside").exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize("region", ["../nyc", "nyc/../bayarea", "/etc", "atlantis"])
def test_a_region_must_be_a_known_plain_name(make_scenario, tmp_path, region):
    folder = make_scenario(region=region)
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, "region")


@pytest.mark.parametrize("text,fragment", [
    ("region = \"nyc\"\n[air\nagents = 3\n", "not valid TOML"),
    ("region = \"nyc\"\n[air]\nagents = 3\nagents = 4\n", "not valid TOML"),
    ("", "region"),
    ("region = \"nyc\"\n[airr]\nagents = 3\n", "airr"),
    ("region = \"nyc\"\n[air]\nagent = 3\n", "air.agent"),
    ("region = \"nyc\"\nair = 3\n", "air"),
])
def test_malformed_scenario_files(make_scenario, tmp_path, text, fragment):
    folder = make_scenario(text)
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, "scenario.toml", fragment)


def test_a_scenario_file_that_is_not_utf8(make_scenario, tmp_path):
    folder = make_scenario()
    (folder / "scenario.toml").write_bytes(b'region = "ny\xff\xfe"\n')
    code, _, err = run_in_process("run", [folder, "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, "scenario.toml", "UTF-8")


@pytest.mark.parametrize("case", ["missing folder", "folder without scenario.toml",
                                  "scenario.toml is a folder", "the scenario is a file"])
def test_missing_or_misshapen_scenarios(tmp_path, case):
    target = tmp_path / "s"
    if case != "missing folder":
        target.mkdir()
    if case == "scenario.toml is a folder":
        (target / "scenario.toml").mkdir()
    if case == "the scenario is a file":
        target.rmdir()
        target.write_bytes(b"\x00\x01 not a scenario")
    code, _, err = run_in_process("run", [target, "--output-dir", tmp_path / "out"])
    assert_one_line_error(code, err, str(target))


@pytest.mark.parametrize("setting", ["air.agents", "=3", "air.agents=", "nosuch.key=1",
                                     "air.agents=[1,2]", "air.agents=3.5", "control=3"])
def test_bad_set_options(make_scenario, tmp_path, setting):
    code, _, err = run_in_process("run", [make_scenario(), "--output-dir", tmp_path / "out",
                                          "--set", setting])
    assert_one_line_error(code, err, "--set")


@pytest.mark.parametrize("phase,flag", [("assignment", "--assignment"),
                                        ("flight_level", "--flight-level"),
                                        ("trajectory", "--trajectory")])
def test_unknown_controllers_name_their_flag(make_scenario, tmp_path, phase, flag):
    code, _, err = run_in_process("run", [make_scenario(), "--output-dir", tmp_path / "out",
                                          flag, "../../etc/passwd"])
    assert_one_line_error(code, err, flag, "controller")


COMMAND_LINES = [("run", ["--bogus"]), ("run", []), ("run", ["x", "--seed", "many"]),
                 ("run", ["x", "--mode", "boat"]), ("replay", ["x", "--begin", "soon"]),
                 ("replay", ["x", "--gui", "--headless"]), ("plot", ["--frobnicate"]),
                 ("sweep", ["--bogus"]), ("report", ["--bogus"]), ("scenario", ["--bogus"]),
                 ("build", ["--bogus"]), ("config", ["--bogus"])]


@pytest.mark.parametrize("module,argv", COMMAND_LINES,
                         ids=[f"{m}:{' '.join(a) or 'nothing'}" for m, a in COMMAND_LINES])
def test_a_bad_command_line_is_one_line_and_exit_2_on_every_command(module, argv):
    code, out, err = run_in_process(module, argv)
    assert_one_line_error(code, err, f"python -m atnp_sumo.{module} --help")
    assert out == ""
