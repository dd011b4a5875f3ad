"""`python -m atnp_sumo.plot RUN_DIR` on one small real run: the PNGs, the replay, bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from atnp_sumo.experiments import plot
from atnp_sumo.files import is_manifest

PROJECT = Path(__file__).resolve().parents[2]
SMALL_RUN = ("--agents", 10, "--vertiports", 5, "--passengers", 60, "--levels", 2,
             "--mode", "both", "--seed", 1, "--quiet")
PNGS = ("tracks.png", "density.png", "comparison.png", "timeline.png")


def written_names(folder) -> list[str]:
    """The files in ``folder``, sorted, but the program's record of them (its manifest)."""
    return sorted(p.name for p in folder.iterdir() if not is_manifest(p.name))



def command(module: str, *args) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PROJECT), env.get("PYTHONPATH")) if p)
    return subprocess.run([sys.executable, "-m", f"atnp_sumo.{module}", *map(str, args)],
                          capture_output=True, text=True, timeout=600, cwd=PROJECT, env=env)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plotrun")
    done = command("run", "scenarios/nyc", "--output-dir", out, *SMALL_RUN)
    assert done.returncode == 0, done.stderr
    return out


@pytest.fixture(scope="module")
def plotted(run_dir) -> tuple[Path, subprocess.CompletedProcess]:
    done = command("plot", run_dir)
    return run_dir / "plots", done


def a_copy(run_dir: Path, tmp_path: Path, leave_out: tuple[str, ...] = ()) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(run_dir, copy, ignore=shutil.ignore_patterns("plots", *leave_out))
    return copy


