"""Sweep files: axes crossed, paired axes zipped, every run checked up front; the results table."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from atnp_sumo.errors import InputError
from atnp_sumo.experiments.sweep import (
    load_sweep,
    results_csv_text,
    summary_metrics,
    summary_status,
    sweep_copy_text,
)

PROJECT = Path(__file__).resolve().parents[1]


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(f'scenario = "{PROJECT / "scenarios" / "nyc"}"\n' + text)
    return path


def test_blocks_cross_their_axes_and_zip_lists_of_tables(tmp_path):
    sweep = load_sweep(write(tmp_path, """
seeds = [1, 2]
[set]
mode = "air"
[[block]]
"control.trajectory" = "mcts"
"control.assignment" = ["greedy", "proposed"]
fleet = [{ "air.agents" = 10, "map.vertiports" = 5 }, { "air.agents" = 40, "map.vertiports" = 12 }]
[[block]]
"control.trajectory" = "greedy"
"air.agents" = 100
"""))
    assert len(sweep.runs) == 2 * 2 * 2 + 2
    first = sweep.runs[0].settings
    assert first == {"mode": "air", "control.trajectory": "mcts", "control.assignment": "greedy",
                     "air.agents": 10, "map.vertiports": 5, "seed": 1}
    pairs = {(r.settings["air.agents"], r.settings.get("map.vertiports")) for r in sweep.runs}
    assert pairs == {(10, 5), (40, 12), (100, None)}  # zipped, never crossed
    ids = [r.run_id for r in sweep.runs]
    assert len(set(ids)) == len(ids)
    assert ids[0] == "mcts_greedy_agents10_vertiports5_seed1"
    assert sweep.swept_keys == ["mode", "control.trajectory", "control.assignment",
                                "air.agents", "map.vertiports", "seed"]


def test_the_same_run_named_twice_runs_once_and_seeds_can_be_cut(tmp_path):
    path = write(tmp_path, """
seeds = [1, 2, 3]
[[block]]
"control.assignment" = ["greedy", "proposed"]
[[block]]
"control.assignment" = "greedy"
""")
    assert len(load_sweep(path).runs) == 6
    assert [r.settings["seed"] for r in load_sweep(path, seeds=1).runs] == [1, 1]


def test_ids_stay_unique_when_runs_differ_in_keys_others_leave_out(tmp_path):
    sweep = load_sweep(write(tmp_path, """
