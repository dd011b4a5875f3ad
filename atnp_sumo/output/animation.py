"""The animation of one run's air fleet: ``animation.mp4`` (or ``.gif``), frame by frame.

The air taxis move over the population and road map (the track figure's muted backdrop): a
taxi in the air is an arrow turned along its heading, one on the ground a dot at its vertiport
(with ``×n`` where several stand), each coloured by its state as sumo-gui and the replay colour
it (:data:`~atnp_sumo.output.airstates.STATE_COLOURS`). Every loss of separation (LOS) and near
mid-air collision (NMAC) of ``conflicts.csv`` flashes as a ring where it happened
(:data:`~atnp_sumo.output.airstates.EVENT_COLOURS`), fading over :data:`FLASH_S` simulated
seconds (at least :data:`FLASH_FRAMES` frames). A box in the corner shows the simulated clock
(H:MM:SS), the taxis airborne and the LOS and NMAC counts since the run began.

Speed: one figure for all frames. The backdrop (the population grid, tens of thousands of road
segments: a full redraw of New York's costs about 0.13 s) is drawn once and kept as a copy of
the pixels; each frame restores that copy, draws only the moving artists into it (Agg
"blitting": taxis, rings, labels, the clock, all numpy arrays) and hands the canvas's pixels to
the encoder.

Encoders: MP4 (H.264, yuv420p: plays in browsers and every player) through imageio, with the
ffmpeg binary the imageio-ffmpeg wheel ships from PyPI (or the one the ``IMAGEIO_FFMPEG_EXE``
environment variable names), never one found elsewhere on the system. Without it (see
:func:`ffmpeg_exe`), GIF through Pillow (matplotlib's own dependency): every frame quantized to
one palette in which the state, event and vertiport colours are exact, held in memory (a byte a
pixel) until the file is written.

The file is written under a temporary name beside its final one (``.<name>.<random>.tmp``) and
renamed when complete; an error or Ctrl-C removes the temporary file, so no half-written
animation ever stands under the final name.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from atnp_sumo.errors import InputError
from atnp_sumo.files import atomic_file
from atnp_sumo.lifetime import StopRequest
from atnp_sumo.output.airstates import (
    EMPTY,
    EVENT_COLOURS,
    GROUNDED,
    HELD,
    OCCUPIED,
    STATE_COLOURS,
    STATE_LABELS,
)
from atnp_sumo.output.plots import Backdrop, _draw_backdrop, _geographic_ticks, _pyplot

FORMATS = ("mp4", "gif")
FPS = 12  # frames per second of video
VIDEO_S = 30.0  # [s] of video the default frame step aims at
FLASH_S = 30.0  # [s] simulated: how long an encounter's ring stays
FLASH_FRAMES = 2  # ... and never fewer frames than this
MAX_FRAMES = 20_000
DPI = {"mp4": 100, "gif": 72}  # a GIF is held in memory until written: smaller frames
WIDTH_IN = 9.6  # frames are 960 pixels wide at 100 dpi, as tall as the view needs
CRF = 20  # H.264 constant rate factor: sharp lines and text, about 1 MB a minute here
PRESET = "veryfast"  # x264: 2.5 times faster than its default ("medium"), 6 % larger files
VERTIPORT_BLUE = (0, 153, 255, 255)  # sumo-gui's vertiport POIs (atnp_sumo.sumo.additional)
ARROW_SHARE = 0.025  # an airborne taxi's arrow, as a share of the view's larger side
AT_VERTIPORT_M = 250.0  # [m] a taxi on the ground this near a vertiport is counted there
RING_PT2 = {"los": 200.0, "nmac": 320.0}  # ring areas [pt²] when an encounter begins

_STATE_RGBA = np.asarray(STATE_COLOURS, dtype=np.float64) / 255.0  # indexed by state code
#: a notched arrow pointing along +x, length 1, centred on the taxi
_ARROW = np.array([[0.55, 0.0], [-0.45, 0.36], [-0.2, 0.0], [-0.45, -0.36]])


def _rgba(colour: tuple[int, int, int, int]) -> tuple[float, ...]:
    return tuple(c / 255.0 for c in colour)


# ----------------------------------------------------------------------------------------------
# Frames and encoders


def frame_step(begin_s: float, end_s: float, *, fps: int, dt_s: float) -> float:
    """The default simulated seconds per frame: the window in about :data:`VIDEO_S` seconds of
    video, never less than the air model's step ``dt_s``."""
    return max(float(dt_s), (end_s - begin_s) / (VIDEO_S * fps))


