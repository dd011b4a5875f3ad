"""Ownership is a record: a run's files are those it recorded in its manifest as it created
them. A file that appears in the folder by any other hand, before or after the run's first
step, is never listed in the summary, never removed by the clean-up of a stopped run or by
``--overwrite``, and never replaced. Outputs named by options stay inside the folder.
"""

from __future__ import annotations

import json
import os

import pytest
from hostile import PROJECT, assert_one_line_error, run_in_process, snapshot

from atnp_sumo.errors import InputError
from atnp_sumo.files import MANIFEST, atomic_write_text, claim, read_manifest, recording
from atnp_sumo.runs.folder import RunFolder

NYC = PROJECT / "scenarios" / "nyc"
#: an air-only run without SUMO: a second or two
ALONE = ("--agents", "3", "--vertiports", "4", "--passengers", "9", "--quiet", "--mode", "air",
         "--set", "sumo.enabled=false", "--set", "control.trajectory=greedy",
         "--set", "control.flight_level=single")


def drop_files_at_step(monkeypatch, step: int, files: dict[str, str]) -> list[int]:
    """While the run records its step ``step``, ``files`` appear in its folder (as if written
    by another program)."""
    from atnp_sumo.runs import recorder

    original = recorder.AirRecorder.record
    seen = [0]

    def record(self, report):
        seen[0] += 1
        if seen[0] == step:
            for name, text in files.items():
                (self.directory / name).write_text(text)
        return original(self, report)

    monkeypatch.setattr(recorder.AirRecorder, "record", record)
    return seen


def test_a_file_appearing_after_the_first_step_is_never_the_runs(tmp_path, monkeypatch):
    out = tmp_path / "out"
    drop_files_at_step(monkeypatch, 2, {"intruder.txt": "theirs", "zz-late.xml": "<x/>"})
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert "intruder.txt" not in summary["files"] and "zz-late.xml" not in summary["files"]
    assert set(summary["files"]) == read_manifest(out) & {p.name for p in out.iterdir()}
    monkeypatch.undo()
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *ALONE])
    assert code == 0, err
    assert (out / "intruder.txt").read_text() == "theirs"
    assert (out / "zz-late.xml").read_text() == "<x/>"


def test_a_file_under_a_run_files_name_appearing_mid_run_is_never_replaced(tmp_path,
                                                                          monkeypatch):
    """passengers.csv is written at the end: the run refuses to replace the stranger's."""
    out = tmp_path / "out"
    drop_files_at_step(monkeypatch, 1, {"passengers.csv": "theirs"})
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert_one_line_error(code, err, "passengers.csv", "not written by this program")
    assert (out / "passengers.csv").read_text() == "theirs"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "passengers.csv" not in summary["files"]


def test_the_clean_up_of_a_stopped_run_keeps_what_appeared_before_its_first_step(
        tmp_path, monkeypatch):
    """Stopped before its first step, a run removes what it wrote, and only that."""
    from atnp_sumo.runs import pipeline

    out = tmp_path / "out"
    original = pipeline._simulate

    def stopped(attempt, ground, quiet, stop, *rest):
        (attempt.folder.path / "intruder.txt").write_text("theirs")
        (attempt.folder.path / "air-fcd-geo.xml.bak").write_text("theirs")
        stop.requested = True
        return original(attempt, ground, quiet, stop, *rest)

    monkeypatch.setattr(pipeline, "_simulate", stopped)
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert code == 130, err
    assert sorted(p.name for p in out.iterdir()) == ["air-fcd-geo.xml.bak", "intruder.txt"]


def test_overwrite_after_a_sigkill_removes_only_the_recorded_files(tmp_path):
    """A run killed with SIGKILL leaves no summary but its manifest: --overwrite removes what
    that records, and a file that appeared meanwhile stays."""
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert code == 0, err
    (out / "summary.json").unlink()  # as a SIGKILL before the summary leaves it
    (out / "notes.txt").write_text("mine")
    (out / "replay-notes.txt").write_text("mine")  # named like a replay's, not recorded
    recorded = read_manifest(out)
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert_one_line_error(code, err, "earlier run", "--overwrite")
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *ALONE])
    assert code == 0, err
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "replay-notes.txt").read_text() == "mine"
    assert read_manifest(out) == recorded  # the same run again: the same record


def test_a_stranger_under_a_run_files_name_in_a_recorded_folder_is_refused_up_front(tmp_path):
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    assert code == 0, err
    (out / "ground-tripinfo.xml").write_text("<mine/>")  # an air-only run never wrote it
    before = snapshot(out)
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *ALONE])
    assert_one_line_error(code, err, "ground-tripinfo.xml", "did not write")
    assert snapshot(out) == before