[[block]]
"control.assignment" = "greedy"
[[block]]
"control.assignment" = "greedy"
"control.k_best" = 3
[[block]]
"control.assignment" = "proposed"
"""))
    ids = [r.run_id for r in sweep.runs]
    assert len(set(ids)) == 3, ids


@pytest.mark.parametrize(("text", "match"), [
    ('[[block]]\n"air.agnets" = [1, 2]\n', r"air\.agnets = 1: unknown scenario key in block 1"),
    ('[set]\ncolour = "red"\n', r"colour = 'red': unknown scenario key in \[set\]"),
    ('[[block]]\n"air.agents" = [10, 0]\n', r"air\.agents = 0: must be >= 1"),
    ('[[block]]\n"control.assignment" = ["psychic"]\n',
     r"control\.assignment = 'psychic': unknown assignment controller"),
    ('[[block]]\n"air.agents" = []\n', r"air\.agents = \[\]: empty axis"),
    ('seeds = [1, -2]\n', r"seeds = \[1, -2\]: must be a list of seeds"),
    ('speed = 3\n', r"speed = 3: unknown key"),
    ('[[block]]\nfleet = [{ "air.agents" = 10 }, 3]\n', r"fleet = .*a list of values or a list"),
    ('[[block\n', r"not valid TOML"),
])
def test_bad_sweep_files_name_file_key_and_value(tmp_path, text, match):
    path = write(tmp_path, text)
    with pytest.raises(InputError, match=match) as info:
        load_sweep(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_a_missing_base_scenario_is_named(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('scenario = "nowhere"\n')
    with pytest.raises(InputError, match=r"s\.toml: scenario = 'nowhere': cannot load"):
        load_sweep(path)


def test_results_table_has_every_swept_key_and_metric(tmp_path):
    sweep = load_sweep(write(tmp_path, '[[block]]\n"air.agents" = [3, 4]\n'))
    summary = {"interrupted": False, "mode": "air", "sim_time_s": 100.0,
               "real_time_factor": 50.0,
               "air": {"agents": 3, "los_events": 2, "wait_mean_s": 12.5, "end_reason": "time cap",
                       "unroutable_ids": ["x"]}}
    rows = {sweep.runs[0].run_id: {"status": "ok", "error": "", "wall_time_s": 2.0,
                                   "metrics": summary_metrics(summary)}}
    table = list(csv.DictReader(io.StringIO(results_csv_text(sweep, rows))))
    assert [r["status"] for r in table] == ["ok", "pending"]
    assert table[0]["air.agents"] == "3" and table[1]["air.agents"] == "4"
    assert table[0]["air.los_events"] == "2" and table[0]["air.wait_mean_s"] == "12.5"
    assert table[0]["air.end_reason"] == "time cap"
    assert "air.unroutable_ids" not in table[0]  # lists are left to summary.json
    header = results_csv_text(sweep, rows).splitlines()[0].split(",")
    assert len(header) == len(set(header))  # the air block's "agents" is the swept key


def test_summary_status_tells_complete_from_interrupted(tmp_path):
    assert summary_status(tmp_path)[0] == "missing"
    (tmp_path / "summary.json").write_text(json.dumps({"interrupted": True, "mode": "air",
                                                       "air": {}}))
    assert summary_status(tmp_path)[0] == "interrupted"
    (tmp_path / "summary.json").write_text(json.dumps({"interrupted": False, "mode": "both",
                                                       "air": {}}))
    assert summary_status(tmp_path)[0] == "missing"  # the ground block is missing
    (tmp_path / "summary.json").write_text('{"interrupted": false, "mode": "air", "air": {')
    assert summary_status(tmp_path)[0] == "missing"
    done = {"interrupted": False, "mode": "air", "air": {}}
    for extra, status in (({"status": "complete"}, "ok"), ({"status": "failed"}, "failed"),
                          ({"status": "running"}, "missing"),
                          ({"timing_s": {"air_steps": 0}}, "ok"),  # older: SUMO stepped
                          ({}, "missing")):  # older, without timing: SUMO never started
        (tmp_path / "summary.json").write_text(json.dumps({**done, **extra}))
        assert summary_status(tmp_path)[0] == status, extra


def test_ids_do_not_depend_on_how_many_seeds_or_values_are_run(tmp_path):
    path = write(tmp_path, 'seeds = [1, 2]\n[[block]]\n"control.assignment" = ["greedy"]\n')
    one = [r.run_id for r in load_sweep(path, seeds=1).runs]
    two = [r.run_id for r in load_sweep(path).runs]
    assert one == ["greedy_seed1"] and two == ["greedy_seed1", "greedy_seed2"]


def test_a_summary_made_with_other_settings_is_not_reused(tmp_path):
    sweep = load_sweep(write(tmp_path, '[[block]]\n"demand.passengers" = [12]\n'))
    expected = sweep.scenario.with_overrides(sweep.runs[0].settings).flat()
    config = dict(expected)
    del config["output.ground_fcd"]  # a key added after the run: its default is assumed
    # an older summary (no "status"): trusted because SUMO stepped (it has timing figures)
    summary = {"interrupted": False, "mode": "air", "air": {}, "config": config,
               "timing_s": {"air_steps": 3}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert summary_status(tmp_path, expected)[0] == "ok"
    config["demand.passengers"] = 500
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert summary_status(tmp_path, expected)[0] == "changed"


def summary_without(tmp_path, key: str, sweep_value: str):
    """A sweep of one run setting ``key = sweep_value``, and a summary of that run written
    without ``key`` (as code from before the key wrote it); returns (expected, config)."""
    sweep = load_sweep(write(tmp_path, f'[[block]]\n"{key}" = [{sweep_value}]\n'))
    expected = sweep.scenario.with_overrides(sweep.runs[0].settings).flat()
    config = dict(expected)
    del config[key]
    write_summary(tmp_path, config)
    return expected, config


def write_summary(tmp_path, config) -> None:
    summary = {"status": "complete", "interrupted": False, "mode": "air", "air": {},
               "config": config}
    (tmp_path / "summary.json").write_text(json.dumps(summary))


def test_a_summary_from_before_control_hold_counts_as_the_threshold_rule(tmp_path):
    # runs made before control.hold existed held by the threshold rule, not today's default
    for rule, status in (("metered", "changed"), ("threshold", "ok")):
        expected, config = summary_without(tmp_path, "control.hold", f'"{rule}"')
        assert summary_status(tmp_path, expected)[0] == status, rule
        config["control.hold"] = rule  # a summary that names its rule is taken at its word
        write_summary(tmp_path, config)
        assert summary_status(tmp_path, expected)[0] == "ok", rule


def test_a_summary_from_before_control_hold_risk_counts_as_the_cells_alone(tmp_path):
    # the meter before control.hold_risk existed had no risk test: hold_risk = inf (which a
    # summary stores as null), not today's default 4.0
    for risk, status in (("4.0", "changed"), ("inf", "ok")):
        expected, _ = summary_without(tmp_path, "control.hold_risk", risk)
        assert summary_status(tmp_path, expected)[0] == status, risk


def test_a_swept_column_holds_the_setting_not_a_summary_value(tmp_path):
    sweep = load_sweep(write(tmp_path, '[[block]]\n"ground.taxis" = [0, 5]\n'))
    rows = {sweep.runs[0].run_id: {"status": "ok", "error": "", "wall_time_s": 1.0,
                                   "metrics": summary_metrics({"ground": {"taxis": 40}})}}
    table = list(csv.DictReader(io.StringIO(results_csv_text(sweep, rows))))
    assert [r["ground.taxis"] for r in table] == ["0", "5"]


def test_a_summary_made_by_other_code_is_not_reused(tmp_path):
    from atnp_sumo.experiments.sweep import same_code

    code = {"version": "0.2.0", "commit": "a" * 40, "dirty": False, "code_digest": "d1"}
    done = {"interrupted": False, "mode": "air", "air": {}, "status": "complete"}
    for made, status in (
            (dict(code), "ok"),
            ({**code, "commit": "b" * 40}, "changed"),  # another commit
            ({**code, "dirty": True, "code_digest": "d2"}, "changed"),  # another dirty tree
            (None, "changed")):  # no provenance: code nobody can name
        summary = {**done, **({"provenance": made} if made else {})}
        (tmp_path / "summary.json").write_text(json.dumps(summary))
        assert summary_status(tmp_path, None, code)[0] == status, made
        assert summary_status(tmp_path)[0] == "ok"  # without code: settings only, as before
    # outside a checkout the version is all there is to compare
    loose = {"version": "0.2.0", "commit": None, "dirty": None, "code_digest": None}
    assert same_code({"provenance": dict(loose)}, loose)
    assert not same_code({"provenance": {**loose, "version": "0.1.0"}}, loose)
    assert not same_code({"provenance": dict(code)}, loose)


def test_the_copy_a_sweep_keeps_names_its_scenario_from_the_results_folder(tmp_path):
    experiments = tmp_path / "experiments"
    experiments.mkdir()
    base = tmp_path / "scenarios" / "nyc"
    base.mkdir(parents=True)
    (base / "scenario.toml").write_bytes((PROJECT / "scenarios" / "nyc" / "scenario.toml")
                                         .read_bytes())
    original = ('# a comment\nscenario = "../scenarios/nyc"   # the base scenario\n'
                'seeds = [1, 2]\n\n[set]\nmode = "air"\n')
    source = experiments / "small.toml"
    source.write_text(original)
    results = tmp_path / "results" / "small"
    results.mkdir(parents=True)
    copy = sweep_copy_text(load_sweep(source), results)
    # one path rewritten, every other byte the file's own
    assert copy == original.replace('"../scenarios/nyc"', '"../../scenarios/nyc"')
    (results / "sweep.toml").write_text(copy)
    kept = load_sweep(results / "sweep.toml")
    assert kept.scenario.directory.resolve() == base.resolve()
    assert kept.runs == load_sweep(source).runs


@pytest.mark.parametrize("copy", sorted((PROJECT / "results").glob("*/sweep.toml")),
                         ids=lambda path: path.parent.name)
def test_every_committed_sweep_copy_names_its_runs_from_where_it_lies(copy):
    # what `sweep COPY --list` and `reproduce FOLDER` read
    sweep = load_sweep(copy)
    assert sweep.scenario.directory.is_dir()
    original = PROJECT / "experiments" / f"{copy.parent.name}.toml"
    if original.is_file():
        assert sweep.scenario.directory.resolve() == \
            load_sweep(original).scenario.directory.resolve()