def frame_times(begin_s: float, end_s: float, step_s: float) -> np.ndarray:
    """[s] the simulated time of every frame: ``begin_s``, then every ``step_s`` up to
    ``end_s``."""
    if not step_s > 0:
        raise ValueError(f"step_s must be > 0, got {step_s}")
    count = int(math.floor((end_s - begin_s) / step_s + 1e-9)) + 1
    return begin_s + step_s * np.arange(max(count, 1))


def ffmpeg_exe() -> str | None:
    """The ffmpeg binary the imageio-ffmpeg wheel ships (or the one ``IMAGEIO_FFMPEG_EXE``
    names), or None when there is none: imageio-ffmpeg would otherwise go on to a system or
    conda ffmpeg, which we do not use."""
    try:
        import imageio.v2  # noqa: F401 - the MP4 writer
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None
    if os.environ.get("IMAGEIO_FFMPEG_EXE"):
        return exe  # named by the user
    shipped = Path(imageio_ffmpeg.__file__).resolve().parent
    return exe if Path(exe).resolve().is_relative_to(shipped) else None


class _Mp4:
    """H.264 in MP4: raw RGBA frames piped to the ffmpeg binary, started as a helper process
    of the run (:func:`atnp_sumo.lifetime.start_helper`: its own process group, dying with the
    run). The command is the one imageio's ffmpeg writer builds for these settings."""

    def __init__(self, path: Path, fps: int):
        self.path = path
        self.fps = fps
        self._proc = None

    def _start(self, width: int, height: int) -> None:
        from fractions import Fraction

        from atnp_sumo.lifetime import start_helper

        exe = ffmpeg_exe()
        if exe is None:
            raise InputError("no ffmpeg from imageio-ffmpeg (pip install imageio-ffmpeg)",
                             key="--format", value="mp4")
        command = [exe, "-y", "-f", "rawvideo", "-vcodec", "rawvideo", "-s",
                   f"{width}x{height}", "-pix_fmt", "rgba", "-r",
                   str(Fraction(self.fps).limit_denominator()), "-i", "-", "-an",
                   "-vcodec", "libx264", "-pix_fmt", "yuv420p"]
        if width % 2 or height % 2:  # H.264 in yuv420p needs even sizes
            command += ["-vf", f"scale={width + width % 2}:{height + height % 2}"]
        # the temporary name ends in .tmp: the format is named for ffmpeg
        command += ["-v", "error", "-crf", str(CRF), "-preset", PRESET, "-movflags",
                    "+faststart", "-f", "mp4", str(self.path)]
        self._proc = start_helper(command, stdin=subprocess.PIPE,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)

    def append(self, rgba: np.ndarray) -> None:
        if self._proc is None:
            self._start(rgba.shape[1], rgba.shape[0])
        try:
            self._proc.stdin.write(np.ascontiguousarray(rgba).data)
        except BrokenPipeError:
            self._failed()

    def _failed(self):
        from atnp_sumo.lifetime import stop_helper

        proc, self._proc = self._proc, None
        with contextlib.suppress(OSError):
            proc.stdin.close()
        stop_helper(proc, grace_s=5.0)
        lines = proc.stderr.read().decode(errors="replace").strip().splitlines()
        proc.stderr.close()
        raise OSError(errno.EIO, "ffmpeg failed: " + (lines[-1] if lines else
                                                     f"exit code {proc.returncode}"))

    def close(self) -> None:
        from atnp_sumo.lifetime import stop_helper

        if self._proc is None:
            return
        try:
            self._proc.stdin.close()
        except BrokenPipeError:
            self._failed()
        if self._proc.wait() != 0:
            self._failed()
        stop_helper(self._proc)
        self._proc.stderr.close()
        self._proc = None

    def abort(self) -> None:
        from atnp_sumo.lifetime import stop_helper

        proc, self._proc = self._proc, None
        if proc is not None:  # ffmpeg goes at once: nothing is written after the abort
            stop_helper(proc)
            for pipe in (proc.stdin, proc.stderr):
                with contextlib.suppress(OSError):
                    pipe.close()


