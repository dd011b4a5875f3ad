"""The animation of one run (``--animate``): its view, its frames from air-states.csv and the
conflict log, and the options checked before anything is drawn.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np

from atnp_sumo.errors import (
    InputError,
)
from atnp_sumo.experiments.plot_figures import VIEW_PAD_M, clock, region_backdrop
from atnp_sumo.experiments.plot_folder import RunFolder, Vertiports, read_vertiports
from atnp_sumo.runs.airrun import FCD
from atnp_sumo.runs.pipeline import VERTIPORTS_CSV as VERTIPORTS

ANIMATION_EDGE_M = 500.0  # [m] beyond a flight that leaves the region square


def animation_view(vertiports: Vertiports, x: np.ndarray, y: np.ndarray,
                   width_m: float, height_m: float | None = None) -> tuple:
    """(x0, x1, y0, y1) [m]: the vertiports and every recorded position ``x, y``, padded as
    the track map is within the region (``width_m`` by ``height_m``; a square when
    ``height_m`` is None), and a flight that leaves the region kept in view."""
    height_m = width_m if height_m is None else height_m
    view = []
    for values, extent in ((np.concatenate([vertiports.x, x]), width_m),
                           (np.concatenate([vertiports.y, y]), height_m)):
        lo, hi = float(values.min()), float(values.max())
        view += [min(max(0.0, lo - VIEW_PAD_M), lo - ANIMATION_EDGE_M),
                 max(min(extent, hi + VIEW_PAD_M), hi + ANIMATION_EDGE_M)]
    return tuple(view)


def _playback(run: RunFolder):
    """The air fleet's playback of ``run``, from air-states.csv (beside its FCD)."""
    from atnp_sumo.output.airstates import FILE_NAME as AIR_STATES
    from atnp_sumo.output.airstates import AirPlayback, TrackError

    s = run.scenario
    fcd_path, states_path = run.path(FCD), run.path(AIR_STATES)
    if s["mode"] == "ground":
        raise InputError("a ground-only run: there is no air fleet to animate", file=run.directory)
    if not fcd_path.is_file():
        why = "output.fcd was off" if not s["output.fcd"] else "not found"
        raise InputError(f"{why}: there is no air fleet to animate", file=fcd_path)
    if not states_path.is_file():
        raise InputError("not found (runs made before air-states.csv existed lack it: run "
                         "again to animate)", file=states_path)
    try:
        playback = AirPlayback(run.directory)
    except TrackError as error:
        raise InputError(str(error)) from None
    if not playback.ids:
        raise InputError("no air taxi in it: there is no air fleet to animate", file=states_path)
    return playback


def _frames(last_s: float, *, fps: int, frame_step_s: float | None, begin_s: float | None,
            end_s: float | None, dt_s: float) -> tuple[float, float, float, np.ndarray]:
    """``(begin, end, step, frame times)`` of the window asked for, checked against the run's
    end (``last_s``) and the most frames an animation may have."""
    from atnp_sumo.output import animation

    for flag, value in (("--begin", begin_s), ("--end", end_s)):
        if value is not None and value > last_s + 1e-9:
            raise InputError(f"after the run's end ({last_s:g} s)", key=flag, value=value)
    begin = 0.0 if begin_s is None else begin_s
    end = last_s if end_s is None else end_s
    if end <= begin:
        raise InputError(f"must be after the first frame ({begin:g} s)", key="--end", value=end)
    step = frame_step_s or animation.frame_step(begin, end, fps=fps, dt_s=dt_s)
    count = int(math.floor((end - begin) / step + 1e-9)) + 1
    if count > animation.MAX_FRAMES:
        raise InputError(f"{count} frames, more than {animation.MAX_FRAMES}: take a longer "
                         "--frame-step or a shorter --begin/--end window", key="--frame-step",
                         value=step)
    return begin, end, step, animation.frame_times(begin, end, step)


def _encounters(run: RunFolder, notes: list[str]):
    """``(encounters, caption)``: the run's conflict log to flash, or None and a caption saying
    why there is none (also added to ``notes``)."""
    from atnp_sumo.output.events import FILE_NAME as CONFLICTS
    from atnp_sumo.output.events import read_conflict_log

    s = run.scenario
    conflicts = run.path(CONFLICTS)
    if not conflicts.is_file():
        why = "output.conflict_log = false" if not s["output.conflict_log"] else "missing"
        notes.append(f"no {CONFLICTS} ({why}): the animation flashes no LOS or NMAC")
        return None, f"no {CONFLICTS}: no LOS/NMAC"
    try:
        encounters = read_conflict_log(conflicts)
    except OSError as exc:
        raise InputError(f"cannot read ({exc.strerror or exc})", file=conflicts) from None
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", file=conflicts) from None
    except ValueError as error:  # names the file and the line
        raise InputError(str(error)) from None
    unknown = sorted(set(encounters["kind"].tolist()) - {"los", "nmac"})
    if unknown:
        raise InputError(f"an event of kind {unknown[0]!r} (expected los or nmac)",
                         file=conflicts)
    return encounters, None


