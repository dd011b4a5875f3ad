"""The air fleet's animation (atnp_sumo.output.animation) on a small synthetic run: decoded MP4
and GIF frames show each taxi in its state's colour where the playback puts it, encounters
flash where and while they should, and an interrupted write leaves nothing behind."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from atnp_sumo.output import animation
from atnp_sumo.output.airstates import (
    EMPTY,
    EVENT_COLOURS,
    GROUNDED,
    HELD,
    OCCUPIED,
    STATE_COLOURS,
    AirPlayback,
)
from atnp_sumo.output.plots import Backdrop

SIDE_M = 10_000.0
VERTIPORTS = {"A": (2000.0, 2000.0), "B": (8000.0, 8000.0), "C": (2000.0, 8000.0),
              "D": (8000.0, 2000.0)}
NMAC = (45.0, 5000.0, 5000.0)  # time [s], x, y [m]
LOS = (62.0, 3000.0, 6000.0)
TIMES = animation.frame_times(0.0, 100.0, 5.0)  # 21 frames


def air0_x(t):  # flies east from A to D with a passenger, 10 s to 90 s
    return 2000.0 + 75.0 * (t - 10.0)


def air1_x(t):  # flies west from B to C, empty, 20 s to 80 s
    return 8000.0 - 100.0 * (t - 20.0)


def write_run(folder: Path) -> Path:
    """air-states.csv and air-fcd.xml of three taxis: air0 occupied A -> D, air1 empty B -> C,
    air2 held at A all along."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "air-states.csv").write_text(
        "time_s,agent,state,x_m,y_m,z_m\n"
        "0.00,air0,grounded,2000.00,2000.00,0.00\n"
        "0.00,air1,grounded,8000.00,8000.00,0.00\n"
        "0.00,air2,held,2000.00,2000.00,0.00\n"
        "10.00,air0,occupied,2000.00,2000.00,300.00\n"
        "20.00,air1,empty,8000.00,8000.00,300.00\n"
        "80.00,air1,grounded,2000.00,8000.00,0.00\n"
        "90.00,air0,grounded,8000.00,2000.00,0.00\n")
    steps = []
    for t in range(10, 91, 10):
        rows = []
        if t < 90:
            rows.append(f'<vehicle id="air0" x="{air0_x(t):.2f}" y="2000.00" z="300.00" '
                        'angle="90.00" speed="75.00"/>')
        if 20 <= t < 80:
            rows.append(f'<vehicle id="air1" x="{air1_x(t):.2f}" y="8000.00" z="300.00" '
                        'angle="270.00" speed="100.00"/>')
        steps.append(f'  <timestep time="{t:.2f}">' + "".join(rows) + "</timestep>")
    (folder / "air-fcd.xml").write_text("<fcd-export>\n" + "\n".join(steps) + "\n</fcd-export>\n")
    return folder


class Population:
    def density_per_km2(self):
        return np.tile(np.linspace(200.0, 20_000.0, 20), (20, 1))


def scene(encounters=True, caption=None) -> animation.Scene:
    region = SimpleNamespace(side_m=SIDE_M, width_m=SIDE_M, height_m=SIDE_M, crs="EPSG:32618",
                             to_lonlat=lambda x, y: (-74.0 + x / 1e5, 40.6 + y / 1e5))
    roads = [np.array([[0.0, 5000.0], [10_000.0, 5000.0]]),
             np.array([[5000.0, 0.0], [5000.0, 10_000.0]])]
    backdrop = Backdrop(region, Population(), roads, np.array(["arterial", "freeway"]))
    events = None
    if encounters:
        events = {"time_s": np.array([NMAC[0], LOS[0]]), "kind": np.array(["nmac", "los"]),
                  "x_m": np.array([NMAC[1], LOS[1]]), "y_m": np.array([NMAC[2], LOS[2]])}
    ids = list(VERTIPORTS)
    return animation.Scene(backdrop=backdrop, title="synthetic run", view_m=(0, SIDE_M, 0, SIDE_M),
                           vertiport_x=np.array([VERTIPORTS[v][0] for v in ids]),
                           vertiport_y=np.array([VERTIPORTS[v][1] for v in ids]),
                           vertiport_ids=ids, encounters=events, caption=caption)


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    return write_run(tmp_path_factory.mktemp("airrun"))


@pytest.fixture(scope="module")
def mp4(run, tmp_path_factory):
    if animation.ffmpeg_exe() is None:
        pytest.skip("imageio-ffmpeg ships no ffmpeg for this platform")
    out = tmp_path_factory.mktemp("mp4") / "animation.mp4"
    written = animation.write_animation(out, scene(), AirPlayback(run), TIMES, fps=10,
                                        fmt="mp4", dpi=72)
    import imageio.v2 as iio

    with iio.get_reader(out) as reader:
        meta = reader.get_meta_data()
        frames = [np.asarray(f) for f in reader]
    return written, meta, frames