class _Gif:
    """GIF through Pillow: each frame quantized to the first frame's palette, with the colours
    in ``exact`` ``(k, 3)`` kept exactly; written when closed."""

    def __init__(self, path: Path, fps: int, exact: np.ndarray):
        self.path = path
        self.duration_ms = int(round(1000.0 / fps))
        self.exact = np.asarray(exact, dtype=np.uint8).reshape(-1, 3)
        e = self.exact.astype(np.int32)
        self._exact_packed = (e[:, 0] << 16) | (e[:, 1] << 8) | e[:, 2]
        self._palette = None
        self._frames: list = []

    def append(self, rgba: np.ndarray) -> None:
        from PIL import Image

        rgb = np.ascontiguousarray(rgba[..., :3])
        image = Image.fromarray(rgb)
        if self._palette is None:
            self._palette = self._make_palette(image)
        frame = image.quantize(palette=self._palette, dither=Image.Dither.NONE)
        # Pillow looks colours up in a cache of 4-level cells: put the exact ones back
        index = np.array(frame)
        packed = (rgb[..., 0].astype(np.int32) << 16) | (rgb[..., 1].astype(np.int32) << 8) \
            | rgb[..., 2]
        for k, colour in enumerate(self._exact_packed.tolist()):
            index[packed == colour] = k
        exact = Image.fromarray(index, mode="P")
        exact.putpalette(self._palette.getpalette())
        self._frames.append(exact)

    def _make_palette(self, image):
        from PIL import Image

        room = 256 - len(self.exact)
        adaptive = image.quantize(colors=room, method=Image.Quantize.MEDIANCUT)
        found = np.asarray(adaptive.getpalette() or [], dtype=np.uint8)[: 3 * room]
        palette = Image.new("P", (1, 1))
        palette.putpalette(np.concatenate([self.exact.ravel(), found]).tolist())
        return palette

    def close(self) -> None:
        first, *rest = self._frames
        with open(self.path, "wb") as out:
            first.save(out, format="GIF", save_all=True, append_images=rest,
                       duration=self.duration_ms, loop=0)
        self._frames = []

    def abort(self) -> None:
        self._frames = []


# ----------------------------------------------------------------------------------------------
# The picture


@dataclass(frozen=True)
class Scene:
    """What the frames show beneath the moving taxis, and the encounters to flash."""

    backdrop: Backdrop
    title: str
    view_m: tuple[float, float, float, float]  # (x0, x1, y0, y1) [m] network coordinates
    vertiport_x: np.ndarray  # [m]
    vertiport_y: np.ndarray  # [m]
    vertiport_ids: list[str]
    #: ``read_conflict_log``'s arrays (time_s, kind, x_m, y_m); None: the run kept no log
    encounters: dict | None = None
    caption: str | None = None  # a last line in the clock's box (why no encounters show)


