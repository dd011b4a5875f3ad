"""`python -m atnp_sumo.replay RUN_DIR`: the playback of the air files, the headless replay
(SUMO's ground side again, to the byte), the drawing, bad input, and sumo-gui under Xvfb."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from processes import XVFB, descendants_running, xvfb_prefix

from atnp_sumo import replay as replay_cli
from atnp_sumo.files import manifest_name
from atnp_sumo.output.airstates import (
    EMPTY,
    GROUNDED,
    HELD,
    OCCUPIED,
    STATE_COLOURS,
    AirPlayback,
)

PROJECT = Path(__file__).resolve().parents[2]
SMALL_RUN = ("--agents", 10, "--vertiports", 6, "--passengers", 30, "--seed", 3, "--quiet")
needs_xvfb = pytest.mark.skipif(XVFB is None, reason="xvfb-run is not installed (Debian: "
                                "apt-get install xvfb; .ci/run installs it)")


def command(module: str, *args, env_extra=None, prefix=(), timeout=600):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PROJECT), env.get("PYTHONPATH")) if p)
    env.update(env_extra or {})
    return subprocess.run([*prefix, sys.executable, "-m", f"atnp_sumo.{module}",
                           *map(str, args)], capture_output=True, text=True, timeout=timeout,
                          cwd=PROJECT, env=env)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("replayrun")
    done = command("run", "scenarios/nyc", "--output-dir", out, *SMALL_RUN)
    assert done.returncode == 0, done.stderr
    return out


def a_copy(run_dir: Path, tmp_path: Path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy)
    return copy


def fcd_steps(path: Path) -> list[tuple[float, dict[str, tuple[float, float]]]]:
    """The flight record, read here with ElementTree on its own (the reference)."""
    steps = []
    for step in ET.parse(path).getroot():
        steps.append((float(step.get("time")),
                      {v.get("id"): (float(v.get("x")), float(v.get("y"))) for v in step}))
    return steps


def rides(path: Path) -> list[tuple[str, float, float]]:
    return [(r.get("vehicle"), float(r.get("depart")), float(r.get("arrival")))
            for r in ET.parse(path).getroot().iter("ride") if float(r.get("arrival", -1)) >= 0]


# ---------------------------------------------------------------------------- the playback


def test_playback_puts_every_flying_taxi_where_the_flight_record_does(run_dir):
    playback = AirPlayback(run_dir, interpolate=False)
    index = {aid: k for k, aid in enumerate(playback.ids)}
    steps = fcd_steps(run_dir / "air-fcd.xml")
    assert len(steps) > 20
    for t, record in steps:
        playback.at(t)
        flying = {aid for aid, k in index.items() if playback.state[k] in (EMPTY, OCCUPIED)}
        assert flying == set(record), t
        for aid, (x, y) in record.items():
            assert (playback.x[index[aid]], playback.y[index[aid]]) == (x, y)
            assert playback.z[index[aid]] > 0
        grounded = [k for aid, k in index.items() if aid not in record]
        assert np.all(playback.z[grounded] == 0)


def test_playback_is_occupied_exactly_during_the_rides(run_dir):
    playback = AirPlayback(run_dir, interpolate=False)
    index = {aid: k for k, aid in enumerate(playback.ids)}
    trips = rides(run_dir / "air-tripinfo.xml")
    assert trips
    checked = 0
    for t, record in fcd_steps(run_dir / "air-fcd.xml"):
        playback.at(t)
        for aid in record:
            aboard = any(v == aid and depart < t <= arrival for v, depart, arrival in trips)
            state = playback.state[index[aid]]
            assert state == (OCCUPIED if aboard else EMPTY), (t, aid)
            checked += 1
    assert checked > 50


def test_playback_moves_on_the_straight_line_between_two_samples(run_dir):
    steps = fcd_steps(run_dir / "air-fcd.xml")
    (t0, a), (t1, b) = next((s, n) for s, n in zip(steps, steps[1:], strict=False)
                            if set(s[1]) & set(n[1]))
    playback = AirPlayback(run_dir)
    playback.at(0.25 * t0 + 0.75 * t1)
    index = {aid: k for k, aid in enumerate(playback.ids)}
    for aid in set(a) & set(b):
        expected = 0.25 * np.array(a[aid]) + 0.75 * np.array(b[aid])
        got = np.array([playback.x[index[aid]], playback.y[index[aid]]])
        assert np.allclose(got, expected, atol=1e-6)


def test_a_grounded_taxi_stays_where_it_landed(run_dir):
    playback = AirPlayback(run_dir, interpolate=False)
    steps = fcd_steps(run_dir / "air-fcd.xml")
    index = {aid: k for k, aid in enumerate(playback.ids)}
    # a taxi in one step and not in the next has landed: it stays put until it flies again
    t_next, landed = next((t, sorted(set(now) - set(later)))
                          for (_, now), (t, later) in zip(steps, steps[1:], strict=False)
                          if set(now) - set(later))
    playback.at(t_next)
    k = index[landed[0]]
    assert playback.state[k] in (GROUNDED, HELD)
    where = (playback.x[k], playback.y[k])
    playback.at(t_next + 0.5)
    assert (playback.x[k], playback.y[k]) == where


def test_the_run_writes_one_state_line_per_change(run_dir):
    lines = (run_dir / "air-states.csv").read_text().splitlines()
    assert lines[0] == "time_s,agent,state,x_m,y_m,z_m"
    first = [line.split(",") for line in lines[1:11]]
    assert [row[0] for row in first] == ["0.00"] * 10 and {row[2] for row in first} == {
        "grounded"}
    last: dict[str, str] = {}
    for line in lines[11:]:
        _, agent, state, *_ = line.split(",")
        assert last.get(agent, "grounded") != state  # a line only when the state changes
        last[agent] = state


# ----------------------------------------------------------------------- headless replay


def digests(folder: Path) -> dict[str, str]:
    """Every file's digest, but the replay's own record of what it wrote (its manifest)."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir()
            if p.is_file() and p.name != manifest_name("replay")}


