"""libsumo's console capture: descriptor 2 always comes back, a sink that cannot write (stderr a
closed pipe) neither stops SUMO nor hides its error, and a crash leaves SUMO's words on disk."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from atnp_sumo.sumo.console import STDERR_FD, ConsoleCapture, without_warnings

PROJECT = Path(__file__).resolve().parents[2]


def _fd2() -> tuple[int, int]:
    st = os.fstat(STDERR_FD)
    return st.st_dev, st.st_ino


def test_fd2_restored_after_an_exception_inside_the_capture_and_double_release():
    before = _fd2()
    got = []
    capture = ConsoleCapture(got.append)
    with pytest.raises(RuntimeError):
        capture.begin()
        assert _fd2() != before  # redirected meanwhile
        os.write(STDERR_FD, b"Warning: one\n")
        raise RuntimeError("inside")
    capture.release()
    assert _fd2() == before
    assert got == ["Warning: one\n"]
    capture.release()  # twice: harmless
    assert _fd2() == before


def test_an_interruption_right_after_the_redirection_is_undone_by_release(monkeypatch):
    before = _fd2()
    capture = ConsoleCapture(lambda text: None)
    real_dup2 = os.dup2

    def dup2_then_interrupted(fd, fd2):
        real_dup2(fd, fd2)
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "dup2", dup2_then_interrupted)
    with pytest.raises(KeyboardInterrupt):
        capture.begin()
    monkeypatch.setattr(os, "dup2", real_dup2)
    capture.release()
    assert _fd2() == before


def test_a_sink_that_cannot_write_stops_forwarding_and_keeps_the_capture_file(tmp_path):
    calls = []

    def broken_pipe(text):
        calls.append(text)
        raise BrokenPipeError(32, "Broken pipe")

    path = tmp_path / "sumo-console.log"
    capture = ConsoleCapture(broken_pipe, path)
    for _ in range(2):
        capture.begin()
        os.write(STDERR_FD, b"Warning: lost on screen\n")
        capture.end()  # does not raise
    capture.release()
    assert len(calls) == 1  # tried once, then left alone
    assert path.read_text() == "Warning: lost on screen\n" * 2  # kept: not all was forwarded


def test_the_named_capture_file_goes_once_all_of_it_was_forwarded(tmp_path):
    got = []
    path = tmp_path / "sumo-console.log"
    capture = ConsoleCapture(got.append, path)
    capture.begin()
    os.write(STDERR_FD, b"Warning: a\nno end")
    capture.end()
    assert path.is_file() and got == ["Warning: a\n"]
    capture.release()
    assert got == ["Warning: a\n", "no end"]
    assert not path.exists()


def test_without_warnings_the_sink_gets_the_errors_and_a_kept_file_all_of_it(tmp_path):
    got = []
    path = tmp_path / "sumo-console.log"
    capture = ConsoleCapture(without_warnings(got.append), path, keep=True)
    capture.begin()
    os.write(STDERR_FD, b"Warning: one\nError: two\nWarning: three\n")
    capture.end()
    capture.begin()
    os.write(STDERR_FD, b"Warning: four\n")
    capture.end()
    capture.release()
    assert got == ["Error: two\n"]  # the second batch, warnings only, is not handed on at all
    assert path.read_text() == "Warning: one\nError: two\nWarning: three\nWarning: four\n"


def test_a_kept_capture_file_that_sumo_never_wrote_to_goes(tmp_path):
    path = tmp_path / "sumo-console.log"
    ConsoleCapture(lambda text: None, path, keep=True).release()
    assert not path.exists()


# SUMO warns at load: an action step that is no multiple of the step length
WARNING_OPTION = "--sumo-option=--default.action-step-length=0.5"
SMALL_RUN = ("--agents", 4, "--vertiports", 4, "--passengers", 12, "--seed", 3, "--mode", "both")


@pytest.mark.parametrize("flags, hidden", [
    pytest.param(["--quiet"], True, id="quiet"),
    # a second and third full SUMO run: the default suite has the quiet one
    pytest.param([], False, id="loud", marks=pytest.mark.slow),
    # a sweep's runs: quiet, SUMO's warnings still printed (into the run's log)
    pytest.param(["--quiet", "--sumo-warnings", "print"], False, id="sweep",
                 marks=pytest.mark.slow),
])
def test_quiet_runs_keep_sumos_warnings_in_the_console_log_alone(flags, hidden, cli, tmp_path):
    out = tmp_path / "run"
    done = cli("run", PROJECT / "scenarios" / "nyc", "--output-dir", out, *SMALL_RUN,
               WARNING_OPTION, *flags)
    assert done.returncode == 0, done.stderr
    warning = "Warning: The parameter action-step-length must be"
    log = out / "sumo-console.log"
    summary = json.loads((out / "summary.json").read_text())
    # the ownership record agrees with the disk: a kept log is the run's, listed as such
    assert ("sumo-console.log" in summary["files"]) == hidden
    assert log.exists() == hidden
    if hidden:
        assert "Warning" not in done.stderr, done.stderr
        assert warning in log.read_text()
    else:
        assert warning in done.stderr  # all of it was printed, and the log removed


def test_the_api_prints_sumos_warnings_unless_asked_to_hide_them(monkeypatch, tmp_path):
    """api.run's default (also quiet=True) is SUMO's warnings on stderr, as before --quiet
    hid them; only hide_sumo_warnings=True (the command line's --quiet) hides them."""
    from atnp_sumo.api import run
    from atnp_sumo.runs import pipeline

    asked = []

    def execute(*args, **kwargs):
        asked.append(kwargs["hide_sumo_warnings"])
        raise RuntimeError("stop here")

    monkeypatch.setattr(pipeline, "execute", execute)
    small = {"air.agents": 2, "map.vertiports": 4, "demand.passengers": 4, "mode": "both"}
    for kwargs in ({}, {"hide_sumo_warnings": True}):
        with pytest.raises(RuntimeError, match="stop here"):
            run(PROJECT / "scenarios" / "nyc", small, output_dir=tmp_path / "run", **kwargs)
    assert asked == [False, True]


def test_a_crash_mid_step_leaves_sumos_last_words_in_the_capture_file(tmp_path):
    child = (
        "import os, sys\n"
        "from atnp_sumo.sumo.console import ConsoleCapture\n"
        "c = ConsoleCapture(lambda t: None, sys.argv[1])\n"
        "c.begin()\n"
        "os.write(2, b'Error: the last words\\n')\n"
        "os.abort()\n")
    path = tmp_path / "sumo-console.log"
    done = subprocess.run([sys.executable, "-c", child, str(path)], cwd=PROJECT,
                          capture_output=True, timeout=60)
    assert done.returncode != 0
    assert path.read_text() == "Error: the last words\n"


class _FakeLibsumo:
    """What SumoSession calls on libsumo: a step that warns and fails, a close to count."""

    def __init__(self):
        self.closed = 0

    class simulation:  # noqa: N801 (libsumo's name)
        @staticmethod
        def getTime():  # noqa: N802
            return 0.0

    def simulationStep(self, t):  # noqa: N802
        import traci

        os.write(STDERR_FD, b"Warning: before the failure\n")
        raise traci.exceptions.TraCIException("the step failed")

    def close(self):
        self.closed += 1


def test_a_failing_sink_neither_replaces_sumos_error_nor_keeps_sumo_open():
    from atnp_sumo.sumo.binaries import SumoError
    from atnp_sumo.sumo.session import SumoSession

    before = _fd2()

    def sink(text):
        raise KeyboardInterrupt if "left" in text else RuntimeError("the sink broke")

    session = SumoSession(Path("x.sumocfg"), interface="libsumo")
    fake = session.conn = _FakeLibsumo()
    session.capture_console(sink)
    with pytest.raises(SumoError, match="the step failed"):
        session.step_to(1.0)
    assert _fd2() == before
    session._console._partial = b"left over"  # handed over at release: the sink is interrupted
    with pytest.raises(KeyboardInterrupt):
        session.close()
    assert fake.closed == 1 and session.conn is None
    assert _fd2() == before
    session.close()  # twice: harmless


# a --quiet run whose stderr is a closed pipe: SUMO's warnings must not end it
CLOSED_PIPE_CHILD = """
import os, sys
from pathlib import Path
sys.path.insert(0, str(Path(sys.argv[2])))
from test_session import WARNING_CHILD
read_end, write_end = os.pipe()
os.dup2(write_end, 2)
os.close(read_end)
os.close(write_end)
sys.argv = [sys.argv[0], sys.argv[1], "capture"]
exec(WARNING_CHILD.replace("StatusLine(quiet=False)", "StatusLine(quiet=True)"))
print("finished")
"""


def test_a_closed_pipe_stderr_does_not_end_a_run_at_sumos_first_warning(tmp_path):
    done = subprocess.run([sys.executable, "-c", CLOSED_PIPE_CHILD, str(tmp_path),
                           str(Path(__file__).parent)], cwd=PROJECT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stdout
    assert done.stdout.strip().endswith("finished")


# SUMO warns while it loads (a vehicle type's tau below the step length): before any step
LOAD_WARNING_CHILD = """
import subprocess, sys
from pathlib import Path
from atnp_sumo.sumo.binaries import binary
from atnp_sumo.sumo.session import SumoSession
work = Path(sys.argv[1])
subprocess.run([str(binary("netgenerate")), "--grid", "--grid.number", "3", "-o",
                str(work / "grid.net.xml")], check=True, capture_output=True)
(work / "r.rou.xml").write_text('<routes><vType id="t" tau="0.1"/>'
    '<vehicle id="v0" type="t" depart="0"><route edges="A0A1 A1A2"/></vehicle></routes>')
(work / "w.sumocfg").write_text(
    '<configuration><input><net-file value="grid.net.xml"/><route-files value="r.rou.xml"/>'
    '</input></configuration>')
s = SumoSession(work / "w.sumocfg", step_length_s=1.0, interface="libsumo")
s.capture_console(lambda text: print("SINK", text.strip(), flush=True))
s.start()
print("STARTED", flush=True)
s.step_to(1.0)
s.close()
"""


def test_sumos_load_warnings_reach_the_sink_when_the_capture_starts_before_start(tmp_path):
    done = subprocess.run([sys.executable, "-c", LOAD_WARNING_CHILD, str(tmp_path)],
                          cwd=PROJECT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Warning" not in done.stderr
    lines = done.stdout.splitlines()
    assert lines[0].startswith("SINK Warning: Value of tau=0.10"), lines  # before the start ended
    assert lines[1] == "STARTED"


def test_the_capture_file_is_recorded_and_never_replaces_a_file_of_someone_elses(tmp_path):
    from atnp_sumo.errors import InputError
    from atnp_sumo.files import read_manifest, recording

    path = tmp_path / "sumo-console.log"
    with recording(tmp_path):
        ConsoleCapture(lambda text: None, path).release()
    assert "sumo-console.log" in read_manifest(tmp_path)  # a crash's leftover is the run's
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep").write_text("x")
    (other / "sumo-console.log").write_text("theirs")
    with recording(other), pytest.raises(InputError, match="not written by this program"):
        ConsoleCapture(lambda text: None, other / "sumo-console.log")
    assert (other / "sumo-console.log").read_text() == "theirs"