def fails_with(capsys, argv, *, names: str) -> str:
    """Run the command in-process; it must exit 2 with one ``error:`` line naming ``names``."""
    assert plot.main([str(a) for a in argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    assert names in lines[0]
    assert captured.out == ""
    return lines[0]


def test_every_figure_is_written(plotted):
    plots, done = plotted
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == [f"wrote {plots / name}" for name in PNGS]
    assert done.stderr == ""
    import matplotlib.image as mpimg

    for name in PNGS:
        path = plots / name
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        assert path.stat().st_size > 10_000, name
        image = mpimg.imread(path)
        assert image.shape[0] > 400 and image.shape[1] > 800, name
        assert image[..., :3].std() > 0.05, f"{name} is nearly one colour"
    assert not [p for p in plots.iterdir()
                if p.name.startswith(".") and not is_manifest(p.name)]  # no temporary left


def test_comparison_is_the_runs_own(plotted, run_dir):
    import matplotlib.image as mpimg

    plots, _ = plotted
    assert np.array_equal(mpimg.imread(plots / "comparison.png"),
                          mpimg.imread(run_dir / "comparison.png"))


def test_replay_reproduces_the_flight_record(run_dir):
    run = plot.load_run(run_dir)
    s = run.scenario
    assert s.flat() == {k: v for k, v in run.summary["config"].items()}
    record = plot.read_flight_record(run_dir / plot.FCD, lowest_level_m=s["air.lowest_level_m"],
                                     level_spacing_m=s["air.level_spacing_m"],
                                     levels=s["air.flight_levels"])
    step = plot.choose_step(record, None, s["air.dt_s"])
    counts = record.airborne_per_step()
    assert counts[step] == counts.max() > 0
    world = plot.replay_world(s, record, step, fcd_path=run_dir / plot.FCD)
    assert world.t == pytest.approx(record.times_s[step])
    rows = record.rows_at(step)
    f = world.fleet
    flying = np.flatnonzero(f.flying)
    assert [f"air{a}" for a in flying] == [record.ids[a] for a in record.agent[rows]]
    np.testing.assert_allclose(f.x[flying], record.x[rows], rtol=0, atol=0.0051)
    np.testing.assert_allclose(f.y[flying], record.y[rows], rtol=0, atol=0.0051)
    np.testing.assert_array_equal(f.level[flying], record.level[rows])
    assert set(record.level[rows].tolist()) <= {0, 1}


def test_time_option_picks_the_nearest_step(run_dir, tmp_path, capsys):
    out = tmp_path / "figures"
    summary = json.loads((run_dir / "summary.json").read_text())
    late = summary["air"]["sim_time_s"] - 33.0  # snaps to a step 30 s before the end
    assert plot.main([str(run_dir), "--output-dir", str(out), "--time", str(late),
                      "--no-replay"]) == 0
    captured = capsys.readouterr()
    assert "wrote" in captured.out and (out / "tracks.png").is_file()
    assert not (out / "density.png").exists()
    assert "no density.png" in captured.err
    fails_with(capsys, [run_dir, "--output-dir", tmp_path / "x", "--time", 1e7], names="--time")
    assert not (tmp_path / "x").exists()


def test_a_changed_record_is_caught_by_the_replay(run_dir, tmp_path, capsys):
    copy = a_copy(run_dir, tmp_path)
    fcd = copy / plot.FCD
    text = fcd.read_text()
    first = text.index(' x="') + 4
    end = text.index('"', first)
    fcd.write_text(text[:first] + f"{float(text[first:end]) + 5.0:.2f}" + text[end:])
    line = fails_with(capsys, [copy], names=str(fcd))
    assert "replaying the run" in line and "--no-replay" in line
    assert not (copy / "plots").exists()


def test_ground_only_folder_skips_the_air_figures(run_dir, tmp_path, capsys):
    copy = a_copy(run_dir, tmp_path, leave_out=(plot.FCD,))
    assert plot.main([str(copy)]) == 0
    captured = capsys.readouterr()
    assert written_names(copy / "plots") == ["comparison.png",
                                                                   "timeline.png"]
    assert "no tracks.png or density.png" in captured.err


@pytest.mark.parametrize("damage", ["no folder", "no summary", "bad json", "no config",
                                    "truncated fcd", "bad z", "no scenario"])
def test_bad_input_is_one_line_and_exit_2(damage, run_dir, tmp_path, capsys):
    copy = a_copy(run_dir, tmp_path)
    summary = copy / "summary.json"
    fcd = copy / plot.FCD
    names = str(summary)
    if damage == "no folder":
        copy, names = tmp_path / "absent", str(tmp_path / "absent")
    elif damage == "no summary":
        summary.unlink()
    elif damage == "bad json":
        summary.write_text("{ not json")
    elif damage == "no config":
        data = json.loads(summary.read_text())
        del data["config"]
        summary.write_text(json.dumps(data))
    elif damage == "truncated fcd":
        fcd.write_text(fcd.read_text()[: len(fcd.read_text()) // 2])
        names = str(fcd)
    elif damage == "bad z":
        fcd.write_text(fcd.read_text().replace('z="300.00"', 'z="370.00"', 1))
        names = str(fcd)
    elif damage == "no scenario":
        data = json.loads(summary.read_text())
        data["scenario"] = "scenarios/nowhere"
        summary.write_text(json.dumps(data))
    fails_with(capsys, [copy], names=names)
    assert not (copy / "plots").exists()


def test_bad_input_from_the_command_line_has_no_traceback(tmp_path):
    done = command("plot", tmp_path / "absent")
    assert done.returncode == 2
    assert done.stderr.strip() == f"error: {tmp_path / 'absent'}: run folder not found"


def test_flight_record_arrays(tmp_path):
    fcd = tmp_path / "fcd.xml"
    fcd.write_text(
        '<fcd-export>\n'
        '  <timestep time="10.00"/>\n'
        '  <timestep time="20.00">\n'
        '    <vehicle id="air1" x="100.00" y="0.00" z="450.00" angle="90.00" speed="90.00"/>\n'
        '  </timestep>\n'
        '  <timestep time="30.00">\n'
        '    <vehicle id="air0" x="0.00" y="5.00" z="300.00" angle="0.00" speed="90.00"/>\n'
        '    <vehicle id="air1" x="190.00" y="0.00" z="450.00" angle="90.00" speed="90.00"/>\n'
        '  </timestep>\n'
        '</fcd-export>\n')
    record = plot.read_flight_record(fcd, lowest_level_m=300.0, level_spacing_m=150.0, levels=2)
    np.testing.assert_array_equal(record.times_s, [10.0, 20.0, 30.0])
    np.testing.assert_array_equal(record.step, [1, 2, 2])
    assert record.ids == ["air1", "air0"]
    np.testing.assert_array_equal(record.agent, [0, 1, 0])
    np.testing.assert_array_equal(record.level, [1, 0, 1])
    np.testing.assert_allclose(record.heading, [0.0, np.pi / 2, 0.0], atol=1e-12)
    np.testing.assert_array_equal(record.airborne_per_step(), [0, 1, 2])
    assert record.rows_at(2) == slice(1, 3) and record.rows_at(0) == slice(0, 0)
    assert plot.choose_step(record, None, 10.0) == 2
    assert plot.choose_step(record, 14.0, 10.0) == 0
    segments = plot.flight_segments(record)  # air1 from step 1 to 2; air0 has one point
    np.testing.assert_array_equal(segments, [[[100.0, 0.0], [190.0, 0.0]]])
    with pytest.raises(plot.InputError, match="flight levels"):
        plot.read_flight_record(fcd, lowest_level_m=300.0, level_spacing_m=150.0, levels=1)


# ----------------------------------------------------------------------------------------------
# --animate: the air fleet's animation, on the same run


def decoded_mp4(path: Path) -> tuple[dict, list[np.ndarray]]:
    import imageio.v2 as iio

    with iio.get_reader(path) as reader:
        return reader.get_meta_data(), [np.asarray(frame) for frame in reader]


def colour_pixels(frame, colour, tolerance=40.0) -> np.ndarray:
    distance = np.linalg.norm(frame[..., :3].astype(float) - np.asarray(colour[:3], float),
                              axis=-1)
    return distance <= tolerance


def test_animate_writes_an_mp4_of_the_fleet(run_dir, tmp_path, capsys):
    from atnp_sumo.output import animation
    from atnp_sumo.output.airstates import OCCUPIED, STATE_COLOURS, AirPlayback

    if animation.ffmpeg_exe() is None:
        pytest.skip("imageio-ffmpeg ships no ffmpeg for this platform")
    out = tmp_path / "figures"
    assert plot.main([str(run_dir), "--animate", "--output-dir", str(out), "--frame-step", "60",
                      "--dpi", "50", "--fps", "8"]) == 0
    captured = capsys.readouterr()
    assert captured.out == f"wrote {out / 'animation.mp4'}\n"  # the animation only: no PNGs
    assert written_names(out) == ["animation.mp4"]
    end = AirPlayback(run_dir).end_s
    expected = len(animation.frame_times(0.0, end, 60.0))
    assert f"{expected} frames" in captured.err
    meta, frames = decoded_mp4(out / "animation.mp4")
    assert len(frames) == expected and meta["fps"] == 8
    assert frames[0].shape == (meta["size"][1], meta["size"][0], 3) == (frames[0].shape[0], 480, 3)

    # the occupied taxis of a frame are drawn in their colour where the playback puts them
    run = plot.load_run(run_dir)
    name, draw, _ = plot.prepare_animation(run, fps=8, frame_step_s=60.0, begin_s=None,
                                           end_s=None, fmt="mp4", dpi=50)
    written = draw(tmp_path / name)
    _, frames = decoded_mp4(written.path)
    assert len(frames) == written.frames == expected
    playback = AirPlayback(run_dir)
    checked = 0
    for k, t in enumerate(animation.frame_times(0.0, end, 60.0).tolist()):
        playback.at(t)
        occupied = np.flatnonzero(playback.state == OCCUPIED)
        if len(occupied) == 0:
            continue
        # 60, not 40: the 12-pixel arrow's colour is smeared by the video's half-resolution
        # chroma, the more so along a diagonal (a heading of 2026-12-24's default run kept 2
        # pixels within 40 and 7 within 60; the light map is over 150 away)
        green = colour_pixels(frames[k], STATE_COLOURS[OCCUPIED], tolerance=60.0)
        rows, cols = written.pixel(playback.x[occupied], playback.y[occupied])
        for row, col in zip(rows.tolist(), cols.tolist(), strict=True):
            assert green[max(row - 6, 0):row + 7, max(col - 6, 0):col + 7].sum() >= 3, (t, row,
                                                                                       col)
        checked += 1
        if checked == 3:
            break
    assert checked == 3


def test_animate_falls_back_to_a_gif(run_dir, tmp_path, capsys, monkeypatch):
    from PIL import Image

    from atnp_sumo.output import animation
    from atnp_sumo.output.airstates import STATE_COLOURS

    monkeypatch.setattr(animation, "ffmpeg_exe", lambda: None)
    copy = a_copy(run_dir, tmp_path, leave_out=("conflicts.csv",))
    assert plot.main([str(copy), "--animate", "--frame-step", "300", "--dpi", "40"]) == 0
    captured = capsys.readouterr()
    gif = copy / "plots" / "animation.gif"
    assert captured.out == f"wrote {gif}\n"
    assert "writing a GIF with Pillow" in captured.err
    assert "no conflicts.csv (missing): the animation flashes no LOS or NMAC" in captured.err
    assert written_names(gif.parent) == ["animation.gif"]
    with Image.open(gif) as image:
        assert image.format == "GIF" and image.size[0] == 384
        frames = image.n_frames
        image.seek(frames // 2)
        frame = np.asarray(image.convert("RGB"))
    summary = json.loads((copy / "summary.json").read_text())
    assert frames == int(summary["air"]["sim_time_s"] // 300) + 1
    flying = colour_pixels(frame, STATE_COLOURS[1], 0.0) | colour_pixels(frame,
                                                                         STATE_COLOURS[2], 0.0)
    assert flying.sum() >= 10


def test_vertiports_are_sumo_guis_blue():
    from atnp_sumo.output.animation import VERTIPORT_BLUE
    from atnp_sumo.sumo.additional import VERTIPORT_COLOR

    assert ",".join(map(str, VERTIPORT_BLUE[:3])) == VERTIPORT_COLOR


@pytest.mark.parametrize("damage", ["no folder", "no air-states", "bad air-states",
                                    "bad conflicts", "ground only", "fps 0", "negative step",
                                    "end before begin", "begin after the end", "fps alone",
                                    "time with animate"])
def test_animate_bad_input_is_one_line_and_exit_2(damage, run_dir, tmp_path, capsys):
    copy = a_copy(run_dir, tmp_path)
    args = [copy, "--animate"]
    states = copy / "air-states.csv"
    if damage == "no folder":
        args, names = [tmp_path / "absent", "--animate"], str(tmp_path / "absent")
    elif damage == "no air-states":  # a run folder from before air-states.csv existed
        states.unlink()
        names = f"{states}: not found"
    elif damage == "bad air-states":
        states.write_text("time,who\n1,2\n")
        names = f"{states}: not an air-states file"
    elif damage == "bad conflicts":
        conflicts = copy / "conflicts.csv"
        conflicts.write_text(conflicts.read_text().splitlines()[0] + "\nten,los\n")
        names = f"{conflicts}: line 2"
    elif damage == "ground only":
        summary = copy / "summary.json"
        data = json.loads(summary.read_text())
        data["config"]["mode"] = "ground"
        summary.write_text(json.dumps(data))
        (copy / plot.FCD).unlink()
        states.unlink()
        names = "there is no air fleet to animate"
    elif damage == "fps 0":
        args += ["--fps", 0]
        names = "--fps = 0"
    elif damage == "negative step":
        args += ["--frame-step", -5]
        names = "--frame-step = -5.0"
    elif damage == "end before begin":
        args += ["--begin", 600, "--end", 300]
        names = "--end = 300.0: must be after --begin"
    elif damage == "begin after the end":
        args += ["--begin", 1e6]
        names = "--begin = 1000000.0: after the run's end"
    elif damage == "fps alone":
        args = [copy, "--fps", 10]
        names = "--fps = 10: only with --animate"
    elif damage == "time with animate":
        args += ["--time", 60]
        names = "--time = 60.0: not with --animate"
    fails_with(capsys, args, names=names)
    assert not (copy / "plots").exists()


def test_animate_from_the_command_line(run_dir, tmp_path):
    done = command("plot", tmp_path / "absent", "--animate")
    assert done.returncode == 2
    assert done.stderr.strip() == f"error: {tmp_path / 'absent'}: run folder not found"
    done = command("plot", run_dir, "--animate", "--fps", "0")
    assert (done.returncode, done.stderr) == (2, "error: --fps = 0: must be 1 to 120 frames per "
                                                 "second\n")


@pytest.mark.parametrize(("sig", "fmt"), [("SIGINT", "mp4"), ("SIGTERM", "gif")])
def test_an_interrupted_animation_leaves_no_file(sig, fmt, run_dir, tmp_path):
    import signal
    import time

    from atnp_sumo.output import animation

    if fmt == "mp4" and animation.ffmpeg_exe() is None:
        pytest.skip("imageio-ffmpeg ships no ffmpeg for this platform")
    out = tmp_path / "figures"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(PROJECT), env.get("PYTHONPATH")) if p)
    child = subprocess.Popen(
        [sys.executable, "-m", "atnp_sumo.plot", str(run_dir), "--animate", "--output-dir",
         str(out), "--frame-step", "0.5", "--dpi", "30", "--format", fmt],
        cwd=PROJECT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out.is_dir() and any(out.iterdir())):  # the temporary file is there
            assert child.poll() is None and time.monotonic() < deadline, child.communicate()
            time.sleep(0.05)
        child.send_signal(getattr(signal, sig))
        stdout, stderr = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
    assert child.returncode == 130, stderr
    assert stdout == "" and stderr.rstrip().endswith("interrupted")
    assert [p for p in out.iterdir() if not is_manifest(p.name)] == []