def body(path: Path) -> str:
    """A tripinfo file without SUMO's header comment (it names the time and the options) and
    the FCD device a vehicle carries when ``fcd-output`` is on (listed in ``devices``)."""
    text = path.read_text()
    return re.sub(r" fcd_\S+", "", text[text.index("<tripinfos"):])


def test_headless_replay_reproduces_the_ground_side_and_leaves_the_run_alone(run_dir,
                                                                              tmp_path):
    copy = a_copy(run_dir, tmp_path)
    before = digests(copy)
    done = command("replay", copy, "--headless", "--sumo-option", "fcd-output=fcd.xml",
                   "--sumo-option", "summary-output=sumo-summary.xml")
    assert done.returncode == 0, done.stderr
    after = digests(copy)
    assert {k: after[k] for k in before} == before  # not one byte of the run changed
    new = sorted(set(after) - set(before))
    assert new == ["replay-fcd.xml", "replay-ground-statistics.xml",
                   "replay-ground-tripinfo.xml", "replay-sumo-messages.log",
                   "replay-sumo-summary.xml"]
    # the same network, demand, seed and end: SUMO's ground taxis do exactly what they did
    assert body(copy / "replay-ground-tripinfo.xml") == body(copy / "ground-tripinfo.xml")
    fcd = ET.parse(copy / "replay-fcd.xml").getroot()
    assert {v.get("id") for v in fcd.iter("vehicle")} >= {f"gtaxi{k}" for k in range(10)}
    assert "replayed" in done.stdout and "10 air taxis" in done.stdout


