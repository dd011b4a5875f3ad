"""The machine refusing a write: ENOSPC (a full disk: a small tmpfs), EFBIG (``ulimit -f``:
RLIMIT_FSIZE), EIO and EACCES (injected) at some point of a run, a sweep, a replay or a plot.
Each gives one line and a non-zero exit; every XML file left in the folder is well-formed or
removed; a run that had stepped writes a ``"failed"`` summary where it fits.
"""

from __future__ import annotations

import errno
import json
import os
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from hostile import PROJECT, run_in_process

from atnp_sumo.output.xmlutil import is_well_formed

NYC = PROJECT / "scenarios" / "nyc"
#: an air-only run without SUMO, with every air file on
ALONE = ("--agents", "20", "--vertiports", "6", "--passengers", "200", "--quiet", "--mode",
         "air", "--set", "sumo.enabled=false")


@pytest.fixture
def small_disk(tmp_path):
    """``small_disk(kib) -> folder`` on a tmpfs of that size (root mounts one); skipped when
    it cannot be mounted."""
    mounted = []

    def make(kib: int) -> Path:
        point = tmp_path / f"disk{len(mounted)}"
        point.mkdir()
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={kib}k", "tmpfs",
                               str(point)], capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip() or done.returncode}")
        mounted.append(point)
        return point

    yield make
    for point in mounted:
        subprocess.run(["umount", "-l", str(point)], capture_output=True)


def one_error_line(code: int, err: str) -> str:
    assert code not in (0, None), err
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def assert_whole_xml_only(folder: Path) -> None:
    """Every XML file left is one whole document; no temporary file is left."""
    if not folder.exists():
        return
    for path in folder.iterdir():
        assert not path.name.endswith(".tmp"), path.name
        if path.suffix == ".xml":
            assert is_well_formed(path), path.name


def test_a_full_disk_mid_run_is_one_line_and_leaves_whole_xml(small_disk):
    out = small_disk(300) / "out"
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    line = one_error_line(code, err)
    assert "No space left on device" in line and str(out) in line
    assert_whole_xml_only(out)
    assert (out / "air-fcd.xml").is_file()  # what it wrote stays, whole


def test_a_file_size_limit_mid_run_is_one_line_and_leaves_whole_xml(tmp_path):
    """``ulimit -f``: a write past the limit fails with EFBIG (Python ignores SIGXFSZ)."""
    out = tmp_path / "out"

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))

    done = subprocess.run([sys.executable, "-m", "atnp_sumo.run", str(NYC), "--output-dir",
                           str(out), *ALONE], capture_output=True, text=True, cwd=PROJECT,
                          preexec_fn=limit, timeout=300)
    line = one_error_line(done.returncode, done.stderr)
    assert "File too large" in line, line
    assert_whole_xml_only(out)
    summary = json.loads((out / "summary.json").read_text())  # small: it fits
    assert summary["status"] == "failed" and "File too large" in summary["error"]
    assert set(summary["files"]) <= {p.name for p in out.iterdir()}


@pytest.mark.parametrize("code", [errno.EIO, errno.EACCES, errno.ENOSPC])
def test_an_error_on_any_write_of_a_stepped_run_writes_a_failed_summary(tmp_path, monkeypatch,
                                                                      code):
    """The third write after the first step fails (a stream's append): the run's files stay
    whole, its summary says failed with the error, in one line on the terminal."""
    from atnp_sumo.runs import recorder

    out = tmp_path / "out"
    real_write = os.write
    state = {"steps": 0, "writes": 0}
    original = recorder.AirRecorder.record

    def record(self, report):
        state["steps"] += 1
        return original(self, report)

    def write(fd, data):
        if state["steps"] >= 2:
            state["writes"] += 1
            if state["writes"] == 3:
                raise OSError(code, os.strerror(code))
        return real_write(fd, data)

    monkeypatch.setattr(recorder.AirRecorder, "record", record)
    monkeypatch.setattr(os, "write", write)
    exit_code, _, err = run_in_process("run", [NYC, "--output-dir", out, *ALONE])
    monkeypatch.undo()
    line = one_error_line(exit_code, err)
    assert os.strerror(code) in line
    assert_whole_xml_only(out)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and os.strerror(code) in summary["error"]


def test_sumo_cut_short_by_a_full_disk_fails_the_run_and_leaves_whole_xml(small_disk):
    """SUMO (in process, through libsumo) does not say when a write fails: its outputs are
    checked when it closes; those cut short are removed and the summary says failed."""
    out = small_disk(200) / "out"
    # SUMO's summary output: a line every SUMO step, soon more than the disk holds
    code, _, err = run_in_process("run", [NYC, "--output-dir", out, "--agents", "3",
                                          "--passengers", "9", "--vertiports", "4",
                                          "--quiet", "--mode", "ground", "--sumo-option",
                                          "summary-output=sumo-summary.xml"])
    line = one_error_line(code, err)
    assert "cut short" in line, line
    assert_whole_xml_only(out)
    assert not (out / "sumo-summary.xml").exists()  # cut short: removed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "cut short" in summary["error"]
    assert set(summary["files"]) <= {p.name for p in out.iterdir()}


def test_a_sweep_on_a_full_disk_is_one_line(small_disk, tmp_path):
    disk = small_disk(64)
    (disk / "filler").write_bytes(b"x" * (64 * 1024 - 4096))  # all but the last block
    with pytest.raises(OSError):
        (disk / "more").write_bytes(b"x" * 8192)
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'scenario = "{NYC}"\nseeds = [1]\n[[block]]\n"air.agents" = [3]\n')
    code, _, err = run_in_process("sweep", [sweep, "--output-dir", disk / "results"])
    line = one_error_line(code, err)
    assert "No space left on device" in line or "cannot" in line, line
    for path in (disk / "results").rglob("*"):
        assert not path.name.endswith(".tmp")


def test_a_plot_onto_a_full_disk_is_one_line_and_leaves_no_partial_figure(small_disk,
                                                                        tmp_path):
    run = tmp_path / "run"
    code, _, err = run_in_process("run", [NYC, "--output-dir", run, *ALONE[:6], "--mode",
                                          "air", "--set", "sumo.enabled=false"])
    assert code == 0, err
    disk = small_disk(32)
    code, _, err = run_in_process("plot", [run, "--output-dir", disk / "plots"])
    errors = [line for line in err.splitlines() if line.startswith("error:")]
    assert code == 2 and "Traceback" not in err and len(errors) == 1, err
    assert "No space left on device" in errors[0]
    assert [p.name for p in (disk / "plots").iterdir() if not p.name.startswith(".")
            and p.stat().st_size == 0] == []
    assert not [p for p in (disk / "plots").iterdir() if p.name.endswith(".tmp")]
