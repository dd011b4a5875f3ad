"""Figures of one finished run, drawn from its output folder.

    python -m atnp_sumo.plot RUN_DIR [--output-dir DIR] [--time SECONDS] [--scenario DIR]
        [--no-replay]
    python -m atnp_sumo.plot RUN_DIR --animate [--output-dir DIR] [--fps N]
        [--frame-step SECONDS] [--begin SECONDS] [--end SECONDS] [--format mp4|gif] [--dpi N]

``RUN_DIR`` is the folder ``python -m atnp_sumo.run SCENARIO --output-dir RUN_DIR`` wrote. The
PNGs go to ``RUN_DIR/plots/`` (or ``--output-dir``), one line printed per file:

* ``tracks.png``: the paper's map figure. The region (land, water, population, roads) in grey,
  vertiports as red dots, each airborne agent's positions over the 60 s up to the moment shown
  as blue dots (its position then larger, with an arrow along its heading), the agents standing
  at vertiports then in green, and every flight of the run faintly underneath.
* ``density.png``: the paper's density-grid figure. The predicted density of the busiest flight
  level at that moment, 1, 10 and 20 steps ahead, as the density flight-level policy models it
  (:func:`atnp_sumo.control.density.density_grids`), in expected agents per km².
* ``comparison.png``: air against ground taxis, wait and door-to-door distributions (as the run
  itself draws it), when the run had both (``--mode both``).
* ``timeline.png``: passengers waiting, riding and delivered over time (and SUMO's ground
  deliveries), and the agents airborne per flight level.
* ``noise-map.png``: with ``noise.enabled``, the population and the run's Lden per cell from
  ``noise-exposure.csv``, the cells at 55 dB or more outlined, the vertiports in red.

The moment shown is ``--time`` (snapped to the nearest step of the flight record), by default
the step with the most agents airborne.

Replay: the flight record (``air-fcd.xml``) holds where the airborne agents are but not where
they are going, which the density prediction needs. The air model is pure numpy driven by the
run's one seeded generator, so this command rebuilds the run from ``summary.json`` (the scenario
folder it names, every resolved setting of the run applied, the same seed), steps it without
SUMO up to the moment shown, and checks after every step that its airborne agents are those of
the flight record at the same places (to the record's 0.01 m) and flight levels. A replay that
leaves the record (the code or the region's data changed since the run) is an error;
``--no-replay`` skips it: then there is no ``density.png`` and ``tracks.png`` marks in green
only the agents whose flight ended within the window (at the vertiport nearest its end).

Animation: ``--animate`` writes ``animation.mp4`` and nothing else (no PNGs: it is the slow
one, and the PNGs are a run of the command without it). The air taxis move over the population
and road map in the colours sumo-gui gives their states (an arrow along its heading in the air,
a dot at its vertiport on the ground, ``×n`` where several stand); every LOS and NMAC of
``conflicts.csv`` flashes as a ring where it happened for 30 simulated seconds (and at least two
frames); a box in the corner shows the clock (H:MM:SS of simulated time), the taxis airborne and
the LOS and NMAC counts so far. One frame every ``--frame-step`` simulated seconds (default: the
run, or ``--begin`` to ``--end``, in about 30 s of video, but never less than the air model's
``dt``), ``--fps`` frames a second (default 12). The MP4 is H.264 from the ffmpeg binary the
imageio-ffmpeg package ships (never a system ffmpeg); without one, or with ``--format gif``, a
GIF is written through Pillow instead, and a note says so. It needs ``air-fcd.xml`` and
``air-states.csv``: a ground-only run, or a folder from before ``air-states.csv`` existed, is an
error; a run without ``conflicts.csv`` (``output.conflict_log = false``) is animated without
flashes, with a note. ``--time`` is refused with ``--animate``, and the animation's options
without it.

A ground-only run has no flight record, so no tracks or density. Bad input (no such folder, no
``summary.json``, a malformed file, a ``--time`` outside the run, an option out of range) prints
one line ``error: <file or option>: <what>`` on stderr and exits with code 2 before any figure
is drawn; every PNG and the animation are written under a temporary name and renamed, so none is
ever half written, and Ctrl-C or SIGTERM (exit code 130) leaves no temporary file behind.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path

from atnp_sumo.errors import (
    CommandLineParser,
    InputError,
    os_error_line,
)
from atnp_sumo.experiments.plot_animation import (
    ANIMATION_EDGE_M,
    animation_view,
    check_animation_options,
    prepare_animation,
)
from atnp_sumo.experiments.plot_figures import (
    DENSITY_CELL_M,
    DENSITY_PAD_M,
    DENSITY_STEPS,
    VIEW_PAD_M,
    WINDOW_S,
    busiest_level,
    clock,
    comparison_figure,
    density_figure,
    flight_segments,
    landed_from_record,
    noise_figure,
    region_backdrop,
    timeline_figure,
    track_view,
    tracks_figure,
)
from atnp_sumo.experiments.plot_folder import (
    PROJECT_DIR,
    FlightRecord,
    PassengerTimes,
    RunFolder,
    Vertiports,
    ground_delivery_times,
    load_run,
    load_summary,
    locate_scenario,
    read_flight_record,
    read_passengers,
    read_vertiports,
    reading,
    run_scenario,
)
from atnp_sumo.experiments.plot_operations import (
    charge_series,
    door_figures,
    operations_figures,
    pad_timeline,
    read_vertiport_rates,
)
from atnp_sumo.experiments.plot_replay import (
    FCD_PRECISION_M,
    choose_step,
    replay_departure,
    replay_world,
)
from atnp_sumo.files import recording
from atnp_sumo.output.animation import FORMATS, FPS, VIDEO_S
from atnp_sumo.output.noise import FILE_NAME as NOISE_FILE
from atnp_sumo.runs.airrun import FCD, PASSENGERS
from atnp_sumo.runs.airrun import TRIPINFO as AIR_TRIPINFO
from atnp_sumo.runs.door import DOOR_TRIPS
from atnp_sumo.runs.pipeline import GROUND_TRIPINFO
from atnp_sumo.runs.pipeline import VERTIPORTS_CSV as VERTIPORTS

__all__ = [
    "ANIMATION_EDGE_M", "DENSITY_CELL_M", "DENSITY_PAD_M", "DENSITY_STEPS", "FCD_PRECISION_M",
    "FlightRecord", "PROJECT_DIR", "PassengerTimes", "RunFolder", "VIEW_PAD_M", "Vertiports",
    "WINDOW_S", "animation_view", "busiest_level", "charge_series", "check_animation_options",
    "choose_step", "clock", "comparison_figure", "density_figure", "door_figures",
    "flight_segments", "ground_delivery_times", "landed_from_record", "load_run",
    "load_summary", "locate_scenario", "noise_figure", "operations_figures", "pad_timeline",
    "prepare_animation", "read_flight_record", "read_passengers", "read_vertiport_rates",
    "read_vertiports", "reading", "region_backdrop", "replay_departure", "replay_world",
    "run_scenario", "timeline_figure", "track_view", "tracks_figure",
]


def prepare_figures(run: RunFolder, *, time_s: float | None, replay: bool
                    ) -> tuple[list[tuple[str, Callable[[Path], None]]], list[str]]:
    """Read and check everything, replay the run if asked: ``([(file name, draw(path))],
    notes)``. Raises InputError before anything is drawn."""
    s = run.scenario
    figures, notes = [], []
    fcd_path = run.path(FCD)
    record = step = None
    if fcd_path.is_file():
        record = read_flight_record(fcd_path, lowest_level_m=s["air.lowest_level_m"],
                                    level_spacing_m=s["air.level_spacing_m"],
                                    levels=s["air.flight_levels"])
        if len(record.times_s) == 0:
            notes.append(f"{fcd_path} holds no time step: no tracks.png or density.png")
            record = None
    else:
        why = ("a ground-only run" if s["mode"] == "ground"
               else "output.fcd was off" if not s["output.fcd"] else "missing")
        notes.append(f"no {FCD} ({why}): no tracks.png or density.png")
    door = s["demand.trips"] == "door-to-door"
    if door and replay:
        replay = False  # SUMO fed the air demand: the air model alone cannot replay it
        notes.append("door to door: the air demand came from SUMO during the run, so the air "
                     "model cannot be replayed alone: no density.png")
    if record is not None:
        step = choose_step(record, time_s, s["air.dt_s"])
        vertiports = read_vertiports(run.path(VERTIPORTS))
        world = replay_world(s, record, step, fcd_path=fcd_path) if replay else None
        backdrop = region_backdrop(s)
        figures.append(("tracks.png", tracks_figure(run, record, vertiports, backdrop, step,
                                                    world)))
        if world is not None:
            density = density_figure(run, world, vertiports, backdrop.land_mask,
                                     backdrop.region.side_m)
            if density is None:
                notes.append(f"no agent airborne at t = {record.times_s[step]:g} s: no "
                             "density.png (pick another --time)")
            else:
                figures.append(("density.png", density))
        elif not door:
            notes.append("--no-replay: no density.png")
    if door:
        notes.append("door to door: no comparison.png (door-legs.png compares the modes)")
    elif run.path(AIR_TRIPINFO).is_file() and run.path(GROUND_TRIPINFO).is_file():
        figures.append(("comparison.png", comparison_figure(run)))
    else:
        notes.append(f"comparison.png needs both {AIR_TRIPINFO} and {GROUND_TRIPINFO} "
                     "(a --mode both run)")
    if run.path(PASSENGERS).is_file():
        figures.append(("timeline.png", timeline_figure(run, record, step)))
    else:
        notes.append(f"no {PASSENGERS}: no timeline.png")
    operations = any(s[f"vertiports.{k}"] for k in ("pads", "stands", "landing_s", "takeoff_s",
                                                     "board_s", "alight_s")) \
        or s["air.battery_kwh"] > 0 or s["demand.profile"] != "constant"
    if operations:
        more, why = operations_figures(run)
        figures += more
        notes += why
    if run.path(NOISE_FILE).is_file():
        figures.append(("noise-map.png", noise_figure(run)))
    elif s["noise.enabled"]:
        notes.append(f"no {NOISE_FILE}: no noise-map.png")
    if run.path(DOOR_TRIPS).is_file():
        figures += door_figures(run)
    elif door:
        notes.append(f"no {DOOR_TRIPS}: no door-to-door figures")
    return figures, notes



def get_parser() -> argparse.ArgumentParser:
    p = CommandLineParser(prog="python -m atnp_sumo.plot", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir", metavar="RUN_DIR", help="output folder of python -m atnp_sumo.run")
    p.add_argument("--output-dir",
                   help="where the PNGs or the animation go (default RUN_DIR/plots)")
    p.add_argument("--time", type=float, metavar="SECONDS",
                   help="simulated time shown by tracks.png and density.png (default: the "
                        "moment with the most agents airborne)")
    p.add_argument("--scenario", metavar="DIR",
                   help="the run's scenario folder, if the one summary.json names is not found")
    p.add_argument("--no-replay", action="store_true",
                   help="do not re-run the air model: no density.png")
    a = p.add_argument_group("animation", "with --animate: animation.mp4 (or .gif) and no PNGs")
    a.add_argument("--animate", action="store_true",
                   help="write the animation of the air fleet instead of the PNGs")
    a.add_argument("--fps", type=int, metavar="N",
                   help=f"frames per second of video (default {FPS})")
    a.add_argument("--frame-step", type=float, metavar="SECONDS",
                   help=f"simulated seconds per frame (default: the window in about "
                        f"{VIDEO_S:g} s of video, at least the air model's dt)")
    a.add_argument("--begin", type=float, metavar="SECONDS",
                   help="simulated time of the first frame (default 0)")
    a.add_argument("--end", type=float, metavar="SECONDS",
                   help="simulated time of the last frame (default: the run's end)")
    a.add_argument("--format", choices=FORMATS,
                   help="mp4 (default; GIF when imageio-ffmpeg's ffmpeg is missing) or gif")
    a.add_argument("--dpi", type=int, metavar="N",
                   help="pixels per inch of the frames, 9.6 in wide (default 100: 960 pixels; "
                        "GIF 72)")
    return p


def main(argv=None) -> int:
    args = get_parser().parse_args(argv)
    from atnp_sumo.files import check_folder_argument, check_output_dir

    try:
        if args.time is not None and not math.isfinite(args.time):
            raise InputError("must be a finite number of seconds", key="--time", value=args.time)
        check_animation_options(args)
        check_folder_argument(args.output_dir)
        run = load_run(Path(args.run_dir), Path(args.scenario) if args.scenario else None)
        if args.animate:
            name, draw, notes = prepare_animation(
                run, fps=args.fps or FPS, frame_step_s=args.frame_step, begin_s=args.begin,
                end_s=args.end, fmt=args.format, dpi=args.dpi)
            figures = [(name, draw)]
        else:
            figures, notes = prepare_figures(run, time_s=args.time, replay=not args.no_replay)
        out_dir = check_output_dir(Path(args.output_dir) if args.output_dir
                                   else run.directory / "plots")
    except InputError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the machine refused a read
        print(f"error: {os_error_line(err)}", file=sys.stderr)
        return 2
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    # the figures replace only figures this command wrote (the folder's manifest)
    with recording(out_dir, adopt=[name for name, _ in figures], kind="plot"):
        for name, draw in figures:
            path = out_dir / name
            try:
                draw(path)
            except OSError as err:  # the folder filled up or went away meanwhile
                print(f"error: {os_error_line(err, path)}", file=sys.stderr)
                return 2
            except InputError as err:
                print(f"error: {err}", file=sys.stderr)
                return 2
            print(f"wrote {path}")
    return 0

