"""experiments/hold_throughput_tables.py and hold_rules_tables.py on results.csv files made to
order: the targets judged by hand-checked numbers, and no verdict without both rules."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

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
    assert "| mean wait at most 2x greedy / MCTS's | NO | 100.5 s against 100.0 s |" in text
    assert "| at least 99% delivered in every seed | NO | least 98.0% |" in text
    assert "misses at least one target" in text


def test_the_throughput_script_refuses_a_folder_without_pairs(tmp_path):
    folder = write_rows(tmp_path / "c", [row("proposed", "metered", 1, 100, 1.0, 1.0),
                                         row("greedy", "threshold", 2, 100, 1.0, 1.0)])
    done = subprocess.run([sys.executable, str(PROJECT / "experiments" /
                                               "hold_throughput_tables.py"), str(folder)],
                          capture_output=True, text=True, cwd=PROJECT)
    assert done.returncode != 0
    assert done.stderr.strip().splitlines() == [
        f"hold_throughput_tables: {folder}: no seed has both a metered run and a greedy "
        "baseline run"]


@pytest.mark.parametrize("with_reference", [True, False])
def test_hold_rules_gives_no_verdict_without_both_rules(tmp_path, with_reference):
    script = load_script("hold_rules_tables")
    rows = []
    if with_reference:  # the first rule of the file is the reference
        rows += [row("proposed", "threshold", s, 100, 70.0 + s, 2.0 + s) for s in (1, 2, 3)]
    rows += [row("proposed", "metered", s, 100, 60.0 + s, 1.0 + s) for s in (1, 2, 3)]
    text = script.table(*script.load([write_rows(tmp_path / "d", rows)]))
    if with_reference:
        assert "|  | metered | yes | yes |" in text
        assert "**metered** passes" in text
    else:
        assert "| yes |" not in text and "| NO |" not in text
        assert "nothing to judge" in text


def test_a_difference_equal_in_every_seed_is_significant(tmp_path):
    script = load_script("hold_rules_tables")
    # metered waits 10 s longer and has one more NMAC per agent-hour in each of the 3 seeds
    rows = [row("proposed", "threshold", s, 100, 70.0 + s, 2.0 + s) for s in (1, 2, 3)]
    rows += [row("proposed", "metered", s, 100, 80.0 + s, 3.0 + s) for s in (1, 2, 3)]
    text = script.table(*script.load([write_rows(tmp_path / "e", rows)]))
    assert "|  | metered | NO | NO |" in text
    assert "**metered** fails" in text
