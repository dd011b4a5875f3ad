"""``python -m atnp_sumo.reproduce`` on a small sweep: its rows come back identical; a tampered
row or summary is caught and named; bad input is one line and exit 2. The runs' provenance."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

PROJECT = Path(__file__).resolve().parents[2]
SWEEP = """seeds = [1]
[set]
mode = "air"
"output.fcd" = false
"air.agents" = 3
"map.vertiports" = 4
"demand.passengers" = 12
[[block]]
"control.assignment" = ["greedy", "proposed"]
"""


def command(module, *args, timeout=900):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [str(PROJECT), os.environ.get("PYTHONPATH")]))}
    return subprocess.run([sys.executable, "-m", module, *map(str, args)], cwd=PROJECT, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    base = tmp_path_factory.mktemp("reproduce")
    (base / "tiny.toml").write_text(f'scenario = "{PROJECT / "scenarios" / "nyc"}"\n' + SWEEP)
    done = command("atnp_sumo.sweep", base / "tiny.toml", "--output-dir", base / "out",
                   "--workers", 2, "--quiet")
    assert done.returncode == 0, done.stderr
    return base / "out"


def table(directory):
    with (directory / "results.csv").open(newline="") as handle:
        return list(csv.reader(handle))


def write_table(directory, rows):
    with (directory / "results.csv").open("w", newline="") as handle:
        csv.writer(handle, lineterminator="\n").writerows(rows)


def copy_of(swept, tmp_path, with_runs=False):
    """The results folder as a repository commits it (table and sweep file only)."""
    out = tmp_path / "results"
    out.mkdir()
    for name in ("results.csv", "sweep.toml"):
        (out / name).write_bytes((swept / name).read_bytes())
    if with_runs:
        for run_id in ("greedy_seed1", "proposed_seed1"):
            (out / run_id).mkdir()
            (out / run_id / "summary.json").write_bytes(
                (swept / run_id / "summary.json").read_bytes())
    return out


def test_every_row_comes_back_identical(swept):
    done = command("atnp_sumo.reproduce", swept, "--runs", "all", "--workers", 2)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert sorted(line.split()[1] for line in lines if line.startswith("identical")) == [
        "greedy_seed1", "proposed_seed1"]
    assert lines[-1] == "2 of 2 rows identical"


def test_a_tampered_row_is_caught_and_named(swept, tmp_path):
    out = copy_of(swept, tmp_path)
    rows = table(out)
    header = rows[0]
    column = header.index("air.wait_mean_s")
    target = next(i for i, row in enumerate(rows) if row[0] == "proposed_seed1")
    rows[target][column] = str(float(rows[target][column]) + 1.0)
    write_table(out, rows)
    done = command("atnp_sumo.reproduce", out, "--runs", "all", "--workers", 2)
    assert done.returncode == 1, done.stdout + done.stderr
    different = [line for line in done.stdout.splitlines() if line.startswith("different")]
    assert len(different) == 1
    assert different[0].startswith("different proposed_seed1")
    assert "results.csv air.wait_mean_s" in different[0]
    assert done.stdout.splitlines()[-1] == "1 of 2 rows identical"


def test_a_tampered_summary_is_caught(swept, tmp_path):
    out = copy_of(swept, tmp_path, with_runs=True)
    path = out / "greedy_seed1" / "summary.json"
    summary = json.loads(path.read_text())
    summary["air"]["passengers_delivered"] -= 1
    path.write_text(json.dumps(summary))
    done = command("atnp_sumo.reproduce", out, "--runs", "all", "--workers", 2)
    assert done.returncode == 1
    line = next(line for line in done.stdout.splitlines() if "greedy_seed1" in line)
    assert line.startswith("different") and "summary.json air.passengers_delivered" in line
    assert "results.csv" not in line  # the table itself is untouched


def test_the_draw_and_its_seed(swept):
    first = command("atnp_sumo.reproduce", swept, "--runs", 1, "--seed", 3)
    again = command("atnp_sumo.reproduce", swept, "--runs", 1, "--seed", 3)
    assert first.returncode == again.returncode == 0
    assert first.stdout == again.stdout
    assert first.stdout.splitlines()[-1] == "1 of 1 rows identical"


def test_runs_carry_their_provenance(swept):
    head = subprocess.run(["git", "-C", str(PROJECT), "rev-parse", "HEAD"],
                          capture_output=True, text=True)
    rows = table(swept)
    header = rows[0]
    for row in rows[1:]:
        summary = json.loads((swept / row[0] / "summary.json").read_text())
        block = summary["provenance"]
        assert set(block) >= {"version", "commit", "dirty", "python", "packages", "platform"}
        assert set(block["packages"]) >= {"numpy", "scipy", "numba", "sumo"}
        if head.returncode == 0:  # a checkout: the commit of the code that ran
            assert block["commit"] == head.stdout.strip()
            assert isinstance(block["dirty"], bool)
        assert row[header.index("commit")] == (block["commit"] or "")
        assert row[header.index("dirty")] == {True: "true", False: "false", None: ""}[
            block["dirty"]]


@pytest.mark.parametrize("case", ["no folder", "no table", "no sweep file", "unknown row",
                                  "runs zero", "runs word", "workers zero"])
def test_bad_input_is_one_line_and_exit_2(swept, tmp_path, case):
    out = copy_of(swept, tmp_path)
    args = [out]
    if case == "no folder":
        args = [tmp_path / "nowhere"]
    elif case == "no table":
        (out / "results.csv").unlink()
    elif case == "no sweep file":
        (out / "sweep.toml").unlink()
    elif case == "unknown row":
        rows = table(out)
        rows[1][0] = "not_a_run"
        write_table(out, rows)
    elif case == "runs zero":
        args += ["--runs", "0"]
    elif case == "runs word":
        args += ["--runs", "some"]
    elif case == "workers zero":
        args += ["--workers", "0"]
    done = command("atnp_sumo.reproduce", *args)
    assert done.returncode == 2, done.stdout + done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), done.stderr
    assert "Traceback" not in done.stderr
    expected = {"no folder": "nowhere", "no table": "results.csv", "no sweep file": "sweep.toml",
                "unknown row": "not_a_run", "runs zero": "--runs", "runs word": "--runs",
                "workers zero": "--workers"}[case]
    assert expected in lines[0]
