"""The SUMO boundary: sessions start, step, fail clearly and close twice; POIs mirror the fleet."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[2]

# libsumo holds one simulation per process: each case runs in a child process of its own.
CHILD = """
import sys
import numpy as np
from atnp_sumo.sumo.binaries import SumoError
from atnp_sumo.sumo.airview import AirMirror
from atnp_sumo.sumo.session import SumoSession
cfg = sys.argv[1]
s = SumoSession(cfg, step_length_s=1.0)
try:
    conn = s.start()
except SumoError as err:
    print("SumoError:", err)
    s.close(); s.close()
    raise SystemExit(0)
s.step_to(30.0)
print("time", s.time())
mirror = AirMirror(conn, ["air0", "air1"], np.array([1000.0, 2000.0]), np.array([500.0, 500.0]))
mirror.update(np.array([1500.0, 2000.0]), np.array([800.0, 500.0]),
              np.array([2, 0]), np.array([0]))
print("pos", conn.poi.getPosition("air0"), conn.poi.getType("air0"))
print("colour", conn.poi.getColor("air0"), conn.poi.getColor("air1"))
s.close(); s.close()
print("closed twice")
"""


def run_child(cfg: Path) -> str:
    done = subprocess.run([sys.executable, "-c", CHILD, str(cfg)], capture_output=True,
                          text=True, cwd=PROJECT, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout


def test_session_steps_mirrors_and_closes_twice():
    out = run_child(PROJECT / "scenarios" / "nyc" / "nyc.sumocfg")
    assert "time 30.0" in out
    assert "pos (1500.0, 800.0) airtaxi" in out
    assert "colour (0, 158, 115, 255) (150, 150, 150, 255)" in out
    assert "closed twice" in out


def test_a_sumo_failure_is_one_clear_line(tmp_path):
    cfg = tmp_path / "broken.sumocfg"
    cfg.write_text('<configuration><input><net-file value="missing.net.xml"/></input>'
                   "</configuration>")
    out = run_child(cfg)
    line = [x for x in out.splitlines() if x.startswith("SumoError:")]
    assert len(line) == 1 and "broken.sumocfg" in line[0]


def test_gui_command_uses_sumo_gui():
    from atnp_sumo.sumo.session import SumoSession

    cmd = SumoSession(Path("x.sumocfg"), gui=True, step_length_s=0.5).command()
    assert Path(cmd[0]).name.startswith("sumo-gui")
    assert cmd[cmd.index("--step-length") + 1] == "0.5"
    assert cmd[cmd.index("-c") + 1] == "x.sumocfg"


# SUMO warns while it steps (a car blocked behind a stop teleports); a status line is on screen
WARNING_CHILD = """
import subprocess, sys
from pathlib import Path
from atnp_sumo.runs.progress import StatusLine
from atnp_sumo.sumo.binaries import binary
from atnp_sumo.sumo.session import SumoSession
work, capture = Path(sys.argv[1]), sys.argv[2] == "capture"
subprocess.run([str(binary("netgenerate")), "--grid", "--grid.number", "3", "-o",
                str(work / "grid.net.xml")], check=True, capture_output=True)
(work / "r.rou.xml").write_text(
    '<routes><vehicle id="v0" depart="0"><route edges="A0A1 A1A2"/>'
    '<stop lane="A0A1_0" endPos="50" duration="100"/></vehicle>'
    '<vehicle id="v1" depart="1"><route edges="A0A1 A1A2"/></vehicle></routes>')
(work / "w.sumocfg").write_text(
    '<configuration><input><net-file value="grid.net.xml"/><route-files value="r.rou.xml"/>'
    '</input><processing><time-to-teleport value="5"/></processing></configuration>')
line = StatusLine(quiet=False)
s = SumoSession(work / "w.sumocfg", step_length_s=1.0, interface="libsumo")
s.start()
if capture:
    s.capture_console(line.message)
for t in range(1, 40):
    s.step_to(float(t))
    line.draw(f"[progress] sim {t} s")
line.close()
s.close()
"""


def _warning_run(tmp_path, capture: bool) -> list[str]:
    done = subprocess.run([sys.executable, "-c", WARNING_CHILD, str(tmp_path),
                           "capture" if capture else "plain"], capture_output=True, text=True,
                          cwd=PROJECT, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stderr.split("\n")


def test_sumo_warnings_start_lines_of_their_own_beside_a_status_line(tmp_path):
    lines = _warning_run(tmp_path, capture=True)
    warned = [line for line in lines if "Warning:" in line]
    assert any("Teleporting vehicle 'v1'" in line for line in warned)
    # what is on screen of each line is its text after the last carriage return
    assert all(line.split("\r")[-1].startswith("Warning:") for line in warned), warned
    assert lines[-2].split("\r")[-1].startswith("[progress] sim 39 s")  # drawn again after
    # without the capture SUMO writes where the cursor is: inside the status line
    plain = [line for line in _warning_run(tmp_path, capture=False) if "Warning:" in line]
    assert any(line.split("\r")[-1].startswith("[progress]") for line in plain), plain