def _check_gif_memory(view_m, frames: int, dpi: int | None, step: float) -> None:
    """A GIF is held in memory until written: frames x pixels, bounded by what is free."""
    from atnp_sumo.output import animation
    from atnp_sumo.runs.resources import HEADROOM, available_bytes

    width_in, height_in = animation.figure_size(view_m)
    frame_dpi = dpi or animation.DPI["gif"]
    need = frames * (width_in * frame_dpi) * (height_in * frame_dpi) * 1.2
    have = available_bytes()
    if need > HEADROOM * have:
        raise InputError(f"{frames} GIF frames need about {need / 1e9:,.1f} GB of "
                         f"memory, more than the {have / 1e9:,.1f} GB available: take a "
                         "longer --frame-step, a lower --dpi or --format mp4",
                         key="--frame-step", value=step)


def prepare_animation(run: RunFolder, *, fps: int, frame_step_s: float | None,
                      begin_s: float | None, end_s: float | None, fmt: str | None,
                      dpi: int | None) -> tuple[str, Callable[[Path], object], list[str]]:
    """Read and check what the animation needs: ``(file name, draw(path), notes)``; ``draw``
    returns the :class:`~atnp_sumo.output.animation.Animation` and can be called once (it plays
    the run forward). Raises InputError before anything is drawn."""
    from atnp_sumo.output import animation

    s = run.scenario
    notes = []
    playback = _playback(run)
    begin, _, step, times = _frames(playback.end_s, fps=fps, frame_step_s=frame_step_s,
                                    begin_s=begin_s, end_s=end_s, dt_s=s["air.dt_s"])
    encounters, caption = _encounters(run, notes)
    if fmt in (None, "mp4") and animation.ffmpeg_exe() is None:
        notes.append("no ffmpeg from imageio-ffmpeg (pip install imageio-ffmpeg): writing a "
                     "GIF with Pillow instead of an MP4")
        fmt = "gif"
    fmt = fmt or "mp4"
    notes.append(f"animation: {len(times)} frames, {step:g} simulated s each, {clock(begin)} to "
                 f"{clock(times[-1])}, at {fps} fps ({len(times) / fps:.1f} s of video)")

    vertiports = read_vertiports(run.path(VERTIPORTS))
    backdrop = region_backdrop(s)
    levels = s["air.flight_levels"]
    title = (f"{run.label}: the air fleet\n{len(playback.ids)} air taxis; "
             f"{s['control.assignment']} / {s['control.flight_level']} / "
             f"{s['control.trajectory']}, {levels} flight level{'s' if levels > 1 else ''}")
    scene = animation.Scene(
        backdrop=backdrop, title=title,
        view_m=animation_view(vertiports, *playback.recorded_xy(), backdrop.region.width_m,
                              backdrop.region.height_m),
        vertiport_x=vertiports.x, vertiport_y=vertiports.y, vertiport_ids=vertiports.ids,
        encounters=encounters, caption=caption)
    if fmt == "gif":
        _check_gif_memory(scene.view_m, len(times), dpi, step)
    return f"animation.{fmt}", partial(animation.write_animation, scene=scene,
                                       playback=playback, times_s=times, fps=fps, fmt=fmt,
                                       dpi=dpi), notes


def check_animation_options(args: argparse.Namespace) -> None:
    """The animation's options alone (before the run folder is read)."""
    given = {"--fps": args.fps, "--frame-step": args.frame_step, "--begin": args.begin,
             "--end": args.end, "--format": args.format, "--dpi": args.dpi}
    if not args.animate:
        for flag, value in given.items():
            if value is not None:
                raise InputError("only with --animate", key=flag, value=value)
        return
    if args.time is not None:
        raise InputError("not with --animate (--begin and --end choose its window)",
                         key="--time", value=args.time)
    if args.fps is not None and not 1 <= args.fps <= 120:
        raise InputError("must be 1 to 120 frames per second", key="--fps", value=args.fps)
    if args.frame_step is not None and not (math.isfinite(args.frame_step)
                                            and args.frame_step > 0):
        raise InputError("must be a positive number of simulated seconds", key="--frame-step",
                         value=args.frame_step)
    for flag, value in (("--begin", args.begin), ("--end", args.end)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise InputError("must be a finite number of seconds, 0 or more", key=flag,
                             value=value)
    if args.begin is not None and args.end is not None and args.end <= args.begin:
        raise InputError(f"must be after --begin ({args.begin:g} s)", key="--end",
                         value=args.end)
    if args.dpi is not None and not 20 <= args.dpi <= 400:
        raise InputError("must be 20 to 400", key="--dpi", value=args.dpi)