@pytest.fixture(scope="module")
def gif(run, tmp_path_factory):
    out = tmp_path_factory.mktemp("gif") / "animation.gif"
    written = animation.write_animation(out, scene(), AirPlayback(run), TIMES, fps=10,
                                        fmt="gif", dpi=60)
    from PIL import Image

    frames = []
    with Image.open(out) as image:
        for k in range(image.n_frames):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
    return written, frames


def frame_at(frames, t: float) -> np.ndarray:
    return frames[int(np.flatnonzero(np.isclose(TIMES, t))[0])]


def positions_at(run: Path, t: float) -> AirPlayback:
    p = AirPlayback(run)
    p.at(t)
    return p


def near(frame, written, x_m, y_m, colour, *, radius=8, tolerance=40.0) -> int:
    """How many pixels within ``radius`` of where (x_m, y_m) is drawn are near ``colour``."""
    row, col = written.pixel(x_m, y_m)
    h, w = frame.shape[:2]
    rows, cols = np.mgrid[max(row - radius, 0):min(row + radius + 1, h),
                          max(col - radius, 0):min(col + radius + 1, w)]
    patch = frame[rows, cols, :3].astype(float)
    return int((np.linalg.norm(patch - np.asarray(colour[:3], float), axis=-1)
                <= tolerance).sum())


def in_map(frame, written, colour, *, tolerance=40.0) -> int:
    """Pixels near ``colour`` over the whole map (not the legend, not the clock's box)."""
    top, left = written.pixel(0.0, SIDE_M)
    bottom, right = written.pixel(SIDE_M, 0.0)
    patch = frame[top:bottom, left:right, :3].astype(float)
    return int((np.linalg.norm(patch - np.asarray(colour[:3], float), axis=-1)
                <= tolerance).sum())


def test_mp4_has_every_frame_at_its_size(mp4):
    written, meta, frames = mp4
    assert written.format == "mp4" and written.frames == len(TIMES) == 21
    assert len(frames) == 21
    assert meta["fps"] == 10 and meta["codec"] == "h264"
    assert frames[0].shape == (written.height, written.width, 3)
    # 9.6 in at 72 dpi is 691 pixels: cropped to an even width, as H.264 in yuv420p needs
    assert written.width == 690 and written.height % 2 == 0
    assert not [p for p in written.path.parent.iterdir() if p.name != "animation.mp4"]


@pytest.mark.parametrize("t", [40.0, 60.0])
def test_mp4_taxis_are_in_their_state_colour_where_they_fly(mp4, run, t):
    written, _, frames = mp4
    frame = frame_at(frames, t)
    p = positions_at(run, t)
    state = dict(zip(p.ids, p.state.tolist(), strict=True))
    assert state == {"air0": OCCUPIED, "air1": EMPTY, "air2": HELD}
    at = {a: (p.x[k], p.y[k]) for k, a in enumerate(p.ids)}
    assert at["air0"] == pytest.approx((air0_x(t), 2000.0))
    assert near(frame, written, *at["air0"], STATE_COLOURS[OCCUPIED]) >= 6
    assert near(frame, written, *at["air1"], STATE_COLOURS[EMPTY]) >= 6
    # each colour only there: not at the other taxi, nor anywhere else on the map
    assert near(frame, written, *at["air1"], STATE_COLOURS[OCCUPIED]) == 0
    assert near(frame, written, *at["air0"], STATE_COLOURS[EMPTY]) == 0
    assert in_map(frame, written, STATE_COLOURS[OCCUPIED]) <= 2 * near(
        frame, written, *at["air0"], STATE_COLOURS[OCCUPIED], radius=12)


def test_mp4_taxis_move_between_frames(mp4):
    written, _, frames = mp4
    before, after = frame_at(frames, 30.0), frame_at(frames, 70.0)
    green = STATE_COLOURS[OCCUPIED]
    assert near(before, written, air0_x(30.0), 2000.0, green) >= 6
    assert near(before, written, air0_x(70.0), 2000.0, green) == 0
    assert near(after, written, air0_x(70.0), 2000.0, green) >= 6
    # at the start nobody flies: no flying colour on the map
    assert in_map(frames[0], written, green) == 0
    assert in_map(frames[0], written, STATE_COLOURS[EMPTY]) == 0


def test_mp4_encounters_flash_where_and_while_they_should(mp4):
    written, _, frames = mp4
    vermillion, yellow = EVENT_COLOURS["nmac"], EVENT_COLOURS["los"]

    def nmac_pixels(t, tolerance=40.0):
        return near(frame_at(frames, t), written, NMAC[1], NMAC[2],
                    vermillion, radius=20, tolerance=tolerance)

    assert nmac_pixels(40.0, tolerance=90.0) == 0  # before it
    assert nmac_pixels(45.0) >= 10 and nmac_pixels(55.0) >= 10  # bright at first
    assert nmac_pixels(70.0, tolerance=90.0) >= 10  # fading, for 30 s
    assert nmac_pixels(75.0, tolerance=90.0) == 0 and nmac_pixels(100.0, tolerance=90.0) == 0
    los_frame = frame_at(frames, 65.0)
    assert near(los_frame, written, LOS[1], LOS[2], yellow, radius=20) >= 10
    assert near(frame_at(frames, 60.0), written, LOS[1], LOS[2], yellow,
                radius=20) == 0