def test_replay_outputs_can_go_elsewhere(run_dir, tmp_path):
    copy = a_copy(run_dir, tmp_path)
    before = digests(copy)
    elsewhere = tmp_path / "elsewhere" / "replay"  # made by the replay, parents too
    # SUMO's raw dump and saved states are outputs too, though their names do not say so
    done = command("replay", copy, "--headless", "--end", 200, "--output-dir", elsewhere,
                   "--sumo-option", "netstate-dump=ground-fcd.xml",
                   "--sumo-option", "save-state.files=air-fcd.xml",
                   "--sumo-option", "save-state.times=100")
    assert done.returncode == 0, done.stderr
    # the progress line, drawn as SUMO goes, ends at the replay's end on a line of its own
    screen = [line.split("\r")[-1].rstrip() for line in done.stderr.split("\n")]
    assert screen[-2].startswith("[####################] replayed 0:03:20 of 0:03:20 |")
    assert digests(copy) == before
    assert sorted(p.name for p in elsewhere.iterdir() if p.name != manifest_name("replay")) == [
        "replay-air-fcd.xml", "replay-ground-fcd.xml", "replay-ground-statistics.xml",
        "replay-ground-tripinfo.xml", "replay-sumo-messages.log"]


def test_two_outputs_under_one_replay_name_are_refused(run_dir, tmp_path, capsys):
    copy = a_copy(run_dir, tmp_path)
    before = digests(copy)
    argv = [str(copy), "--headless", "--sumo-option", "fcd-output=a/x.xml",
            "--sumo-option", "summary-output=b/x.xml"]
    assert replay_cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "replay-x.xml" in err[0]
    assert digests(copy) == before


def test_a_configuration_end_short_of_the_run_does_not_cut_the_replay(run_dir, tmp_path):
    """A door-to-door run's configuration keeps a placeholder end: the summary's counts."""
    copy = a_copy(run_dir, tmp_path)
    cfg = copy / "nyc.sumocfg"
    cfg.write_text(re.sub(r'<end value="[^"]*"/>', '<end value="100.0"/>', cfg.read_text()))
    assert json.loads((copy / "summary.json").read_text())["sim_time_s"] > 500
    done = command("replay", copy, "--headless", "--end", 500)
    assert done.returncode == 0, done.stderr
    assert "to t = 500 s" in done.stdout


@pytest.mark.slow
def test_a_run_without_sumo_replays_over_the_regions_network(tmp_path):
    out = tmp_path / "air"
    done = command("run", "scenarios/nyc", "--output-dir", out, "--mode", "air",
                   "--set", "sumo.enabled=false", "--agents", 4, "--passengers", 8, "--quiet")
    assert done.returncode == 0, done.stderr
    assert not list(out.glob("*.sumocfg"))
    before = digests(out)
    done = command("replay", out, "--headless")
    assert done.returncode == 0, done.stderr
    assert "4 air taxis" in done.stdout
    assert digests(out) == before


MIRROR_CHILD = """
import sys
import numpy as np
from atnp_sumo.sumo.airview import AirMirror, LEGEND, LEGEND_PREFIX, LABEL
from atnp_sumo.sumo.session import SumoSession
s = SumoSession(sys.argv[1], step_length_s=1.0, end_s=100)
conn = s.start()
m = AirMirror(conn, ["air0", "air1"], np.array([1000.0, 2000.0]), np.array([500.0, 500.0]))
s.step_to(1.0)
m.update(np.array([1500.0, 2000.0]), np.array([800.0, 500.0]), np.array([2, 0]),
         np.array([0]), angle=np.array([90.0, 0.0]), z=np.array([450.0, 0.0]))
poi = conn.poi
print("air0", poi.getPosition("air0"), poi.getColor("air0"), poi.getAngle("air0"),
      poi.getParameter("air0", "altitude"), poi.getParameter("air0", "state"),
      poi.getParameter("air0", LABEL), poi.getType("air0"))
print("air1", poi.getColor("air1"), poi.getParameter("air1", "state"),
      repr(poi.getParameter("air1", LABEL)))
tip = conn.polygon.getShape("air0:arrow")[0]
print("arrow", round(tip[0], 6), round(tip[1], 6), conn.polygon.getColor("air0:arrow"),
      conn.polygon.getType("air0:arrow"), conn.polygon.getColor("air1:arrow"))
legend = sorted(p for p in poi.getIDList() if p.startswith(LEGEND_PREFIX))
print("legend", len(legend), len(LEGEND), poi.getParameter(legend[0], LABEL))
m.flash(10.0, ["los", "nmac"], np.array([100.0, 200.0]), np.array([0.0, 0.0]), hold_s=30.0)
print("flashes", sorted(p for p in poi.getIDList() if p.startswith(("los:", "nmac:"))))
m.flash(39.0, [], np.empty(0), np.empty(0))
print("still", len([p for p in poi.getIDList() if p.startswith(("los:", "nmac:"))]))
m.flash(40.0, [], np.empty(0), np.empty(0))
print("gone", len([p for p in poi.getIDList() if p.startswith(("los:", "nmac:"))]))
m.update(np.array([1500.0, 2000.0]), np.array([800.0, 500.0]), np.array([0, 0]),
         np.array([], dtype=int), z=np.array([0.0, 0.0]))
print("landed", repr(poi.getParameter("air0", LABEL)), poi.getParameter("air0", "altitude"))
s.close()
"""


