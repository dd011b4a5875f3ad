"""Replay checks its input before SUMO starts: a folder without a complete summary, a run that
never simulated a step, a file its summary or configuration names that is missing: one line,
exit 2, nothing written (``--incomplete`` replays an unfinished run on purpose). It makes its
output folder, and ``--overwrite`` means what it means for a run: only the replay's own
earlier outputs are replaced."""

from __future__ import annotations

import json
import shutil

import pytest
from hostile import PROJECT, assert_one_line_error, run_in_process, snapshot

from atnp_sumo.files import manifest_name

NYC = PROJECT / "scenarios" / "nyc"
ALONE = ("--agents", "3", "--vertiports", "4", "--passengers", "9", "--quiet", "--mode", "air",
         "--set", "sumo.enabled=false")


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A finished air-only run (no SUMO: its replay loads the region's network)."""
    out = tmp_path_factory.mktemp("replays") / "run"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert code == 0, err
    return out


@pytest.fixture
def copy(finished, tmp_path):
    target = tmp_path / "run"
    shutil.copytree(finished, target)
    return target


def edit_summary(folder, **changes):
    path = folder / "summary.json"
    summary = json.loads(path.read_text())
    summary.update(changes)
    path.write_text(json.dumps(summary))


@pytest.mark.parametrize("damage, needle", [
    ("no-summary", "no summary.json"),
    ("interrupted", "interrupted, not complete"),
    ("failed", "failed, not complete"),
    ("no-status", "unknown status"),
    ("not-json", "not a readable summary"),
    ("no-step", "never simulated a step"),
    ("listed-missing", "listed in summary.json but missing"),
])
def test_a_run_folder_replay_cannot_trust_is_refused(copy, damage, needle):
    if damage == "no-summary":
        (copy / "summary.json").unlink()
    elif damage in ("interrupted", "failed"):
        edit_summary(copy, status=damage)
    elif damage == "no-status":
        summary = json.loads((copy / "summary.json").read_text())
        del summary["status"]
        (copy / "summary.json").write_text(json.dumps(summary))
    elif damage == "not-json":
        (copy / "summary.json").write_text('{"status": "compl')
    elif damage == "no-step":
        edit_summary(copy, sim_time_s=0.0)
    elif damage == "listed-missing":
        (copy / "conflicts.csv").unlink()
    before = snapshot(copy)
    code, _, err = run_in_process("replay", [copy, "--headless"])
    assert_one_line_error(code, err, needle)
    assert snapshot(copy) == before


def test_incomplete_replays_an_interrupted_run_and_makes_its_output_folder(copy, tmp_path):
    edit_summary(copy, status="interrupted", interrupted=True)
    target = tmp_path / "new" / "deeper"
    code, out, err = run_in_process("replay", [copy, "--headless", "--end", 60,
                                               "--output-dir", target, "--incomplete",
                                               "--sumo-option", "summary-output=s.xml"])
    assert code == 0, err
    assert (target / "replay-s.xml").is_file()
    # again: the earlier replay's output is replaced only with --overwrite
    before = snapshot(target)
    code, _, err = run_in_process("replay", [copy, "--headless", "--end", 60, "--incomplete",
                                             "--output-dir", target,
                                             "--sumo-option", "summary-output=s.xml"])
    assert_one_line_error(code, err, "earlier replay", "--overwrite")
    assert snapshot(target) == before
    code, _, err = run_in_process("replay", [copy, "--headless", "--end", 60, "--incomplete",
                                             "--output-dir", target, "--overwrite",
                                             "--sumo-option", "summary-output=s.xml"])
    assert code == 0, err
    assert "replay-s.xml" in (target / manifest_name("replay")).read_text().split()


def test_a_bad_replay_makes_no_output_folder(copy, tmp_path):
    target = tmp_path / "never"
    code, _, err = run_in_process("replay", [copy, "--headless", "--end", 1e9,
                                             "--output-dir", target])
    assert_one_line_error(code, err, "--end")
    assert not target.exists()