def test_gif_frames_hold_the_exact_state_colours(gif, run):
    written, frames = gif
    assert written.format == "gif" and len(frames) == written.frames == 21
    assert frames[0].shape == (written.height, written.width, 3)
    t = 40.0
    frame = frame_at(frames, t)
    p = positions_at(run, t)
    for k, state in enumerate(p.state.tolist()):
        if state in (EMPTY, OCCUPIED):  # the palette keeps these colours exactly
            assert near(frame, written, p.x[k], p.y[k], STATE_COLOURS[state],
                        tolerance=0.0) >= 8
    # air2, held at A, is drawn over its idle neighbour on the ground there (air0 has left)
    assert near(frame, written, *VERTIPORTS["A"], STATE_COLOURS[HELD], tolerance=0.0) >= 4
    late = frames[-1]  # t = 100: every taxi on the ground, none held but air2
    assert in_map(late, written, STATE_COLOURS[OCCUPIED], tolerance=0.0) == 0
    assert near(late, written, *VERTIPORTS["D"], STATE_COLOURS[GROUNDED], tolerance=0.0) >= 2


class Interrupted:
    """A playback that raises KeyboardInterrupt when asked for its third frame."""

    def __init__(self, run: Path):
        self.inner = AirPlayback(run)
        self.calls = 0

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def at(self, t):
        self.calls += 1
        if self.calls == 3:
            raise KeyboardInterrupt
        self.inner.at(t)


@pytest.mark.parametrize("fmt", animation.FORMATS)
def test_an_interrupted_write_leaves_nothing_behind(fmt, run, tmp_path):
    if fmt == "mp4" and animation.ffmpeg_exe() is None:
        pytest.skip("imageio-ffmpeg ships no ffmpeg for this platform")
    out = tmp_path / f"animation.{fmt}"
    out.write_bytes(b"the previous animation")
    with pytest.raises(KeyboardInterrupt):
        animation.write_animation(out, scene(), Interrupted(run), TIMES, fmt=fmt, dpi=30)
    assert out.read_bytes() == b"the previous animation"
    assert [p.name for p in tmp_path.iterdir()] == [out.name]


def test_no_conflict_log_shows_its_caption(run, tmp_path):
    out = tmp_path / "animation.gif"
    written = animation.write_animation(out, scene(encounters=False, caption="no log"),
                                        AirPlayback(run), TIMES[:12], fmt="gif", dpi=60)
    from PIL import Image

    with Image.open(out) as image:
        image.seek(9)  # t = 45 s: no NMAC ring without a log
        frame = np.asarray(image.convert("RGB"))
    assert written.frames == 12
    assert near(frame, written, NMAC[1], NMAC[2], EVENT_COLOURS["nmac"], radius=20) == 0


def test_frame_schedule():
    assert animation.frame_step(0.0, 1200.0, fps=12, dt_s=10.0) == 10.0  # never under dt
    assert animation.frame_step(0.0, 36_000.0, fps=12, dt_s=10.0) == 100.0  # 30 s of video
    np.testing.assert_allclose(animation.frame_times(0.0, 100.0, 30.0), [0, 30, 60, 90])
    np.testing.assert_allclose(animation.frame_times(0.0, 90.0, 30.0), [0, 30, 60, 90])
    np.testing.assert_allclose(animation.frame_times(50.0, 50.0, 30.0), [50.0])
    with pytest.raises(ValueError):
        animation.frame_times(0.0, 10.0, 0.0)


def test_only_the_shipped_ffmpeg_is_used(monkeypatch):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    monkeypatch.delenv("IMAGEIO_FFMPEG_EXE", raising=False)
    exe = animation.ffmpeg_exe()
    if exe is not None:
        assert Path(exe).resolve().is_relative_to(Path(imageio_ffmpeg.__file__).resolve().parent)
    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: "/usr/bin/ffmpeg")
    assert animation.ffmpeg_exe() is None  # a system ffmpeg: the GIF instead

    def missing():
        raise RuntimeError("No ffmpeg exe could be found")

    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", missing)
    assert animation.ffmpeg_exe() is None


def test_bad_arguments(run, tmp_path):
    with pytest.raises(ValueError, match="fmt"):
        animation.write_animation(tmp_path / "a.avi", scene(), AirPlayback(run), TIMES,
                                  fmt="avi")
    with pytest.raises(ValueError, match="increasing"):
        animation.write_animation(tmp_path / "a.gif", scene(), AirPlayback(run), [10.0, 5.0],
                                  fmt="gif")
    folder = tmp_path / "a.gif"
    folder.mkdir()
    with pytest.raises(animation.InputError, match="is a folder"):
        animation.write_animation(folder, scene(), AirPlayback(run), TIMES, fmt="gif")
    assert [p.name for p in tmp_path.iterdir()] == ["a.gif"]