def test_the_mirror_draws_state_heading_altitude_legend_and_flashes(run_dir):
    done = subprocess.run([sys.executable, "-c", MIRROR_CHILD, str(run_dir / "nyc.sumocfg")],
                          capture_output=True, text=True, cwd=PROJECT, timeout=120)
    assert done.returncode == 0, done.stderr
    out = dict(line.split(" ", 1) for line in done.stdout.splitlines())
    assert out["air0"] == (f"(1500.0, 800.0) {STATE_COLOURS[OCCUPIED]} 90.0 450 occupied "
                           "air0 450 m airtaxi")
    assert out["air1"] == f"{STATE_COLOURS[GROUNDED]} grounded ''"  # its vertiport's label
    assert out["landed"] == "'' 0"
    # the arrow turned east: its tip half its length (1200 m) east of the taxi
    assert out["arrow"] == (f"2100.0 800.0 {STATE_COLOURS[OCCUPIED]} airtaxi-arrow "
                            f"{STATE_COLOURS[GROUNDED]}")
    assert out["legend"] == "8 8 on the ground, idle"
    assert out["flashes"] == "['los:0', 'nmac:1']"
    assert out["still"] == "2" and out["gone"] == "0"


# ---------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("damage, args, names", [
    ("", ("--end", 1e7), "--end"),
    ("", ("--begin", 500, "--end", 100), "--end"),
    ("", ("--begin", -1), "--begin"),
    ("", ("--sumo-option", "step-length=0.1"), "step-length"),
    ("", ("--sumo-option", "no-such-option=1"), "no-such-option"),
    ("", ("--sumo-option", "nokey"), "--sumo-option"),
    ("", ("--delay", -5), "--delay"),
    ("", ("--screenshot", "shot.png"), "--screenshot"),
    ("", ("--screenshot", "shot.jpg", "--gui"), "--screenshot"),
    ("shot-dir", ("--gui",), "is a folder"),
    ("no-states", (), "air-states.csv"),
    ("bad-states", (), "air-states.csv"),
    ("bad-fcd", (), "air-fcd.xml"),
    ("bad-cfg", (), "nyc.sumocfg"),
    ("bad-door-legs", (), "door-legs.rou.xml"),
    ("door-leg-without-stage", (), "door-legs.rou.xml"),
    ("empty", (), "not a run folder"),
    ("missing", (), "no such run folder"),
])
def test_bad_input_is_one_line_and_exit_2(damage, args, names, run_dir, tmp_path, capsys):
    copy = a_copy(run_dir, tmp_path)
    if damage == "no-states":
        (copy / "air-states.csv").unlink()
    elif damage == "bad-states":
        (copy / "air-states.csv").write_text("time_s,agent,state,x_m,y_m,z_m\n1,air0,flying\n")
    elif damage == "bad-fcd":
        (copy / "air-fcd.xml").write_text("<fcd-export><timestep time='1'>")
    elif damage == "bad-cfg":
        (copy / "nyc.sumocfg").write_text("<sumoConfiguration><input>")
    elif damage.endswith("door-legs") or damage.startswith("door-leg"):
        # a door-to-door run's live legs, cut short or missing their stage
        cfg = copy / "nyc.sumocfg"
        cfg.write_text(re.sub(r'(<route-files value="[^"]*)"', r'\1,door-legs.rou.xml"',
                              cfg.read_text()))
        (copy / "door-legs.rou.xml").write_text(
            "<routes><person id='p0.access' depart='1'" if damage == "bad-door-legs" else
            "<routes><person id='p0.access' depart='1' departPos='2'/></routes>")
    elif damage == "empty":
        shutil.rmtree(copy)
        copy.mkdir()
    elif damage == "missing":
        copy = tmp_path / "nowhere"
    elif damage == "shot-dir":
        (tmp_path / "d.png").mkdir()
        args = (*args, "--screenshot", str(tmp_path / "d.png"))
    before = digests(copy) if copy.is_dir() else {}
    argv = [str(copy), *(() if "--gui" in args else ("--headless",)), *map(str, args)]
    if "--gui" in args:
        argv.remove("--gui")
    assert replay_cli.main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    assert names in lines[0]
    assert (digests(copy) if copy.is_dir() else {}) == before


