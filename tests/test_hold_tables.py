"""experiments/hold_throughput_tables.py and hold_rules_tables.py on results.csv files made to
order: the targets judged by hand-checked numbers, and no verdict without both rules."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[1]


def load_script(name: str):
    spec = importlib.util.spec_from_file_location(f"experiments_{name}",
                                                  PROJECT / "experiments" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


FIELDS = ["run_id", "status", "dirty", "control.assignment", "control.hold", "seed",
          "air.passengers_delivered", "air.passengers_total", "air.wait_mean_s",
          "air.wait_max_s", "air.nmac_per_agent_hour", "air.los_per_agent_hour",
          "air.los_per_agent_paper", "air.nmac_per_agent_paper", "air.hold_mean_s",
          "air.hold_per_takeoff_s", "air.trip_ratio_mean", "air.passengers_per_agent_hour",
          "air.sim_time_s"]


def write_rows(folder: Path, rows: list[dict]) -> Path:
    folder.mkdir()
    with (folder / "results.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, FIELDS, restval="1.0")
        writer.writeheader()
        writer.writerows(rows)
    return folder


def row(assignment, hold, seed, delivered, wait, nmac):
    return {"run_id": f"{assignment}{seed}", "status": "ok", "dirty": "False",
            "control.assignment": assignment, "control.hold": hold, "seed": seed,
            "air.passengers_delivered": delivered, "air.passengers_total": 100,
            "air.wait_mean_s": wait, "air.nmac_per_agent_hour": nmac}


def test_the_throughput_targets_by_hand(tmp_path):
    script = load_script("hold_throughput_tables")
    rows = [row("proposed", "metered", 1, 100, 110.0, 5.0),
            row("proposed", "metered", 2, 99, 90.0, 7.0),
            row("greedy", "threshold", 1, 100, 50.0, 8.0),
            row("greedy", "threshold", 2, 100, 50.0, 4.0)]
    text = script.table(*script.load(write_rows(tmp_path / "a", rows)))
    # mean wait 100 against 2 x 50: met at the limit; NMAC 6 against 6: met; 99 % delivered
    assert "| mean | 99.5% | 100.0 / 50.0 | 2.00 | 6.00 / 6.00 |" in text
    assert "**The metered rule meets every target** (2 seeds)." in text
    rows[0]["air.wait_mean_s"] = 111.0  # now 100.5 > 100
    rows[1]["air.passengers_delivered"] = 98
    text = script.table(*script.load(write_rows(tmp_path / "b", rows)))
    assert ("| mean wait at most 2x greedy / MCTS's | NO | 100.5 s against 100.0 s; 1 of 2 "
            "seeds |") in text
    assert "| at least 99% delivered in every seed | NO | least 98.0% |" in text
    assert "misses at least one target" in text


def run_script(folder):
    return subprocess.run([sys.executable, str(PROJECT / "experiments" /
                                               "hold_throughput_tables.py"), str(folder)],
                          capture_output=True, text=True, cwd=PROJECT)


def test_the_throughput_script_refuses_a_seed_without_both_runs(tmp_path):
    folder = write_rows(tmp_path / "c", [row("proposed", "metered", 1, 100, 1.0, 1.0),
                                         row("greedy", "threshold", 1, 100, 1.0, 1.0),
                                         row("greedy", "threshold", 2, 100, 1.0, 1.0)])
    done = run_script(folder)
    assert done.returncode != 0
    assert done.stderr.strip().splitlines() == [
        f"hold_throughput_tables: {folder}: seed 2: no metered run"]


def test_the_throughput_script_refuses_a_failed_run_rather_than_leave_it_out(tmp_path):
    # the failed seed is the one that could miss the 99 % target
    failed = row("proposed", "metered", 2, 10, 900.0, 1.0)
    failed["status"] = "failed"
    folder = write_rows(tmp_path / "f", [row("proposed", "metered", 1, 100, 1.0, 1.0), failed,
                                         row("greedy", "threshold", 1, 100, 1.0, 1.0),
                                         row("greedy", "threshold", 2, 100, 1.0, 1.0)])
    done = run_script(folder)
    assert done.returncode != 0
    assert done.stderr.strip().splitlines() == [
        f"hold_throughput_tables: {folder}: seed 2: the metered run proposed2 is 'failed', "
        "not ok"]
    twice = write_rows(tmp_path / "t", [row("proposed", "metered", 1, 100, 1.0, 1.0),
                                        row("proposed", "metered", 1, 100, 2.0, 1.0),
                                        row("greedy", "threshold", 1, 100, 1.0, 1.0)])
    assert "seed 1: two metered runs" in run_script(twice).stderr
    blank = row("proposed", "metered", 1, 100, "", 1.0)
    folder = write_rows(tmp_path / "b", [blank, row("greedy", "threshold", 1, 100, 1.0, 1.0)])
    assert ("run proposed1 (seed 1): air.wait_mean_s = '' is not a number"
            in run_script(folder).stderr)


def test_hold_rules_judges_only_cases_with_both_rules_on_two_seeds(tmp_path):
    script = load_script("hold_rules_tables")
    rows = []
    for agents, seeds in ((40, (1, 2, 3)), (100, (1,)), (200, ())):
        # threshold on seeds 1-3 everywhere; metered on `seeds`, and on seed 4 (never paired)
        for s in (1, 2, 3):
            rows.append({**row("proposed", "threshold", s, 100, 70.0 + s, 2.0 + s),
                         "air.agents": agents})
        for s in (*seeds, 4):
            rows.append({**row("proposed", "metered", s, 100, 700.0 + s, 20.0 + s),
                         "air.agents": agents})
    folder = tmp_path / "g"
    folder.mkdir()
    with (folder / "results.csv").open("w", newline="") as f:
        fields = FIELDS[:FIELDS.index("seed")] + ["air.agents"] + FIELDS[FIELDS.index("seed"):]
        writer = csv.DictWriter(f, fields, restval="1.0")
        writer.writeheader()
        writer.writerows(rows)
    text = script.table(*script.load([folder]))
    verdicts = [line for line in text.splitlines() if line.startswith("| 40") or
                line.startswith("| 100") or line.startswith("| 200")]
    # 40: three paired seeds, ten times the waits: judged, and failed; 100 (one paired seed)
    # and 200 (none) get no verdict, however different their numbers
    assert verdicts == ["| 40 | metered | NO | NO |"]
    assert "**metered** fails" in text


def hold_rules_text(tmp_path, reference_rows, metered_rows) -> str:
    script = load_script("hold_rules_tables")
    rows = [row("proposed", "threshold", s, 100, wait, nmac) for s, wait, nmac in reference_rows]
    rows += [row("proposed", "metered", s, 100, wait, nmac) for s, wait, nmac in metered_rows]
    return script.table(*script.load([write_rows(tmp_path / "h", rows)]))


def test_hold_rules_says_when_there_is_nothing_to_judge(tmp_path):
    text = hold_rules_text(tmp_path, [], [(s, 60.0 + s, 1.0 + s) for s in (1, 2, 3)])
    assert "| yes |" not in text and "| NO |" not in text
    assert "nothing to judge" in text


def test_a_rule_no_worse_than_the_reference_passes(tmp_path):
    text = hold_rules_text(tmp_path, [(s, 70.0 + s, 2.0 + s) for s in (1, 2, 3)],
                           [(s, 60.0 + s, 1.0 + s) for s in (1, 2, 3)])
    assert "|  | metered | yes | yes |" in text
    assert "**metered** passes" in text


def test_a_difference_equal_in_every_seed_is_significant(tmp_path):
    # metered waits 10 s longer and has one more NMAC per agent-hour in each of the 3 seeds
    text = hold_rules_text(tmp_path, [(s, 70.0 + s, 2.0 + s) for s in (1, 2, 3)],
                           [(s, 80.0 + s, 3.0 + s) for s in (1, 2, 3)])
    assert "|  | metered | NO | NO |" in text
    assert "**metered** fails" in text
