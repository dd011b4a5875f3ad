"""Output folders and run ids: nothing the user had is lost, no folder looks complete when it is
not, and no run id can reach outside its own folder."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from hostile import (
    PROJECT,
    SMALL,
    assert_one_line_error,
    run_in_process,
    snapshot,
)

from atnp_sumo.experiments.sweep import RESERVED_NAMES, load_sweep, safe_run_id
from atnp_sumo.runs.folder import LOCK_FILE, RunFolder, run_files

NYC = PROJECT / "scenarios" / "nyc"


def test_a_run_refuses_a_scenario_folder(make_scenario):
    folder = make_scenario()
    before = snapshot(folder)
    code, _, err = run_in_process("run", [NYC, "--output-dir", folder, *SMALL])
    assert_one_line_error(code, err, "holds a scenario")
    assert snapshot(folder) == before


def test_a_run_refuses_a_folder_holding_an_earlier_run_and_keeps_it(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text('{"status": "complete"}')
    (out / "air-fcd.xml").write_text("<fcd-export/>")
    (out / "my-notes.txt").write_text("mine")
    before = snapshot(out)
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *SMALL])
    assert_one_line_error(code, err, "earlier run", "--overwrite")
    assert snapshot(out) == before


def test_overwrite_removes_only_the_earlier_runs_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"files": ["air-fcd.xml", "old-extra.xml",
                                                            "../escape.txt", "/etc/passwd"]}))
    (out / "old-extra.xml").write_text("from the earlier run")
    (out / ".air-fcd.xml.abc123.tmp").write_text("a write cut short")
    (out / "my-notes.txt").write_text("mine")
    # a replay's outputs go with the run they replayed; a user's replay- file stays
    (out / "replay-ground-tripinfo.xml").write_text("from a replay of the earlier run")
    (out / "replay-old-extra.xml").write_text("from a replay of the earlier run")
    (out / "replay-my-notes.txt").write_text("mine")
    (out / "plots").mkdir()
    (out / "plots" / "mine.png").write_bytes(b"png")
    (tmp_path / "escape.txt").write_text("outside")
    with RunFolder(out, overwrite=True):
        left = sorted(p.name for p in out.iterdir())
    assert left == [LOCK_FILE, "my-notes.txt", "plots", "replay-my-notes.txt"]  # lock: held
    assert (out / "plots" / "mine.png").read_bytes() == b"png"
    assert (tmp_path / "escape.txt").read_text() == "outside"


def test_a_real_rerun_with_overwrite_keeps_the_users_files(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "my-notes.txt").write_text("mine")
    first = run_in_process("run", [NYC, "--output-dir", out, *SMALL])
    assert first[0] == 0, first[2]
    listed = json.loads((out / "summary.json").read_text())["files"]
    assert "my-notes.txt" not in listed  # the summary lists what the run wrote, only that
    again = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *SMALL])
    assert again[0] == 0, again[2]
    assert (out / "my-notes.txt").read_text() == "mine"
    assert not (out / LOCK_FILE).exists()  # released


@pytest.mark.parametrize("name", ["ground-tripinfo.xml", "sumo-messages.log", "air-fcd.xml",
                                  LOCK_FILE])
def test_a_run_never_writes_through_a_link_named_like_its_files(tmp_path, name):
    out, victim = tmp_path / "out", tmp_path / "victim.txt"
    out.mkdir()
    victim.write_text("keep")
    os.symlink(victim, out / name)
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *SMALL])
    if name == LOCK_FILE:
        assert_one_line_error(code, err, "lock")
    else:
        assert_one_line_error(code, err, "earlier run", name)
        code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *SMALL])
        assert code == 0, err
        assert not (out / name).is_symlink()  # the link went, not its target
    assert victim.read_text() == "keep"


def test_a_folder_named_like_a_run_file_is_refused_even_with_overwrite(tmp_path):
    out = tmp_path / "out"
    (out / "air-fcd.xml").mkdir(parents=True)
    (out / "air-fcd.xml" / "inside.txt").write_text("keep")
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *SMALL])
    assert_one_line_error(code, err, "folder named like a run's file")
    assert (out / "air-fcd.xml" / "inside.txt").read_text() == "keep"


def test_a_symlink_named_like_a_run_file_is_not_followed(tmp_path):
    out, precious = tmp_path / "out", tmp_path / "precious.xml"
    out.mkdir()
    precious.write_text("keep")
    os.symlink(precious, out / "air-fcd.xml")
    assert run_files(out) == []  # not a regular file of this folder: not ours
    with RunFolder(out, overwrite=True):
        pass
    assert precious.read_text() == "keep"


def test_a_second_run_into_a_locked_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    with RunFolder(out):
        code, _, err = run_in_process("run", [NYC, "--output-dir", out, *SMALL])
    assert_one_line_error(code, err, "another run is writing")


@pytest.mark.parametrize("kind", ["a file", "a file's child", "read-only"])
def test_unusable_output_folders(tmp_path, kind):
    target = tmp_path / "target"
    if kind == "a file":
        target.write_text("x")
    elif kind == "a file's child":
        (tmp_path / "f").write_text("x")
        target = tmp_path / "f" / "out"
    elif os.geteuid() == 0:
        # root writes into a folder whatever its mode (CI runs as root): sysfs takes no new
        # file from anyone
        target = Path("/sys/kernel")
        assert target.is_dir()
    else:
        target.mkdir()
        target.chmod(0o500)
    code, _, err = run_in_process("run", [NYC, "--output-dir", target, *SMALL])
    assert_one_line_error(code, err, "--output-dir", str(target))


@pytest.mark.parametrize("command,flag", [("report", "--output"), ("scenario", "--output")])
def test_an_output_file_path_that_is_a_folder(tmp_path, command, flag):
    folder = tmp_path / "a-folder"
    folder.mkdir()
    if command == "report":
        argv = [PROJECT / "tests" / "data" / "report-fixture", flag, folder]
    else:
        argv = ["plot", NYC, flag, folder]
    code, _, err = run_in_process(command, argv)
    assert_one_line_error(code, err, str(folder))
    assert list(folder.iterdir()) == []


HOSTILE = [".", "..", "a/b", "../../x", "logs", "LOGS", "Results.CSV", "results.csv",
           "sweep.toml", "plots", "report.md", "-rf", "", " ", "x" * 500, "é", "\x00", ".hidden",
           "a\\b"]


@pytest.mark.parametrize("value", HOSTILE, ids=[repr(v)[:20] for v in HOSTILE])
def test_a_run_id_is_always_one_safe_folder_name(value):
    rid = safe_run_id(value, {"k": value})
    assert rid == Path(rid).name and rid not in ("", ".", "..")
    assert not rid.startswith((".", "-"))
    assert rid.lower() not in {n.lower() for n in RESERVED_NAMES}
    assert len(rid) <= 120 and set(rid) <= set(
        "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.+_-")


def test_hostile_axis_values_give_distinct_safe_run_ids(tmp_path):
    values = ", ".join(f'"{v}"' for v in (".", "..", "a/b", "logs", "results.csv", "a-b",
                                          "A-B"))
    sweep_file = tmp_path / "s.toml"
    sweep_file.write_text(f'scenario = "{NYC}"\n[[block]]\n"name" = [{values}]\n')
    # names are checked as scenario values: the sweep refuses them before any run
    code, _, err = run_in_process("sweep", [sweep_file, "--list"])
    assert_one_line_error(code, err, "name")
    sweep_file.write_text(f'scenario = "{NYC}"\n[[block]]\n"map.population" = [{values}]\n')
    ids = [r.run_id for r in load_sweep(sweep_file).runs]
    assert len({i.lower() for i in ids}) == len(ids) == 7  # distinct even without case
    for rid in ids:
        assert rid == Path(rid).name and not rid.startswith(".")
        assert rid.lower() not in {n.lower() for n in RESERVED_NAMES}