def test_without_a_display_sumo_gui_is_refused_at_once(run_dir):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(PROJECT)
    done = subprocess.run([sys.executable, "-m", "atnp_sumo.replay", str(run_dir)],
                          capture_output=True, text=True, timeout=60, cwd=PROJECT, env=env)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]
    assert "DISPLAY is not set" in done.stderr and "Traceback" not in done.stderr


# ---------------------------------------------------------------- sumo-gui, under Xvfb

SHOT_CHILD = """
import json, sys
from atnp_sumo.sumo.replay import replay
r = replay(sys.argv[1], gui=True, end_s=float(sys.argv[3]), screenshot=sys.argv[2],
           window_size=(1200, 900), output_dir=sys.argv[4])
print(json.dumps(r.view))
"""


def under_xvfb(*argv, timeout=300):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(PROJECT)
    return subprocess.run([*xvfb_prefix(), *argv],
                          capture_output=True, text=True, timeout=timeout, cwd=PROJECT, env=env)


def colour_near(image: np.ndarray, px: float, py: float, rgb, radius: int = 18,
                tolerance: int = 12) -> int:
    """How many pixels within ``radius`` of (px, py) have the colour ``rgb``."""
    h, w = image.shape[:2]
    x0, x1 = max(int(px) - radius, 0), min(int(px) + radius + 1, w)
    y0, y1 = max(int(py) - radius, 0), min(int(py) + radius + 1, h)
    patch = image[y0:y1, x0:x1, :3].astype(int)
    return int(np.all(np.abs(patch - np.asarray(rgb[:3])) <= tolerance, axis=-1).sum())