def test_writers_never_replace_a_file_they_did_not_record(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    (folder / "theirs.txt").write_text("theirs")
    with recording(folder):
        atomic_write_text(folder / "ours.txt", "1")
        atomic_write_text(folder / "ours.txt", "2")  # recorded: replaced
        with pytest.raises(InputError, match="not written by this program"):
            atomic_write_text(folder / "theirs.txt", "x")
        os.symlink(tmp_path / "victim", folder / "link.xml")
        from atnp_sumo.output.xmlstream import XmlStreamWriter

        with pytest.raises(InputError, match="link.xml"):
            XmlStreamWriter(folder / "link.xml", "x", schema="x.xsd")
    assert (folder / "ours.txt").read_text() == "2"
    assert (folder / "theirs.txt").read_text() == "theirs"
    assert not (tmp_path / "victim").exists()
    assert read_manifest(folder) == {"ours.txt"}


def test_a_file_appearing_while_it_is_written_atomically_is_kept(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    with recording(folder), pytest.raises(InputError, match="appeared"):
        from atnp_sumo.files import atomic_open

        with atomic_open(folder / "late.txt") as out:
            out.write("ours")
            (folder / "late.txt").write_text("theirs")
    assert (folder / "late.txt").read_text() == "theirs"
    assert [p.name for p in folder.iterdir() if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize("value, needle", [
    ("/tmp/anywhere.xml", "plain file name in the run folder"),
    ("../outside.xml", "plain file name in the run folder"),
    ("sub/inside.xml", "plain file name in the run folder"),
    (".hidden.xml", "plain file name in the run folder"),
    ("ok.xml,../b.xml", "plain file name in the run folder"),
])
def test_sumo_outputs_named_by_options_stay_in_the_run_folder(tmp_path, value, needle):
    out = tmp_path / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--agents", "3",
                                          "--passengers", "9", "--vertiports", "4", "--quiet",
                                          "--sumo-option", f"summary-output={value}"])
    assert_one_line_error(code, err, "summary-output", needle)
    assert not out.exists()
    assert not (tmp_path / "outside.xml").exists()


def test_a_sumo_option_naming_a_users_file_in_the_folder_is_refused(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.xml").write_text("<mine/>")
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--agents", "3",
                                          "--passengers", "9", "--vertiports", "4", "--quiet",
                                          "--mode", "ground",
                                          "--sumo-option", "summary-output=mine.xml"])
    assert_one_line_error(code, err, "mine.xml", "not written by this program")
    assert sorted(p.name for p in out.iterdir()) == ["mine.xml"]  # the run took its files
    assert (out / "mine.xml").read_text() == "<mine/>"


def test_the_manifest_is_written_before_each_file_appears(tmp_path):
    """The record leads the file: whatever moment a SIGKILL comes, no file of the run is
    missing from it."""
    folder = tmp_path / "f"
    folder.mkdir()
    seen = []
    with recording(folder):
        for name in ("a.xml", "b.csv"):
            claim(folder / name)
            seen.append(set((folder / MANIFEST).read_text().split()))
            assert not (folder / name).exists()
            atomic_write_text(folder / name, "x")
    assert seen == [{"a.xml"}, {"a.xml", "b.csv"}]


def test_plot_replaces_only_figures_it_wrote(tmp_path):
    """plot's figures: a stranger's file under a figure's name is never replaced (the folder's
    plot manifest; its own are, as atomic_write_text's test shows)."""
    from atnp_sumo.files import manifest_name

    run = tmp_path / "run"
    code, _, err = run_in_process("run", [NYC, "--output-dir", run, *ALONE])
    assert code == 0, err
    plots = tmp_path / "plots"
    code, out, err = run_in_process("plot", [run, "--output-dir", plots])
    assert code == 0, err
    figures = sorted(p.name for p in plots.iterdir() if not p.name.startswith("."))
    assert figures and (plots / manifest_name("plot")).is_file()
    (plots / manifest_name("plot")).write_text("")  # as if another hand had drawn them
    before = snapshot(plots)
    code, _, err = run_in_process("plot", [run, "--output-dir", plots])
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert code == 2 and "Traceback" not in err and len(errors) == 1, err
    assert "not written by this program" in errors[0]
    assert any(name in errors[0] for name in figures)
    assert snapshot(plots) == before


def test_a_replay_output_the_replay_did_not_write_is_never_replaced(tmp_path):
    """Checked before SUMO starts: a stranger under a replay output's name, even with
    --overwrite."""
    run = tmp_path / "run"
    code, _, err = run_in_process("run", [NYC, "--output-dir", run, *ALONE])
    assert code == 0, err
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "replay-fcd.xml").write_text("<mine/>")
    for extra in ((), ("--overwrite",)):
        code, _, err = run_in_process("replay", [run, "--headless", "--output-dir", elsewhere,
                                                 "--sumo-option", "fcd-output=fcd.xml",
                                                 *extra])
        assert_one_line_error(code, err, "replay-fcd.xml", "not written by a replay")
        assert (elsewhere / "replay-fcd.xml").read_text() == "<mine/>"


def test_ownership_never_follows_a_manifest_out_of_its_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (tmp_path / "precious.txt").write_text("keep")
    (out / MANIFEST).write_text("../precious.txt\n/etc/passwd\nsummary.json\n")
    (out / "summary.json").write_text("{}")
    with RunFolder(out, overwrite=True):
        pass
    assert (tmp_path / "precious.txt").read_text() == "keep"
    assert not (out / "summary.json").exists()


def test_a_planted_manifest_link_is_never_written_through(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    os.symlink(victim, out / MANIFEST)
    (out / "keep").write_text("a user's file the victim's text names")
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--overwrite", *ALONE])
    assert code == 0, err
    assert victim.read_text() == "keep"  # never read as a record, never written through
    assert (out / "keep").exists()
    assert not (out / MANIFEST).is_symlink() and "summary.json" in read_manifest(out)