@dataclass(frozen=True)
class Animation:
    """What :func:`write_animation` wrote."""

    path: Path
    format: str  # "mp4" or "gif"
    frames: int
    width: int  # [px] of every frame
    height: int  # [px]
    #: (3, 3): (x_km, y_km, 1) to display pixels (from the canvas's bottom left)
    affine: np.ndarray
    canvas_height: int  # [px] before cropping to an even size

    def pixel(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(row, column) of the frame pixel where the network point ``(x_m, y_m)`` [m] is
        drawn (row 0 at the top)."""
        x_km = np.asarray(x_m, dtype=np.float64) / 1000.0
        y_km = np.asarray(y_m, dtype=np.float64) / 1000.0
        dx, dy, _ = self.affine @ np.stack([x_km, y_km, np.ones_like(x_km)])
        return (np.floor(self.canvas_height - dy).astype(np.int64),
                np.floor(dx).astype(np.int64))


class _Picture:
    """The one figure of an animation: the backdrop drawn once, the moving artists redrawn
    over a copy of it for every frame."""

    def __init__(self, fig, scene: Scene, *, agents: int, flash_s: float):
        from matplotlib.collections import PolyCollection

        self.fig = fig
        self.scene = scene
        self.agents = agents
        self.flash_s = flash_s
        b = scene.backdrop
        ax = self.ax = fig.add_subplot()
        _draw_backdrop(fig, ax, region=b.region, population=b.population,
                       road_shapes=b.road_shapes, road_types=b.road_types,
                       land_mask=b.land_mask, crossing=b.crossing, muted=True)
        self.vx = np.asarray(scene.vertiport_x, dtype=np.float64)
        self.vy = np.asarray(scene.vertiport_y, dtype=np.float64)
        ax.scatter(self.vx / 1000.0, self.vy / 1000.0, s=90, marker="s",
                   color=_rgba(VERTIPORT_BLUE), edgecolors="white", linewidths=1.0, zorder=5)
        for k, vid in enumerate(scene.vertiport_ids):
            ax.annotate(vid, (self.vx[k] / 1000.0, self.vy[k] / 1000.0), xytext=(6, 5),
                        textcoords="offset points", fontsize=7, color="#00497a", zorder=5)
        x0, x1, y0, y1 = (v / 1000.0 for v in scene.view_m)
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.set_aspect("equal")
        ax.set_xlabel(f"x [km] ({b.region.crs}, offset)")
        ax.set_ylabel("y [km]")
        _geographic_ticks(ax, b.region, (x0, x1), (y0, y1))
        ax.set_title(scene.title, fontsize=10)
        self.arrow_km = _ARROW * ARROW_SHARE * max(x1 - x0, y1 - y0)

        # the moving artists: animated, so the background draw leaves them out
        self.ground = ax.scatter(np.empty(0), np.empty(0), s=36, marker="o",
                                 edgecolors="white", linewidths=0.7, zorder=6, animated=True)
        self.air = PolyCollection(np.empty((0, len(_ARROW), 2)), edgecolors="white",
                                  linewidths=0.4, zorder=7, animated=True)
        ax.add_collection(self.air, autolim=False)
        # each ring over a dark halo, so the pale LOS yellow shows over a light map too
        self.halos = ax.scatter(np.empty(0), np.empty(0), s=0, facecolors="none",
                                linewidths=4.4, zorder=8, animated=True)
        self.rings = ax.scatter(np.empty(0), np.empty(0), s=0, facecolors="none",
                                linewidths=2.6, zorder=8, animated=True)
        self.counts = [ax.annotate("", (self.vx[k] / 1000.0, self.vy[k] / 1000.0),
                                   xytext=(6, -11), textcoords="offset points", fontsize=8,
                                   fontweight="bold", color="#202020", zorder=9, animated=True)
                       for k in range(len(self.vx))]
        self.clock = ax.text(0.015, 0.985, "", transform=ax.transAxes, ha="left", va="top",
                             family="monospace", fontsize=10, zorder=10, animated=True,
                             bbox={"boxstyle": "round", "facecolor": "white",
                                   "edgecolor": "#888888", "alpha": 0.9})
        self.shown_counts: list[int] = []

        if scene.encounters is not None:
            self.set_encounters(scene.encounters)

        fig.legend(handles=_legend_handles(flash_s), loc="outside lower center", ncol=3,
                   fontsize=8, frameon=False)

        canvas = fig.canvas
        canvas.draw()  # lays the figure out and draws everything that does not move
        self.background = canvas.copy_from_bbox(fig.bbox)
        w, h = canvas.get_width_height()
        self.canvas_height = h
        self.width, self.height = w - w % 2, h - h % 2  # H.264 in yuv420p needs even sizes
        self.cropped = (w, h) != (self.width, self.height)
        self.affine = ax.transData.get_affine().get_matrix().copy()

    def set_encounters(self, enc: dict) -> None:
        """The encounters to flash (``read_conflict_log``'s arrays): the scene's at first; a
        live run (:mod:`atnp_sumo.env`) sets those so far before each frame."""
        order = np.argsort(np.asarray(enc["time_s"], dtype=np.float64), kind="stable")
        self.enc_t = np.asarray(enc["time_s"], dtype=np.float64)[order]
        kind = np.asarray(enc["kind"]).astype(str)[order]
        self.enc_nmac = kind == "nmac"
        self.enc_x = np.asarray(enc["x_m"], dtype=np.float64)[order] / 1000.0
        self.enc_y = np.asarray(enc["y_m"], dtype=np.float64)[order] / 1000.0
        self.los_t, self.nmac_t = self.enc_t[~self.enc_nmac], self.enc_t[self.enc_nmac]
        self.enc_rgba = np.where(self.enc_nmac[:, None], _rgba(EVENT_COLOURS["nmac"]),
                                 _rgba(EVENT_COLOURS["los"]))
        self.enc_size = np.where(self.enc_nmac, RING_PT2["nmac"], RING_PT2["los"])

    def render(self, t: float, playback) -> np.ndarray:
        """The frame at ``t`` [s] of ``playback`` (already moved there): ``(h, w, 4)`` uint8
        RGBA, the canvas's own pixels (valid until the next call; ffmpeg takes them as they
        are, without a copy to RGB)."""
        self.fig.canvas.restore_region(self.background)
        self._update(t, playback)
        ax = self.ax
        ax.draw_artist(self.ground)
        for k in self.shown_counts:
            ax.draw_artist(self.counts[k])
        ax.draw_artist(self.air)
        ax.draw_artist(self.halos)
        ax.draw_artist(self.rings)
        ax.draw_artist(self.clock)
        rgba = np.asarray(self.fig.canvas.buffer_rgba())
        return rgba[: self.height, : self.width] if self.cropped else rgba

    def _update(self, t: float, p) -> None:
        state = np.asarray(p.state)
        flying = (state == EMPTY) | (state == OCCUPIED)
        x_km, y_km = np.asarray(p.x) / 1000.0, np.asarray(p.y) / 1000.0

        a = np.flatnonzero(flying)
        heading = np.radians(90.0 - np.asarray(p.angle)[a])[:, None]  # from SUMO's angle
        cos, sin = np.cos(heading), np.sin(heading)
        bx, by = self.arrow_km[:, 0], self.arrow_km[:, 1]
        self.air.set_verts(np.stack([x_km[a, None] + bx * cos - by * sin,
                                     y_km[a, None] + bx * sin + by * cos], axis=-1))
        self.air.set_facecolor(_STATE_RGBA[state[a]])

        g = np.flatnonzero(~flying)
        g = g[np.argsort(state[g] == HELD, kind="stable")]  # a held taxi on top of idle ones
        self.ground.set_offsets(np.column_stack([x_km[g], y_km[g]]))
        self.ground.set_facecolor(_STATE_RGBA[state[g]])
        self._count_at_vertiports(np.asarray(p.x)[g], np.asarray(p.y)[g])

        lines = [_clock(t), f"airborne {len(a):3d} / {self.agents}"]
        if self.scene.encounters is not None:
            self._flash(t)
            los = int(np.searchsorted(self.los_t, t, side="right"))
            nmac = int(np.searchsorted(self.nmac_t, t, side="right"))
            lines.append(f"LOS {los:3d}  NMAC {nmac:3d}")
        else:
            self.rings.set_offsets(np.empty((0, 2)))
            self.halos.set_offsets(np.empty((0, 2)))
        if self.scene.caption:
            lines.append(self.scene.caption)
        self.clock.set_text("\n".join(lines))

    def _count_at_vertiports(self, gx: np.ndarray, gy: np.ndarray) -> None:
        self.shown_counts = []
        if len(gx) == 0 or len(self.vx) == 0:
            return
        d2 = (gx[:, None] - self.vx[None, :]) ** 2 + (gy[:, None] - self.vy[None, :]) ** 2
        nearest = np.argmin(d2, axis=1)
        there = d2[np.arange(len(gx)), nearest] <= AT_VERTIPORT_M ** 2
        count = np.bincount(nearest[there], minlength=len(self.vx))
        self.shown_counts = np.flatnonzero(count > 1).tolist()
        for k in self.shown_counts:
            self.counts[k].set_text(f"×{count[k]}")

    def _flash(self, t: float) -> None:
        """Rings for the encounters of the last ``flash_s`` seconds, fading and widening with
        their age; NMACs on top."""
        lo = int(np.searchsorted(self.enc_t, t - self.flash_s, side="right"))
        hi = int(np.searchsorted(self.enc_t, t, side="right"))
        k = np.arange(lo, hi)
        k = k[np.isfinite(self.enc_x[k]) & np.isfinite(self.enc_y[k])]
        k = k[np.argsort(self.enc_nmac[k], kind="stable")]
        age = (t - self.enc_t[k]) / self.flash_s  # 0 when it happened, towards 1
        colours = self.enc_rgba[k].copy()
        colours[:, 3] = 1.0 - 0.6 * age**2  # bright at first, fading towards the end
        halo = np.zeros_like(colours)
        halo[:, 3] = 0.45 * colours[:, 3]
        at = np.column_stack([self.enc_x[k], self.enc_y[k]])
        sizes = self.enc_size[k] * (1.0 + 1.5 * age)
        for artist, edge in ((self.halos, halo), (self.rings, colours)):
            artist.set_offsets(at)
            artist.set_sizes(sizes)
            artist.set_edgecolors(edge)


def figure_size(view_m) -> tuple[float, float]:
    """(width, height) [in]: :data:`WIDTH_IN` wide, as tall as the map of the view ``(x0, x1,
    y0, y1)`` needs under its title and over its legend."""
    x0, x1, y0, y1 = view_m
    map_in = 0.74 * WIDTH_IN * min(max((y1 - y0) / (x1 - x0), 0.5), 1.4)
    return WIDTH_IN, round(map_in + 2.0, 2)


def _legend_handles(flash_s: float) -> list:
    """What the legend under the map names: the states (arrows in the air, dots on the
    ground), the vertiports and the two kinds of encounter."""
    from matplotlib.lines import Line2D

    marker = {EMPTY: ">", OCCUPIED: ">", GROUNDED: "o", HELD: "o"}
    handles = [Line2D([], [], linestyle="none", marker=marker[code], markersize=8,
                      markerfacecolor=_STATE_RGBA[code], markeredgecolor="white",
                      label=STATE_LABELS[code])
               for code in (OCCUPIED, EMPTY, GROUNDED, HELD)]
    handles.append(Line2D([], [], linestyle="none", marker="s", markersize=8,
                          markerfacecolor=_rgba(VERTIPORT_BLUE), markeredgecolor="white",
                          label="vertiport (×n: taxis on the ground there)"))
    for kind, name in (("los", "loss of separation (LOS)"),
                       ("nmac", "near mid-air collision (NMAC)")):
        handles.append(Line2D([], [], linestyle="none", marker="o", markersize=11,
                              markerfacecolor="none", markeredgewidth=2.6,
                              markeredgecolor=_rgba(EVENT_COLOURS[kind]),
                              label=f"{name}, shown for {flash_s:g} s"))
    return handles


def _clock(t_s: float) -> str:
    t = int(round(t_s))
    return f"{t // 3600:d}:{t % 3600 // 60:02d}:{t % 60:02d}"


# ----------------------------------------------------------------------------------------------
# Writing


def write_animation(path: Path, scene: Scene, playback, times_s, *, fps: int = FPS,
                    fmt: str = "mp4", dpi: int | None = None) -> Animation:
    """Write the frames at ``times_s`` [s] (increasing) of ``playback`` to ``path``: MP4 or
    GIF (``fmt``), ``fps`` frames a second, frames :data:`WIDTH_IN` wide at ``dpi`` (default
    by format). ``playback`` is an :class:`~atnp_sumo.output.airstates.AirPlayback` (anything with
    its ``ids``, ``at(t)``, ``x, y, angle, state``); it is moved forward to each time, so it
    serves one animation. An error leaves nothing at ``path``; so does Ctrl-C or SIGTERM,
    which stops the writing after the frame in hand (the signal is caught while writing, so
    that it never lands inside ffmpeg's pipe or a finalizer) and raises KeyboardInterrupt."""
    if fmt not in FORMATS:
        raise ValueError(f"fmt must be one of {FORMATS}, got {fmt!r}")
    times = np.asarray(times_s, dtype=np.float64)
    if times.ndim != 1 or len(times) == 0 or np.any(np.diff(times) <= 0):
        raise ValueError("times_s must be a non-empty increasing 1-d array")
    path = Path(path)
    if path.is_dir():
        raise InputError("is a folder, not a file", file=path)
    step = float(np.min(np.diff(times))) if len(times) > 1 else 0.0
    plt = _pyplot()
    fig = plt.figure(figsize=figure_size(scene.view_m), dpi=dpi or DPI[fmt],
                     layout="constrained")
    try:
        with StopRequest().installed() as request:
            picture = _Picture(fig, scene, agents=len(playback.ids),
                               flash_s=max(FLASH_S, FLASH_FRAMES * step))
            _encode(path, picture, playback, times, fmt=fmt, fps=fps, request=request)
    finally:
        plt.close(fig)
    return Animation(path, fmt, len(times), picture.width, picture.height, picture.affine,
                     picture.canvas_height)


def _encode(path: Path, picture: _Picture, playback, times: np.ndarray, *, fmt: str, fps: int,
            request: StopRequest) -> None:
    """Every frame into a temporary file beside ``path``, renamed to ``path`` once complete;
    on an error or a stop request the temporary file is removed."""
    writer = None
    try:
        with atomic_file(path) as tmp:
            exact = np.array([*STATE_COLOURS, *EVENT_COLOURS.values(), VERTIPORT_BLUE,
                              (255, 255, 255, 255), (0, 0, 0, 255)], dtype=np.uint8)[:, :3]
            writer = _Mp4(tmp, fps) if fmt == "mp4" else _Gif(tmp, fps, exact)
            for t in times.tolist():
                if request.requested:
                    raise KeyboardInterrupt
                playback.at(t)
                writer.append(picture.render(t, playback))
            done, writer = writer, None
            done.close()
    finally:
        if writer is not None:
            writer.abort()