@needs_xvfb
def test_sumo_gui_shows_the_air_taxis_where_they_are(run_dir, tmp_path):
    import matplotlib.image as mpimg

    shot = tmp_path / "replay.png"
    done = under_xvfb(sys.executable, "-c", SHOT_CHILD, str(run_dir), str(shot), "400",
                      str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    view = json.loads(done.stdout.strip().splitlines()[-1])
    image = (mpimg.imread(shot)[..., :3] * 255).round()
    h, w = image.shape[:2]
    xmin, ymin, xmax, ymax = view["boundary"]

    def pixel(x, y):
        return (x - xmin) / (xmax - xmin) * w, (ymax - y) / (ymax - ymin) * h

    flying = [t for t in view["taxis"] if t["state"] in (EMPTY, OCCUPIED)]
    assert len(flying) >= 3
    for taxi in flying:
        px, py = pixel(taxi["x"], taxi["y"])
        assert colour_near(image, px, py, STATE_COLOURS[taxi["state"]]) >= 15, taxi
    # and the colour of a flying taxi is not just everywhere: a corner far from all is free
    corner = colour_near(image, w - 20, h - 60, STATE_COLOURS[OCCUPIED])
    assert corner == 0


@pytest.mark.slow
@needs_xvfb
def test_the_replay_command_saves_a_screenshot_atomically(run_dir, tmp_path):
    shot = tmp_path / "view.png"
    done = under_xvfb(sys.executable, "-m", "atnp_sumo.replay", str(run_dir), "--end", "60",
                      "--screenshot", str(shot), "--output-dir", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # no temporary file left (the replay's record of its outputs is not one)
    assert sorted(p.name for p in tmp_path.iterdir()
                  if p.name.startswith(".") and p.name != manifest_name("replay")) == []


@needs_xvfb
def test_the_live_gui_run_closes_itself_and_writes_its_summary(tmp_path):
    out = tmp_path / "live"
    done = under_xvfb(sys.executable, "-m", "atnp_sumo.run", "scenarios/nyc", "--gui",
                      "--output-dir", str(out), "--agents", "4", "--passengers", "8",
                      "--quiet")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and not summary["interrupted"]


def test_ctrl_c_stops_the_replay_and_leaves_the_run_alone(run_dir, tmp_path):
    import time

    copy = a_copy(run_dir, tmp_path)
    for old in copy.glob("replay-*"):
        old.unlink()  # so that the one waited for below is this replay's
    before = digests(copy)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(PROJECT)
    proc = subprocess.Popen([sys.executable, "-m", "atnp_sumo.replay", str(copy), "--headless"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=PROJECT, env=env)
    deadline = time.monotonic() + 60
    while not (copy / "replay-sumo-messages.log").exists() and time.monotonic() < deadline:
        time.sleep(0.02)  # SUMO has started: the replay is under way
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    after = digests(copy)
    assert {k: after[k] for k in before} == before
    # SUMO closed its outputs on the way out: what it wrote of the replay is well-formed
    ET.parse(copy / "replay-ground-tripinfo.xml")


class FakePoi:
    """The POI calls of libsumo/TraCI the mirror makes, kept in a dict (no SUMO)."""

    def __init__(self):
        self.pois: dict[str, dict] = {}

    def add(self, pid, x, y, colour, poiType="", layer=0, imgFile="", width=1.0, height=1.0):
        assert pid not in self.pois, f"POI {pid} added twice"
        self.pois[pid] = {"x": x, "y": y, "colour": colour, "type": poiType, "params": {}}

    def setPosition(self, pid, x, y):  # noqa: N802 (TraCI's names)
        self.pois[pid].update(x=x, y=y)

    def setAngle(self, pid, angle):  # noqa: N802 (TraCI's names)
        self.pois[pid]["angle"] = angle

    def setColor(self, pid, colour):  # noqa: N802 (TraCI's names)
        self.pois[pid]["colour"] = colour

    def setParameter(self, pid, key, value):  # noqa: N802 (TraCI's names)
        self.pois[pid]["params"][key] = value

    def remove(self, pid):
        del self.pois[pid]

    def getIDList(self):  # noqa: N802 (TraCI's names)
        return list(self.pois)

    def getType(self, pid):  # noqa: N802 (TraCI's names)
        return self.pois[pid]["type"]

    def setWidth(self, pid, w):  # noqa: N802 (TraCI's names)
        pass

    def setHeight(self, pid, h):  # noqa: N802 (TraCI's names)
        pass


class FakePolygon:
    def __init__(self):
        self.shapes: dict[str, list] = {}

    def add(self, pid, shape, colour, fill=False, polygonType="", layer=0):
        assert pid not in self.shapes, f"polygon {pid} added twice"
        self.shapes[pid] = list(shape)

    def setShape(self, pid, shape):  # noqa: N802 (TraCI's names)
        self.shapes[pid] = list(shape)

    def setColor(self, pid, colour):  # noqa: N802 (TraCI's names)
        assert pid in self.shapes


class FakeConn:
    def __init__(self):
        self.poi = FakePoi()
        self.polygon = FakePolygon()
        self.simulation = type("Simulation", (), {
            "getNetBoundary": staticmethod(lambda: ((0.0, 0.0), (40000.0, 40000.0)))})()


def conflict_log(path: Path, encounters: list[tuple[float, str]]) -> Path:
    """A conflicts.csv of the run's format holding ``encounters`` (time, kind), in the order
    given, each at its own place."""
    lines = ["time_s,kind,agent_a,agent_b,distance_m,level,x_m,y_m,lon,lat"]
    for k, (t, kind) in enumerate(encounters):
        lines.append(f"{t:.2f},{kind},air0,air1,{120.0 if kind == 'nmac' else 800.0:.2f},0,"
                     f"{1000.0 + 100 * k:.2f},{2000.0:.2f},-74.000000,40.700000")
    path.write_text("\n".join(lines) + "\n")
    return path


def flash_marks(conn) -> list[str]:
    return sorted(p for p in conn.poi.pois if p.startswith(("los:", "nmac:")))


def test_a_replay_from_its_begin_draws_every_taxi_where_it_is_then(run_dir, tmp_path):
    """Taxis that flew and landed before --begin are drawn where they landed, and only the
    encounters of the last 30 s before it are flashed."""
    from atnp_sumo.sumo.airview import AirMirror
    from atnp_sumo.sumo.replay import _draw, _Flashes

    playback = AirPlayback(run_dir)
    playback.at(0.0)
    start = np.column_stack([playback.x, playback.y])
    # the first moment a taxi stands on the ground away from where it started
    scout = AirPlayback(run_dir)
    for begin in np.arange(10.0, scout.end_s, 10.0):
        scout.at(begin)
        away = (scout.state == GROUNDED) & np.any(
            np.column_stack([scout.x, scout.y]) != start, axis=1)
        if away.any():
            break
    assert away.any()
    # encounters over before begin, on at begin, and after it, written out of time order
    # (a log is written pair by pair within a step)
    log_path = conflict_log(tmp_path / "conflicts.csv", [
        (begin - 5.0, "nmac"), (begin - 40.0, "los"), (begin + 10.0, "los"),
        (begin - 20.0, "los"), (begin - 30.0, "los")])
    conn = FakeConn()
    mirror = AirMirror(conn, playback.ids, playback.x, playback.y)
    flashes = _Flashes(log_path, hold_s=30.0)
    _draw(mirror, playback, flashes, begin)
    for k, aid in enumerate(playback.ids):
        poi = conn.poi.pois[aid]
        assert (poi["x"], poi["y"]) == (playback.x[k], playback.y[k]), aid
        assert poi["colour"] == STATE_COLOURS[playback.state[k]]
    # the two of the last 30 s (the one 30 s before has just ended), of their own kinds
    marks = flash_marks(conn)
    assert len(marks) == 2 and {m.split(":")[0] for m in marks} == {"los", "nmac"}
    assert np.all(np.diff(flashes.log["time_s"]) >= 0)  # played in time order all the same


def test_the_first_picture_flashes_only_the_encounters_still_on(run_dir, tmp_path):
    from atnp_sumo.sumo.airview import AirMirror
    from atnp_sumo.sumo.replay import _draw, _Flashes

    flashes = _Flashes(conflict_log(tmp_path / "conflicts.csv", [
        (100.0, "los"), (110.0, "nmac"), (125.0, "los"), (300.0, "los")]), hold_s=30.0)
    assert len(flashes.log["time_s"]) == 4
    playback = AirPlayback(run_dir)
    playback.at(0.0)
    conn = FakeConn()
    mirror = AirMirror(conn, playback.ids, playback.x, playback.y)
    _draw(mirror, playback, flashes, 120.0)  # the first two are on, the others to come
    assert flash_marks(conn) == ["los:0", "nmac:1"]
    # at 140 s the first two are over (30 s each) and the third is on
    _draw(mirror, playback, flashes, 140.0)
    assert flash_marks(conn) == ["los:2"]


@pytest.mark.slow
@needs_xvfb
def wait_until(condition, timeout: float) -> None:
    import time

    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting"
        time.sleep(0.1)


def test_closing_the_window_ends_the_replay_in_one_line(run_dir, tmp_path):
    import time

    env = dict(os.environ)
    env["PYTHONPATH"] = str(PROJECT)
    proc = subprocess.Popen([*xvfb_prefix(), sys.executable, "-m", "atnp_sumo.replay",
                             str(run_dir), "--delay", "5", "--output-dir", str(tmp_path),
                             "--sumo-option", "summary-output=sumo-summary.xml"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=PROJECT, env=env)
    deadline = time.monotonic() + 60
    gui = []
    while not gui and time.monotonic() < deadline:
        time.sleep(0.2)
        if (tmp_path / "replay-sumo-messages.log").exists():
            # this replay's sumo-gui: below the xvfb-run this test started, never another's
            gui = [p.pid for p in descendants_running(proc.pid, "sumo-gui", "-c")]
    assert gui, "sumo-gui did not start"
    # well into the replay (however long a loaded machine takes to open the window): SUMO's
    # summary of the replay has many steps (5 ms a step: 40 s in all)
    steps = tmp_path / "replay-sumo-summary.xml"
    wait_until(lambda: steps.exists() and steps.read_text().count("<step ") > 50, timeout=300)
    for pid in gui:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)  # the window goes, as when a user closes it
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert "Traceback" not in err
    assert "sumo-gui was closed at t = " in err


def test_the_documented_playback_example_runs(run_dir, capsys):
    text = (PROJECT / "docs" / "api.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S)
                 if "AirPlayback(" in b)
    exec(block.replace('"output/nyc"', repr(str(run_dir))), {})
    lines = capsys.readouterr().out.splitlines()
    assert lines and all(line.endswith("taxis carry a passenger") for line in lines)
    assert any(int(line.split()[1]) > 0 for line in lines)


# ------------------------------------------------------------------ replay's flags


def test_sumo_interface_traci_replays_through_a_sumo_of_its_own_with_the_same_result(run_dir,
                                                                                     tmp_path):
    """``--sumo-interface traci`` drives a ``sumo`` child over TraCI (seen below this test's
    process while the replay runs); ``libsumo`` runs SUMO in the replay's process. SUMO's
    ground side comes out the same either way."""
    import time

    outs = {}
    for interface in ("traci", "libsumo"):
        out = outs[interface] = tmp_path / interface
        out.mkdir()
        env = {**os.environ, "PYTHONPATH": str(PROJECT)}
        proc = subprocess.Popen([sys.executable, "-m", "atnp_sumo.replay", str(run_dir),
                                 "--headless", "--end", "300", "--sumo-interface", interface,
                                 "--output-dir", str(out)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, cwd=PROJECT, env=env)
        over_traci = False
        while proc.poll() is None:
            over_traci |= bool(descendants_running(proc.pid, "--remote-port"))
            time.sleep(0.02)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert over_traci == (interface == "traci")
    assert body(outs["traci"] / "replay-ground-tripinfo.xml") == body(
        outs["libsumo"] / "replay-ground-tripinfo.xml")


def test_sumo_interface_traci_is_refused_when_traci_would_load_libsumo(run_dir):
    done = command("replay", run_dir, "--headless", "--sumo-interface", "traci",
                   env_extra={"LIBSUMO_AS_TRACI": "1"})
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "LIBSUMO_AS_TRACI" in lines[0], done.stderr


@pytest.mark.parametrize("size", ["50x50", "800", "wide", "20000x600"])
def test_a_window_size_out_of_range_is_one_line_and_exit_2(run_dir, size):
    done = command("replay", run_dir, "--window-size", size)
    assert done.returncode == 2
    assert "--window-size" in done.stderr and "WIDTHxHEIGHT" in done.stderr
    assert "Traceback" not in done.stderr


@needs_xvfb
def test_the_window_size_sets_the_size_of_sumo_gui_and_its_screenshot(run_dir, tmp_path):
    import matplotlib.image as mpimg

    sizes = {}
    for window in ("1200x900", "700x500"):
        shot = tmp_path / f"{window}.png"
        # a folder for each replay: a second one into the first's would need --overwrite
        done = under_xvfb(sys.executable, "-m", "atnp_sumo.replay", str(run_dir), "--end", "30",
                          "--window-size", window, "--screenshot", str(shot),
                          "--output-dir", str(tmp_path / f"replay-{window}"))
        assert done.returncode == 0, done.stderr[-2000:]
        sizes[window] = mpimg.imread(shot).shape[1::-1]  # (width, height) of the view
    # the view is the window less its menus and panels: within it, and smaller with it
    for window, (w, h) in sizes.items():
        width, height = map(int, window.split("x"))
        assert 0.5 * width < w <= width and 0.5 * height < h <= height, (window, w, h)
    assert sizes["700x500"][0] < sizes["1200x900"][0]
